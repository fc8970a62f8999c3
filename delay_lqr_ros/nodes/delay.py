"""The delay node: the actuator's time delay, and the only node that knows it.

Each command on ``actuator_command`` (stamped with its sample time kT) is
forwarded on ``applied_force`` stamped kT + lambda, the instant it reaches the
structure, fractional periods included.  Forces are never reordered: the out
stamp is max(kT + lambda, previous out stamp), so a shorter delay set mid-run
cannot make a force overtake an earlier one.

Lockstep sim time: the force is forwarded at once; the plant switches to it at
the instant its stamp says.  A change of ``delay`` applies to the commands
received from then on.
"""

from rclpy.node import Node
from sensor_msgs.msg import JointState

from . import topics
from .executor import spin_node
from .messages import set_stamp, stamp_ns
from .params import check_delay, DELAY_SPECS, delay_defaults, ParameterSet
from ..core.discretization import decompose_delay


class DelayNode(Node):
    """Re-stamps each command with the time it reaches the structure."""

    def __init__(self, **kwargs):
        super().__init__('delay', **kwargs)
        self._applied_pub = self.create_publisher(
            JointState, topics.APPLIED_FORCE, topics.LOOP_QOS)
        self._last_ns = None
        self._params = ParameterSet(
            self, DELAY_SPECS, delay_defaults(), check_delay, self._configure)
        self._command_sub = self.create_subscription(
            JointState, topics.ACTUATOR_COMMAND, self._on_command, topics.LOOP_QOS)

    @property
    def delay(self):
        """The actual delay [s] in use."""
        return self._config.delay

    def _configure(self, config, changed):
        self._config = config
        l, mbar = decompose_delay(config.delay, config.common.sample_period)
        self.get_logger().info(f'delay {config.delay:g} s = {l} T - {mbar:g} s')

    def _on_command(self, msg):
        out_ns = stamp_ns(msg.header.stamp) + self._config.delay_ns
        if self._last_ns is not None and out_ns < self._last_ns:
            out_ns = self._last_ns
        self._last_ns = out_ns
        set_stamp(msg, out_ns)
        self._applied_pub.publish(msg)


def main(args=None):
    """Run the delay node."""
    spin_node(DelayNode, args)


if __name__ == '__main__':
    main()
