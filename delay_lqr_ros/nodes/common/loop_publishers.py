"""Who publishes on a loop topic, and who else runs under a node's name: from the ROS graph.

One publisher each feeds the loop: the plant ``state``, the controller ``actuator_command``
and the delay node ``applied_force``.  A second one (a stray ``ros2 topic pub``, a second
controller, a plant started twice) interleaves its messages with the loop's.  ROS 2 itself
neither refuses nor reports it; the nodes report it on /diagnostics at ERROR
(:func:`extra_publishers`, asked by :mod:`.diagnostics` every status), and a plant refuses
to start under the name and namespace of a running one (:func:`namesakes`).

The message too, where rclpy gives its publisher's GID: a message taken by the node itself (a
polled input in real time, :mod:`.polled`) carries it on Kilted (Jazzy's message info has no
``publisher_gid``); a callback of the EventsExecutor the nodes spin in never gets it (one that
takes the message info fails, ``SystemError``, both wheels).  :class:`PublisherCheck` then
tells the loop's own publisher (the node :data:`..transport.topics.LOOP_PUBLISHER` names, in
the node's namespace) from a stranger by the graph's endpoint GIDs, and the stranger's messages
are dropped and counted.  Elsewhere (lockstep, the controller's ``state``, Jazzy, a loop node
renamed) a second publisher is detected and named, but its messages cannot be told from the
loop's: the guard's rules (stamps, order, plausibility) drop what does not fit, and the rest is
the operator's to stop.  SROS2 access control (a permission per topic and node) is what keeps
a stranger off a loop topic on a real rig; see docs/realtime.md.
"""

import time

from rclpy import subscription as _subscription

from ..transport import topics

GID_IN_MESSAGE_INFO = 'publisher_gid' in getattr(
    getattr(_subscription, 'MessageInfo', None), '__annotations__', {})
"""True where a message taken carries its publisher's GID (Kilted; not Jazzy)."""

RECHECK = 0.1
"""Shortest time [s] between two looks at the graph for a publisher not known yet."""
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
"""The node name the graph gives an endpoint before its node's own name is discovered."""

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


class PublisherCheck:
    """Tells the loop's own publisher of a topic from a stranger, by the GID of each message.

    Parameters
    ----------
    node : rclpy.node.Node
    topic : str
        The resolved topic name.
    peer : str
        Name of the loop's publisher node, in ``node``'s namespace.

    Notes
    -----
    A GID not seen before is looked up in the graph (at most every :data:`RECHECK`): one of
    ``peer`` is the loop's, one of another named node a stranger's, one the graph does not name
    yet is judged later.  A stranger's message is refused only once the loop's own publisher is
    known: a loop whose publisher runs under another name (renamed) is not cut off.
    """

    def __init__(self, node, topic, peer):
        self._node, self._topic, self.peer = node, topic, peer
        self._ours, self._strangers = set(), set()
        self._looked = None

    def refuses(self, gid):
        """Return True if a message of ``gid`` (message info's ``publisher_gid``) is a stranger's.

        None (no GID in the message info) is never refused.
        """
        if gid is None:
            return False
        key = gid['data']
        if key in self._ours:
            return False
        if key not in self._strangers:
            self._look()
        return key in self._strangers and bool(self._ours)

    def _look(self):
        now = time.monotonic()
        if self._looked is not None and now - self._looked < RECHECK:
            return
        self._looked = now
        namespace = self._node.get_namespace()
        for info in self._node.get_publishers_info_by_topic(self._topic):
            key = bytes(info.endpoint_gid)
            if info.node_name == self.peer and info.node_namespace == namespace:
                self._ours.add(key)
            elif info.node_name and info.node_name != UNKNOWN_NODE:
                self._strangers.add(key)
