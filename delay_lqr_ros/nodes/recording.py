"""What the recorder keeps of an episode, and the files it writes (no rclpy here).

:class:`EpisodeLog` collects the samples as they arrive and turns them into
an :class:`EpisodeResult`, the node-loop twin of the core's
``SimulationResult`` (same fields, same ``peaks()``).  :func:`write_files`
writes ``summary.json``, ``histories.csv`` and, given the recorder's
``nodes.bag.BagRecorder``, the ROS 2 bag ``bag/`` of the messages received.
"""

import csv
from dataclasses import dataclass, field
import json
import pathlib

import numpy as np

from ..core.simulation import SimulationResult

CHANNELS = ('state', 'accel', 'ground', 'command', 'applied')
SUMMARY_FILE = 'summary.json'
HISTORIES_FILE = 'histories.csv'
BAG_DIR = 'bag'


class RecordingError(ValueError):
    """Samples that do not form an episode (gaps, wrong stamps)."""


@dataclass
class EpisodeResult(SimulationResult):
    """Time histories of an episode run through the nodes, sampled at kT.

    The fields of the core's SimulationResult (``peaks()`` included), with
    ``applied`` the force the delay node delivered that acts from kT on (before
    the plant's force limit, which the plant counts in ``saturated_samples``),
    and:

    Attributes
    ----------
    reason : str
        Why the episode ended: 'completed', 'diverged', 'peer_timeout' or
        'startup_timeout'.
    saturated_samples : int
        Samples in which the plant clipped the force to its force limit.
    wall_time : float
        Wall-clock time [s] the episode took (set by the harness).
    dropped : dict
        Messages the nodes dropped, ``{node: {topic: {reason: count}}}`` (only
        nodes that dropped something).
    error : str or None
        The plant's one-line reason for a run that failed; None otherwise.
    realtime : dict or None
        Timing of a real-time episode (None in lockstep): ``start_ns`` (ROS time
        of sample 0), the plant's tick timing (``period_jitter_s``,
        ``late_samples``, ``missed_ticks``), ``command_to_release_s``,
        ``release_to_arrival_s``, ``command_to_arrival_s``, the watchdog's events
        and gaps, and ``command_gaps`` (samples without a command).
    applied_delay : ndarray, shape (N,), or None
        Real time: when U(k) reached the plant after its stamp kT [s], the
        measured command-to-application delay (NaN: not before the episode ended).
    """

    reason: str = 'completed'
    saturated_samples: int = 0
    wall_time: float = float('nan')
    dropped: dict = field(default_factory=dict)
    error: str = None
    realtime: dict = None
    applied_delay: np.ndarray = None

    @property
    def samples(self):
        """Number of samples recorded."""
        return len(self.time)

    def summary(self):
        """Return the peaks and how the episode ended, as a JSON-ready dict."""
        summary = {**self.peaks(), 'samples': self.samples, 'reason': self.reason,
                   'diverged_at': self.diverged_at,
                   'saturated_samples': self.saturated_samples,
                   'spectral_radius': None if np.isnan(self.spectral_radius)
                   else self.spectral_radius, 'dropped': self.dropped, 'error': self.error}
        if self.realtime is not None:
            summary['realtime'] = self.realtime
        return summary


