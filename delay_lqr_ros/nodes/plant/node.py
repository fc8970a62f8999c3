"""The plant node: the shear building under the ground motion, integrated exactly.

Its two time bases are two steppers behind one interface (see :mod:`.stepper`):
:class:`.lockstep.LockstepStepper` (lockstep sim time: the plant owns the clock and
completes sample k once the force answering Z(k) is in) and
:class:`.realtime.RealtimeStepper` (``mode: realtime``: one sample per tick of the wall
clock). The node keeps the topics and the parameters, :mod:`.startup` the start-up handshake
and the watch on the peers. Besides the truth (``state``, ``floor_acceleration``,
``ground_acceleration``) it publishes what a rig's accelerometers give, with their seeded
noise, on ``sensors/floor_acceleration`` and ``sensors/ground_acceleration`` (see
:mod:`.stepper`). After N = duration / T samples, or when the response diverges, it
publishes ``episode_end``. The plant never knows the actuator delay.

Faults (see :mod:`..common.faults`): a force the plant cannot use (malformed, or one
:mod:`.lockstep` refuses) is dropped and counted; in lockstep the plant then goes on waiting
(in real time it takes its forces in its ticks, :mod:`..common.polled`).  Peers not found
within ``startup_timeout``, or (lockstep) no force answering a state within ``peer_timeout``,
end the episode with reason 'startup_timeout' or 'peer_timeout' and a one-line ``error`` that
says which peer.  ``episode_end`` carries the drops (``dropped``) and that ``error``.

Lifecycle (see :mod:`..common.loop_node`): configure prepares the episode
(the ground motion read, the stepper made); activate starts the start-up
handshake, and the episode once every peer is active and matched.
Deactivating the plant ends a running episode with reason 'deactivated' (the
recorder then records it as it stands); a stop request (SIGINT, SIGTERM) ends
it with reason 'interrupted'.  An ended episode is not resumed: activate is
refused until a cleanup and a configure prepare a new one.
"""

import json

from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String

from ..transport import topics
from ..common.executor import spin_node
from ..common.loop_node import LoopNode
from ..common.params import REALTIME
from ..common.readiness import PlantPeers
from .lockstep import LockstepStepper
from .params import check_plant, GROUND_PARAMETERS, PLANT_SPECS
from .realtime import RealtimeStepper
from .startup import PeerStartup
from .stepper import PlantOutputs


