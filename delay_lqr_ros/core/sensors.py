"""What a rig measures: floor accelerometers, a ground accelerometer, drift sensors, their noise.

A :class:`Sensors` set names the channels; the measurement vector of a sample is, in this
order, the absolute accelerations of the listed floors [m/s^2] (just after kT, with the
force acting from kT on), the drifts of the listed stories [m], and the ground acceleration
[m/s^2] if there is a ground accelerometer.  Each channel carries Gaussian white noise of its
own RMS (default 0: the paper's numbers do not move).

The noise is reproducible sample by sample: :class:`SensorNoise` draws, once per sample and
in channel order, one standard normal per channel from ``numpy.random.Generator(PCG64(seed))``
and scales it by the channel's RMS.  A plant that draws the same way from the same seed
produces the same noise, bit for bit.
"""

from dataclasses import dataclass
from math import sqrt

import numpy as np

from .errors import DelayLqrError
from .model import ShearBuilding


BENCHMARK_NOISE_POWER = 0.03 / 1000 * 10
"""Noise power [V^2 s] of each accelerometer's measurement noise in the sample controller of
the benchmark of Ohtori et al. (2004): ``NP_snr`` of ``ctrlr_20.m`` (Y. Ohtori and R. E.
Christenson, University of Notre Dame, November 1999), fed to a band-limited white noise."""

BENCHMARK_NOISE_SAMPLE_TIME = 0.01
"""Its sample time [s] (``ST_snr``): each draw of the benchmark's noise holds 10 ms."""

BENCHMARK_SENSOR_GAIN = 10 / 9.81
"""The benchmark's accelerometer gain [V per m/s^2] (``Max_volts / Max_acc``)."""

REALISTIC_ACCEL_RMS = sqrt(BENCHMARK_NOISE_POWER / BENCHMARK_NOISE_SAMPLE_TIME) \
    / BENCHMARK_SENSOR_GAIN
"""Noise RMS [m/s^2] of the benchmark's accelerometers, 0.1699: a band-limited white noise of
power P and sample time Ts draws N(0, P/Ts) every Ts (Simulink's block of that name; the
Modelica Standard Library's ``BandLimitedWhiteNoise``: sigma = sqrt(noisePower/samplePeriod)),
0.173 V, over the gain.  Drawn every sample here, not held for Ts: at T < Ts the same RMS is
a smaller noise intensity than the benchmark's (see docs/output_feedback.md)."""


class SensorError(DelayLqrError, ValueError):
    """A sensor set that cannot be used."""


def _rms(name, value, count):
    """Return ``value`` (one number or ``count``) as ``count`` finite RMS values >= 0."""
    rms = np.broadcast_to(np.asarray(value, dtype=float), (count,)) if np.ndim(value) == 0 \
        else np.asarray(value, dtype=float)
    if rms.shape != (count,) or not np.all(np.isfinite(rms)) or np.any(rms < 0):
        raise SensorError(f'{name}: expected one RMS or {count} (one per channel), each a finite '
                          f'number >= 0, got {np.ravel(value).tolist()}')
    return tuple(float(v) for v in rms)


def _numbers(name, values, n, what):
    numbers = tuple(values)
    for v in numbers:
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= n:
            raise SensorError(f'{name}: each entry must be a {what} number 1..{n}, got {v!r}')
    if len(set(numbers)) != len(numbers):
        raise SensorError(f'{name}: a {what} is listed twice: {list(numbers)}')
    return tuple(int(v) for v in numbers)


