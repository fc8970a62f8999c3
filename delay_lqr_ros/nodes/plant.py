"""The plant node: the shear building under the ground motion, integrated exactly.

Lockstep sim time: the plant owns the clock.  For each sample k it publishes
the ground acceleration g(k) and the state Z(k), both stamped kT, and /clock =
kT every ``clock_period`` of sim time (and at the end of the episode),
then waits for the force that answers Z(k) (each state produces one command,
which the delay node forwards once).  Forces issued later act from (k+1)T on
at the earliest, so it then knows every force acting on [kT, (k+1)T): it
publishes the floor accelerations at kT+ (with the force acting from kT),
integrates to Z(k+1), switching force at the instants the stamps say, and goes
on with k + 1.  After N = duration / T samples, or when the response diverges,
it publishes ``episode_end``.  The plant never knows the actuator delay.

Real-time mode (``mode: realtime``): the plant steps on a wall-clock timer at
1/T.  Sample k is stamped start + kT in ROS time (the system clock; /clock is
not published).  Each force acts from the instant it arrives (see
:class:`.schedule.ForceTimeline`); once the end of sample k has passed, the
plant integrates it exactly with those segments and publishes sample k + 1
(several samples after a missed tick).  When no force has arrived for
``watchdog_timeout`` it applies ``watchdog_action`` (zero force, or hold the
last one) until a force arrives again; it looks at the samples the plant
publishes on time, not at those it catches up after a missed tick (their
forces may still wait in its own queue).  ``episode_end`` then carries a
``realtime`` report: the start, tick jitter, late samples, missed ticks,
release-to-arrival latency and the watchdog's gaps.

Faults (see :mod:`.faults`): a force the plant cannot use (malformed; in
lockstep also one stamped before the previous one or before the sample it
would answer, or beyond :data:`PENDING_LIMIT` forces held) is dropped and
counted; in lockstep the plant then goes on waiting.  Peers not found within
``startup_timeout``, or (lockstep) no force answering a state within
``peer_timeout``, end the episode with reason 'startup_timeout' or
'peer_timeout' and a one-line ``error`` that says which peer.
``episode_end`` carries the drops (``dropped``) and that ``error``.
"""

from collections import deque
import json

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String

from . import topics
from .executor import spin_node
from .faults import InputGuard, MONOTONIC
from .messages import read_force
from .common_params import REALTIME
from .parameters import ParameterSet
from .plant_params import check_plant, GROUND_PARAMETERS, PLANT_SPECS
from .schedule import ForceTimeline, RESOLUTION_NS
from .timing import period_timing, spread
from .wire import floor_acceleration_format, force_format, ground_format, state_format
from ..core.discretization import NS_PER_S, SampleIntegrator, seconds_to_ns
from ..core.simulation import is_diverged, saturate

STARTUP_POLL = 0.02
"""Period [s, wall clock] at which the plant looks for its peers before starting."""

PEER_POLL = 0.1
"""Period [s, wall clock] at which the lockstep plant checks that its peers still answer."""

PENDING_LIMIT = 10_000
"""Most forces the lockstep plant holds for later samples (at T = 2 ms, delays up to 20 s);
a force beyond it is dropped ('queue_full')."""

FUTURE_TOLERANCE_NS = 1_000_000
"""Real-time mode: a force that arrives more than this before its release stamp is reported
(the delay node's clock is ahead of the plant's, or it runs in lockstep mode)."""


