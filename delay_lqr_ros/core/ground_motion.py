"""Earthquake ground-acceleration records: reading, scaling, truncation and sampling.

A record is a uniformly sampled ground acceleration a_j at t_j = j * dt, j = 0..n-1, taken
as piecewise linear between the samples and zero after the last one.

Two file formats are read:

* CSV: two columns ``time, acceleration``, comma separated, with an optional header line
  (a first line none of whose fields is a number).  Units of the acceleration are given by
  the caller or in parentheses in the header's second field, e.g. ``time,acc (g)``.
* PEER NGA ``.AT2``: four header lines (line 3 names the units, line 4 the number of points
  and the time step), then the values in any number of whitespace-separated columns.

Acceleration units: ``'g'`` (standard gravity, 9.80665 m/s^2), ``'m/s2'`` and ``'cm/s2'``;
also accepted are ``'m/s^2'``, ``'cm/s^2'``, ``'gal'`` and the PEER spellings such as
``'CM/S/S'`` or ``'CM/SEC/SEC'`` (case, blanks and ``sec`` vs ``s`` do not matter).
Records are stored in m/s^2.

Every malformed-input error is a :class:`GroundMotionError` that names the file, the 1-based
line number, and what was expected versus what was found.
"""

from dataclasses import dataclass, field
import functools
from importlib import resources
import math
import operator
import os
import pathlib
import re

import numpy as np

from .files import FileRefused, read_limited_text

STANDARD_GRAVITY = 9.80665
"""Standard acceleration of gravity g [m/s^2]."""

_DATA_PACKAGE = 'delay_lqr_ros'
_DATA_DIR = 'data'
_UNIT_FACTORS = {'g': STANDARD_GRAVITY, 'm/s2': 1.0, 'cm/s2': 0.01, 'gal': 0.01}
_UNITS_HELP = "'g', 'm/s2' or 'cm/s2' (also 'm/s^2', 'cm/s^2', 'gal')"
_NUMBER = re.compile(r'[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eEdD][+-]?[0-9]+)?')
_NON_FINITE = ('nan', 'inf', 'infinity')
_CSV_TIME_UNITS = ('s', 'sec', 'seconds')
_CSV_STEP_RTOL = 1e-6
_AT2_NPTS_DT = re.compile(
    r'\s*NPTS\s*=\s*([^,\s]+)\s*,\s*DT\s*=\s*([^,\s]+?)\s*(?:SEC)?\s*,?\s*', re.IGNORECASE)
_AT2_OLD_NPTS_DT = re.compile(r'\s*(\S+)\s+(\S+)\s+NPTS\s*,\s*DT\b.*', re.IGNORECASE)
_AT2_UNITS = re.compile(r'UNITS\s+OF\s+(.+)', re.IGNORECASE)
_AT2_NPTS_DT_HELP = "'NPTS=<int>, DT=<float> SEC' (or '<int> <float> NPTS, DT')"
# Relative tolerance for "this time falls on a sample" (0.086 / 0.002 = 42.99999999999999).
_GRID_RTOL = 1e-9
RECORD_ALIASES = {'elcentro_1940_ns': 'elcentro_1940_ns_chopra'}
"""Older names of bundled records: the Chopra digitization was bundled as ``elcentro_1940_ns``."""
PAPER_RECORD = 'elcentro_1940_ns_caltech'
"""The bundled record of the paper's set-up (the Caltech-processed El Centro NS)."""
MAX_EPISODE_SAMPLES = 1_000_000
"""Most samples N of one episode (2000 s at T = 2 ms): a longer one is refused, not attempted."""
MAX_RECORD_BYTES = 8 * 2**20
"""Largest record file [bytes] (8 MiB: about 300,000 samples of .AT2 or CSV, read in about a
second); a larger one is refused unread."""
MIN_RECORD_STEP = 1e-5
"""Shortest time step dt of a record [s]."""
MAX_RECORD_STEP = 1.0
"""Longest time step dt of a record [s]."""
_RECORD_STEP_HELP = f'a time step in [{MIN_RECORD_STEP:g}, {MAX_RECORD_STEP:g}] s'


