"""Input a node cannot use: dropped, counted per topic and reason, logged with throttling.

Every subscribing node reads its messages through one :class:`InputGuard`.  A
message is dropped when it does not fit the building (reason ``'length'``,
``'names'``, ``'nan'`` or ``'inf'``: see :mod:`.messages`), when its stamp
repeats the previous one on a sampled topic (``'duplicate'``) or goes back
(``'stamp_backwards'``).  A node may drop more for reasons of its own: the
plant drops a force stamped before the sample it would answer (``'stale'``),
one it has no room for (``'queue_full'``) and any force outside an episode
(``'outside_episode'``).

Drops are counted as ``{topic: {reason: count}}``, e.g. ``{'state': {'nan':
2}}``; the plant's ``episode_end``, the recorder's summary and the harness
result carry them.  The first drop of each topic and reason is logged at once,
later ones at most every :data:`THROTTLE` seconds per node (rclpy's
``throttle_duration_sec``), with the counts so far.  A wall-clock check comes
first: rclpy's throttle filter inspects the caller's source line on every call
(0.2-0.5 ms measured), which would make a flood of bad messages expensive.
"""

import time

import numpy as np

from .messages import MessageError

THROTTLE = 1.0
"""Shortest wall-clock interval [s] between two logged repeated drops of one node."""

STRICT = 'strict'
"""Stamp order of a sampled topic: each stamp later than the previous one."""
MONOTONIC = 'monotonic'
"""Stamp order of ``applied_force``: never earlier than the previous one (equal is fine:
after a shorter delay is set, the delay node holds forces at the last stamp)."""


class PeerTimeoutError(TimeoutError):
    """A lockstep peer that is missing or stopped answering; the message says which."""


class InputGuard:
    """Reads the messages of one node, drops and counts those it cannot use.

    Parameters
    ----------
    logger : rclpy.impl.rcutils_logger.RcutilsLogger
        The node's logger.
    """

    def __init__(self, logger):
        self._logger = logger
        self._counts = {}
        self._last = {}
        self._next_log = 0.0

    @property
    def dropped(self):
        """Return the drops so far, ``{topic: {reason: count}}`` (a copy)."""
        return {topic: dict(reasons) for topic, reasons in self._counts.items()}

    def read(self, topic, reader, msg, order=STRICT, earliest=None):
        """Return ``(stamp [ns], values)`` of a message, or None if it is dropped.

        Parameters
        ----------
        topic : str
            Topic name, the key of the counts.
        reader : callable
            ``reader(msg) -> (stamp, values)``, raising MessageError (a messages.read_* function).
        msg : message
        order : {STRICT, MONOTONIC, None}
            How the stamps of the topic must follow each other (None: not checked).
        earliest : int, optional
            Stamp [ns] the message must not precede (reason ``'stale'``).

        Returns
        -------
        tuple or None
        """
        try:
            stamp, values = reader(msg)
        except MessageError as error:
            self.drop(topic, error.reason, str(error))
            return None
        last = self._last.get(topic)
        if last is not None and order is not None and (
                stamp < last or stamp == last and order == STRICT):
            reason, how = ('duplicate', 'repeats') if stamp == last else (
                'stamp_backwards', 'is before')
            self.drop(topic, reason, f'{topic}: stamp {stamp} ns {how} the previous one '
                                     f'({last} ns)')
            return None
        if earliest is not None and stamp < earliest:
            self.drop(topic, 'stale', f'{topic}: stamp {stamp} ns is before the sample it '
                                      f'would answer ({earliest} ns)')
            return None
        self._last[topic] = stamp
        return stamp, values

    def read_many(self, topic, wire, reader, messages, order=STRICT):
        """Read serialized messages at once; drop and count those :meth:`read` would drop.

        Parameters
        ----------
        topic : str
        wire : nodes.wire.WireFormat
            Layout of the topic's messages (``decode_many`` reads them).
        reader : callable
            Reader of one serialized message (``wire.reader(...)``), for those
            in another layout.
        messages : sequence of bytes
            In arrival order.
        order : {STRICT, MONOTONIC}

        Returns
        -------
        stamps : ndarray of int64, shape (m,)
        values : ndarray, shape (m, wire.width)
            Of the m messages kept, in arrival order.
        """
        stamps, values, keep = wire.decode_many(messages)
        for i in np.flatnonzero(~keep):
            try:
                stamps[i], values[i] = reader(messages[i])
            except MessageError as error:
                self.drop(topic, error.reason, str(error))
            else:
                keep[i] = True
        kept = np.flatnonzero(keep)
        last = self._last.get(topic)
        ordered = stamps[kept]
        # A message is kept when its stamp follows every stamp kept before it.
        before = np.maximum.accumulate(np.concatenate(
            [[np.iinfo(np.int64).min if last is None else last], ordered]))[:-1]
        late = ordered <= before if order == STRICT else ordered < before
        for stamp, previous in zip(ordered[late].tolist(), before[late].tolist()):
            reason, how = ('duplicate', 'repeats') if stamp == previous else (
                'stamp_backwards', 'is before')
            self.drop(topic, reason, f'{topic}: stamp {stamp} ns {how} the previous one '
                                     f'({previous} ns)')
        kept = kept[~late]
        if kept.size:
            self._last[topic] = int(stamps[kept[-1]])
        return stamps[kept], values[kept]

    def drop(self, topic, reason, detail):
        """Count a dropped message and log it (throttled after the first of its kind).

        Parameters
        ----------
        topic : str
        reason : str
            One word, the key of the count.
        detail : str
            What was wrong with the message.
        """
        reasons = self._counts.setdefault(topic, {})
        first = reason not in reasons
        reasons[reason] = reasons.get(reason, 0) + 1
        if first:
            self._logger.warning(f'{detail}: dropped ({reason}; repeats are counted and logged '
                                 f'at most every {THROTTLE:g} s)')
            return
        now = time.monotonic()
        if now >= self._next_log:
            self._next_log = now + THROTTLE
            self._logger.warning(f'{detail}: dropped; dropped so far: {self.dropped}',
                                 throttle_duration_sec=THROTTLE)
