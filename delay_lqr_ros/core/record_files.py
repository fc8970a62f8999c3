"""Record files: the CSV and PEER ``.AT2`` readers.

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

import math
import os
import pathlib
import re

import numpy as np

from .files import FileRefused, read_limited_text
from .record import (
    GroundMotion, GroundMotionError, MAX_RECORD_STEP, MIN_RECORD_STEP, RECORD_STEP_HELP,
    STANDARD_GRAVITY)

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
MAX_RECORD_BYTES = 8 * 2**20
"""Largest record file [bytes] (8 MiB: about 300,000 samples of .AT2 or CSV, read in about a
second); a larger one is refused unread."""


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
    factor = None if units is None else unit_factor(units, 'read_csv units')
    path = pathlib.Path(path)
    text = _read_text(path)
    return parse_csv(text, str(path), factor, units, path.stem, str(path))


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


def unit_factor(units, what):
    """Return m/s^2 per unit of ``units``; raise GroundMotionError naming ``what``."""
    factor = _known_unit(units) if isinstance(units, str) else None
    if factor is None:
        raise GroundMotionError(f'{what}: expected one of {_UNITS_HELP}, got {units!r}')
    return factor


def _known_unit(units):
    key = re.sub(r'\s+', '', units).lower().rstrip('.').replace('sec', 's')
    key = key.replace('**', '').replace('^', '').replace('/s/s', '/s2')
    return _UNIT_FACTORS.get(key)


def parse_csv(text, label, factor, units, name, source):
    """Return the GroundMotion of a CSV text (``label`` names it in errors; see read_csv)."""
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
            label, linenos[1], f'time {times[1]:g} s: expected {RECORD_STEP_HELP}, got a step '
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
        raise _line_error(label, 4, f'DT: expected {RECORD_STEP_HELP}, got {_shown(dt_token)}')
    return npts, dt
