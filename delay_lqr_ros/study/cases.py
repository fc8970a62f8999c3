"""From a spec to cases and batches, and one batch through the vectorised core.

Every scenario (a combination of factor levels and a ground motion) is run
with every method, so the methods meet the same scenarios (and the same
jitter draws).  Cases that share a ground motion and a PGA are batched
together, ``batch_size`` at most, in a fixed order: a batch's number
identifies the same cases each time the spec is expanded, which is what
``--resume`` relies on.  Each case integrates its own (perturbed) plant, so a
Monte Carlo study of continuous model-error factors batches as well as a
grid.
"""

from dataclasses import dataclass
import functools
import itertools
import pathlib

import numpy as np

from ..core.config import load_setup
from ..core.ground_motion import episode_ground, episode_samples, load_record
from ..core.jitter import jittered_releases
from ..core.model import ShearBuilding
from ..core.synthetic import synthetic_record
from .methods import case_feedback, method_design, sensor_seed
from .spec import DEFAULTS, FACTORS, SpecError
from .varying import ADAPTIVE_METHODS, change_time, final_delays, simulate_batch

COLUMNS = ('case', 'scenario', 'method', 'motion', 'pga_g', 'design_delay', 'delay',
           'delay_error', 'delay_jitter', 'mass_scale', 'stiffness_scale', 'damping_scale',
           'delay_step', 'delay_drift', 'floor_noise_rms', 'ground_noise_rms')
_GROUP = ('motion', 'pga_g')


@dataclass(frozen=True)
class Study:
    """A spec expanded: the set-up, the ground motions, the cases and their batches.

    Attributes
    ----------
    setup : core.setup.Setup
    motions : dict
        Ground motion name -> core.ground_motion.GroundMotion.
    cases : dict of ndarray
        One array per name of COLUMNS, one entry per case.
    batches : list of ndarray
        Case numbers of each batch.
    """

    spec: object
    setup: object
    motions: dict
    cases: dict
    batches: list

    @property
    def n_cases(self):
        """Number of cases."""
        return len(self.cases['case'])


def _motions(spec, setup):
    if not spec.ground_motions:
        motion = load_record(setup.record)
        return {motion.name: motion}
    motions = {}
    for i, (kind, value) in enumerate(spec.ground_motions):
        where = f'ground_motions[{i}]'
        if kind == 'record':
            path = pathlib.Path(value)
            if path.suffix and not path.is_absolute():
                value = spec.path.parent / path
            found = [load_record(value)]
        elif kind == 'folder':
            folder = pathlib.Path(value)
            folder = folder if folder.is_absolute() else spec.path.parent / folder
            files = sorted(p for p in folder.glob('*') if p.suffix.lower() in ('.at2', '.csv'))
            if not files:
                raise SpecError(f'{where}.folder: no .AT2 or .csv file in {folder}')
            found = [load_record(p) for p in files]
        else:
            options = dict(value)
            count, seed = options.pop('count'), options.pop('seed')
            length = options.pop('duration', setup.duration)
            envelope = options.pop('envelope', 'saragoni_hart')
            extra = options.pop('envelope_options', None)
            found = [synthetic_record(length, setup.sample_period, seed + j, envelope=envelope,
                                      envelope_options=extra, name=f'kt-{seed + j}', **options)
                     for j in range(count)]
        for motion in found:
            if motion.name in motions:
                raise SpecError(f'{where}: a second ground motion named {motion.name!r}')
            motions[motion.name] = motion
    return motions


def _levels(spec, setup):
    """Return the factors with their defaults, in FACTORS order (delay or delay_error)."""
    factors = dict(spec.factors)
    for name, value in DEFAULTS.items():
        if name == 'delay_error' and 'delay' in factors:
            continue
        factors.setdefault(name, value)
    if factors['pga_g'] is None:
        factors['pga_g'] = setup.pga_g
    return {name: factors[name] for name in FACTORS if name in factors}


def _values(factor):
    return factor.levels if hasattr(factor, 'levels') else (factor,)


def _draw(factor, rng, count):
    if not hasattr(factor, 'kind'):
        return np.full(count, float(factor))
    if factor.kind == 'uniform':
        return rng.uniform(*factor.parameters, count)
    if factor.kind == 'normal':
        return rng.normal(*factor.parameters, count)
    return np.asarray(factor.levels)[rng.integers(len(factor.levels), size=count)]


