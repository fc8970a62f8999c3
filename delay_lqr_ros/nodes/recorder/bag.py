"""ROS 2 bags in MCAP format of the messages a node receives, written as they arrive.

A :class:`BagRecorder` writes every message its subscriptions receive (and
admit, see :meth:`BagRecorder.subscribe`), with the time it arrived, into a
rosbag2 directory bag through rosbags' rosbag2 writer (MCAP storage,
zstd-compressed chunks)::

    <name>/<name>.mcap       MCAP, profile ros2
    <name>/metadata.yaml     rosbag2 bag metadata (version 8), written on close

(``metadata.yaml`` names the MCAP file relative to the directory, as rosbag2 does on Jazzy
and Kilted.)  ``ros2 bag info|play <name>`` (rosbag2 with its mcap storage plugin), Foxglove
and PlotJuggler read it.  Each message type has one schema in ``ros2msg``
encoding, its full definition (the type and every type it uses) and RIHS01
type hash from rosbags' type store of the ROS distro (``ROS_DISTRO``, else
the latest).  The data are the CDR bytes as they arrived (the subscriptions
take them serialized), as ``ros2 bag record`` stores them; their time, in
integer ns, is when they arrived on the node's clock (ROS time: the system
clock, or the simulation's /clock with ``use_sim_time``).

Messages are handed to the writer :data:`WRITE_EVERY` at a time, so that
memory stays bounded by that batch and the writer's chunk (1 MiB).

A bag is either whole or absent, even when its process is killed: it is written under a
partial name, ``<name>.partial/<name>/`` beside where it belongs (:func:`partial_path`), and
:meth:`BagRecorder.close` checks that the MCAP file ends with its footer and magic and that
``metadata.yaml`` is there, flushes both to the disk and only then renames the bag directory
into place (one ``rename``, atomic within the file system), so ``<name>/`` never shows a bag
that is not whole.  A bag that cannot be closed so (a file error during the episode or at the
end) is removed.  A recorder killed outright (SIGKILL) leaves ``<name>.partial/``; the next
recorder started into that folder refuses it as it refuses a result, and removes it with
``overwrite`` (see :func:`.files.prepare_output_dir` and :func:`remove_bag`).
"""

import errno
import os
import pathlib

from rclpy.serialization import deserialize_message

from ...core.errors import DelayLqrError

WRITE_EVERY = 1024
"""Messages kept before they are written together (arrival order across topics)."""
BAG_VERSION = 8
"""rosbag2 metadata version written: read by Jazzy and later."""
METADATA_FILE = 'metadata.yaml'
MCAP_MAGIC = b'\x89MCAP0\r\n'
"""The bytes that begin and end a whole MCAP file."""
PARTIAL_SUFFIX = '.partial'
"""What the folder a bag is written in until it is whole adds to the bag's name."""


class BagError(DelayLqrError, ValueError):
    """A bag that cannot be written (a message type unknown, rosbags missing, a file error)."""


def partial_path(directory):
    """Return where the bag ``directory`` is written until it is whole.

    Parameters
    ----------
    directory : str or path-like
        Where the bag belongs, ``.../<name>``.

    Returns
    -------
    pathlib.Path
        ``.../<name>.partial/<name>``: a directory of the bag's own name, so that its MCAP
        file has the name it keeps (``<name>.mcap``), in a folder that marks it partial.
    """
    directory = pathlib.Path(directory)
    return directory.with_name(directory.name + PARTIAL_SUFFIX) / directory.name


def bag_files(directory):
    """Return the MCAP file and the metadata file of the bag ``directory`` (paths)."""
    directory = pathlib.Path(directory)
    return [directory / f'{directory.name}.mcap', directory / METADATA_FILE]