class GroundMotionError(ValueError):
    """A ground-motion record, file or request that cannot be used."""


@dataclass(frozen=True, eq=False)
class GroundMotion:
    """A uniformly sampled ground-acceleration record.

    The signal is a_j at t_j = j * dt (j = 0..n-1), linear between samples and zero after
    the last sample.  The acceleration array is copied and made read-only.  Objects compare
    by identity (an array has no single truth value).

    Parameters
    ----------
    dt : float
        Time step [s], finite and > 0.
    acceleration : array_like, shape (n,)
        Ground acceleration [m/s^2], n >= 1 finite values.
    name : str
        Short name, e.g. ``'elcentro_1940_ns_caltech'`` or the file stem.
    source : str
        Where the record came from (file path, bundled resource, header text).
    """

    dt: float
    acceleration: np.ndarray = field(repr=False)
    name: str
    source: str

    def __post_init__(self):
        dt = _positive('GroundMotion dt [s]', self.dt)
        if not MIN_RECORD_STEP <= dt <= MAX_RECORD_STEP:
            raise GroundMotionError(f'GroundMotion dt [s]: expected {_RECORD_STEP_HELP}, '
                                    f'got {dt!r}')
        acc = np.array(self.acceleration, dtype=float)
        if acc.ndim != 1 or acc.size == 0:
            raise GroundMotionError(
                f'GroundMotion acceleration: expected a non-empty 1-D array, got shape '
                f'{acc.shape}')
        bad = np.flatnonzero(~np.isfinite(acc))
        if bad.size:
            raise GroundMotionError(
                f'GroundMotion acceleration: expected finite values, got {acc[bad[0]]} at '
                f'index {bad[0]}')
        acc.flags.writeable = False
        object.__setattr__(self, 'dt', dt)
        object.__setattr__(self, 'acceleration', acc)
        object.__setattr__(self, 'name', str(self.name))
        object.__setattr__(self, 'source', str(self.source))

    @property
    def pga_g(self) -> float:
        """Peak ground acceleration max |a_j| in units of g (float)."""
        return float(np.max(np.abs(self.acceleration))) / STANDARD_GRAVITY

    @property
    def duration(self) -> float:
        """Time of the last sample, (n - 1) * dt [s] (0 for a single sample)."""
        return (self.acceleration.size - 1) * self.dt

    def scaled_to_pga(self, pga_g: float) -> 'GroundMotion':
        """Return a copy scaled so that its peak |a| is pga_g * g.

        Parameters
        ----------
        pga_g : float
            Target peak ground acceleration [g], finite and > 0.

        Returns
        -------
        GroundMotion
            The scaled record; the sample(s) of largest |a| become exactly
            +/- pga_g * STANDARD_GRAVITY.

        Raises
        ------
        GroundMotionError
            If pga_g is not a finite number > 0 or the record is identically zero.
        """
        peak = float(np.max(np.abs(self.acceleration)))
        return _rescaled(self, peak, pga_g, f"record '{self.name}'")

    def truncated(self, duration: float) -> 'GroundMotion':
        """Return the samples with t_j <= duration (to a relative tolerance of 1e-9).

        Parameters
        ----------
        duration : float
            Time [s], finite and >= 0.  A duration beyond the record keeps all of it.

        Returns
        -------
        GroundMotion
            The first min(n, floor(duration / dt) + 1) samples.
        """
        duration = _non_negative('truncated duration [s]', duration)
        last = _floor_on_grid(duration / self.dt)
        return GroundMotion(self.dt, self.acceleration[:last + 1], self.name, self.source)

    def sampled(self, sample_period: float, n_samples: int) -> np.ndarray:
        """Sample the piecewise-linear record at t = k T, k = 0..n_samples (T = sample_period).

        Values come from linear interpolation between the record samples and are zero for
        t after the last sample.  Where k T falls on a record sample (to a relative tolerance
        of 1e-9, so 10 * 0.002 hits 0.02) the record value is returned exactly.  When dt is a
        multiple of T every record sample is hit, so the piecewise-linear signal through the
        returned values is the record's own, exactly; otherwise the peaks between the k T are
        cut.

        Parameters
        ----------
        sample_period : float
            T [s], finite and > 0.
        n_samples : int
            Number of periods N >= 0.

        Returns
        -------
        numpy.ndarray, shape (n_samples + 1,)
            Ground acceleration [m/s^2] at t = k T.
        """
        T = _positive('sample period T [s]', sample_period)
        try:
            n = operator.index(n_samples)
        except TypeError:
            raise GroundMotionError(
                f'n_samples: expected an integer >= 0, got {n_samples!r}') from None
        if n < 0:
            raise GroundMotionError(f'n_samples: expected an integer >= 0, got {n}')
        position = np.arange(n + 1) * (T / self.dt)
        nearest = np.rint(position)
        on_sample = np.abs(position - nearest) <= _GRID_RTOL * np.maximum(1.0, position)
        position = np.where(on_sample, nearest, position)
        index = np.arange(self.acceleration.size, dtype=float)
        return np.interp(position, index, self.acceleration, right=0.0)