class PlantNode(PeerStartup, LoopNode):
    """Publishes the building's response and integrates it under the applied force."""

    def __init__(self, **kwargs):
        super().__init__('plant', **kwargs)

    def configure_loop(self):
        """Create the publishers and the stepper of the episode; subscribe to the forces."""
        self.refuse_namesake()
        self._state_pub = self.guarded_publisher(JointState, topics.STATE, topics.LOOP_QOS)
        self._accel_pub = self.guarded_publisher(
            JointState, topics.FLOOR_ACCELERATION, topics.LOOP_QOS)
        self._ground_pub = self.guarded_publisher(
            Imu, topics.GROUND_ACCELERATION, topics.LOOP_QOS)
        self._end_pub = self.guarded_publisher(String, topics.EPISODE_END, topics.LATCHED_QOS)
        self._outputs = PlantOutputs(
            state=self._state_pub, accel=self._accel_pub, ground=self._ground_pub,
            sensor_accel=self.guarded_publisher(
                JointState, topics.SENSOR_FLOOR_ACCELERATION, topics.LOOP_QOS),
            sensor_ground=self.guarded_publisher(
                Imu, topics.SENSOR_GROUND_ACCELERATION, topics.LOOP_QOS),
            clock=self.guarded_publisher(ClockMsg, topics.CLOCK, topics.CLOCK_QOS),
            guard=self.guard,
            arrivals=self.guarded_publisher(String, topics.ARRIVAL_LATENCIES, topics.LOOP_QOS))
        self.cleanup_loop()
        self.parameters(PLANT_SPECS, check_plant, self._configure)
        self._force_sub = self.create_loop_input(  # real time: taken in the ticks
            JointState, topics.APPLIED_FORCE, self._on_force, topics.LOOP_QOS,
            polled=self._config.mode == REALTIME)
        self._peers = PlantPeers(self, self._outputs, self._force_sub,
                                 lambda: self._config.wait_for_recorder)
        self.get_logger().info(
            f'{self._stepper.samples} samples of T = {self._config.common.sample_period:g} s')

    def cleanup_loop(self):
        """Forget the episode: a configure prepares a new one, whose ground may change again."""
        if self._params is not None:
            self._params.unlock(GROUND_PARAMETERS)
        self._running = False
        self._finished = False
        self._stepper = None
        self._peer_timer = None
        self._startup_timer = None
        self._watched = None
        self.error = None
        """One-line reason of an episode that failed ('startup_timeout', 'peer_timeout')."""
        self.done = Future()
        """Completed with the ``episode_end`` summary (a dict) when the episode ends."""

    def deactivate_loop(self):
        """End a running episode ('deactivated'), or stop waiting for the peers."""
        if self._startup_timer is not None:
            self._stop_timer(self._startup_timer)
        if self._running:
            self._end('deactivated')

    def shutdown_loop(self):
        """End a running episode ('interrupted': a stop request), or stop waiting."""
        if self._startup_timer is not None:
            self._stop_timer(self._startup_timer)
        if self._running:
            self._end('interrupted')

    @property
    def sample(self):
        """Index k of the sample in progress."""
        return self._stepper.k

    @property
    def finished(self):
        """True once the episode has ended."""
        return self._finished

    @property
    def pending(self):
        """Number of forces held for later samples (lockstep)."""
        return self._stepper.pending

    def health_values(self):
        """Return the plant's entries of its /diagnostics status."""
        stepper = self._stepper
        episode = ('ended' if self._finished else 'running' if self._running else 'waiting')
        values = {'episode': episode, 'sample': stepper.k, 'queue_depth': stepper.pending,
                  'peak_applied_force_N': stepper.peak_applied}
        values.update(stepper.health())
        return values

    def _configure(self, config, changed):
        """Take a validated configuration (ground motion changes only before the start)."""
        self._config = config
        if self._stepper is not None and 'sample_period' not in changed and not (
                changed & set(GROUND_PARAMETERS)):
            self._stepper.configure(config)
            if 'force_limit' in changed:
                self.get_logger().info(
                    f'force_limit = {config.force_limit:g} N from the next sample')
            return
        stepper = RealtimeStepper if config.mode == REALTIME else LockstepStepper
        self._stepper = stepper(self, config, self._outputs, self._end)
        if config.past_record:
            self.get_logger().warning(
                f'the episode runs {config.past_record:.6g} s past the end of its record: '
                f'the ground is at rest for its last {config.past_record:.6g} s')

    def _on_force(self, msg, arrived_ns=None):
        if self._running:
            self._stepper.take(msg, arrived_ns)
        else:
            topic = topics.APPLIED_FORCE
            self.guard.drop(topic, 'outside_episode', f'{topic}: no episode running')

    def on_publish_failure(self, topic, seconds):
        """End a running episode whose publishes keep failing ('publish_failed')."""
        if self._running:
            self._end('publish_failed', f'publishing on {topic} has failed for {seconds:.2g} s '
                      '(cannot publish data)')

    def health_problems(self):
        """Return the stepper's problems (a tripped watchdog), a sample waiting (lockstep)."""
        return (self._stepper.problems() if self._stepper is not None else []) + (
            self.waiting_problems())

    def _end(self, reason, error=None):
        if error is not None:
            self.error = error
        self._running = False
        self._finished = True
        stepper = self._stepper
        summary = {'samples': stepper.k, 'reason': reason,
                   'saturated_samples': stepper.saturated,
                   'force_limit': self._config.force_limit, 'dropped': self.dropped,
                   'clipped': self.guard.clipped, 'max_force_N': self._config.max_force,
                   'peak_received_force_N': stepper.peak_received,
                   'peak_applied_force_N': stepper.peak_applied,
                   'error': self.error, **stepper.finish()}
        if self._peer_timer is not None:
            self._stop_timer(self._peer_timer)
            self._peer_timer = None
        self._end_pub.publish(String(data=json.dumps(summary)))
        log = self.get_logger().info if reason == 'completed' else self.get_logger().error
        log(f'episode {reason} after {stepper.k} samples' + (
            f': {self.error}' if self.error else '') + f'; applied_force {self.guard.totals()}')
        self.done.set_result(summary)


def main(args=None):
    """Run the plant node."""
    spin_node(PlantNode, args)


if __name__ == '__main__':
    main()
