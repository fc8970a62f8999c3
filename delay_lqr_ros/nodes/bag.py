"""ROS 2 bags in MCAP format of the messages a node receives.

A :class:`BagRecorder` keeps every message its subscriptions receive, with the
time it arrived, and writes them as a rosbag2 directory bag, the layout
``ros2 bag record -s mcap -o <name>`` produces::

    <name>/<name>_0.mcap     MCAP, profile ros2, zstd-compressed chunks
    <name>/metadata.yaml     rosbag2 bag metadata (version 8)

``ros2 bag info|play <name>`` (rosbag2 with its mcap storage plugin), Foxglove
and PlotJuggler read it; ``ros2 bag info <name>/<name>_0.mcap`` reads the file
alone.  Each message type has one schema in ``ros2msg`` encoding: its full
definition, the type's ``.msg`` file followed by those of every type it uses,
as rosbag2 writes it.  The data are the CDR bytes as they arrived (the
subscriptions take them serialized), as
``ros2 bag record`` stores them; ``rclpy.serialization.serialize_message``
would not do: its buffer can be longer than the message (4 bytes more for a
JointState here, uninitialised on Jazzy), which strict readers (rosbags)
refuse.  Times, in integer ns:

- log time: when the message arrived, on the node's clock (ROS time: the
  system clock, or the simulation's /clock with ``use_sim_time``), as
  ``ros2 bag record`` does;
- publish time: the header stamp (the sample time kT, or for a force the time
  it acts), or the log time for a message without a header (read when the
  bag is written).

The messages stay in memory until written (0.2-0.4 kB each, five per sample
for the recorder).  The ``.msg`` files are read
from ``share/<package>/msg/`` of the prefix that holds each message package's
Python module (a ROS distro, a colcon install or the PyPI wheels' virtualenv).
"""

import collections
import importlib.util
import json
import os
import pathlib
import re

from rclpy.serialization import deserialize_message
import yaml

from ..core.discretization import NS_PER_S
from .messages import stamp_ns

BAG_VERSION = 8
"""rosbag2 metadata version written: read by Jazzy and later."""
DELIMITER = '=' * 80 + '\n'
"""Line before each dependency of a ros2msg definition."""
PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring'))
_ARRAY_OR_BOUND = re.compile(r'(\[[^\]]*\]|<=\d+)')


class BagError(ValueError):
    """A bag that cannot be written (a message definition not found, mcap missing)."""


def type_name(msg_type):
    """Return the ROS 2 name of a message class, e.g. ``'sensor_msgs/msg/JointState'``."""
    package, interface = msg_type.__module__.split('.')[:2]
    return f'{package}/{interface}/{msg_type.__name__}'


def _interface_file(package, name, suffix):
    """Return ``<prefix>/share/<package>/msg/<name><suffix>`` of an installed message package.

    The prefix is the one that holds the package's Python module: its first
    parent directory with a ``share/<package>/msg`` directory (the ament layout).
    """
    spec = importlib.util.find_spec(package)
    if spec is None or spec.origin is None:
        raise BagError(f'message package {package!r} is not installed (no Python module)')
    module = pathlib.Path(spec.origin).resolve()
    for prefix in module.parents:
        directory = prefix / 'share' / package / 'msg'
        if directory.is_dir():
            path = directory / f'{name}{suffix}'
            if not path.is_file():
                raise BagError(f'{package}/msg/{name}: {path} does not exist')
            return path
    raise BagError(f'{package}/msg/{name}: no share/{package}/msg/ directory in a parent of '
                   f'{module}')


def _dependencies(text, package):
    """Return the non-primitive field types of a .msg text as 'package/Name'."""
    types = set()
    for line in text.splitlines():
        fields = line.split('#', 1)[0].split()
        if not fields:
            continue
        base = _ARRAY_OR_BOUND.sub('', fields[0])
        if base in PRIMITIVE_TYPES:
            continue
        parts = base.split('/')
        types.add(f'{parts[0]}/{parts[-1]}' if len(parts) > 1 else f'{package}/{base}')
    return types


def message_definition(name):
    """Return the full ros2msg definition of a message type, as rosbag2 stores it.

    Parameters
    ----------
    name : str
        ``'package/msg/Type'`` (or ``'package/Type'``).

    Returns
    -------
    str
        The type's .msg text, then for each type it uses (recursively, each
        once, sorted by name within a level) a line of 80 ``=``, a line
        ``MSG: package/Type`` and that type's .msg text.

    Raises
    ------
    BagError
        If a .msg file is not installed.
    """
    seen = set()

    def expand(package, type_):
        text = _interface_file(package, type_, '.msg').read_text(encoding='utf-8')
        parts = [text]
        for dependency in sorted(_dependencies(text, package)):
            if dependency not in seen:
                seen.add(dependency)
                parts.append(f'\n{DELIMITER}MSG: {dependency}\n'
                             + expand(*dependency.split('/')))
        return ''.join(parts)

    package, *_, type_ = name.split('/')
    return expand(package, type_)


def type_hash(name):
    """Return the RIHS01 type hash of a message type (from its installed .json description)."""
    package, *_, type_ = name.split('/')
    path = _interface_file(package, type_, '.json')
    for entry in json.loads(path.read_text(encoding='utf-8'))['type_hashes']:
        if entry['type_name'] == f'{package}/msg/{type_}':
            return entry['hash_string']
    raise BagError(f'{path}: no type hash of {package}/msg/{type_}')