class EpisodeLog:
    """Samples of one episode, in arrival order per channel.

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
        self._stamps = {channel: [] for channel in CHANNELS}
        self._values = {channel: [] for channel in CHANNELS}
        self._counts = dict.fromkeys(CHANNELS, 0)

    def add(self, channel, stamp_ns, values):
        """Keep one sample of a channel ('state', 'accel', 'ground', 'command', 'applied')."""
        self.extend(channel, [stamp_ns], np.reshape(values, (1, -1)))

    def extend(self, channel, stamps_ns, values):
        """Keep samples of a channel, ``stamps_ns`` (m,) [ns] with ``values`` (m, width)."""
        self._stamps[channel].append(np.asarray(stamps_ns, dtype=np.int64))
        self._values[channel].append(np.asarray(values, dtype=float))
        self._counts[channel] += len(stamps_ns)

    def count(self):
        """Return the number of samples of the sampled channels and of forwarded forces."""
        return min(self._counts.values())

    def _channel(self, channel):
        """Return the stamps (m,) and values (m, width) of a channel."""
        stamps, values = self._stamps[channel], self._values[channel]
        if len(stamps) > 1:
            stamps[:] = [np.concatenate(stamps)]
            values[:] = [np.concatenate(values)]
        if not stamps:
            return np.zeros(0, dtype=np.int64), np.zeros((0, 1))
        return stamps[0], values[0]

    def result(self, samples=None, reason='completed', saturated_samples=0):
        """Return the episode as arrays.

        Parameters
        ----------
        samples : int, optional
            Number of samples N of the episode (default: as many as every
            channel has).
        reason : str
            How the episode ended ('diverged' marks it unstable).
        saturated_samples : int

        Returns
        -------
        EpisodeResult
        """
        count = self.count() if samples is None else samples
        if self.count() < count:
            raise RecordingError(f'expected {count} samples on every topic, got {self._counts}')
        expected = np.arange(count) * self._period_ns
        sampled = {}
        for channel in CHANNELS[:-1]:
            stamps, values = self._channel(channel)
            stamps = stamps[:count]
            if not np.array_equal(stamps, expected):
                k = int(np.argmax(stamps != expected))
                raise RecordingError(
                    f'{channel}: sample {k} expected at {expected[k]} ns, got {stamps[k]} ns')
            sampled[channel] = values[:count]
        state = sampled['state'].reshape(count, 2 * self._n)
        diverged = reason == 'diverged'
        return EpisodeResult(
            time=expected / 1e9, drift=state[:, :self._n], drift_velocity=state[:, self._n:],
            accel=sampled['accel'].reshape(count, self._n), command=sampled['command'].reshape(
                count, self._r),
            applied=self._acting(expected), ground=sampled['ground'].reshape(count),
            stable=not diverged, diverged_at=count if diverged else None, reason=reason,
            saturated_samples=saturated_samples)

    def _acting(self, times_ns):
        """Return the delivered force acting from each time on (the latest stamped <= t)."""
        stamps, values = self._channel('applied')
        values = values.reshape(-1, self._r)
        index = np.searchsorted(stamps, times_ns, side='right') - 1
        acting = np.zeros((len(times_ns), self._r))
        acting[index >= 0] = values[index[index >= 0]]
        return acting


def write_files(output_dir, result, bag=None):
    """Write ``summary.json``, ``histories.csv`` and the bag of an episode.

    Parameters
    ----------
    output_dir : str or path-like
        Created if missing.
    result : EpisodeResult
    bag : nodes.bag.BagRecorder, optional
        Written last, as the bag directory ``bag/`` (``bag_0.mcap`` and
        ``metadata.yaml``).

    Returns
    -------
    list of pathlib.Path
        The files written.

    Raises
    ------
    OSError
        If a file cannot be written.
    nodes.bag.BagError
        If the bag cannot be written (the other files are written by then).
    """
    directory = pathlib.Path(output_dir)
    directory.mkdir(parents=True, exist_ok=True)
    summary = directory / SUMMARY_FILE
    summary.write_text(json.dumps(result.summary(), indent=2) + '\n')
    n, r = result.drift.shape[1], result.command.shape[1]
    columns = (['time_s'] + [f'drift_{i}_m' for i in range(1, n + 1)]
               + [f'drift_velocity_{i}_m_s' for i in range(1, n + 1)]
               + [f'accel_{i}_m_s2' for i in range(1, n + 1)] + ['ground_m_s2']
               + [f'command_{j}_N' for j in range(1, r + 1)]
               + [f'applied_{j}_N' for j in range(1, r + 1)])
    table = np.column_stack([result.time, result.drift, result.drift_velocity, result.accel,
                             result.ground, result.command, result.applied])
    histories = directory / HISTORIES_FILE
    with histories.open('w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(columns)
        writer.writerows(table.tolist())
    paths = [summary, histories]
    if bag is not None:
        paths += bag.write(directory / BAG_DIR)
    return paths
