"""The study spec: a YAML file of factors, ground motions and methods, checked field by field.

Example (every key but ``factors`` has a default)::

    setup: paper              # or a ROS 2 parameters file, relative to the spec
    duration: 8.0             # s (default: the set-up's)
    sampling: grid            # grid: every combination; monte_carlo: `samples` draws
    samples: 1000             # monte_carlo only
    seed: 1                   # Monte Carlo draws, jitter and synthetic records
    batch_size: 1024          # cases per task
    methods: [augmented, none, latency]   # and adaptive
    jitter: uniform           # each command's delay: delay + U(-x, x), or + N(0, x^2)
    change_at: 3.0            # s: when delay_step / delay_drift begin (default: mid-episode)
    adaptive_margin: 0.01     # s: adaptive designs up to design_delay + this
    factors:
      design_delay: [0.0, 0.1, 0.2]                     # s
      delay_error: {from: -0.004, to: 0.004, count: 9}  # s, actual = design + error
      delay_jitter: [0.0, 0.001]                        # s (x above)
      mass_scale: [0.95, 1.0, 1.05]                     # plant / model
      stiffness_scale: 1.0
      damping_scale: 1.0
      pga_g: [0.12, 0.3]
      delay_step: [-0.002, 0.002]                       # s, at change_at (or delay_drift)
      floor_noise_rms: [0.0, 0.17]                      # m/s^2, augmented-lqg, adaptive(-lqg)
      ground_noise_rms: 0.17                            # m/s^2, augmented-lqg, adaptive(-lqg)
    ground_motions:                                     # default: the set-up's record
      - elcentro_1940_ns_caltech                        # bundled name or a file
      - folder: records/                                # every .AT2 and .csv in it
      - synthetic: {count: 10, envelope: saragoni_hart, omega_g: 15.6, zeta_g: 0.6}

A factor is a number, a list of levels, or ``{from, to, count}`` (evenly
spaced); under ``monte_carlo`` it may also be ``{uniform: [low, high]}`` or
``{normal: [mean, sd]}``, and a list is drawn from uniformly.  ``delay`` (the
actual delay) may be given instead of ``delay_error``.  ``delay_step`` [s] changes the
actual delay at ``change_at`` by that much, ``delay_drift`` [s/s] moves it at that rate from
``change_at`` to the episode's end (one of the two; neither with jitter).

Limits, checked when the spec is read and before any case or record is made (a shared
cluster runs it): at most MAX_CASES cases, MAX_LEVELS levels of a factor, MAX_SYNTHETIC
records of a ``synthetic`` entry and MAX_DURATION seconds of an episode or record; delays
and jitter up to MAX_STUDY_DELAY, |delay_drift| up to MAX_DELAY_DRIFT, scales up to
MAX_SCALE, noise RMS up to MAX_NOISE_RMS and pga_g up to the set-up's MAX_PGA_G.  YAML aliases
are refused (see core.yaml_file).  ``augmented-lqg`` runs at constant delays: refused with a
``delay_jitter`` other than 0, a ``delay_step`` or a ``delay_drift``.
"""

from dataclasses import dataclass, field
import math
import pathlib


from ..core.bounds import check_bounds, number_in_text, shown
from ..core.config import MAX_CONFIG_BYTES
from ..core.errors import DelayLqrError
from ..core.setup_check import MAX_PGA_G
from ..core.synthetic import ENVELOPES, KANAI_TAJIMI_DEFAULTS
from ..core.yaml_file import load_yaml, read_yaml_text, YamlError
from .methods import DEFAULT_METHODS, FILTERED_METHODS, STUDY_METHODS

FACTORS = ('design_delay', 'delay', 'delay_error', 'delay_jitter', 'mass_scale',
           'stiffness_scale', 'damping_scale', 'pga_g', 'delay_step', 'delay_drift',
           'floor_noise_rms', 'ground_noise_rms')
DEFAULTS = {'design_delay': 0.0, 'delay_error': 0.0, 'delay_jitter': 0.0, 'mass_scale': 1.0,
            'stiffness_scale': 1.0, 'damping_scale': 1.0, 'pga_g': None, 'delay_step': 0.0,
            'delay_drift': 0.0, 'floor_noise_rms': 0.0, 'ground_noise_rms': 0.0}