def bundled_records() -> list[str]:
    """Return the names of the records in ``delay_lqr_ros/data`` (one per ``*.csv`` file).

    Returns
    -------
    list of str
        Sorted record names, e.g. ``['elcentro_1940_ns_caltech', 'elcentro_1940_ns_chopra']``
        (the aliases of :data:`RECORD_ALIASES` are not listed).
    """
    names = [p.name[:-len('.csv')] for p in _data_dir().iterdir()
             if p.name.endswith('.csv') and p.is_file()]
    return sorted(names)


def read_csv(path: str | os.PathLike, units: str | None = 'g') -> GroundMotion:
    """Read a two-column ``time, acceleration`` CSV file.

    Blank lines are skipped.  The first non-blank line is a header if none of its fields is
    a number; a header's second field may name the acceleration units in parentheses, e.g.
    ``acc (g)`` (and the first field the time unit, which must then be seconds).  Times must
    start at t0 >= 0, increase strictly and be uniformly spaced (each step equal to the first
    one within 1e-6 relative).  If t0 > 0 it must be a multiple of the step, at most the
    record's length (number of rows times the step), and the record is padded with zeros
    from t = 0 (ground at rest).  The time step is the mean step rounded to 12 significant
    digits (a file written with 0.02 gives exactly 0.02).

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file.
    units : str or None
        Acceleration units, one of 'g', 'm/s2', 'cm/s2' (also 'm/s^2', 'cm/s^2', 'gal').
        None takes them from the header.  Units given both ways must agree.

    Returns
    -------
    GroundMotion
        The record in m/s^2, named after the file stem.

    Raises
    ------
    GroundMotionError
        If the file cannot be read or is malformed (the message names file and line), or the
        units are unknown, missing or contradict the header.
    """
    factor = None if units is None else _unit_factor(units, 'read_csv units')
    path = pathlib.Path(path)
    text = _read_text(path)
    return _parse_csv(text, str(path), factor, units, path.stem, str(path))


