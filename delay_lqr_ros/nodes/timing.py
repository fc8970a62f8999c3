"""Timing of a real-time episode: statistics and the recorder's log (no rclpy here).

In real-time mode the loop's stamps are ROS time (the system clock): state,
floor and ground accelerations of sample k and the controller's command U(k)
are stamped start + kT, the applied forces with the instant the delay node
released them.  :class:`RealtimeLog` turns what the recorder received into
the same episode-relative :class:`~.recording.EpisodeResult` as lockstep
(histories at kT), with the timing in its ``realtime`` summary.
"""

from dataclasses import replace

import numpy as np

from .recording import CHANNELS, EpisodeLog
from ..core.discretization import NS_PER_S

LATE_PERIOD = 1.5
"""A sample is late when it was published more than 1.5 T after the previous one."""

PAIRING_WINDOW = 64
"""Commands searched ahead when pairing an applied force with the command it forwards."""


def spread(values_ns):
    """Return the count, p50, p99 and max of a set of durations, in seconds.

    Parameters
    ----------
    values_ns : array_like of int
        Durations [ns].

    Returns
    -------
    dict
        ``count``, and ``p50_s``, ``p99_s``, ``max_s`` (None for an empty set).
    """
    values = np.asarray(values_ns, dtype=float) / NS_PER_S
    if not values.size:
        return {'count': 0, 'p50_s': None, 'p99_s': None, 'max_s': None}
    return {'count': int(values.size), 'p50_s': float(np.percentile(values, 50)),
            'p99_s': float(np.percentile(values, 99)), 'max_s': float(np.max(values))}


def period_timing(published_ns, period_ns):
    """Return the period jitter and late samples of the plant's ticks.

    Parameters
    ----------
    published_ns : array_like of int, shape (N,)
        Wall-clock instant [ns] at which the plant published each sample;
        the first is the episode start.
    period_ns : int
        T [ns].

    Returns
    -------
    dict
        ``period_jitter_s``: :func:`spread` of |actual period - T|;
        ``late_samples``: periods longer than :data:`LATE_PERIOD` T;
        ``lateness_s``: :func:`spread` of how long after start + kT sample k
        was published.
    """
    published = np.asarray(published_ns, dtype=np.int64)
    periods = np.diff(published)
    lateness = published - published[0] - np.arange(published.size) * period_ns
    return {'period_jitter_s': spread(np.abs(periods - period_ns)),
            'late_samples': int(np.sum(periods > LATE_PERIOD * period_ns)),
            'lateness_s': spread(lateness)}


def pair_releases(commands, applied):
    """Pair each applied force with the command it forwards.

    The delay node forwards every command once and in order, unchanged, so
    the i-th applied force is the next command with the same forces.

    Parameters
    ----------
    commands, applied : sequence of (int, ndarray)
        (stamp [ns], force [N]) in arrival order.

    Returns
    -------
    list of (int, int)
        (index in ``commands``, index in ``applied``) of each pair.
    """
    pairs, i = [], 0
    for index, (_, force) in enumerate(applied):
        for j in range(i, min(i + PAIRING_WINDOW, len(commands))):
            if np.array_equal(commands[j][1], force):
                pairs.append((j, index))
                i = j + 1
                break
    return pairs


def runs(indices):
    """Return the runs of consecutive integers as [[first, last], ...]."""
    result = []
    for k in indices:
        if result and k == result[-1][1] + 1:
            result[-1][1] = k
        else:
            result.append([k, k])
    return result


class RealtimeLog:
    """What the recorder received of a real-time episode, in arrival order per channel.

    Parameters
    ----------
    n : int
        Stories.
    r : int
        Actuators.
    period_ns : int
        Sampling period T [ns].
    """

    def __init__(self, n, r, period_ns):
        self._n = n
        self._r = r
        self._period_ns = period_ns
        self._samples = {channel: [] for channel in CHANNELS}

    def add(self, channel, stamp_ns, values):
        """Keep one message of a channel ('state', 'accel', 'ground', 'command', 'applied')."""
        self._samples[channel].append((stamp_ns, values))

    def extend(self, channel, stamps_ns, values):
        """Keep messages of a channel, ``stamps_ns`` (m,) [ns] with ``values`` (m, width)."""
        self._samples[channel].extend(zip(np.asarray(stamps_ns).tolist(), values))

    def count(self):
        """Return the number of samples of the channels the plant publishes."""
        return min(len(self._samples[c]) for c in ('state', 'accel', 'ground'))

    def commanded(self, sample):
        """Return True once the command answering ``sample`` (or a later one) has arrived."""
        states, commands = self._samples['state'], self._samples['command']
        return bool(commands and states) and (
            commands[-1][0] - states[0][0] >= sample * self._period_ns)

    def result(self, samples=None, reason='completed', saturated_samples=0, realtime=None):
        """Return the episode as arrays at kT, k = 0..N-1, relative to its start.

        Parameters
        ----------
        samples : int, optional
            Number of samples N (default: as many as the plant's channels have).
        reason : str
        saturated_samples : int
        realtime : dict, optional
            The plant's real-time report (``start_ns`` and its timing); default
            the first state's stamp as the start.

        Returns
        -------
        EpisodeResult
            Samples without a command count as zero command and are listed
            in ``realtime['command_gaps']``; ``applied`` follows the release
            stamps (the plant applies each force on arrival: ``applied_delay``).

        Raises
        ------
        RecordingError
            If a channel misses samples or a sample's stamp is not start + kT.
        """
        count = self.count() if samples is None else samples
        realtime = dict(realtime or {})
        states = self._samples['state']
        start = realtime.setdefault('start_ns', states[0][0] if states else 0)
        log = EpisodeLog(self._n, self._r, self._period_ns)
        for channel in ('state', 'accel', 'ground', 'applied'):
            for stamp, values in self._samples[channel]:
                log.add(channel, stamp - start, values)
        commands = {}
        for stamp, values in self._samples['command']:
            k, off = divmod(stamp - start, self._period_ns)
            if off == 0 and 0 <= k < count:
                commands.setdefault(k, values)
        missing = [k for k in range(count) if k not in commands]
        for k in range(count):
            log.add('command', k * self._period_ns, commands.get(k, np.zeros(self._r)))
        # The forces still held by the delay node when the episode ended act after its last
        # sample: entries stamped from N T on stand for them and never act on the histories.
        applied = self._samples['applied']
        after = max(count * self._period_ns, applied[-1][0] - start if applied else 0)
        for _ in range(count - len(applied)):
            log.add('applied', after, np.zeros(self._r))
        result = log.result(count, reason, saturated_samples)
        commands, applied = self._samples['command'], self._samples['applied']
        pairs = pair_releases(commands, applied)
        realtime['command_to_release_s'] = spread(
            [applied[i][0] - commands[j][0] for j, i in pairs])
        # The plant's i-th arrival is the i-th force released.
        latencies = realtime.pop('arrival_latencies_ns', None) or []
        delays = np.full(count, np.nan)
        for j, i in pairs:
            k = (commands[j][0] - start) // self._period_ns
            if i < len(latencies) and 0 <= k < count:
                delays[k] = (applied[i][0] - commands[j][0] + latencies[i]) / NS_PER_S
        realtime['command_to_arrival_s'] = spread(delays[np.isfinite(delays)] * NS_PER_S)
        realtime['command_gaps'] = runs(missing)
        return replace(result, realtime=realtime, applied_delay=delays)