SIGNED = ('delay_error', 'delay_step', 'delay_drift')
"""Factors whose levels may be negative (down to minus their upper limit)."""
SAMPLINGS = ('grid', 'monte_carlo')
JITTERS = ('uniform', 'normal')
MAX_CASES = 1_000_000
"""Most cases of a study (levels x ground motions x methods, or samples x ...), checked when
the spec is read, before anything is allocated."""
MAX_LEVELS = 10_000
"""Most levels of a ``{from, to, count}`` factor."""
MAX_SYNTHETIC = 10_000
"""Most records of one ``synthetic`` entry."""
MAX_DURATION = 3600.0
"""Longest episode or synthetic record [s]."""
MAX_STUDY_DELAY = 10.0
"""Largest design delay, delay, |delay_error| and delay_jitter [s] a spec may give (the
set-up's limit of MAX_DELAY_PERIODS sample periods is checked per case)."""
MAX_DELAY_DRIFT = 1.0
"""Largest |delay_drift| [s/s]: a delay that moves a second per second of the episode."""
MAX_SCALE = 100.0
"""Largest mass, stiffness or damping scale of the plant against the model."""
MAX_NOISE_RMS = 10.0
"""Largest accelerometer noise RMS [m/s^2] (about 1 g; the realistic level is 0.03)."""
CONSTANT_DELAY_FACTORS = ('delay_jitter', 'delay_step', 'delay_drift')
"""Factors that vary the delay within an episode, refused with ``FILTERED_METHODS`` (those
that are factors of this version)."""
_HIGH = {'design_delay': MAX_STUDY_DELAY, 'delay': MAX_STUDY_DELAY,
         'delay_error': MAX_STUDY_DELAY, 'delay_jitter': MAX_STUDY_DELAY,
         'mass_scale': MAX_SCALE, 'stiffness_scale': MAX_SCALE, 'damping_scale': MAX_SCALE,
         'pga_g': MAX_PGA_G, 'delay_step': MAX_STUDY_DELAY, 'delay_drift': MAX_DELAY_DRIFT,
         'floor_noise_rms': MAX_NOISE_RMS, 'ground_noise_rms': MAX_NOISE_RMS}
"""The upper limit of each factor's levels (pga_g: that of the set-up check)."""
_KEYS = ('setup', 'duration', 'force_limit', 'sampling', 'samples', 'seed', 'batch_size',
         'methods', 'jitter', 'factors', 'ground_motions', 'synthesis', 'change_at',
         'adaptive_margin')
_SYNTHETIC_KEYS = ('count', 'seed', 'envelope', 'envelope_options', 'duration',
                   *KANAI_TAJIMI_DEFAULTS)


class SpecError(DelayLqrError, ValueError):
    """A study spec that cannot be run; the message names the field."""


@dataclass(frozen=True)
class Factor:
    """One factor: fixed levels, or a distribution to draw from (Monte Carlo).

    Attributes
    ----------
    levels : tuple of float
        The levels (grid), or the values drawn from (Monte Carlo, ``kind`` 'choice').
    kind : {'choice', 'uniform', 'normal'}
    parameters : tuple of float
        (low, high) or (mean, sd) of a distribution.
    """

    levels: tuple = ()
    kind: str = 'choice'
    parameters: tuple = ()


@dataclass(frozen=True)
class Spec:
    """A checked study spec (see the module docstring for the fields)."""

    path: pathlib.Path
    setup: str = 'paper'
    duration: float = None
    force_limit: float = None
    sampling: str = 'grid'
    samples: int = 0
    seed: int = 0
    batch_size: int = 1024
    methods: tuple = DEFAULT_METHODS
    jitter: str = 'uniform'
    synthesis: str = 'predictor'
    factors: dict = field(default_factory=dict)
    ground_motions: tuple = ()
    change_at: float = None
    adaptive_margin: float = 0.01
    text: str = ''

    def setup_path(self):
        """Return the parameters file of the set-up (None for the bundled paper set-up)."""
        if self.setup == 'paper':
            return None
        path = pathlib.Path(self.setup)
        return path if path.is_absolute() else self.path.parent / path


def _fail(where, message):
    raise SpecError(f'{where}: {message}')


def _number(where, value, low=None, strict=False, high=None):
    return check_bounds(where, number_in_text(value), low, high, low_open=strict, error=SpecError)


def _whole(where, value, low, high=None):
    if isinstance(value, bool) or not isinstance(value, int) or value < low or (
            high is not None and value > high):
        within = f'>= {low}' if high is None else f'from {low} to {high}'
        _fail(where, f'expected a whole number {within}, got {shown(value)}')
    return value


