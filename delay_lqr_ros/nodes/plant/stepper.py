"""What the plant's two steppers share: one episode's building, state and sample index.

:class:`~.plant.PlantNode` keeps the topics, parameters and start-up; a
stepper (:class:`~.lockstep.LockstepStepper` or
:class:`~.realtime.RealtimeStepper`) runs the samples of the episode:

``start()``
    the episode starts (the peers are matched);
``take(msg)``
    an ``applied_force`` message (raw bytes) arrived during the episode;
``configure(config)``
    a live parameter changed;
``finish()``
    the episode ended: stop, and return what the stepper adds to ``episode_end``.

Both publish the sensors of sample k when they publish its state
(:meth:`Stepper._publish_sensors`): the floor accelerometers read Cs Z(k) + Ds u with u the
force acting just after kT (the force already in: with no delay, the one acting just before
kT), the ground accelerometer g(k), each plus the noise of
:class:`~delay_lqr_ros.core.sensors.SensorNoise`, drawn once per sample in the order of
core.simulation.simulate, so that a lockstep run with ``feedback: acceleration`` equals the
core's bit for bit.
"""

from dataclasses import dataclass

import numpy as np

from ..transport.messages import read_force
from ..transport.wire import floor_acceleration_format, force_format, ground_format, state_format
from ...core.capacity import clip_force
from ...core.discretization import SampleIntegrator
from ...core.sensors import NOISE_BLOCK, SensorNoise
from ...core.simulation import is_diverged, saturate


@dataclass(frozen=True)
class PlantOutputs:
    """The plant node's publishers and input guard, as the steppers use them."""

    state: object
    accel: object
    ground: object
    clock: object
    guard: object
    arrivals: object
    sensor_accel: object = None
    sensor_ground: object = None


class Stepper:
    """The sample loop of one episode, without its clock (see the module docstring).

    Parameters
    ----------
    node : rclpy.node.Node
        The plant node (its logger and timers).
    config : params.PlantConfig
        Validated configuration.
    outputs : PlantOutputs
    end : callable
        ``end(reason, error=None)`` when the episode ends ('completed', 'diverged'; with a
        one-line ``error`` when it failed).
    """

    watches_peers = False
    """True if the node is to end an episode whose peers stop answering (lockstep)."""

    def __init__(self, node, config, outputs, end):
        self._node = node
        self._config = config
        self._outputs = outputs
        self._end = end
        self._publish_state, self._publish_accel = outputs.state.publish, outputs.accel.publish
        self._publish_ground = outputs.ground.publish
        building = config.common.building
        a, b, e = building.state_space()
        self._ca, self._da = building.absolute_acceleration_output()
        self._integrator = SampleIntegrator(
            a, b, e, config.common.sample_period, self._ca, self._da)
        self._period_ns = self._integrator.period_ns
        n_stories, n_actuators = building.n_stories, building.n_actuators
        self._state_wire = state_format(n_stories)
        self._accel_wire = floor_acceleration_format(n_stories)
        self._ground_wire = ground_format()
        self._read_force = force_format(n_actuators).reader(
            lambda msg: read_force(msg, n_actuators))
        self._ground = config.ground.tolist()  # Python floats: cheaper per sample
        self._sensor_c, self._sensor_d = config.sensors.output()
        self._noise = SensorNoise(config.sensors, config.sensor_seed)
        self._noise_rows = self._noise_draws()
        self.samples = len(config.ground) - 1
        """Samples N of the episode."""
        self.k = 0
        """Index of the sample in progress."""
        self._z = [0.0] * (2 * n_stories)  # Python floats: encoded and checked every sample
        self.saturated = 0
        """Samples in which the force limit clipped a force."""
        self.peak_received = 0.0
        """Largest |force| [N] received (before max_force clipped it)."""
        self.peak_applied = 0.0
        """Largest |force| [N] that acted on the structure."""

    @property
    def pending(self):
        """Number of forces held for later samples."""
        return 0

    def health(self):
        """Return this stepper's entries of the plant's /diagnostics status."""
        return {}

    def problems(self):
        """Return what is wrong now, ``[(severity, text)]`` (see common.diagnostics)."""
        return []

    def configure(self, config):
        """Take a changed configuration (live parameters only: the building stays)."""
        self._config = config

    def start(self):
        """Start the episode."""
        raise NotImplementedError

    def take(self, msg, arrived_ns=None):
        """Take an ``applied_force`` message (raw bytes) that arrived during the episode.

        ``arrived_ns``: when the middleware received it (a polled input), else now.
        """
        raise NotImplementedError

    def finish(self):
        """Stop; return the entries this stepper adds to the ``episode_end`` summary."""
        return {}

    def _capped(self, force):
        """Return a received force within max_force (clipped and counted beyond it)."""
        limit = self._config.max_force
        force, peak = clip_force(force, limit)
        if peak > self.peak_received:
            self.peak_received = peak
        if peak > limit:
            topic = 'applied_force'
            self._outputs.guard.clip(topic, f'{topic}: force {peak:g} N beyond max_force = '
                                            f'{limit:g} N')
        return force

    def _clip(self, segments):
        """Apply the force limit to each segment; count the sample if it clipped."""
        limit = self._config.force_limit
        if limit:
            clipped = [(duration, saturate(f, limit)) for duration, f in segments]
            if any(not np.array_equal(c, f) for (_, c), (_, f) in zip(clipped, segments)):
                self.saturated += 1
            segments = clipped
        for duration, force in segments:
            if duration:
                peak = max(map(abs, force))
                if peak > self.peak_applied:
                    self.peak_applied = peak
        return segments

    def _publish_sensors(self, time_ns, acting):
        """Publish the accelerometers of sample k (``acting``: the force acting at kT+).

        The sample's noise is drawn whether or not anyone listens (the sequence stays the
        seed's); a topic no subscription has matched is not computed or published: no one
        would receive it (the topics keep no history).
        """
        drawn = next(self._noise_rows)
        floors = self._sensor_c.shape[0]
        outputs = self._outputs
        if outputs.sensor_accel.get_subscription_count():
            accel = self._sensor_c @ self._z + self._sensor_d @ acting + drawn[:floors]
            outputs.sensor_accel.publish(self._accel_wire.encode(time_ns, accel))
        if outputs.sensor_ground.get_subscription_count():
            outputs.sensor_ground.publish(
                self._ground_wire.encode(time_ns, (self._ground[self.k] + drawn[floors],)))

    def _noise_draws(self):
        """Yield the sensors' noise sample by sample, drawn :data:`NOISE_BLOCK` at a time."""
        while True:
            yield from self._noise.draws(NOISE_BLOCK)

    def _next_sample(self):
        """Go on to sample k + 1 (Z(k+1) is in); return False if the episode ended there."""
        self.k += 1
        if self.k == self.samples:
            self._end('completed')
        elif is_diverged(self._z):
            self._end('diverged')
        else:
            return True
        return False