def expand(spec):
    """Expand a spec into its cases and batches.

    Parameters
    ----------
    spec : spec.Spec

    Returns
    -------
    Study
    """
    setup = load_setup(spec.setup_path())
    changes = {k: getattr(spec, k) for k in ('duration', 'force_limit')
               if getattr(spec, k) is not None}
    setup = setup.with_changes(**changes)
    episode_samples(setup.duration, setup.sample_period)
    motions = _motions(spec, setup)
    factors = _levels(spec, setup)
    names = list(factors)
    if spec.sampling == 'grid':
        rows = list(itertools.product(*(_values(factors[n]) for n in names), list(motions)))
        columns = {n: np.array([row[i] for row in rows], dtype=float)
                   for i, n in enumerate(names)}
        scenario_motions = np.array([row[-1] for row in rows], dtype=object)
    else:
        rng = np.random.default_rng(spec.seed)
        columns = {n: _draw(factors[n], rng, spec.samples) for n in names}
        scenario_motions = np.array(list(motions), dtype=object)[
            rng.integers(len(motions), size=spec.samples)]
    if 'delay' in columns:
        columns['delay_error'] = columns['delay'] - columns['design_delay']
    else:
        columns['delay'] = columns['design_delay'] + columns['delay_error']
    bad = np.flatnonzero(columns['delay'] < 0)
    if bad.size:
        raise SpecError(f'{spec.path}: factors.delay_error: design delay '
                        f'{columns["design_delay"][bad[0]]:g} s with an error of '
                        f'{columns["delay_error"][bad[0]]:g} s is a negative actual delay')
    _check_changes(spec, setup, columns)
    scenarios = len(scenario_motions)
    methods = len(spec.methods)
    total = scenarios * methods
    cases = {name: np.repeat(columns[name], methods) for name in columns}
    cases['motion'] = np.repeat(scenario_motions, methods)
    cases['method'] = np.tile(np.array(spec.methods, dtype=object), scenarios)
    cases['scenario'] = np.repeat(np.arange(scenarios), methods)
    cases['case'] = np.arange(total)
    cases = {name: cases[name] for name in COLUMNS}
    return Study(spec, setup, motions, cases, _batches(cases, spec.batch_size))


def _check_changes(spec, setup, columns):
    """Refuse a delay that changes to below 0, a change outside the episode, or with jitter."""
    at = change_time(spec.change_at, setup.duration)
    if at > setup.duration:
        raise SpecError(f'{spec.path}: change_at: expected a time within the episode '
                        f'[0, {setup.duration:g}] s, got {at:g} s')
    changing = (columns['delay_step'] != 0) | (columns['delay_drift'] != 0)
    final = final_delays(columns['delay'], columns['delay_step'], columns['delay_drift'], at,
                         setup.duration)
    name = 'delay_step' if 'delay_step' in spec.factors else 'delay_drift'
    bad = np.flatnonzero(final < 0)
    if bad.size:
        raise SpecError(f'{spec.path}: factors.{name}: an actual delay of '
                        f'{columns["delay"][bad[0]]:g} s changed by '
                        f'{columns[name][bad[0]]:g} ends at a negative delay '
                        f'({final[bad[0]]:g} s)')
    jittered = columns['delay_jitter'] > 0
    if np.any(jittered) and np.any(changing):  # a batch's releases are jittered or profiled
        raise SpecError(f'{spec.path}: factors.{name}: a study whose delay changes has no '
                        'jitter (give delay_jitter 0 with it)')
    adapting = [name for name in spec.methods if name in ADAPTIVE_METHODS]
    if adapting and np.any(jittered):
        raise SpecError(f'{spec.path}: methods: {adapting[0]} runs without jitter (give '
                        'delay_jitter 0 with it)')


def _batches(cases, size):
    keys = list(zip(*(cases[name].tolist() for name in _GROUP)))
    order = sorted(range(len(keys)), key=lambda c: (keys[c], c))
    batches = []
    for _, members in itertools.groupby(order, key=lambda c: keys[c]):
        members = np.array(list(members))
        batches.extend(members[i:i + size] for i in range(0, members.size, size))
    return batches


