"""A recorder in the test process, fed by a node that publishes as the loop's nodes would.

Shared by the recorder's in-process tests: :func:`recorder_rig` makes the recorder (writing
into the test's tmp_path), a publishing node ``source`` in its namespace and the executor;
:class:`LoopSource` publishes serialized samples on the loop topics from ``source`` and
the plant's ``episode_end``.  Import it after :func:`conftest.require_rclpy`.
"""

import contextlib
import json

import numpy as np
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String

from conftest import spinning
from delay_lqr_ros.nodes.recorder.node import RecorderNode
from delay_lqr_ros.nodes.transport import topics, wire

LOOP_TOPICS = (topics.STATE, topics.FLOOR_ACCELERATION, topics.GROUND_ACCELERATION,
               topics.ACTUATOR_COMMAND, topics.APPLIED_FORCE)
"""The topics the plant, controller and delay node publish a sample on, in their order."""


@contextlib.contextmanager
def recorder_rig(ros_context, tmp_path, request, **parameters):
    """Yield a recorder writing into tmp_path, a node publishing on its topics, the executor.

    Parameters
    ----------
    ros_context : rclpy.context.Context
    tmp_path : pathlib.Path
        The recorder's ``output_dir``.
    request : pytest.FixtureRequest
        The fixture's request: the test's name makes the namespace; parametrized
        indirectly, its ``{name: value}`` are further recorder parameters.
    **parameters
        Recorder parameters beyond ``output_dir``.

    Yields
    ------
    tuple
        ``(recorder, source, executor)``; the nodes are destroyed on exit.
    """
    parameters = {'output_dir': str(tmp_path), **parameters, **getattr(request, 'param', {})}
    module = request.path.stem.removeprefix('test_nodes_')
    options = {'context': ros_context, 'namespace': f'/{module}_{request.node.name[:40]}'}
    recorder = RecorderNode(parameter_overrides=[
        Parameter(name, value=value) for name, value in parameters.items()], **options)
    source = Node('source', **options)
    with spinning(ros_context, recorder, source) as executor:
        yield recorder, source, executor


class LoopSource:
    """Publishers on loop topics of ``source``, once the recorder subscribes to each.

    Parameters
    ----------
    setup : delay_lqr_ros.core.config.Setup
        Gives the message widths and the sample period T.
    source : rclpy.node.Node
    executor : rclpy.executors.Executor
        Spun while waiting for the recorder.
    names : tuple of str
        The topics to publish on, from :data:`LOOP_TOPICS`.
    """

    def __init__(self, setup, source, executor, names=LOOP_TOPICS):
        n_stories, n_actuators = setup.building.n_stories, setup.building.n_actuators
        formats = {topics.STATE: (wire.state_format(n_stories), 2 * n_stories),
                   topics.FLOOR_ACCELERATION: (wire.floor_acceleration_format(n_stories),
                                               n_stories),
                   topics.GROUND_ACCELERATION: (wire.ground_format(), 1),
                   topics.ACTUATOR_COMMAND: (wire.force_format(n_actuators), n_actuators),
                   topics.APPLIED_FORCE: (wire.force_format(n_actuators), n_actuators)}
        self.formats = {topic: formats[topic] for topic in names}
        self.period_ns = round(setup.sample_period * 1e9)
        self.source, self.executor = source, executor
        self.publishers = {topic: source.create_publisher(layout.msg_type, topic,
                                                          topics.LOOP_QOS)
                           for topic, (layout, _) in self.formats.items()}
        while any(p.get_subscription_count() == 0 for p in self.publishers.values()):
            executor.spin_once(timeout_sec=0.05)

    def publish(self, k, lost=None, release_ns=0):
        """Publish sample k on each topic: the values k + 1, stamped kT.

        Parameters
        ----------
        k : int
        lost : dict, optional
            ``{topic: samples}``: a topic whose samples hold k is left out.
        release_ns : int
            ``applied_force`` is stamped this much after kT (the delay node's release).

        Returns
        -------
        int
            How many messages were published.
        """
        published = 0
        for topic, (layout, width) in self.formats.items():
            if k in (lost or {}).get(topic, ()):
                continue
            stamp = k * self.period_ns + (release_ns if topic == topics.APPLIED_FORCE else 0)
            self.publishers[topic].publish(layout.encode(stamp, np.full(width, k + 1.0)))
            published += 1
        return published

    def publish_episode(self, samples, lost=None):
        """Publish samples 0 to ``samples - 1`` (see :meth:`publish`), spinning once after each.

        Returns
        -------
        int
            How many messages were published.
        """
        published = 0
        for k in range(samples):
            published += self.publish(k, lost)
            self.executor.spin_once(timeout_sec=0.0)
        return published

    def end(self, samples, **fields):
        """Publish the plant's ``episode_end``: ``samples``, reason completed, and ``fields``."""
        end = self.source.create_publisher(String, topics.EPISODE_END, topics.LATCHED_QOS)
        end.publish(String(data=json.dumps({'samples': samples, 'reason': 'completed',
                                            **fields})))
