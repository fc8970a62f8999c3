"""Cases whose actual delay changes (``delay_step``, ``delay_drift``) or that adapt to it.

A case's actual delay starts at ``delay`` (design delay + delay error); from ``change_at`` on it
is ``delay + delay_step`` (a step), or it moves at ``delay_drift`` [s/s] to the episode's end
(a ramp): a :class:`~delay_lqr_ros.core.delay_profile.DelayProfile`.  The fixed designs of a
batch under such profiles run together through
:func:`~delay_lqr_ros.core.batch_profile.simulate_profiles`; the ``adaptive`` and
``adaptive-lqg`` cases run one by one through the reference simulation
(:func:`~delay_lqr_ros.core.adaptive_simulation.simulate_delay_profile` with
:func:`~delay_lqr_ros.core.adaptive.adaptive_law`; ``adaptive-lqg`` fed back the delay-aware
Kalman filter's estimate, retuned at each switch): the law's estimator, its re-designs and
its switches depend on each case's own history, which a batch over the cases does not share.
Such a case costs about a millisecond per sample (docs/adaptive.md), a batched case some
microseconds.  Its ``peak_applied_N`` is that of the forces acting at the sample instants
(the reference's ``applied``); the batch's also counts a force that acts only within a sample.
"""

import numpy as np

from ..core.adaptive import adaptive_law
from ..core.adaptive_simulation import simulate_delay_profile
from ..core.batch import simulate_cases
from ..core.batch_profile import simulate_profiles
from ..core.delay_profile import DelayProfile
from ..core.estimator import DelayAwareEstimator
from ..core.sensors import SensorNoise

ADAPTIVE = 'adaptive'
ADAPTIVE_LQG = 'adaptive-lqg'
ADAPTIVE_METHODS = (ADAPTIVE, ADAPTIVE_LQG)
"""The methods whose cases run one by one through the reference simulation, adapting."""


def change_time(change_at, duration):
    """Return when the delay changes [s]: ``change_at``, by default mid-episode."""
    return duration / 2 if change_at is None else float(change_at)


def final_delays(delay, step, drift, change_at, duration):
    """Return the actual delay [s] at the episode's end of cases (arrays of their factors)."""
    return delay + step + drift * max(duration - change_at, 0.0)


def delay_profile(delay, step, drift, change_at, duration):
    """Return the actual delay of one case against time.

    Parameters
    ----------
    delay : float
        Actual delay [s] before ``change_at``.
    step : float
        Change [s] at ``change_at`` (0: none).
    drift : float
        Rate [s/s] from ``change_at`` to ``duration`` (0: none); not with ``step``.
    change_at, duration : float
        [s].

    Returns
    -------
    DelayProfile
    """
    if drift and duration > change_at:
        return DelayProfile.ramp(delay, final_delays(delay, 0.0, drift, change_at, duration),
                                 change_at, duration)
    if step:
        return DelayProfile.step(delay, delay + step, change_at)
    return DelayProfile.constant(delay)


def _adaptive_case(plant, nominal, setup, ground, design_delay, profile, margin, sensed=None,
                   filtered=False):
    """Run one adaptive case; return its metrics (as one case of simulate_cases) and record.

    ``sensed``: the accelerometers its estimator reads (a SensorFeedback), None for exact ones.
    The estimator is told their noise; a floor noise of 0 leaves its default (it needs one).
    ``filtered`` (``adaptive-lqg``): the law is fed the estimate of the delay-aware Kalman
    filter of the nominal building from the same readings (``augmented-lqg``'s filter, its
    history as long as the law's), instead of the exact state.
    """
    options, noise, estimator = {}, None, None
    if sensed is not None:
        sensors = sensed.sensors
        noise = SensorNoise(sensors, sensed.seed)
        if sensors.floor_rms[0] > 0:
            options['accel_noise'] = sensors.floor_rms[0]
        if sensors.ground_rms > 0:
            options['ground_noise'] = sensors.ground_rms
    law = adaptive_law(nominal, setup.sample_period, setup.Q, setup.R, design_delay,
                       design_delay + margin, estimator=options)
    if filtered:
        estimator = DelayAwareEstimator(sensed.sensors, setup.sample_period, design_delay,
                                        max_l=law.law.max_l)
    run = simulate_delay_profile(plant, setup.sample_period, ground, law.design, profile, law,
                                 setup.force_limit, noise=noise, estimator=estimator)
    result = run.result
    n_stories, n_actuators = plant.n_stories, plant.n_actuators

    def peak(values, width):
        return np.max(np.abs(values), axis=0) if len(values) else np.zeros(width)

    return {
        'drift_m': peak(result.drift, n_stories), 'accel_m_s2': peak(result.accel, n_stories),
        'rms_drift_m': (np.sqrt(np.mean(result.drift ** 2, axis=0)) if len(result.drift)
                        else np.zeros(n_stories)),
        'force_N': float(peak(result.command, n_actuators).max()),
        'applied_N': float(peak(result.applied, n_actuators).max()),
        'samples': result.time.size, 'spectral_radius': result.spectral_radius,
        'stable': result.stable, 'switches': len(run.switches),
        'last_design_delay': law.design.delay,
    }


