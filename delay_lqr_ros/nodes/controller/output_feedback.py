"""The controller's acceleration feedback: the law fed a Kalman estimate from the accelerometers.

With ``feedback: acceleration`` the controller does not answer ``state``: it subscribes to
``sensors/floor_acceleration`` and ``sensors/ground_acceleration``, and answers each sample
once the readings its filter takes (the ground's only with ``ground_sensor``) are in. Per
sample, in the order of core.simulation.simulate: the filter
(:class:`~delay_lqr_ros.core.estimator.DelayAwareEstimator`) corrects its prediction with the
measurements of kT, the same law as under full state commands U(k) from [x_hat; U(k-l) ...
U(k-1)], and the filter records U(k), the force it will predict with. So a lockstep episode
equals the core's ``simulate(feedback='acceleration')`` bit for bit, the sensor noise
included.  In real time a sample whose readings were lost is first made up for: the filter
predicts it with the force the actuator held, uncorrected (:mod:`.lost_samples`).

Nothing reaches the actuator without an estimate.  A filter that starts with the episode (its
first measurement the lockstep plant's sample 0, the building at rest, which is the filter's
initial estimate) is exact from the start.  Any other start (a controller joining a running
episode, a real-time episode whose stamps are the wall clock) holds zero force for
max(``settling_samples``, l) samples, those zeros being the commands in flight the law then
needs, and rejoins with the capped ramp of :mod:`delay_lqr_ros.core.rejoin`; the samples held
are counted (``filter_settling_held`` on /diagnostics and in the episode-end log).

A change of ``q``, ``r``, ``design_delay`` re-designs the law's gain as under full state, and
the filter is retuned to the new design delay at the same sample boundary, its estimate and
commands kept (its Kalman gain does not depend on the delay).  ``feedback`` and the filter's
parameters (:data:`.feedback_params.FILTER_PARAMETERS`) change only before the controller's
first sample: mid-episode the filter would start from a wrong estimate (or the law lose its
estimate), so such a change is refused with the reason and the configuration stays.
"""

import numpy as np
from sensor_msgs.msg import Imu, JointState

from ..common.specs import ParameterError
from ..transport import topics
from ..transport.messages import read_floor_acceleration, read_ground
from ..transport.wire import floor_acceleration_format, ground_format
from .feedback_params import FILTER_PARAMETERS
from ...core.record import STANDARD_GRAVITY

MAX_ACCELERATION = 100 * STANDARD_GRAVITY
"""Largest plausible accelerometer reading [m/s^2], 100 g: beyond any building's floor or
ground (and most accelerometers' range), a reading past it is a fault, dropped
('implausible') before it reaches the filter, whose estimate it would spoil for good."""


def _plausible(values):
    peak = max(map(abs, values))
    if peak > MAX_ACCELERATION:
        return f'acceleration {peak:g} m/s^2 beyond {MAX_ACCELERATION:g} m/s^2 (100 g)'
    return None