class PlantNode(Node):
    """Publishes the building's response and integrates it under the applied force."""

    def __init__(self, **kwargs):
        super().__init__('plant', **kwargs)
        self._clock_pub = self.create_publisher(ClockMsg, topics.CLOCK, topics.CLOCK_QOS)
        self._clock_msg = ClockMsg()
        self._state_pub = self.create_publisher(JointState, topics.STATE, topics.LOOP_QOS)
        self._accel_pub = self.create_publisher(
            JointState, topics.FLOOR_ACCELERATION, topics.LOOP_QOS)
        self._ground_pub = self.create_publisher(Imu, topics.GROUND_ACCELERATION, topics.LOOP_QOS)
        self._end_pub = self.create_publisher(String, topics.EPISODE_END, topics.LATCHED_QOS)
        self._running = False
        self._finished = False
        self._timeline = None
        self._guard = InputGuard(self.get_logger())
        self._peer_timer = None
        self.error = None
        """One-line reason of an episode that failed ('startup_timeout', 'peer_timeout')."""
        self.done = Future()
        """Completed with the ``episode_end`` summary (a dict) when the episode ends."""
        self._params = ParameterSet(self, PLANT_SPECS, check_plant, self._configure)
        self._force_sub = self.create_subscription(
            JointState, topics.APPLIED_FORCE, self._on_force, topics.LOOP_QOS, raw=True)
        self._matched_since = None
        self._startup_timer = self.create_timer(
            STARTUP_POLL, self._try_start, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._waiting_since = self._startup_timer.clock.now()
        self.get_logger().info(
            f'{self._samples} samples of T = {self._config.common.sample_period:g} s; '
            'waiting for controller, delay' + (
                ' and recorder' if self._config.wait_for_recorder else ''))

    @property
    def sample(self):
        """Index k of the sample in progress."""
        return self._k

    @property
    def finished(self):
        """True once the episode has ended."""
        return self._finished

    @property
    def dropped(self):
        """Forces dropped so far, ``{'applied_force': {reason: count}}``."""
        return self._guard.dropped

    @property
    def pending(self):
        """Number of forces held for later samples (lockstep)."""
        return len(self._pending)

    def _configure(self, config, changed):
        """Take a validated configuration (ground motion changes only before the start)."""
        self._config = config
        self._clock_period_ns = seconds_to_ns(config.clock_period)
        if self._timeline is not None:
            self._timeline.configure_watchdog(
                seconds_to_ns(config.watchdog_timeout), config.watchdog_action)
        if 'sample_period' not in changed and not changed & set(GROUND_PARAMETERS):
            if 'force_limit' in changed:
                self.get_logger().info(
                    f'force_limit = {config.force_limit:g} N from the next sample')
            return
        building = config.common.building
        a, b, e = building.state_space()
        self._ca, self._da = building.absolute_acceleration_output()
        self._integrator = SampleIntegrator(
            a, b, e, config.common.sample_period, self._ca, self._da)
        if config.mode == REALTIME:
            # Every segment a real-time sample can have, computed now rather than mid-tick.
            period = self._integrator.period_ns
            for duration in range(0, period + 1, RESOLUTION_NS):
                self._integrator.segment(duration)
                self._integrator.segment(period - duration)
        n, r = building.n, building.r
        self._state_wire, self._accel_wire = state_format(n), floor_acceleration_format(n)
        self._ground_wire = ground_format()
        self._read_force = force_format(r).reader(lambda msg: read_force(msg, r))
        self._next_clock_ns = 0
        self._period_ns = self._integrator.period_ns
        self._ground = config.ground.tolist()  # Python floats: cheaper per sample
        self._samples = len(config.ground) - 1
        self._k = 0
        self._z = [0.0] * (2 * building.n)  # Python floats: encoded and checked every sample
        self._acting = (0.0,) * building.r
        self._pending = deque()
        self._received = 0
        self._saturated = 0

    def _peers_matched(self):
        """Return True once controller, delay node (and recorder) are connected."""
        recorder = self._config.wait_for_recorder
        matched = (
            self._state_pub.get_subscription_count() >= 1 + recorder
            and self._force_sub.get_publisher_count() >= 1
            and self.count_subscribers(topics.ACTUATOR_COMMAND) >= 1 + recorder
            and self.count_publishers(topics.ACTUATOR_COMMAND) >= 1)
        if recorder:
            matched = (matched and self._accel_pub.get_subscription_count() >= 1
                       and self._ground_pub.get_subscription_count() >= 1
                       and self.count_subscribers(topics.APPLIED_FORCE) >= 2)
        return matched

    def _missing_peers(self):
        """Return a phrase naming the peers not found, e.g. 'controller and delay node'."""
        found = {'controller': self.count_publishers(topics.ACTUATOR_COMMAND) >= 1,
                 'delay node': self._force_sub.get_publisher_count() >= 1}
        if self._config.wait_for_recorder:
            found['recorder'] = self._accel_pub.get_subscription_count() >= 1
        missing = [name for name, ok in found.items() if not ok]
        return ' and '.join(missing)

    def _try_start(self):
        """Start the episode once the peers are matched and the settle time has passed."""
        now = self._startup_timer.clock.now()
        if not self._peers_matched():
            self._matched_since = None
            waited = (now - self._waiting_since).nanoseconds / 1e9
            limit = self._config.startup_timeout
            if limit and waited >= limit:
                self._stop_timer(self._startup_timer)
                missing = self._missing_peers()
                if missing:
                    verb = 'are they' if ' and ' in missing else 'is it'
                    why = (f'{missing} not found after {limit:g} s: {verb} running, with the '
                           f'same ROS_DOMAIN_ID and namespace ({self.get_namespace()})?')
                else:
                    why = (f'peers found but not all their topics matched after {limit:g} s: '
                           'do their topic names and QoS match?')
                self._fail('startup_timeout', why)
            return
        if self._matched_since is None:
            self._matched_since = now
        if (now - self._matched_since).nanoseconds < self._config.startup_delay * 1e9:
            return
        self._stop_timer(self._startup_timer)
        self._params.lock(
            GROUND_PARAMETERS, 'the episode has started: record, record_units, pga_g and '
            'duration can only change before it starts')
        self._running = True
        self.get_logger().info('peers matched: episode starts')
        if self._config.mode == REALTIME:
            self._start_realtime()
        else:
            self._watched = (self._k, now)
            self._peer_timer = self.create_timer(
                PEER_POLL, self._check_peers, clock=self._startup_timer.clock)
            self._publish_sample()

    def _stop_timer(self, timer):
        timer.cancel()
        self.destroy_timer(timer)

    def _check_peers(self):
        """End a lockstep episode whose sample k has waited peer_timeout for its force."""
        now = self._peer_timer.clock.now()
        k, since = self._watched
        if k != self._k:
            self._watched = (self._k, now)
            return
        limit = self._config.peer_timeout
        if not limit or (now - since).nanoseconds < limit * 1e9:
            return
        missing = self._missing_peers()
        why = (f'{missing} no longer found' if missing else
               'the controller and the delay node are matched but silent, or their answers '
               f'were dropped (dropped: {self.dropped or "none"})')
        self._fail('peer_timeout', (
            f'no applied_force answering the state of sample {k} '
            f'(t = {k * self._config.common.sample_period:g} s) within peer_timeout = '
            f'{limit:g} s: {why}'))

    def _publish_sample(self):
        k = self._k
        time_ns = k * self._period_ns
        if time_ns >= self._next_clock_ns:
            self._publish_clock(time_ns)
        self._ground_pub.publish(self._ground_wire.encode(time_ns, (self._ground[k],)))
        self._state_pub.publish(self._state_wire.encode(time_ns, self._z))

    def _publish_clock(self, time_ns):
        self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = divmod(time_ns, NS_PER_S)
        self._clock_pub.publish(self._clock_msg)
        self._next_clock_ns = time_ns + self._clock_period_ns

    def _on_force(self, msg):
        topic = topics.APPLIED_FORCE
        if not self._running:
            self._guard.drop(topic, 'outside_episode', f'{topic}: no episode running')
            return
        if self._timeline is not None:
            force = self._guard.read(topic, self._read_force, msg, order=None)
            if force is not None:
                self._arrive(*force)
            return
        if len(self._pending) >= PENDING_LIMIT:
            self._guard.drop(topic, 'queue_full', f'{topic}: {PENDING_LIMIT} forces are held '
                                                  'for later samples already')
            return
        force = self._guard.read(topic, self._read_force, msg, MONOTONIC,
                                 earliest=self._k * self._period_ns)
        if force is None:
            return
        self._pending.append(force)
        self._received += 1
        if self._received > self._k:
            self._advance()

    def _advance(self):
        """Complete sample k: integrate to Z(k+1), publish the floor accelerations at kT+."""
        k, period = self._k, self._period_ns
        start = k * period
        end = start + period
        pending = self._pending
        while pending and pending[0][0] <= start:
            self._acting = pending.popleft()[1]
        segments = []
        force = self._acting
        while pending and pending[0][0] < end:
            stamp, following = pending.popleft()
            segments.append((stamp - start, force))
            start, force = stamp, following
        segments.append((end - start, force))
        self._acting = force
        values = self._integrator.advance(
            self._z, self._ground[k], self._ground[k + 1], self._clip(segments)).tolist()
        n_state = len(self._z)
        self._z = values[:n_state]
        self._accel_pub.publish(self._accel_wire.encode(k * period, values[n_state:]))
        if self._next_sample():
            self._publish_sample()

    def _clip(self, segments):
        """Apply the force limit to each segment; count the sample if it clipped."""
        limit = self._config.force_limit
        if not limit:
            return segments
        clipped = [(duration, saturate(f, limit)) for duration, f in segments]
        if any(not np.array_equal(c, f) for (_, c), (_, f) in zip(clipped, segments)):
            self._saturated += 1
        return clipped

    def _next_sample(self):
        """Go on to sample k + 1 (Z(k+1) is in); return False if the episode ended there."""
        self._k += 1
        if self._k == self._samples:
            self._end('completed')
        elif is_diverged(self._z):
            self._end('diverged')
        else:
            return True
        return False

    def _start_realtime(self):
        """Publish sample 0 now, then complete one sample per tick of the wall clock."""
        config = self._config
        self._wall = Clock(clock_type=ClockType.SYSTEM_TIME)
        start = self._wall.now().nanoseconds
        self._timeline = ForceTimeline(
            len(self._acting), self._integrator.period_ns, start,
            seconds_to_ns(config.watchdog_timeout), config.watchdog_action)
        self._published = []
        self._missed = 0
        self._tripped = False
        self._publish_realtime_sample(start)
        self._tick_timer = self.create_timer(
            config.common.sample_period, self._tick, clock=self._wall)

    def _publish_realtime_sample(self, now):
        """Publish sample k; the watchdog looks only when the plant is on time."""
        k = self._k
        time_ns = self._timeline.sample_start(k)
        on_time = self._timeline.sample_start(k + 1) > now
        acting = saturate(self._timeline.begin(k, on_time), self._config.force_limit)
        self._report_watchdog(k)
        self._published.append(now)
        self._state_pub.publish(self._state_wire.encode(time_ns, self._z))
        self._ground_pub.publish(self._ground_wire.encode(time_ns, (self._ground[k],)))
        self._accel_pub.publish(self._accel_wire.encode(
            time_ns, self._ca.dot(self._z) + self._da.dot(acting)))

    def _tick(self):
        """Complete every sample whose end has passed (more than one after a missed tick)."""
        now = self._wall.now().nanoseconds
        completed = 0
        while self._running and self._timeline.sample_start(self._k + 1) <= now:
            self._missed += completed > 0
            completed += 1
            k = self._k
            segments = self._timeline.segments(k)
            self._report_watchdog(k)
            self._z = self._integrator.step(
                self._z, self._ground[k], self._ground[k + 1], self._clip(segments)).tolist()
            if self._next_sample():
                self._publish_realtime_sample(now)

    def _arrive(self, stamp, force):
        """Take a real-time force: it acts from now on."""
        now = self._wall.now().nanoseconds
        if not self._timeline.arrive(now, stamp, force):
            self.get_logger().warning(
                f'applied_force released at {stamp} ns, before the previous one: ignored',
                throttle_duration_sec=1.0)
        elif stamp - now > FUTURE_TOLERANCE_NS:
            self.get_logger().warning(
                f'applied_force arrived {(stamp - now) / 1e9:.6f} s before its release stamp: '
                "is the delay node's clock ahead, or the delay node in mode 'lockstep'?",
                throttle_duration_sec=1.0)

    def _report_watchdog(self, k):
        """Log the watchdog's safe force starting or ending in sample k."""
        tripped = self._timeline.tripped
        if tripped == self._tripped:
            return
        self._tripped = tripped
        config = self._config
        if tripped:
            self.get_logger().warning(
                f'watchdog: no force for {config.watchdog_timeout:g} s: '
                f'{config.watchdog_action} force from sample {k} on')
        else:
            first = self._timeline.gaps[-1][0]
            self.get_logger().info(f'watchdog: a force arrived again in sample {k}, after '
                                   f'{k - first} samples of {config.watchdog_action} force')

    def _realtime_report(self):
        """Return the timing and watchdog report of a real-time episode (JSON-ready)."""
        timeline, config = self._timeline, self._config
        return {
            'start_ns': timeline.sample_start(0),
            **period_timing(self._published, self._integrator.period_ns),
            'missed_ticks': self._missed,
            'release_to_arrival_s': spread(timeline.latencies_ns),
            'arrival_latencies_ns': timeline.latencies_ns,
            'stale_forces': timeline.stale,
            'watchdog': {'action': config.watchdog_action,
                         'timeout_s': config.watchdog_timeout,
                         'events': len(timeline.gaps), 'gaps': timeline.gaps},
        }

    def _fail(self, reason, message):
        self.error = message
        self._end(reason)

    def _end(self, reason):
        self._running = False
        self._finished = True
        summary = {'samples': self._k, 'reason': reason, 'saturated_samples': self._saturated,
                   'dropped': self.dropped, 'error': self.error}
        if self._timeline is not None:
            self._tick_timer.cancel()
            summary['realtime'] = self._realtime_report()
        elif self._k:
            self._publish_clock(self._k * self._integrator.period_ns)
        if self._peer_timer is not None:
            self._stop_timer(self._peer_timer)
            self._peer_timer = None
        self._end_pub.publish(String(data=json.dumps(summary)))
        log = self.get_logger().info if reason == 'completed' else self.get_logger().error
        log(f'episode {reason} after {self._k} samples' + (
            f': {self.error}' if self.error else ''))
        self.done.set_result(summary)


def main(args=None):
    """Run the plant node."""
    spin_node(PlantNode, args)


if __name__ == '__main__':
    main()