def simulate_batch(plants, nominal, setup, ground, designs, cases, change_at, margin,
                   releases=None, feedback=None):
    """Simulate a batch's cases: fixed designs batched, adaptive ones one by one.

    Parameters
    ----------
    plants : list of ShearBuilding
        Each case's plant.
    nominal : ShearBuilding
        The model the controllers are designed with.
    setup : core.setup.Setup
    ground : ndarray, shape (N + 1,)
    designs : list of lqr.Design
        Each case's (starting) design.
    cases : dict of ndarray
        The batch's case columns (``method``, ``design_delay``, ``delay``, ``delay_step``,
        ``delay_drift``).
    change_at : float
        When the delay changes [s].
    margin : float
        An adaptive case designs up to its design delay + ``margin`` [s].
    releases : ndarray, shape (C, N), optional
        Jittered release instants (cases with a constant delay only).
    feedback : list of (core.batch_estimator.SensorFeedback or None), optional
        Each case's sensors (:func:`.methods.case_feedback`): a fixed design's acceleration
        feedback (at a constant delay only), or what an adaptive case's estimator reads.

    Returns
    -------
    dict of ndarray
        As :func:`.core.batch.simulate_cases`, and ``switches`` (C,) and
        ``last_design_delay`` (C,) [s] (a fixed design's own delay, no switch).
    """
    duration = setup.duration
    profiles = [delay_profile(d, s, r, change_at, duration) for d, s, r in zip(
        cases['delay'].tolist(), cases['delay_step'].tolist(), cases['delay_drift'].tolist())]
    adaptive = np.isin(cases['method'], ADAPTIVE_METHODS)
    fixed = np.flatnonzero(~adaptive)
    changing = np.any(cases['delay_step'] != 0) or np.any(cases['delay_drift'] != 0)
    metrics = None
    if fixed.size:
        args = ([plants[c] for c in fixed], setup.sample_period, ground,
                [designs[c] for c in fixed])
        if changing:
            metrics = simulate_profiles(*args, [profiles[c] for c in fixed], setup.force_limit)
        else:
            metrics = simulate_cases(*args, cases['delay'][fixed], setup.force_limit,
                                     releases=None if releases is None else releases[fixed],
                                     feedback=None if feedback is None else
                                     [feedback[c] for c in fixed])
    count, n_stories = len(plants), plants[0].n_stories
    out = {'drift_m': np.zeros((count, n_stories)), 'accel_m_s2': np.zeros((count, n_stories)),
           'rms_drift_m': np.zeros((count, n_stories)), 'force_N': np.zeros(count),
           'applied_N': np.zeros(count), 'samples': np.zeros(count, dtype=int),
           'spectral_radius': np.zeros(count), 'stable': np.zeros(count, dtype=bool),
           'switches': np.zeros(count, dtype=int),
           'last_design_delay': np.array([d.delay for d in designs], dtype=float)}
    for key, values in (metrics or {}).items():
        out[key][fixed] = values
    for c in np.flatnonzero(adaptive):
        case = _adaptive_case(plants[c], nominal, setup, ground, float(cases['design_delay'][c]),
                              profiles[c], margin, None if feedback is None else feedback[c],
                              cases['method'][c] == ADAPTIVE_LQG)
        for key, value in case.items():
            out[key][c] = value
    return out