def _factor(where, value, sampling, low, strict, high):
    value = number_in_text(value)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return Factor((_number(where, value, low, strict, high),))
    if isinstance(value, list):
        if not value:
            _fail(where, 'expected at least one level')
        if len(value) > MAX_LEVELS:
            _fail(where, f'expected at most {MAX_LEVELS} levels, got {len(value)}')
        return Factor(tuple(_number(f'{where}[{i}]', v, low, strict, high)
                            for i, v in enumerate(value)))
    if not isinstance(value, dict):
        _fail(where, f'expected a number, a list, {{from, to, count}}, {{uniform: [a, b]}} or '
                     f'{{normal: [mean, sd]}}, got {shown(value)}')
    if set(value) == {'from', 'to', 'count'}:
        start = _number(f'{where}.from', value['from'], low, strict, high)
        stop = _number(f'{where}.to', value['to'], start, high=high)
        count = _whole(f'{where}.count', value['count'], 1, MAX_LEVELS)
        step = (stop - start) / (count - 1) if count > 1 else 0.0
        return Factor(tuple(start + i * step for i in range(count)))
    if len(value) == 1 and next(iter(value)) in ('uniform', 'normal'):
        kind, pair = next(iter(value.items()))
        if sampling != 'monte_carlo':
            _fail(where, f'a {kind} distribution needs sampling: monte_carlo')
        if not isinstance(pair, list) or len(pair) != 2:
            _fail(f'{where}.{kind}', f'expected two numbers, got {shown(pair)}')
        first = _number(f'{where}.{kind}[0]', pair[0], high=high)
        second = _number(f'{where}.{kind}[1]', pair[1], first if kind == 'uniform' else 0.0,
                         high=high)
        if kind == 'uniform' and first < low:
            _fail(f'{where}.uniform[0]', f'expected a number >= {low:g}, got {first!r}')
        return Factor(kind=kind, parameters=(first, second))
    _fail(where, f'expected keys from, to, count or one of uniform, normal; got {sorted(value)}')


def _factors(raw, sampling):
    where = 'factors'
    if not isinstance(raw, dict):
        _fail(where, f'expected a mapping of factor names to levels, got {shown(raw)}')
    unknown = sorted(set(raw) - set(FACTORS))
    if unknown:
        _fail(f'{where}.{unknown[0]}', f'unknown factor; expected one of {", ".join(FACTORS)}')
    if 'delay' in raw and 'delay_error' in raw:
        _fail(f'{where}.delay', 'give delay (actual) or delay_error (actual - design), not both')
    if 'delay_step' in raw and 'delay_drift' in raw:
        _fail(f'{where}.delay_drift', 'give delay_step or delay_drift (the delay changes by '
                                      'one step or one ramp from change_at), not both')
    factors = {}
    for name, value in raw.items():
        scale = name.endswith('_scale') or name == 'pga_g'
        low = -_HIGH[name] if name in SIGNED else 0.0
        factors[name] = _factor(f'{where}.{name}', value, sampling, low, scale, _HIGH[name])
    return factors


def _motion(where, entry, default_seed):
    if isinstance(entry, str) and entry:
        return ('record', entry)
    if isinstance(entry, dict) and set(entry) == {'folder'} and isinstance(entry['folder'], str):
        return ('folder', entry['folder'])
    if isinstance(entry, dict) and set(entry) == {'synthetic'}:
        options = entry['synthetic'] or {}
        if not isinstance(options, dict):
            _fail(f'{where}.synthetic', f'expected a mapping, got {shown(options)}')
        unknown = sorted(set(options) - set(_SYNTHETIC_KEYS))
        if unknown:
            _fail(f'{where}.synthetic.{unknown[0]}',
                  f'unknown key; expected one of {", ".join(_SYNTHETIC_KEYS)}')
        checked = dict(options)
        checked['count'] = _whole(f'{where}.synthetic.count', options.get('count', 1), 1,
                                  MAX_SYNTHETIC)
        checked['seed'] = _whole(f'{where}.synthetic.seed', options.get('seed', default_seed), 0)
        for key in (*KANAI_TAJIMI_DEFAULTS, 'duration'):
            if key in options and not (key == 'omega_f' and options[key] is None):
                checked[key] = _number(f'{where}.synthetic.{key}', options[key], 0.0, True,
                                       MAX_DURATION if key == 'duration' else None)
        envelope = options.get('envelope', 'saragoni_hart')
        if envelope not in ENVELOPES:
            _fail(f'{where}.synthetic.envelope', f'expected one of {", ".join(ENVELOPES)}, got '
                                                 f'{shown(envelope)}')
        extra = options.get('envelope_options', {}) or {}
        if not isinstance(extra, dict):
            _fail(f'{where}.synthetic.envelope_options', f'expected a mapping, got {shown(extra)}')
        for key, value in extra.items():
            _number(f'{where}.synthetic.envelope_options.{key}', value, 0.0, True)
        return ('synthetic', checked)
    _fail(where, f'expected a record name or path, {{folder: PATH}} or {{synthetic: {{...}}}}, '
                 f'got {shown(entry)}')