def remove_bag(directory):
    """Remove the bag ``directory`` and its partial copy (see :func:`partial_path`), if any.

    Nothing is removed if either holds another file than a bag's, or if the partial folder
    is not a directory; a file or symlink named as the bag itself is removed.

    Parameters
    ----------
    directory : str or path-like

    Raises
    ------
    OSError
        ENOTEMPTY if a folder holds another file (the message names the folder and the
        file), or the error of a removal that failed.
    """
    directory = pathlib.Path(directory)
    partial = partial_path(directory)
    folders = ((directory, {path.name for path in bag_files(directory)}),
               (partial, {path.name for path in bag_files(partial)}),
               (partial.parent, {partial.name}))
    plain = directory.is_symlink() or directory.exists() and not directory.is_dir()
    if plain:
        folders = folders[1:]
    for folder, names in folders:  # all checked before anything is removed
        if folder.is_symlink() or folder.exists() and not folder.is_dir():
            raise OSError(errno.ENOTDIR, f'{folder} is not a bag directory')
        others = sorted({path.name for path in folder.iterdir()} - names) if (
            folder.is_dir()) else []
        if others:
            raise OSError(errno.ENOTEMPTY, f'{folder} holds other files than a bag ({others[0]})')
    if plain:
        directory.unlink()
    for folder, _ in folders:
        if folder.is_dir():
            for path in bag_files(folder) if folder != partial.parent else ():
                path.unlink(missing_ok=True)
            folder.rmdir()


def type_name(msg_type):
    """Return the ROS 2 name of a message class, e.g. ``'sensor_msgs/msg/JointState'``."""
    package, interface = msg_type.__module__.split('.')[:2]
    return f'{package}/{interface}/{msg_type.__name__}'


def qos_profile(qos):
    """Return an rclpy QoS profile as rosbags' ``Qos`` (the policies as rmw enum values).

    Parameters
    ----------
    qos : rclpy.qos.QoSProfile

    Returns
    -------
    rosbags.interfaces.Qos
    """
    from rosbags.interfaces import (
        Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime)

    def duration(value):
        return QosTime(*divmod(value.nanoseconds, 10**9))
    return Qos(QosHistory(int(qos.history)), int(qos.depth),
               QosReliability(int(qos.reliability)), QosDurability(int(qos.durability)),
               duration(qos.deadline), duration(qos.lifespan),
               QosLiveliness(int(qos.liveliness)), duration(qos.liveliness_lease_duration),
               bool(qos.avoid_ros_namespace_conventions))


