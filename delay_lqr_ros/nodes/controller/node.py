"""The controller node: delay-compensated LQR, U(k) for each state sample Z(k).

On each ``state`` message it computes U(k) = -L1 Z(k) - L2 U(k-l) - ... - L_{l+1} U(k-1)
(paper eq. 30) and publishes it on ``actuator_command`` stamped with the sample time.  It
knows only its design delay.  ``feedback: acceleration``: see :mod:`.output_feedback`.
A change of the design or ``enabled`` takes effect at the next state (:mod:`.design_switch`);
``adaptive: true`` tracks the actual delay and re-designs for it (:mod:`.adaptive_mode`).

A state it cannot use (undecodable, malformed, outside the envelope ``max_drift`` /
``max_drift_velocity``, out of window, repeated or earlier) is dropped and counted
(:mod:`..common.faults`) and gets no command; in real time the samples lost are made up for
(:mod:`.lost_samples`).  A command that would not be finite is replaced by zero force; every
command is clipped to ``max_force`` before it is published and kept (counted as ``clipped``).
Bumpless start: a controller that joins a running episode (a first state not at rest) holds
zero force for l states, then rejoins with its command capped at max_force x t /
``rejoin_time`` (:mod:`delay_lqr_ros.core.rejoin`; docs/realtime.md, "Bumpless restart").

Lifecycle (:mod:`..common.loop_node`): configure designs the gain with ``gain_method``; while
inactive (``ros2 lifecycle set /controller deactivate``) the controller answers each state
with zero force, kept in the history as the force really sent, so that the lockstep loop goes
on, uncontrolled; the next activate rejoins a running episode bumplessly.
"""

import numpy as np
from sensor_msgs.msg import JointState

from ..transport import topics
from .adaptive_mode import AdaptiveMode
from .lost_samples import LostSamples
from .output_feedback import OutputFeedback
from ..common.executor import spin_node
from ..common.loop_node import LoopNode
from ..transport.messages import read_state
from .params import CONTROLLER_SPECS, DESIGN_PARAMETERS
from ..common.readiness import all_matched, Readiness
from ..transport.wire import force_format, state_format
from ...core.controller import ControlLawError
from ...core.input_guard import state_envelope
from ...core.lqr import Design
from ...core.rejoin import Rejoin