class OutputFeedback:
    """The controller node's acceleration-feedback mode (a mixin; see the module docstring)."""

    _estimator = None
    _sensor_subs = ()

    def _check(self, values):
        """Refuse a change of ``feedback`` (or of the filter in use) mid-episode, then check."""
        if self.in_episode():
            config = self._params.config
            names = FILTER_PARAMETERS if config.feedback == 'acceleration' else ('feedback',)
            changed = [name for name in names if values[name] != _value(self, name)]
            if changed:
                raise ParameterError(
                    f'{changed[0]}: the controller is in an episode (feedback: '
                    f'{config.feedback}); what it is fed can only change before its first '
                    'sample: a filter started mid-run would feed the law a wrong estimate '
                    '(deactivate, cleanup and configure the controller to change it)')
        return super()._check(values)

    def _configure_feedback(self, config):
        """Take the feedback of ``config``: make the filter and the subscriptions (no episode)."""
        if self.in_episode():
            return
        spec = config.filter
        self._estimator = None if spec is None else spec.make(config.design.delay)
        self._filter_delay = config.design.delay
        self.filter_settling_held = 0
        self._unsettled = None
        if spec is None:
            self._drop_sensors()
            return
        self._settling = spec.settling_samples
        self._floors = [floor - 1 for floor in spec.sensors.floors]
        self._floor_sample = self._ground_sample = None
        if not self._sensor_subs:
            # Both topics, whatever the filter reads: a later change of its sensors before the
            # episode then keeps the subscriptions (and their matching) as they are.
            n_floors = config.common.building.n_stories
            self._read_floors = floor_acceleration_format(n_floors).reader(
                lambda msg: read_floor_acceleration(msg, n_floors))
            self._read_ground = ground_format().reader(lambda msg: _one(read_ground(msg)))
            self._sensor_subs = (
                self.create_subscription(JointState, topics.SENSOR_FLOOR_ACCELERATION,
                                         self._on_floors, topics.LOOP_QOS, raw=True),
                self.create_subscription(Imu, topics.SENSOR_GROUND_ACCELERATION,
                                         self._on_ground, topics.LOOP_QOS, raw=True))
        self.get_logger().info(
            f'acceleration feedback from {spec.sensors.describe()}; the filter settles in '
            f'{spec.settling_samples} samples')

    def _drop_sensors(self):
        """Destroy the sensor subscriptions (those a cleanup has not destroyed already)."""
        for sub in self._sensor_subs:
            if sub in self.all_subscriptions:
                self.destroy_subscription(sub)
        self._sensor_subs = ()

    def inputs_matched(self):
        """Return True once what the law is fed (``state``, or the sensors) has a publisher.

        Under acceleration feedback ``state`` is not waited for: a rig has no such topic.
        """
        subs = self._sensor_subs or (self._state_sub,)
        return all(sub.get_publisher_count() >= 1 for sub in subs)

    def on_cleanup(self, state):
        """Destroy the sensor subscriptions too (a live change may have made them)."""
        transition = super().on_cleanup(state)
        self._drop_sensors()
        return transition

    def _send_zero(self, stamp):
        """Command zero force at ``stamp``, kept in the history as the force really sent."""
        u = np.zeros(self._n_actuators)
        self._law.record(u)
        return self._publish(stamp, u)

    @property
    def estimator(self):
        """The DelayAwareEstimator in use; None under state feedback."""
        return self._estimator

    def _take_design(self, stamp):
        """Take a pending design; retune the filter to its design delay at the same sample."""
        enabling = super()._take_design(stamp)
        adaptive = self.adaptive_law
        self._follow((adaptive.design if adaptive is not None else self._active_config.design)
                     .delay)
        return enabling

    def adapt(self, stamp, z):
        """Let the adaptive law switch at Z(k); retune the filter to a switch's design delay.

        As a parameter change's: the filter assumes the new delay from the command of this
        sample on (``simulate_delay_profile(estimator=...)`` does the same).
        """
        super().adapt(stamp, z)
        if self.adaptive_law is not None:
            self._follow(self.adaptive_law.design.delay)

    def _started_at_rest(self, stamp, z):
        """Return True at the episode's first sample (stamp 0), as the filter's own start.

        A filter's estimate is never exactly at rest, so it cannot tell; in real time (stamps
        from the wall clock) the controller's start counts as joining a running episode.
        """
        if self._estimator is None:
            return super()._started_at_rest(stamp, z)
        return stamp == 0

    def _follow(self, delay):
        """Retune the filter (if any) to ``delay`` [s] unless it assumes it already."""
        if self._estimator is not None and delay != self._filter_delay:
            self._estimator.retune(delay)
            self._filter_delay = delay

    def _on_floors(self, msg):
        sample = self.guard.read(topics.SENSOR_FLOOR_ACCELERATION, self._read_floors, msg,
                                 check=_plausible, **self.stamp_rules())
        if sample is not None:
            self._floor_sample = sample
            self._measured()

    def _on_ground(self, msg):
        sample = self.guard.read(topics.SENSOR_GROUND_ACCELERATION, self._read_ground, msg,
                                 check=_plausible, **self.stamp_rules())
        if sample is not None:
            self._ground_sample = sample
            self._measured()

    def _measured(self):
        """Answer the sample once its floor (and ground) measurements are in."""
        floors, ground = self._floor_sample, self._ground_sample
        if floors is None or self._estimator.sensors.ground and (
                ground is None or ground[0] != floors[0]):
            return
        self._floor_sample = self._ground_sample = None
        stamp, values = floors
        self.make_up(stamp)   # (in real time, lost samples; it may start a new filter)
        enabling = self._take_design(stamp)
        estimator = self._estimator
        x_hat = estimator.estimate([values[i] for i in self._floors],
                                   ground[1][0] if ground is not None else None)
        if self._unsettled is None:
            # The filter's start: exact only at the episode's first sample, at rest.
            hold = max(self._settling, self._law.design.delay_periods)
            self._unsettled = 0 if stamp == 0 else hold
        if self._unsettled:
            self._unsettled -= 1
            self.filter_settling_held += 1
            self._resume = not self._unsettled  # the law rejoins as after an activation
            self._bumpless.idle()
            self.adapt(stamp, x_hat)   # the adaptive mode's worker answered all the same
            u = self._send_zero(stamp)
        else:
            u = self._answer(stamp, x_hat, enabling, stamp != 0)
        estimator.record(u)

    def feedback_health(self):
        """Return the acceleration-feedback entries of the controller's /diagnostics status."""
        if self._estimator is None:
            return {'feedback': 'state'}
        return {'feedback': 'acceleration', 'filter_settling_samples': self._settling,
                'filter_settling_held': self.filter_settling_held,
                'filter_settling_left': self._unsettled or 0}

    def feedback_totals(self):
        """Return the episode-end log's words on the filter ('' under state feedback)."""
        if self._estimator is None:
            return ''
        return (f'; acceleration feedback: {self.filter_settling_held} samples held at zero '
                'force while the filter settled')


def _value(node, name):
    """Return a parameter's value now, an array as a tuple (as specs.coerce gives it)."""
    value = node.get_parameter(name).value
    return value if isinstance(value, (str, bool, int, float)) else tuple(value)


def _one(sample):
    """Return a ground reading ``(stamp, value)`` as ``(stamp, (value,))``, like the wire's."""
    return sample[0], (sample[1],)