def read_at2(path: str | os.PathLike) -> GroundMotion:
    """Read a PEER NGA strong-motion ``.AT2`` acceleration file.

    Layout: line 1 title; line 2 event, date, station, component; line 3 ``ACCELERATION
    TIME SERIES IN UNITS OF G`` (any known units); line 4 ``NPTS=   5372, DT=   .0100 SEC``
    or, in the older PEER format, ``5372   .0100   NPTS, DT``; then NPTS values,
    whitespace separated, any number per line (Fortran E format such as ``.9984852E-03``,
    a ``D`` exponent is accepted).

    Parameters
    ----------
    path : str or os.PathLike
        The ``.AT2`` file.

    Returns
    -------
    GroundMotion
        The record in m/s^2, named after the file stem; the source quotes line 2.

    Raises
    ------
    GroundMotionError
        If the file cannot be read or is malformed; the message names file and line.
    """
    path = pathlib.Path(path)
    label = str(path)
    lines = _read_text(path).split('\n')
    if not any(line.strip() for line in lines):
        raise _line_error(label, 1, 'expected a PEER .AT2 header, got an empty file')
    if len(lines) < 3:
        raise _line_error(
            label, len(lines) + 1,
            "expected the units line 'ACCELERATION ... IN UNITS OF G', got end of file")
    factor = _at2_units(lines[2], label)
    if len(lines) < 4:
        raise _line_error(label, 4, f'expected {_AT2_NPTS_DT_HELP}, got end of file')
    npts, dt = _at2_npts_dt(lines[3], label)
    values = []
    for lineno, line in enumerate(lines[4:], start=5):
        values.extend(_number(token, 'value', label, lineno) for token in line.split())
    if len(values) != npts:
        raise _line_error(
            label, 4, f'NPTS={npts} but the file has {len(values)} values (from line 5)')
    description = lines[1].strip()
    source = f'{label} ({description})' if description else label
    return GroundMotion(dt, np.asarray(values) * factor, path.stem, source)


def load_record(name_or_path: str | os.PathLike, units: str | None = None) -> GroundMotion:
    """Load a bundled record by name, or a record file by path.

    Parameters
    ----------
    name_or_path : str or os.PathLike
        A name from :func:`bundled_records` (or an alias of :data:`RECORD_ALIASES`), or a
        path ending in ``.AT2``/``.at2`` or ``.csv`` (case-insensitive).
    units : str or None
        CSV acceleration units (see :func:`read_csv`); None takes them from the header.
        AT2 files name their own units, so units must be None for them.

    Returns
    -------
    GroundMotion
        The record in m/s^2.

    Raises
    ------
    GroundMotionError
        For an unknown name (the message lists the bundled ones), a file that is missing,
        unreadable or malformed (the message names it), or units given for an AT2 file.
    """
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise GroundMotionError(
            f'load_record: expected a record name or file path, got {name_or_path!r}')
    if isinstance(name_or_path, str):
        name_or_path = RECORD_ALIASES.get(name_or_path, name_or_path)
    if isinstance(name_or_path, str) and name_or_path in bundled_records():
        factor = None if units is None else _unit_factor(units, 'load_record units')
        return _bundled(name_or_path, factor, units)
    suffix = pathlib.PurePath(os.fspath(name_or_path)).suffix.lower()
    if suffix == '.at2':
        if units is not None:
            raise GroundMotionError(
                f'load_record units={units!r}: an AT2 file names its own units (line 3); '
                'expected units=None')
        return read_at2(name_or_path)
    if suffix == '.csv':
        return read_csv(name_or_path, units)
    raise GroundMotionError(
        f'unknown ground motion {os.fspath(name_or_path)!r}: expected a bundled record '
        f"({', '.join(bundled_records())}) or a path ending in .AT2 or .csv")


@functools.lru_cache(maxsize=8)
def _bundled(name, factor, units):
    """Read a bundled record once (a GroundMotion is immutable)."""
    label = f'{_DATA_PACKAGE}/{_DATA_DIR}/{name}.csv'
    text = (_data_dir() / f'{name}.csv').read_text(encoding='utf-8-sig')
    return _parse_csv(text, label, factor, units, name, f'bundled: {label}')


def episode_samples(duration: float, sample_period: float) -> int:
    """Return the number of samples N of an episode, checking its length.

    Parameters
    ----------
    duration : float
        Episode length [s], > 0 and a multiple of T (within 1e-9 relative), at most
        MAX_EPISODE_SAMPLES periods.
    sample_period : float
        T [s], > 0.

    Returns
    -------
    int
        N = round(duration / T).

    Raises
    ------
    GroundMotionError
        For non-positive arguments, too long an episode or one that is not a multiple of T.
    """
    T = _positive('sample period T [s]', sample_period)
    duration = _positive('episode duration [s]', duration)
    if not duration / T <= MAX_EPISODE_SAMPLES + 0.5:
        raise GroundMotionError(
            f'episode duration: expected at most {MAX_EPISODE_SAMPLES} samples '
            f'({MAX_EPISODE_SAMPLES * T:g} s at T={T:g} s), got {duration:g} s '
            f'({duration / T:.6g} samples)')
    n = round(duration / T)
    if n < 1 or abs(n * T - duration) > _GRID_RTOL * duration:
        raise GroundMotionError(
            f'episode duration: expected a multiple of the sample period T={T:g} s, got '
            f'{duration:g} s ({duration / T:.9g} periods)')
    return n