def task(study, number):
    """Return what a worker needs to run one batch but its ground motion (picklable).

    Parameters
    ----------
    study : Study
    number : int
        The batch.

    Returns
    -------
    dict
        With ``ground_key`` (motion, PGA): see :func:`task_ground`.
    """
    rows = study.batches[number]
    first = int(rows[0])
    return {
        'batch': number, 'cases': {name: values[rows] for name, values in study.cases.items()},
        'setup': study.setup, 'synthesis': study.spec.synthesis, 'jitter': study.spec.jitter,
        'seed': study.spec.seed,
        'change_at': change_time(study.spec.change_at, study.setup.duration),
        'adaptive_margin': study.spec.adaptive_margin,
        'ground_key': (study.cases['motion'][first], float(study.cases['pga_g'][first])),
    }


def task_ground(study, ground_key):
    """Return the episode's ground acceleration (N + 1,) [m/s^2] of a task's ground_key."""
    motion, pga_g = ground_key
    return episode_ground(study.motions[motion], pga_g, study.setup.duration,
                          study.setup.sample_period)


def perturbed(building, mass_scale, stiffness_scale, damping_scale):
    """Return the building with every mass, stiffness and damping scaled."""
    return ShearBuilding([m * mass_scale for m in building.masses],
                         [k * stiffness_scale for k in building.stiffnesses],
                         [c * damping_scale for c in building.dampings],
                         building.actuator_stories)


@functools.lru_cache(maxsize=512)
def _design(name, building, period, Q, R, design_delay, synthesis):
    shape = (int(round(len(Q) ** 0.5)),) * 2
    return method_design(name, building, period, np.reshape(Q, shape),
                         np.reshape(R, (building.n_actuators,) * 2), design_delay, synthesis)


def run_task(work, ground):
    """Run one batch through the vectorised core; return its results as columns.

    Parameters
    ----------
    work : dict
        From :func:`task`.
    ground : ndarray, shape (N + 1,)
        From :func:`task_ground`.

    Returns
    -------
    dict of list
        The case columns (COLUMNS), then ``peak_drift_m``, ``peak_accel_m_s2``,
        ``rms_drift_m`` (maxima over the stories), ``peak_command_N``,
        ``peak_applied_N``, ``spectral_radius``, ``stable``, ``diverged``,
        ``drift_m`` and ``accel_m_s2`` (per story, lists), ``switches`` and
        ``last_design_delay`` [s] (of an adaptive case; 0 and the design delay otherwise).
    """
    setup, cases = work['setup'], work['cases']
    nominal = setup.building
    scales = zip(*(cases[k].tolist() for k in ('mass_scale', 'stiffness_scale',
                                               'damping_scale')))
    plants = [perturbed(nominal, *s) for s in scales]
    Q, R = tuple(np.ravel(setup.Q)), tuple(np.ravel(setup.R))
    designs = [_design(m, nominal, setup.sample_period, Q, R, float(d), work['synthesis'])
               for m, d in zip(cases['method'], cases['design_delay'])]
    n_samples = len(ground) - 1
    releases = None
    if np.any(cases['delay_jitter'] > 0):
        # Seeded by scenario: every method meets the same delays.
        releases = np.stack([
            jittered_releases(d, x, n_samples, setup.sample_period, (work['seed'], int(s)),
                              work['jitter'])
            for d, x, s in zip(cases['delay'], cases['delay_jitter'], cases['scenario'])])
    feedback = [case_feedback(m, nominal, floor, rms, sensor_seed(work['seed'], int(s)))
                for m, floor, rms, s in zip(cases['method'], cases['floor_noise_rms'],
                                            cases['ground_noise_rms'], cases['scenario'])]
    metrics = simulate_batch(plants, nominal, setup, ground, designs, cases, work['change_at'],
                             work['adaptive_margin'], releases, feedback)
    out = {name: values.tolist() for name, values in cases.items()}
    out.update({
        'peak_drift_m': metrics['drift_m'].max(axis=1).tolist(),
        'peak_accel_m_s2': metrics['accel_m_s2'].max(axis=1).tolist(),
        'rms_drift_m': metrics['rms_drift_m'].max(axis=1).tolist(),
        'peak_command_N': metrics['force_N'].tolist(),
        'peak_applied_N': metrics['applied_N'].tolist(),
        'spectral_radius': metrics['spectral_radius'].tolist(),
        'stable': metrics['stable'].tolist(),
        'diverged': (metrics['samples'] < n_samples).tolist(),
        'drift_m': metrics['drift_m'].tolist(),
        'accel_m_s2': metrics['accel_m_s2'].tolist(),
        'switches': metrics['switches'].tolist(),
        'last_design_delay': metrics['last_design_delay'].tolist(),
    })
    return out
