"""The plant's lockstep stepper: sim time, the plant owns the clock.

For each sample k it publishes the ground acceleration g(k), the sensors of kT
(``sensors/``, see :mod:`.stepper`) and the state Z(k), all stamped kT, and /clock = kT
every ``clock_period`` of sim time (and at the end of the episode), then waits for the force
that answers Z(k) (each state produces one command, which the delay node forwards once).
Forces issued later act from (k+1)T on at the earliest, so it then knows every force acting
on [kT, (k+1)T): it publishes the floor accelerations at kT+ (with the force acting from
kT), integrates to Z(k+1), switching force at the instants the stamps say
(:class:`delay_lqr_ros.core.force_schedule.ForceQueue`), and goes on with k + 1. A force
stamped before the sample it would answer (``'stale'``), more than the longest delay
(:data:`~delay_lqr_ros.core.setup_check.MAX_DELAY_PERIODS` periods) after it
(``'stamp_out_of_window'``), or beyond :data:`PENDING_LIMIT` forces held, is dropped and
counted. A force within the window but out of order (a stray message between the loop's
forces) takes its place in release order: it acts until the next force released after it, at
most one period, and never holds up the later ones.
"""

from rosgraph_msgs.msg import Clock as ClockMsg

from ..transport import topics
from .stepper import Stepper
from ...core.discretization import NS_PER_S, seconds_to_ns
from ...core.force_schedule import ForceQueue
from ...core.setup_check import MAX_DELAY_PERIODS
from ...core.simulation import saturate

PENDING_LIMIT = 10_000
"""Most forces the lockstep plant holds for later samples (at T = 2 ms, delays up to 20 s);
a force beyond it is dropped ('queue_full')."""


class LockstepStepper(Stepper):
    """Steps the plant sample by sample as the forces answering its states come in."""

    watches_peers = True

    def __init__(self, node, config, outputs, end):
        super().__init__(node, config, outputs, end)
        self._clock_msg = ClockMsg()
        self._clock_period_ns = seconds_to_ns(config.clock_period)
        self._next_clock_ns = 0
        self._forces = ForceQueue((0.0,) * config.common.building.n_actuators)
        self._received = 0

    @property
    def pending(self):
        """Number of forces held for later samples."""
        return len(self._forces)

    def configure(self, config):
        """Take a changed configuration (``clock_period``, ``force_limit``)."""
        super().configure(config)
        self._clock_period_ns = seconds_to_ns(config.clock_period)

    def start(self):
        """Publish sample 0."""
        self._publish_sample()

    def take(self, msg, arrived_ns=None):
        """Take a force; complete sample k once the force answering Z(k) is in (by its stamp)."""
        topic = topics.APPLIED_FORCE
        guard = self._outputs.guard
        if len(self._forces) >= PENDING_LIMIT:
            guard.drop(topic, 'queue_full', f'{topic}: {PENDING_LIMIT} forces are held '
                                            'for later samples already')
            return
        start = self.k * self._period_ns
        force = guard.read(topic, self._read_force, msg, None, earliest=start,
                           window=(None, start + (MAX_DELAY_PERIODS + 1) * self._period_ns))
        if force is None:
            return
        self._forces.insert(force[0], self._capped(force[1]))
        self._received += 1
        if self._received > self.k:
            self._advance()

    def finish(self):
        """Publish /clock at the end of the episode."""
        if self.k:
            self._publish_clock(self.k * self._period_ns)
        return {}

    def _publish_sample(self):
        k = self.k
        time_ns = k * self._period_ns
        if time_ns >= self._next_clock_ns:
            self._publish_clock(time_ns)
        self._publish_ground(self._ground_wire.encode(time_ns, (self._ground[k],)))
        self._publish_sensors(time_ns, saturate(self._forces.begin(time_ns),
                                                self._config.force_limit))
        self._publish_state(self._state_wire.encode(time_ns, self._z))

    def _publish_clock(self, time_ns):
        self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = divmod(time_ns, NS_PER_S)
        self._outputs.clock.publish(self._clock_msg)
        self._next_clock_ns = time_ns + self._clock_period_ns

    def _advance(self):
        """Complete sample k: integrate to Z(k+1), publish the floor accelerations at kT+."""
        k, period = self.k, self._period_ns
        start = k * period
        segments = self._forces.segments(start, start + period)
        values = self._integrator.advance(
            self._z, self._ground[k], self._ground[k + 1], self._clip(segments)).tolist()
        n_states = len(self._z)
        self._z = values[:n_states]
        self._publish_accel(self._accel_wire.encode(start, values[n_states:]))
        if self._next_sample():
            self._publish_sample()