def episode_ground(record: str | os.PathLike | GroundMotion, pga_g: float, duration: float,
                   sample_period: float) -> np.ndarray:
    """Return the ground acceleration of one episode, sampled at the controller period.

    The record is cut to [0, duration], scaled so that the peak |a| of its piecewise-linear
    signal over [0, duration] (the record samples there, plus the interpolated value at
    t = duration) equals pga_g * g, and sampled at t = k T, k = 0..N (see
    :meth:`GroundMotion.sampled`; zero after the record ends).

    Parameters
    ----------
    record : str, os.PathLike or GroundMotion
        A bundled name or a file path (see :func:`load_record`), or a loaded record.
    pga_g : float
        Target peak ground acceleration [g], > 0.
    duration : float
        Episode length [s], > 0 and a multiple of T (within 1e-9 relative), at most
        MAX_EPISODE_SAMPLES periods.
    sample_period : float
        T [s], > 0.

    Returns
    -------
    numpy.ndarray, shape (N + 1,)
        Ground acceleration [m/s^2] at t = k T, with N = round(duration / T).

    Raises
    ------
    GroundMotionError
        For a bad record, non-positive arguments, a duration that is not a multiple of T, or
        a record that is zero over [0, duration].
    """
    n = episode_samples(duration, sample_period)
    T, duration = float(sample_period), float(duration)
    motion = record if isinstance(record, GroundMotion) else load_record(record)
    window = motion.truncated(duration).acceleration
    peak = max(float(np.max(np.abs(window))), abs(float(motion.sampled(duration, 1)[1])))
    scaled = _rescaled(motion, peak, pga_g, f"record '{motion.name}' over [0, {duration:g} s]")
    return scaled.sampled(T, n)


def _rescaled(motion, peak, pga_g, what):
    """Scale motion so that |a| = peak becomes pga_g * g (the division first keeps it exact)."""
    pga_g = _positive('pga_g [g]', pga_g)
    if peak == 0.0:
        raise GroundMotionError(f'{what}: acceleration is zero everywhere; cannot scale to a PGA')
    target = pga_g * STANDARD_GRAVITY
    return GroundMotion(motion.dt, motion.acceleration / peak * target, motion.name,
                        motion.source)


def _data_dir():
    return resources.files(_DATA_PACKAGE) / _DATA_DIR


def _read_text(path):
    try:
        return read_limited_text(path, MAX_RECORD_BYTES)
    except FileRefused as exc:
        prefix = 'cannot read ' if exc.unreadable else ''
        raise GroundMotionError(f"{prefix}ground-motion file '{path}': {exc}") from None


def _line_error(label, lineno, message):
    return GroundMotionError(f'{label} line {lineno}: {message}')


def _number(token, what, label, lineno):
    """Parse a decimal/Fortran number token, or raise naming file, line and token."""
    token = token.strip()
    if token.lstrip('+-').lower() in _NON_FINITE:
        raise _line_error(label, lineno, f'{what} {token!r}: expected a finite number')
    if not _NUMBER.fullmatch(token):
        raise _line_error(label, lineno, f'{what} {_shown(token)} is not a number')
    value = float(token.replace('d', 'e').replace('D', 'E'))
    if not math.isfinite(value):
        raise _line_error(label, lineno, f'{what} {_shown(token)}: expected a finite number '
                          '(it overflows)')
    return value


def _is_number_like(token):
    try:
        float(token)
    except ValueError:
        return _NUMBER.fullmatch(token.strip()) is not None
    return True