def parse_spec(text, path='spec.yaml'):
    """Check a study spec given as YAML text.

    Parameters
    ----------
    text : str
        The YAML document.
    path : str or path-like
        Its file (names it in errors; relative paths in it are taken from its folder).

    Returns
    -------
    Spec

    Raises
    ------
    SpecError
        One line naming the file and the field.
    """
    path = pathlib.Path(path)
    try:
        raw = load_yaml(text, path)
    except YamlError as exc:
        raise SpecError(str(exc)) from None
    try:
        return _spec(raw, path, text)
    except SpecError as exc:
        raise SpecError(f'{path}: {exc}') from None


def _spec(raw, path, text):
    if not isinstance(raw, dict):
        _fail('spec', 'expected a mapping with at least `factors`')
    unknown = sorted(set(raw) - set(_KEYS))
    if unknown:
        _fail(unknown[0], f'unknown key; expected one of {", ".join(_KEYS)}')
    sampling = raw.get('sampling', 'grid')
    if sampling not in SAMPLINGS:
        _fail('sampling', f'expected one of {", ".join(SAMPLINGS)}, got {shown(sampling)}')
    values = {'sampling': sampling, 'path': path, 'text': text}
    if sampling == 'monte_carlo':
        values['samples'] = _whole('samples', raw.get('samples'), 1, MAX_CASES)
    elif 'samples' in raw:
        _fail('samples', 'only for sampling: monte_carlo')
    values['seed'] = _whole('seed', raw.get('seed', 0), 0)
    values['batch_size'] = _whole('batch_size', raw.get('batch_size', 1024), 1)
    for key in ('duration', 'force_limit', 'change_at'):
        if key in raw:
            values[key] = _number(key, raw[key], 0.0, key == 'duration',
                                  MAX_DURATION if key != 'force_limit' else None)
    if 'adaptive_margin' in raw:
        values['adaptive_margin'] = _number('adaptive_margin', raw['adaptive_margin'], 0.0,
                                            True, MAX_STUDY_DELAY)
    setup = raw.get('setup', 'paper')
    if not isinstance(setup, str) or not setup:
        _fail('setup', f'expected paper or a parameters file, got {shown(setup)}')
    values['setup'] = setup
    methods = raw.get('methods', list(DEFAULT_METHODS))
    if not isinstance(methods, list) or not methods:
        _fail('methods', f'expected a list from {", ".join(STUDY_METHODS)}, got {shown(methods)}')
    for i, name in enumerate(methods):
        if name not in STUDY_METHODS:
            _fail(f'methods[{i}]',
                  f'expected one of {", ".join(STUDY_METHODS)}, got {shown(name)}')
    if len(set(methods)) != len(methods):
        _fail('methods', f'each method once, got {methods}')
    values['methods'] = tuple(methods)
    for key, allowed in (('jitter', JITTERS), ('synthesis', ('predictor', 'dare'))):
        if key in raw and raw[key] not in allowed:
            _fail(key, f'expected one of {", ".join(allowed)}, got {shown(raw[key])}')
        if key in raw:
            values[key] = raw[key]
    if 'factors' not in raw:
        _fail('factors', 'missing (a mapping of factor names to levels)')
    values['factors'] = _factors(raw['factors'], sampling)
    filtered = [name for name in values['methods'] if name in FILTERED_METHODS]
    for name in CONSTANT_DELAY_FACTORS:
        factor = values['factors'].get(name)
        if filtered and factor is not None and (factor.kind != 'choice' or any(factor.levels)):
            _fail(f'factors.{name}', f'method {filtered[0]} runs at constant delays (its filter '
                                     f'and noise are not simulated under a varying delay); give '
                                     f'{name} 0 or drop the method')
    motions = raw.get('ground_motions', [])
    if not isinstance(motions, list) or ('ground_motions' in raw and not motions):
        _fail('ground_motions', f'expected a non-empty list, got {shown(motions)}')
    values['ground_motions'] = tuple(_motion(f'ground_motions[{i}]', m, values['seed'])
                                     for i, m in enumerate(motions))
    cases = _most_cases(values)
    if cases > MAX_CASES:
        _fail('spec', f'expected at most {MAX_CASES} cases, got {cases} (factor levels or '
                      'samples x ground motions x methods)')
    return Spec(**values)


def _most_cases(values):
    """Return the number of cases a spec asks for (a folder of records counted as one)."""
    if values['sampling'] == 'monte_carlo':
        cases = values['samples']
    else:
        cases = math.prod(len(factor.levels) for factor in values['factors'].values())
    records = sum(value['count'] if kind == 'synthetic' else 1
                  for kind, value in values['ground_motions']) or 1
    return cases * records * len(values['methods'])


def load_spec(path):
    """Read and check a study spec file (see :func:`parse_spec`)."""
    path = pathlib.Path(path)
    try:
        text = read_yaml_text(path, MAX_CONFIG_BYTES, 'the study spec')
    except YamlError as exc:
        raise SpecError(str(exc)) from None
    return parse_spec(text, path)
