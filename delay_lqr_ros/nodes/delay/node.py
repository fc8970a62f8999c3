"""The delay node: the actuator's time delay, and the only node that knows it.

Each command on ``actuator_command`` (stamped with its sample time kT) is forwarded on
``applied_force`` stamped kT + lambda, the instant it reaches the structure, fractional
periods included: the command's own bytes, re-stamped, when it comes in the loop's layout (see
:mod:`..transport.wire`), else its forces in a message of that layout (names
``actuator_1..r``).  Forces are never reordered: the out stamp is max(kT + lambda, previous out
stamp), so a shorter delay set mid-run cannot make a force overtake an earlier one.

Lockstep sim time: the force is forwarded at once; the plant switches to it at the instant its
stamp says.  A change of ``delay`` applies to the commands received from then on.  A drift
(``drift: step|ramp``, :mod:`.drift`) moves the delay to ``drift_delay``, by the command's stamp.

A command it cannot use (undecodable, malformed, a repeated or earlier stamp, a stamp out of
window; see :mod:`..common.faults`) is dropped and counted, so the forces it forwards are
stamped in order and finite.  The window: in lockstep within one period of the last command's
stamp (commands follow the states, one period apart), in real time within [now - 10 s, now +
T] of its clock.  A force beyond the actuator capacity ``max_force`` is clipped to it and
forwarded (counted as ``clipped``): a dropped command would stall a lockstep loop, a clipped
one acts as a saturated actuator would.

Real-time mode (``mode: realtime``): the node takes its commands every T and before each
release (:mod:`..common.polled`: a flood cannot queue ahead of the loop), holds each until kT
+ lambda of ROS time (the system clock), on a timer re-armed for the next release, and then
publishes it stamped with the instant it really released it.  A command taken after its release
time (a loop slower than lambda, or lambda below T and the loop's latency) goes at once, unless
it arrived more than ``stale_tolerance`` late: it is then dropped as ``'late'``, never applied.
At most max_delay / T + ``core.realtime_schedule.RELEASE_MARGIN`` commands wait; a command
beyond that is dropped and counted (``'queue_full'``).

Lifecycle (see :mod:`..common.loop_node`): while inactive the node forwards
nothing; a command then is dropped and counted as ``inactive`` (a lockstep
plant waiting for its force ends the episode after ``peer_timeout``).
"""

from sensor_msgs.msg import JointState

from ..transport import topics
from ..common.executor import spin_node, timer_callback
from ..common.faults import realtime_window
from ..common.loop_node import LoopNode
from ..common.wall_clock import now_ns, wall_clock
from ..transport.messages import read_force
from ..common.params import REALTIME
from .params import check_delay, DELAY_SPECS
from ..common.readiness import all_matched, Readiness
from ..transport.wire import force_format
from .drift import Drift
from ...core.capacity import clip_force
from ...core.discretization import decompose_delay
from ...core.realtime_schedule import ReleaseQueue

MIN_WAIT_NS = 1000
"""Shortest wait [ns] the release timer is armed for (a command already due goes next)."""