def _unit_factor(units, what):
    """Return m/s^2 per unit of ``units``; raise GroundMotionError naming ``what``."""
    factor = _known_unit(units) if isinstance(units, str) else None
    if factor is None:
        raise GroundMotionError(f'{what}: expected one of {_UNITS_HELP}, got {units!r}')
    return factor


def _known_unit(units):
    key = re.sub(r'\s+', '', units).lower().rstrip('.').replace('sec', 's')
    key = key.replace('**', '').replace('^', '').replace('/s/s', '/s2')
    return _UNIT_FACTORS.get(key)


def _parse_csv(text, label, factor, units, name, source):
    rows = [(lineno, line) for lineno, line in enumerate(text.split('\n'), start=1)
            if line.strip()]
    if not rows:
        raise _line_error(label, 1, 'expected rows of time, acceleration, got an empty file')
    first_lineno, first_line = rows[0]
    first_fields = first_line.split(',')
    if not any(_is_number_like(f) for f in first_fields):
        factor = _csv_header_units(rows[0], label, factor, units)
        rows = rows[1:]
    if factor is None:
        raise _line_error(
            label, first_lineno, 'expected the acceleration units: name them in a first line '
            "like 'time,acc (g)' (units g, m/s2 or cm/s2; the plant node also takes them as "
            'its record_units parameter, Python as units=)')
    times, values = [], []
    for lineno, line in rows:
        fields = _csv_fields(line, label, lineno)
        times.append(_number(fields[0], 'time', label, lineno))
        values.append(_number(fields[1], 'acceleration', label, lineno))
    end = text.count('\n') + 1
    if len(times) < 2:
        raise _line_error(
            label, end, f'expected at least 2 data rows (time, acceleration) to define the '
            f'time step, got {len(times)}')
    dt = _csv_time_step(times, [lineno for lineno, _ in rows], label)
    n_pad = round(min(times[0] / dt, len(values) + 1))
    if abs(times[0] - n_pad * dt) > _CSV_STEP_RTOL * dt or n_pad > len(values):
        raise _line_error(
            label, rows[0][0], f'first time {times[0]:g} s: expected 0 or a multiple of the '
            f'time step {dt:g} s no later than the record length {len(values) * dt:g} s')
    acc = np.concatenate([np.zeros(n_pad), np.asarray(values) * factor])
    return GroundMotion(dt, acc, name, source)


def _csv_fields(line, label, lineno):
    fields = line.split(',')
    if len(fields) != 2:
        raise _line_error(
            label, lineno, f'expected 2 columns (time, acceleration), got {len(fields)}')
    return fields


def _csv_header_units(row, label, factor, units):
    """Check the header row's units against the caller's; return the factor to use."""
    lineno, line = row
    fields = [f.strip().strip('"\'') for f in _csv_fields(line, label, lineno)]
    time_unit = _parenthesized(fields[0])
    if time_unit is not None and time_unit.strip().lower() not in _CSV_TIME_UNITS:
        raise _line_error(
            label, lineno, f'time column {_shown(fields[0])}: expected time in seconds, e.g. '
            f"'time (s)', got units {_shown(time_unit)}")
    named = _parenthesized(fields[1])
    if named is None:
        return factor
    header_factor = _known_unit(named)
    if header_factor is None:
        raise _line_error(
            label, lineno, f'acceleration column {_shown(fields[1])}: expected units '
            f'{_UNITS_HELP}, got {_shown(named)}')
    if factor is not None and factor != header_factor:
        raise _line_error(
            label, lineno, f'header says acceleration in {named!r} but units='
            f'{units!r} was given; expected them to agree (pass units=None to use the header)')
    return header_factor


def _parenthesized(text):
    """Return the text between the first '(' and the ')' after it, or None."""
    start = text.find('(')
    end = text.find(')', start + 1) if start >= 0 else -1
    return text[start + 1:end] if end >= 0 else None