class BagRecorder:
    """A ROS 2 bag being written from what a node's subscriptions receive.

    Parameters
    ----------
    directory : str or path-like
        The bag directory, created on :meth:`close` (until then the bag is written in
        :func:`partial_path`); a bag already there or a partial one (``<name>.mcap`` and
        ``metadata.yaml``, nothing else) is removed.

    Raises
    ------
    BagError
        If rosbags is missing or the directory holds something else.
    OSError
        If the directory cannot be created.
    """

    def __init__(self, directory):
        try:
            from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
            from rosbags.typesys import get_typestore, Stores
        except ImportError as error:
            raise BagError(f'writing a bag needs the Python package rosbags ({error}); '
                           'install it with pip install rosbags') from error
        self.directory = pathlib.Path(directory)
        """Where the bag is once closed whole."""
        self.partial = partial_path(self.directory)
        """Where the bag is written until then."""
        try:
            remove_bag(self.directory)
        except OSError as error:
            raise BagError(str(error)) from error
        distro = os.environ.get('ROS_DISTRO', '').upper()
        self._types = get_typestore(getattr(Stores, f'ROS2_{distro}', Stores.LATEST))
        self._writer = Writer(self.partial, version=BAG_VERSION,
                              storage_plugin=StoragePlugin.MCAP)
        self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._writer.open()
        self._pending = []
        self._error = None
        self._closed = False

    def subscribe(self, node, msg_type, topic, callback, qos, raw=False, admit=None,
                  lazy=False, polled=False):
        """Create a subscription of ``node`` whose messages also go into the bag.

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
        admit : callable, optional
            Called without arguments as each message arrives: False drops it
            (neither kept nor passed on).
        lazy : bool
            Add the topic to the bag with its first message (a topic that may have none,
            ``adaptive_delay``, leaves no trace then).
        polled : bool
            A subscription the node takes in its ticks (``create_loop_input`` of
            :class:`..common.polled.PolledInputs`), not the executor.

        Returns
        -------
        rclpy.subscription.Subscription

        Raises
        ------
        BagError
            If rosbags does not know the message type.
        """
        from rosbags.typesys import TypesysError

        name = node.resolve_topic_name(topic)
        msgtype = type_name(msg_type)
        try:
            self._types.get_msgdef(msgtype)
        except (TypesysError, KeyError) as error:
            raise BagError(f'{name}: no definition of {msgtype} ({error})') from error
        connections = []

        def add_connection():
            connections.append(self._writer.add_connection(
                name, msgtype, typestore=self._types, offered_qos_profiles=[qos_profile(qos)]))
        if not lazy:
            add_connection()
        clock = node.get_clock()
        pending = self._pending
        keep = pending.append

        def receive(data):
            if admit is not None and not admit():
                return
            if not connections:
                add_connection()
            keep((connections[0], clock.now().nanoseconds, data))
            if len(pending) >= WRITE_EVERY:
                self.flush()
            callback(data if raw else deserialize_message(data, msg_type))
        return node.create_loop_input(msg_type, topic, receive, qos, polled, arrival=False)

    @property
    def closed(self):
        """True once :meth:`close` was called (messages received since are dropped)."""
        return self._closed

    def flush(self):
        """Write the messages kept so far (after a file error or close: drop them)."""
        if self._error is None and not self._closed:
            try:
                for connection, log_time, data in self._pending:
                    self._writer.write(connection, log_time, data)
            except OSError as error:
                self._error = error
                self._writer.abort()
        self._pending.clear()

    def close(self):
        """Write the messages kept, finish the MCAP file and ``metadata.yaml``, move them in.

        Returns
        -------
        list of pathlib.Path
            The MCAP file and the metadata file, in :attr:`directory`.

        Raises
        ------
        BagError
            If writing failed (during the episode or now): the bag is removed then, and
            the message says so.
        """
        self.flush()
        if not self._closed:
            self._closed = True
            if self._error is None:
                try:
                    self._writer.close()
                    mcap, metadata = bag_files(self.partial)
                    if whole(mcap) and metadata.is_file():
                        self._move_in()
                    else:
                        self._error = 'the MCAP file has no footer or metadata.yaml is missing'
                except OSError as error:
                    self._error = error
            if self._error is not None:
                _remove_quietly(*bag_files(self.partial), self.partial, self.partial.parent)
        if self._error is not None:
            raise BagError(f'{self.directory}: {self._error}; the bag was removed')
        return bag_files(self.directory)

    def discard(self):
        """Close the bag and remove it (a recording that received nothing)."""
        try:
            self.close()
        except BagError:
            return  # removed already
        _remove_quietly(*bag_files(self.directory), self.directory)

    def _move_in(self):
        """Flush the closed, whole bag to the disk and rename it into place.

        Raises
        ------
        OSError
        """
        for path in (*bag_files(self.partial), self.partial):
            descriptor = os.open(path, os.O_RDONLY)
            try:
                os.fsync(descriptor)
            finally:
                os.close(descriptor)
        os.rename(self.partial, self.directory)
        try:
            self.partial.parent.rmdir()
        except OSError:
            pass  # the bag is whole in place; an empty <name>.partial/ goes with the next start


def _remove_quietly(*paths):
    """Remove files and (empty) directories, in order, as far as the file system allows."""
    for path in paths:
        try:
            if path.is_dir():
                path.rmdir()
            else:
                path.unlink(missing_ok=True)
        except OSError:
            pass


def whole(path):
    """Return True if an MCAP file begins and ends with its magic (the footer written last).

    Parameters
    ----------
    path : pathlib.Path

    Returns
    -------
    bool
    """
    try:
        with path.open('rb') as stream:
            head = stream.read(len(MCAP_MAGIC))
            stream.seek(0, os.SEEK_END)
            if stream.tell() < 2 * len(MCAP_MAGIC):
                return False
            stream.seek(-len(MCAP_MAGIC), os.SEEK_END)
            return head == MCAP_MAGIC and stream.read() == MCAP_MAGIC
    except OSError:
        return False