class DelayNode(LoopNode):
    """Re-stamps each command with the time it reaches the structure."""

    def __init__(self, **kwargs):
        super().__init__('delay', **kwargs)

    def configure_loop(self):
        """Create the forwarding publisher, read the delay, subscribe to the commands."""
        self._applied_pub = self.guarded_publisher(
            JointState, topics.APPLIED_FORCE, topics.LOOP_QOS)
        self._last_ns = None
        self._queue = None
        self._drift = Drift(self.get_logger())
        self.parameters(DELAY_SPECS, check_delay, self._configure)
        if self._config.mode == REALTIME:
            self._queue = ReleaseQueue(self._config.capacity)
            self._wall = wall_clock()
            self._release_timer = self.create_timer(
                self._config.common.sample_period, timer_callback(self._release),
                clock=self._wall, autostart=False)
        n_actuators = self._config.common.building.n_actuators
        wire = force_format(n_actuators)
        self._restamp = wire.restamp
        read = wire.reader(lambda msg: read_force(msg, n_actuators, topics.ACTUATOR_COMMAND))
        limit = self._config.max_force

        def read_forwarded(data):
            """Return (stamp, (the command's bytes in the loop's layout, its forces))."""
            stamp, force = read(data)
            within, peak = clip_force(force, limit)
            if peak <= limit:
                return stamp, (data if wire.checked_stamp(data) is not None
                               else wire.encode(stamp, force), None)
            return stamp, (None, (within, peak))

        def clipped(stamp, beyond):
            """Return the bytes of a command clipped to max_force, ``(forces, peak)``; count it."""
            within, peak = beyond
            self.guard.clip(topics.ACTUATOR_COMMAND, f'{topics.ACTUATOR_COMMAND}: force '
                            f'{peak:g} N beyond max_force = {limit:g} N')
            return wire.encode(stamp, within)
        self._read, self._clipped = read_forwarded, clipped
        self._command_sub = self.create_loop_input(
            JointState, topics.ACTUATOR_COMMAND, self._on_command, topics.LOOP_QOS,
            polled=self._queue is not None, period=self._config.common.sample_period)
        self.readiness = Readiness(self, (
            (topics.ACTUATOR_COMMAND, lambda: self._command_sub.get_publisher_count() >= 1),
            (topics.APPLIED_FORCE,
             lambda: all_matched(self._applied_pub, self, topics.APPLIED_FORCE))),
            {topics.APPLIED_FORCE: self._applied_pub})

    def health_values(self):
        """Return the delay node's entries of its /diagnostics status."""
        return {'queue_depth': len(self._queue) if self._queue is not None else 0,
                'mode': self._config.mode, 'delay_s': self.delay}

    def in_episode(self):
        """Return True once a command has been forwarded or queued."""
        return self._last_ns is not None or bool(self._queue)

    def on_episode_end(self, msg):
        """Log the totals when the plant ends the episode."""
        self.get_logger().info(f'episode end: actuator_command {self.guard.totals()}')

    @property
    def delay(self):
        """The actual delay [s] of the last command (before one: ``delay``)."""
        return self._config.delay if self._drift.delay is None else self._drift.delay

    def _configure(self, config, changed):
        self._config = config
        delay_periods, delay_lead = decompose_delay(config.delay, config.common.sample_period)
        self.get_logger().info(f'delay {config.delay:g} s = {delay_periods} T - {delay_lead:g} s')

    def _on_command(self, data, arrived_ns=None):
        if not self.active:
            topic = topics.ACTUATOR_COMMAND
            self.guard.drop(topic, 'inactive', f'{topic}: the delay node is inactive')
            return
        if self._queue is not None:  # polled: judged at its arrival
            now, config = arrived_ns, self._config
            command = self.guard.read(
                topics.ACTUATOR_COMMAND, self._read, data,
                window=realtime_window(now, config.common.period_ns),
                late=(now - config.delay_ns - config.stale_ns, 'delay + stale_tolerance'))
        else:
            command = self.guard.read(topics.ACTUATOR_COMMAND, self._read, data,
                                      step=self._config.common.period_ns)
        if command is None:
            return
        stamp, (forwarded, beyond) = command
        if forwarded is None:
            forwarded = self._clipped(stamp, beyond)
        if self._queue is not None:
            self._hold(stamp, forwarded)
            return
        out_ns = stamp + self._drift.delay_ns(stamp, self._config)
        if self._last_ns is not None and out_ns < self._last_ns:
            out_ns = self._last_ns
        self._last_ns = out_ns
        self._applied_pub.publish(self._restamp(forwarded, out_ns))

    def _hold(self, stamp, forwarded):
        """Queue a real-time command for release at its stamp + lambda."""
        idle = not len(self._queue)
        if not self._queue.push(stamp + self._drift.delay_ns(stamp, self._config), forwarded):
            self.guard.drop(
                topics.ACTUATOR_COMMAND, 'queue_full',
                f'{topics.ACTUATOR_COMMAND}: {self._queue.capacity} commands already wait for '
                f'release (command stamped {stamp} ns)')
            return
        now = now_ns()
        # A first command arms the timer; a head overdue by a period re-arms it, in case the
        # release timer missed its call.
        if idle or now - self._queue.next_release > self._config.common.period_ns:
            self._arm(now)

    def _release(self):
        """Publish every command whose release time has come, stamped with the release instant."""
        self.take_polled()
        now = now_ns()
        for forwarded in self._queue.due(now):
            out_ns = now if self._last_ns is None else max(now, self._last_ns)
            self._last_ns = out_ns
            self._applied_pub.publish(self._restamp(forwarded, out_ns))
        self._arm(now)

    def _arm(self, now):
        """Make the release timer fire at the next release time (or stop it when none waits)."""
        release = self._queue.next_release
        if release is None:
            self._release_timer.cancel()
            return
        self._release_timer.timer_period_ns = max(release - now, MIN_WAIT_NS)
        self._release_timer.reset()


def main(args=None):
    """Run the delay node."""
    spin_node(DelayNode, args)


if __name__ == '__main__':
    main()
