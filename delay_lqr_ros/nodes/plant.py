"""The plant node: the shear building under the ground motion, integrated exactly.

Lockstep sim time: the plant owns the clock.  For each sample k it publishes
/clock = kT, the ground acceleration g(k) and the state Z(k), all stamped kT,
then waits for the force that answers Z(k) (each state produces one command,
which the delay node forwards once).  Forces issued later act from (k+1)T on
at the earliest, so it then knows every force acting on [kT, (k+1)T): it
publishes the floor accelerations at kT+ (with the force acting from kT),
integrates to Z(k+1), switching force at the instants the stamps say, and goes
on with k + 1.  After N = duration / T samples, or when the response diverges,
it publishes ``episode_end``.  The plant never knows the actuator delay.
"""

from collections import deque
import json

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String

from . import topics
from .executor import spin_node
from .messages import (
    clock_message, floor_acceleration_message, ground_message, MessageError, read_force,
    state_message)
from .params import (
    check_plant, GROUND_PARAMETERS, ParameterSet, PLANT_SPECS, plant_defaults)
from ..core.discretization import SampleIntegrator
from ..core.simulation import is_diverged, saturate

STARTUP_POLL = 0.02
"""Period [s, wall clock] at which the plant looks for its peers before starting."""


class PlantNode(Node):
    """Publishes the building's response and integrates it under the applied force."""

    def __init__(self, **kwargs):
        super().__init__('plant', **kwargs)
        self._clock_pub = self.create_publisher(ClockMsg, topics.CLOCK, topics.CLOCK_QOS)
        self._state_pub = self.create_publisher(JointState, topics.STATE, topics.LOOP_QOS)
        self._accel_pub = self.create_publisher(
            JointState, topics.FLOOR_ACCELERATION, topics.LOOP_QOS)
        self._ground_pub = self.create_publisher(Imu, topics.GROUND_ACCELERATION, topics.LOOP_QOS)
        self._end_pub = self.create_publisher(String, topics.EPISODE_END, topics.LATCHED_QOS)
        self._running = False
        self._finished = False
        self._params = ParameterSet(
            self, PLANT_SPECS, plant_defaults(), check_plant, self._configure)
        self._force_sub = self.create_subscription(
            JointState, topics.APPLIED_FORCE, self._on_force, topics.LOOP_QOS)
        self._matched_since = None
        self._startup_timer = self.create_timer(
            STARTUP_POLL, self._try_start, clock=Clock(clock_type=ClockType.STEADY_TIME))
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

    def _configure(self, config, changed):
        """Take a validated configuration (ground motion changes only before the start)."""
        self._config = config
        if 'sample_period' not in changed and not changed & set(GROUND_PARAMETERS):
            self.get_logger().info(f'force_limit = {config.force_limit:g} N from the next sample')
            return
        building = config.common.building
        a, b, e = building.state_space()
        self._integrator = SampleIntegrator(a, b, e, config.common.sample_period)
        self._ca, self._da = building.absolute_acceleration_output()
        self._ground = config.ground
        self._samples = len(config.ground) - 1
        self._k = 0
        self._z = np.zeros(2 * building.n)
        self._acting = np.zeros(building.r)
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

    def _try_start(self):
        """Start the episode once the peers are matched and the settle time has passed."""
        now = self._startup_timer.clock.now()
        if not self._peers_matched():
            self._matched_since = None
            return
        if self._matched_since is None:
            self._matched_since = now
        if (now - self._matched_since).nanoseconds < self._config.startup_delay * 1e9:
            return
        self._startup_timer.cancel()
        self.destroy_timer(self._startup_timer)
        self._params.lock(
            GROUND_PARAMETERS, 'the episode has started: record, record_units, pga_g and '
            'duration can only change before it starts')
        self._running = True
        self.get_logger().info('peers matched: episode starts')
        self._publish_sample()

    def _publish_sample(self):
        time_ns = self._k * self._integrator.period_ns
        self._clock_pub.publish(clock_message(time_ns))
        self._ground_pub.publish(ground_message(time_ns, self._ground[self._k]))
        self._state_pub.publish(state_message(time_ns, self._z))

    def _on_force(self, msg):
        if not self._running:
            self.get_logger().warning('applied_force received outside an episode: ignored')
            return
        try:
            stamp, force = read_force(msg, len(self._acting))
        except MessageError as error:
            self.get_logger().error(f'{error}: episode stopped')
            self._end('invalid_force')
            return
        if self._pending and stamp < self._pending[-1][0]:
            self.get_logger().warning(
                f'applied_force stamped {stamp} ns before the previous one: applied at '
                f'{self._pending[-1][0]} ns')
            stamp = self._pending[-1][0]
        self._pending.append((stamp, force))
        self._received += 1
        if self._received > self._k:
            self._advance()

    def _advance(self):
        """Complete sample k: floor accelerations at kT+, then integrate to Z(k+1)."""
        k, period = self._k, self._integrator.period_ns
        start, end = k * period, (k + 1) * period
        pending, limit = self._pending, self._config.force_limit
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
        clipped = [(duration, saturate(f, limit)) for duration, f in segments]
        if any(not np.array_equal(c, f) for (_, c), (_, f) in zip(clipped, segments)):
            self._saturated += 1
        self._accel_pub.publish(floor_acceleration_message(
            k * period, self._ca @ self._z + self._da @ clipped[0][1]))
        self._z = self._integrator.step(
            self._z, self._ground[k], self._ground[k + 1], clipped)
        self._k = k + 1
        if self._k == self._samples:
            self._end('completed')
        elif is_diverged(self._z):
            self._end('diverged')
        else:
            self._publish_sample()

    def _end(self, reason):
        self._running = False
        self._finished = True
        summary = {'samples': self._k, 'reason': reason, 'saturated_samples': self._saturated}
        self._end_pub.publish(String(data=json.dumps(summary)))
        log = self.get_logger().info if reason == 'completed' else self.get_logger().error
        log(f'episode {reason} after {self._k} samples')


def main(args=None):
    """Run the plant node."""
    spin_node(PlantNode, args)


if __name__ == '__main__':
    main()