def _duration(duration):
    sec, nsec = divmod(duration.nanoseconds, NS_PER_S)
    return {'sec': sec, 'nsec': nsec}


def offered_qos_profiles(qos):
    """Return a QoS profile as rosbag2's ``offered_qos_profiles`` (metadata version 8).

    Parameters
    ----------
    qos : rclpy.qos.QoSProfile

    Returns
    -------
    str
        A YAML list of one profile, the policies as rmw enum values.
    """
    profile = {
        'history': int(qos.history), 'depth': int(qos.depth),
        'reliability': int(qos.reliability), 'durability': int(qos.durability),
        'deadline': _duration(qos.deadline), 'lifespan': _duration(qos.lifespan),
        'liveliness': int(qos.liveliness),
        'liveliness_lease_duration': _duration(qos.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
    }
    return yaml.safe_dump([profile], sort_keys=False)


class BagRecorder:
    """Messages received by a node's subscriptions, to be written as a ROS 2 bag."""

    def __init__(self):
        self._topics = {}
        self._messages = []

    def subscribe(self, node, msg_type, topic, callback, qos, raw=False):
        """Create a subscription of ``node`` whose messages are also kept for the bag.

        Parameters
        ----------
        node : rclpy.node.Node
        msg_type : type
            Message class.
        topic : str
            Topic name, as for ``create_subscription`` (resolved in the node's
            namespace for the bag).
        callback : callable
            Called with each message after it is kept.
        qos : rclpy.qos.QoSProfile
            Also recorded as the profile the topic is offered with.
        raw : bool
            Call ``callback`` with the serialized message (bytes), as a raw
            subscription does, instead of the message object.

        Returns
        -------
        rclpy.subscription.Subscription
        """
        name = node.resolve_topic_name(topic)
        self._topics[name] = (msg_type, qos)
        clock = node.get_clock()
        messages = self._messages

        def receive(data):
            messages.append((name, clock.now().nanoseconds, data))
            callback(data if raw else deserialize_message(data, msg_type))
        return node.create_subscription(msg_type, topic, receive, qos, raw=True)

    def _publish_time(self, name, log_time, data):
        """Return the header stamp of a kept message, or its log time if it has no header."""
        msg_type = self._topics[name][0]
        if 'header' not in msg_type.get_fields_and_field_types():
            return log_time
        return stamp_ns(deserialize_message(data, msg_type).header.stamp)

    def write(self, directory):
        """Write the messages kept so far as a rosbag2 bag directory.

        Parameters
        ----------
        directory : str or path-like
            The bag directory, created if missing; its files are
            ``<dirname>_0.mcap`` and ``metadata.yaml`` (replaced if present).

        Returns
        -------
        list of pathlib.Path
            The MCAP file and the metadata file.

        Raises
        ------
        BagError
            If the mcap package is missing or a message definition is not found.
        OSError
            If the files cannot be written.
        """
        try:
            from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
            from mcap.writer import CompressionType, Writer
        except ImportError as error:
            raise BagError(f'writing a bag needs the Python package mcap ({error}); '
                           'install it with pip install mcap') from error
        directory = pathlib.Path(directory)
        types = {type_name(msg_type) for msg_type, _ in self._topics.values()}
        hashes = {type_: type_hash(type_) for type_ in types}
        topics = [{'name': name, 'type': type_name(msg_type),
                   'serialization_format': MessageEncoding.CDR,
                   'offered_qos_profiles': offered_qos_profiles(qos),
                   'type_description_hash': hashes[type_name(msg_type)]}
                  for name, (msg_type, qos) in self._topics.items()]
        directory.mkdir(parents=True, exist_ok=True)
        path = directory / f'{directory.name}_0.mcap'
        with path.open('wb') as stream:
            writer = Writer(stream, compression=CompressionType.ZSTD)
            writer.start(profile=Profile.ROS2)
            schemas = {type_: writer.register_schema(
                type_, SchemaEncoding.ROS2, message_definition(type_).encode())
                for type_ in sorted(types)}
            channels = {topic['name']: writer.register_channel(
                topic['name'], topic['serialization_format'], schemas[topic['type']],
                {'offered_qos_profiles': topic['offered_qos_profiles'],
                 'topic_type_hash': topic['type_description_hash']})
                for topic in topics}
            for name, log_time, data in self._messages:
                writer.add_message(channels[name], log_time, data,
                                   self._publish_time(name, log_time, data))
            writer.finish()
        metadata = directory / 'metadata.yaml'
        metadata.write_text(yaml.safe_dump(
            self._metadata(path.name, topics), sort_keys=False, width=float('inf')))
        return [path, metadata]

    def _metadata(self, file_name, topics):
        """Return the rosbag2 metadata (``metadata.yaml``) of the bag."""
        times = [log_time for _, log_time, _ in self._messages] or [0]
        counts = collections.Counter(name for name, *_ in self._messages)

        def span():
            return {'starting_time': {'nanoseconds_since_epoch': min(times)},
                    'duration': {'nanoseconds': max(times) - min(times)},
                    'message_count': len(self._messages)}
        return {'rosbag2_bagfile_information': {
            'version': BAG_VERSION,
            'storage_identifier': 'mcap',
            **span(),
            'topics_with_message_count': [
                {'topic_metadata': topic, 'message_count': counts[topic['name']]}
                for topic in topics],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [file_name],
            'files': [{'path': file_name, **span()}],
            'custom_data': None,
            'ros_distro': os.environ.get('ROS_DISTRO', ''),
        }}