@dataclass(frozen=True)
class Sensors:
    """The channels of a rig and the RMS of their noise.

    Parameters
    ----------
    building : ShearBuilding
        The building the sensors are on (it fixes the floor and story numbers).
    floors : sequence of int, optional
        Floors (1-based) with an absolute accelerometer; default every floor.
    ground : bool
        Whether the ground acceleration is measured (default True).
    drift_stories : sequence of int
        Stories (1-based) with an interstory drift sensor; default none.
    floor_rms : float or sequence of float
        Noise RMS of the floor accelerometers [m/s^2], one or one per listed floor.
    ground_rms : float
        Noise RMS of the ground accelerometer [m/s^2].
    drift_rms : float or sequence of float
        Noise RMS of the drift sensors [m].
    """

    building: ShearBuilding
    floors: tuple = None
    ground: bool = True
    drift_stories: tuple = ()
    floor_rms: object = 0.0
    ground_rms: float = 0.0
    drift_rms: object = 0.0

    def __post_init__(self):
        n_stories = self.building.n_stories
        floors = tuple(range(1, n_stories + 1)) if self.floors is None else self.floors
        object.__setattr__(self, 'floors', _numbers('floors', floors, n_stories, 'floor'))
        object.__setattr__(self, 'drift_stories',
                           _numbers('drift_stories', self.drift_stories, n_stories, 'story'))
        if not isinstance(self.ground, (bool, np.bool_)):
            raise SensorError(f'ground: expected true or false, got {self.ground!r}')
        object.__setattr__(self, 'ground', bool(self.ground))
        object.__setattr__(self, 'floor_rms',
                           _rms('floor_rms', self.floor_rms, len(self.floors)))
        object.__setattr__(self, 'drift_rms',
                           _rms('drift_rms', self.drift_rms, len(self.drift_stories)))
        object.__setattr__(self, 'ground_rms', _rms('ground_rms', self.ground_rms, 1)[0])

    @property
    def n_structural(self) -> int:
        """Number of channels that see the structure (floors and drifts)."""
        return len(self.floors) + len(self.drift_stories)

    @property
    def n_channels(self) -> int:
        """Number of channels, the ground's included."""
        return self.n_structural + int(self.ground)

    @property
    def rms(self) -> np.ndarray:
        """Noise RMS of every channel, in channel order, shape (n_channels,)."""
        ground = (self.ground_rms,) if self.ground else ()
        return np.array(self.floor_rms + self.drift_rms + ground)

    def output(self) -> tuple[np.ndarray, np.ndarray]:
        """Return Cs, Ds of the structural channels: y = Cs Z + Ds u (noise-free).

        Returns
        -------
        Cs : ndarray, shape (n_structural, 2n)
        Ds : ndarray, shape (n_structural, r)
            u is the force acting on the structure at the instant of the measurement.
        """
        ca, da = self.building.absolute_acceleration_output()
        n_stories, n_actuators = self.building.n_stories, self.building.n_actuators
        floors = [f - 1 for f in self.floors]
        drifts = np.eye(2 * n_stories)[[s - 1 for s in self.drift_stories]]
        return (np.vstack([ca[floors], drifts]),
                np.vstack([da[floors], np.zeros((len(self.drift_stories), n_actuators))]))

    def describe(self) -> str:
        """Return the channels in words (for messages)."""
        parts = [f'floor accelerometers {list(self.floors)}' if self.floors else
                 'no floor accelerometer']
        if self.drift_stories:
            parts.append(f'drift sensors {list(self.drift_stories)}')
        parts.append('a ground accelerometer' if self.ground else 'no ground accelerometer')
        return ', '.join(parts)


NOISE_BLOCK = 256
"""Samples of noise drawn at once (:meth:`SensorNoise.draws`) where a loop takes them."""


def check_seed(seed) -> int:
    """Return ``seed`` as an int after checking it is a whole number >= 0 (``sensor_seed``)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise SensorError(f'sensor_seed: expected a whole number >= 0, got {seed!r}')
    return int(seed)


class SensorNoise:
    """The noise of a sensor set, drawn sample by sample from one seeded generator.

    Parameters
    ----------
    sensors : Sensors
    seed : int
        ``sensor_seed``, >= 0.
    """

    def __init__(self, sensors: Sensors, seed: int = 0):
        self._rms = sensors.rms
        self._generator = np.random.Generator(np.random.PCG64(check_seed(seed)))

    @property
    def n_channels(self) -> int:
        """Number of channels a draw has a value for."""
        return self._rms.size

    def draw(self) -> np.ndarray:
        """Return the noise of the next sample, one value per channel in channel order.

        One ``standard_normal(n_channels)`` is drawn every sample, whatever the RMS (a
        channel of RMS 0 gets exactly 0), so the sequence depends on the seed and the
        number of channels only.
        """
        return self._generator.standard_normal(self._rms.size) * self._rms

    def draws(self, count: int) -> np.ndarray:
        """Return the noise of the next ``count`` samples, shape (count, n_channels).

        The same numbers as ``count`` calls of :meth:`draw` (the generator fills the rows in
        order).
        """
        return self._generator.standard_normal((count, self._rms.size)) * self._rms