class ControllerNode(LostSamples, OutputFeedback, AdaptiveMode, LoopNode):
    """Computes the actuator command for each state sample."""

    def __init__(self, **kwargs):
        self._law = None
        self._background = None
        super().__init__('controller', **kwargs)

    def configure_loop(self):
        """Create the command publisher, design the gain, subscribe to the states."""
        self._command_pub = self.guarded_publisher(
            JointState, topics.ACTUATOR_COMMAND, topics.LOOP_QOS)
        self.cleanup_loop()
        self.parameters(CONTROLLER_SPECS, self._check, self._configure)
        self.subscribe_adaptive()
        self._state_sub = self.create_subscription(
            JointState, topics.STATE, self._on_state, topics.LOOP_QOS, raw=True)
        self.readiness = Readiness(self, (
            (topics.STATE, self.inputs_matched),
            (topics.ACTUATOR_COMMAND,
             lambda: all_matched(self._command_pub, self, topics.ACTUATOR_COMMAND))),
            {topics.ACTUATOR_COMMAND: self._command_pub})

    def cleanup_loop(self):
        """Forget the design and the episode (a configure designs again)."""
        self._stop_background()
        self._law = None
        self._pending = None
        self._bumpless = None   # the bumpless start and rejoin (core.rejoin.Rejoin)
        self._resume = False

    def activate_loop(self):
        """Let the law act; an episode running rejoins at the next state."""
        self._resume = self.in_episode()

    def deactivate_loop(self):
        """Hold zero force from the next state on (see "Lifecycle")."""
        self.get_logger().info('inactive: zero force from the next state on')

    def in_episode(self):
        """Return True once a state has been answered."""
        return self._bumpless is not None and self._bumpless.started

    def shutdown_loop(self):
        """Stop a background design."""
        self._stop_background()

    def health_values(self):
        """Return the controller's entries of its /diagnostics status."""
        return {'clipped.actuator_command': self._law.clipped,
                'bumpless_hold': self._bumpless.hold,
                'force_cap_N': self.force_cap, 'rejoin_limited': self._law.limited,
                'enabled': self._active_config.enabled, **self.feedback_health(),
                **self.adaptive_values(), **self.lost_samples_health()}

    @property
    def clipped(self):
        """Commands clipped to ``max_force`` so far, ``{'actuator_command': count}``."""
        return {topics.ACTUATOR_COMMAND: self._law.clipped} if self._law.clipped else {}

    @property
    def rejoin_limited(self):
        """Commands clipped to the force cap of a rejoin so far."""
        return self._law.limited

    @property
    def force_cap(self):
        """The force cap [N] now: max_force, less while rejoining (see "Bumpless start")."""
        return self._bumpless.cap(self._active_config.max_force)

    def _configure(self, config, changed):
        """Take a validated configuration: at once when starting, else at the next sample."""
        if self._law is not None and changed & {*DESIGN_PARAMETERS, 'enabled'}:
            self._change_design(config)
        if self._law is None:
            building = config.common.building
            self._n_stories, self._n_actuators = building.n_stories, building.n_actuators
            self._read_state = state_format(self._n_stories).reader(
                lambda msg: read_state(msg, self._n_stories))
            self._command_wire = force_format(self._n_actuators)
            self._off = Design(delay=0.0, delay_periods=0, delay_lead=0.0,
                               gain=np.zeros((self._n_actuators, 2 * self._n_stories)))
            self._active_config = config
            self._law = self._control_law(config)
            self._log_design('design')
        # What needs no design applies from the next state on.
        self._check_state = state_envelope(self._n_stories, config.max_drift,
                                           config.max_drift_velocity)
        self._rejoin_time = config.rejoin_time
        rejoin_samples = config.rejoin_time / config.common.sample_period
        if self._bumpless is None:
            self._bumpless = Rejoin(rejoin_samples)
        self._bumpless.rejoin_samples = rejoin_samples
        self._configure_lost_samples(config)
        self._configure_feedback(config)

    def _on_state(self, msg):
        sample = None if self._estimator else self.guard.read(
            topics.STATE, self._read_state, msg, check=self._check_state, **self.stamp_rules())
        if sample is not None:
            self.make_up(sample[0])
            self._answer(sample[0], sample[1], self._take_design(sample[0]), any(sample[1]))

    def _answer(self, stamp, z, enabling, moving):
        """Command, publish and return U(k) for the state (or estimate) ``z`` of ``stamp``."""
        self.adapt(stamp, z)
        if not self.active:
            # Inactive: zero force held, and recorded as the history it is (see "Lifecycle").
            self._bumpless.idle()
            return self._send_zero(stamp)
        resuming, self._resume = self._resume, False
        step = self._bumpless.sample(moving, self._law.design.delay_periods,
                                     self._active_config.enabled,
                                     self._active_config.max_force, enabling, resuming)
        if step.joined is not None:
            self.get_logger().warning(
                f'first state (stamp {stamp} ns) not at rest: joining a running episode; '
                f'zero force for {step.joined} samples while the history fills (bumpless '
                'start)')
        if step.rejoined is not None:
            self.get_logger().info(
                f'{step.rejoined}: the law takes over after stamp {stamp} ns, its force cap '
                f'rising to max_force {self._active_config.max_force:g} N over rejoin_time '
                f'{self._rejoin_time:g} s')
        if step.hold:
            return self._send_zero(stamp)
        try:
            u = self._law.command(z, step.cap)
        except ControlLawError as error:
            self.get_logger().error(f'{error}: commanding zero force')
            u = np.zeros(self._n_actuators)
        return self._publish(stamp, u)

    def _publish(self, stamp, u):
        # The adaptive mode's estimator is told of every force issued.
        self._command_pub.publish(self._command_wire.encode(stamp, u))
        self.issued(stamp, u)
        return u

    def on_episode_end(self, msg):
        """Log the totals when the plant ends the episode."""
        self.get_logger().info(f'episode end: state {self.guard.totals()}; commands clipped '
                               f'to max_force: {self._law.clipped}, to the rejoin cap: '
                               f'{self._law.limited}{self.input_totals()}')


def main(args=None):
    """Run the controller node."""
    spin_node(ControllerNode, args)


if __name__ == '__main__':
    main()
