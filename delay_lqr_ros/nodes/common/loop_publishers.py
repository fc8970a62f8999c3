"""Who publishes on a loop topic, and who else runs under a node's name: from the ROS graph.

One publisher each feeds the loop: the plant ``state``, the controller ``actuator_command``
and the delay node ``applied_force``.  A second one (a stray ``ros2 topic pub``, a second
controller, a plant started twice) interleaves its messages with the loop's.  ROS 2 itself
neither refuses nor reports it; the nodes report it on /diagnostics at ERROR
(:func:`extra_publishers`, asked by :mod:`.diagnostics` every status), and a plant refuses
to start under the name and namespace of a running one (:func:`namesakes`).

The graph, not the message: rclpy gives the publisher's GID with each message only to a
callback that takes the message info, on Kilted's SingleThreadedExecutor (Jazzy's message
info has no ``publisher_gid``), and the EventsExecutor the nodes spin in fails on such a
callback (``SystemError``, both wheels).  So a second publisher is detected and named, but
its messages cannot be told from the loop's: the guard's rules (stamps, order, plausibility)
drop what does not fit, and the rest is the operator's to stop.  SROS2 access control (a
permission per topic and node) is what keeps a stranger off a loop topic on a real rig; see
docs/realtime.md.
"""

from ..transport import topics

LOOP_TOPICS = (topics.STATE, topics.ACTUATOR_COMMAND, topics.APPLIED_FORCE)
"""The topics whose one publisher is the loop's own."""


def _name(info):
    namespace = info.node_namespace.rstrip('/')
    return f'{namespace}/{info.node_name}'


def extra_publishers(node):
    """Return the loop topics ``node`` subscribes to that have more than one publisher.

    Parameters
    ----------
    node : rclpy.node.Node

    Returns
    -------
    dict
        ``{topic: [fully qualified name of each publisher's node, ...]}`` (sorted).
    """
    found = {}
    # A LoopNode's polled inputs are not among the subscriptions the executor spins.
    for subscription in getattr(node, 'all_subscriptions', node.subscriptions):
        resolved = subscription.topic_name
        topic = resolved.rsplit('/', 1)[-1]
        if topic not in LOOP_TOPICS or topic in found:
            continue
        if node.count_publishers(resolved) > 1:
            found[topic] = sorted(
                _name(info) for info in node.get_publishers_info_by_topic(resolved))
    return found


def namesakes(node):
    """Return how many other nodes in the graph have ``node``'s name and namespace."""
    mine = (node.get_name(), node.get_namespace())
    return sum(1 for entry in node.get_node_names_and_namespaces() if entry == mine) - 1
