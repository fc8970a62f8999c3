"""Polled loop inputs: taken by the node in its ticks, never by the executor (issue 23).

An executor-spun subscription under a flood queues one event per message beside the loop's
timer; a polled one is hidden from the executor and taken by ``take_polled``, at most its depth
at a time, each message with the instant the middleware received it.  The callbacks here take
two arguments: an executor that ran one (with the message alone) would raise.
"""

import time

import pytest

from conftest import require_rclpy, spinning

require_rclpy()

from rclpy.duration import Duration  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from delay_lqr_ros.core.config import load_setup  # noqa: E402
from delay_lqr_ros.harness import Episode  # noqa: E402
from delay_lqr_ros.nodes.common.faults import InputGuard  # noqa: E402
from delay_lqr_ros.nodes.common.polled import PolledInputs  # noqa: E402
from delay_lqr_ros.nodes.transport import topics  # noqa: E402
from delay_lqr_ros.nodes.transport.wire import force_format  # noqa: E402

pytestmark = pytest.mark.ros

TOPIC = 'polled_probe'
WAIT = 10.0
"""Longest wait [s] for discovery or delivery: only there to stop a hang."""


class PolledNode(PolledInputs, Node):
    """A node with the mixin and the guard it counts a full cache in."""

    def __init__(self, context):
        super().__init__('polled_probe', context=context)
        self.guard = InputGuard(self.get_logger())


@pytest.fixture
def pair(ros_context):
    """Yield a PolledNode, a publishing node and an executor spinning both."""
    polled = PolledNode(ros_context)
    source = Node('polled_source', context=ros_context)
    with spinning(ros_context, polled, source) as executor:
        yield polled, source, executor


def wait_for(condition, executor=None):
    deadline = time.monotonic() + WAIT
    while not condition() and time.monotonic() < deadline:
        if executor is not None:
            executor.spin_once(timeout_sec=0.01)
        else:
            time.sleep(0.01)
    return condition()


def matched(subscription, publisher):
    return subscription.get_publisher_count() >= 1 and publisher.get_subscription_count() >= 1


def test_the_executor_never_takes_a_polled_input_and_each_comes_with_its_arrival(pair):
    polled, source, executor = pair
    got = []
    sub = polled.create_polled_subscription(
        JointState, TOPIC, lambda data, received_ns: got.append((data, received_ns)),
        topics.LOOP_QOS)
    assert sub not in set(polled.subscriptions) and sub in polled.all_subscriptions
    pub = source.create_publisher(JointState, TOPIC, topics.LOOP_QOS)
    assert wait_for(lambda: matched(sub, pub), executor)
    wire = force_format(1)
    sent = []
    for i in range(20):
        sent.append(time.time_ns())
        pub.publish(wire.encode(i, [float(i)]))
    # The executor spins the node's poll timer, which takes them: never the executor itself.
    assert wait_for(lambda: len(got) == 20, executor)
    assert [wire.decode(data)[0] for data, _ in got] == list(range(20))
    received = [received_ns for _, received_ns in got]
    assert received == sorted(received)
    assert all(published <= arrival <= time.time_ns()
               for published, arrival in zip(sent, received))
    assert polled.guard.dropped == {}


def test_one_take_takes_at_most_the_depth_and_counts_a_full_cache(pair):
    polled, source, _ = pair
    depth = 10
    qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
    got = []
    sub = polled.create_polled_subscription(
        JointState, TOPIC, lambda data, received_ns: got.append(data), qos)
    pub = source.create_publisher(JointState, TOPIC, topics.LOOP_QOS)
    assert wait_for(lambda: matched(sub, pub))
    wire = force_format(1)
    for i in range(25):
        pub.publish(wire.encode(i, [float(i)]))
    # Not spun: the messages wait in the middleware (all acknowledged), the newest `depth`.
    assert pub.wait_for_all_acked(Duration(seconds=WAIT))
    assert polled.take_polled() == depth
    assert [wire.decode(data)[0] for data in got] == list(range(25 - depth, 25))
    assert polled.guard.dropped == {TOPIC: {'cache_full': 1}}
    assert polled.take_polled() == 0
    assert polled.guard.dropped == {TOPIC: {'cache_full': 1}}
    polled.destroy_subscription(sub)
    pub.publish(wire.encode(25, [25.0]))
    assert polled.take_polled() == 0 and len(got) == depth


@pytest.mark.parametrize('mode, polled', [('realtime', True), ('lockstep', False)])
def test_in_real_time_the_plant_delay_and_recorder_poll_their_loop_inputs(mode, polled):
    with Episode(load_setup().with_changes(duration=0.1), mode=mode,
                 use_sim_time=mode == 'lockstep') as episode:
        plant, delay, recorder = episode.plant, episode.delay, episode.recorder
        spun = {*plant.subscriptions, *delay.subscriptions, *recorder.subscriptions}
        loop_inputs = [plant._force_sub, delay._command_sub] + [
            sub for sub in recorder.all_subscriptions
            if sub.topic_name.rsplit('/', 1)[1] in topics.CHANNEL_TOPICS.values()]
        assert len(loop_inputs) == 2 + len(topics.CHANNEL_TOPICS)
        assert all((sub not in spun) == polled for sub in loop_inputs)
        # What the executor spins besides: the episode's end, services, the controller's state.
        assert {sub.topic_name.rsplit('/', 1)[1] for sub in episode.controller.subscriptions
                } >= {topics.STATE}