def _shown(text, limit=60):
    """Return repr(text), cut to about ``limit`` characters (a message stays short)."""
    return repr(text) if len(text) <= limit else repr(text[:limit]) + '...'


def _csv_time_step(times, linenos, label):
    """Validate t0 >= 0, strictly increasing, uniform times; return the time step [s]."""
    if times[0] < 0.0:
        raise _line_error(label, linenos[0], f'first time {times[0]:g} s: expected >= 0')
    first_step = times[1] - times[0]
    if first_step > 0.0 and not MIN_RECORD_STEP <= first_step <= MAX_RECORD_STEP:
        raise _line_error(
            label, linenos[1], f'time {times[1]:g} s: expected {_RECORD_STEP_HELP}, got a step '
            f'of {first_step:g} s after {times[0]:g} s (line {linenos[0]})')
    for i in range(1, len(times)):
        step = times[i] - times[i - 1]
        if step <= 0.0:
            raise _line_error(
                label, linenos[i], f'time {times[i]:g} s: expected strictly increasing times, '
                f'got it after {times[i - 1]:g} s (line {linenos[i - 1]})')
        if abs(step - first_step) > _CSV_STEP_RTOL * first_step:
            raise _line_error(
                label, linenos[i], f'time {times[i]:g} s: expected uniformly spaced times '
                f'(step {first_step:g} s from lines {linenos[0]}-{linenos[1]}), got a step '
                f'of {step:g} s')
    return float(f'{(times[-1] - times[0]) / (len(times) - 1):.12g}')


def _at2_units(line, label):
    if 'ACCELERATION' not in line.upper():
        raise _line_error(
            label, 3, f"expected an acceleration time series ('ACCELERATION ... IN UNITS OF "
            f"G'), got {_shown(line.strip())}")
    match = _AT2_UNITS.search(' '.join(line.split()))
    if match is None:
        raise _line_error(label, 3, f"expected 'IN UNITS OF <unit>', got {_shown(line.strip())}")
    factor = _known_unit(match.group(1))
    if factor is None:
        raise _line_error(
            label, 3, f'expected units {_UNITS_HELP} or CM/S/S, got {_shown(match.group(1))}')
    return factor


def _at2_npts_dt(line, label):
    """Parse line 4 (either PEER format) into (NPTS >= 1, DT [s])."""
    # One blank between words keeps the patterns' backtracking linear in the line's length.
    line = ' '.join(line.split())
    match = _AT2_NPTS_DT.fullmatch(line) or _AT2_OLD_NPTS_DT.fullmatch(line)
    npts_token, dt_token = match.groups() if match else ('', '')
    if not (re.fullmatch('[0-9]{1,18}', npts_token) and _NUMBER.fullmatch(dt_token)):
        raise _line_error(label, 4, f'expected {_AT2_NPTS_DT_HELP}, got {_shown(line)}')
    npts = int(npts_token)
    dt = float(dt_token.replace('d', 'e').replace('D', 'E'))
    if npts < 1:
        raise _line_error(label, 4, f'expected NPTS >= 1, got {npts}')
    if not MIN_RECORD_STEP <= dt <= MAX_RECORD_STEP:
        raise _line_error(label, 4, f'DT: expected {_RECORD_STEP_HELP}, got {_shown(dt_token)}')
    return npts, dt


def _positive(name, value):
    value = _finite(name, value)
    if value <= 0.0:
        raise GroundMotionError(f'{name}: expected a finite number > 0, got {value!r}')
    return value


def _non_negative(name, value):
    value = _finite(name, value)
    if value < 0.0:
        raise GroundMotionError(f'{name}: expected a finite number >= 0, got {value!r}')
    return value


def _finite(name, value):
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise GroundMotionError(f'{name}: expected a finite number, got {value!r}') from None
    if not math.isfinite(value):
        raise GroundMotionError(f'{name}: expected a finite number, got {value!r}')
    return value


def _floor_on_grid(position):
    """Return floor(position), taking values within 1e-9 below an integer as that integer."""
    return math.floor(position + _GRID_RTOL * max(1.0, position))
