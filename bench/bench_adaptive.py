"""The goals of online delay estimation and adaptive re-design, on the paper's set-up.

Prints the tables of docs/adaptive.md (El Centro at 0.12 g, T = 2 ms, full 8 s episodes):
the estimator's accuracy at constant delays, without and with white noise on every
accelerometer (with and without the bank of predictors, memory 0 being the window alone; over
several noise seeds at 0.0294 m/s^2; at the benchmark's level, 0.17 m/s^2), the Cramer-Rao
bound of the delay beside the estimator's standard error, a step that breaks a fixed design and
a ramp it cannot follow (each also with the estimator reading noisy accelerations), a drift
too fast for the estimator (at 20 ms/s), the adaptive law under a matched constant delay, and
the estimator's cost per sample (wall and CPU time, on one BLAS thread and on OpenBLAS's
default threads; the only numbers here that depend on the machine).

    PYTHONPATH=. python bench/bench_adaptive.py [--duration S]
"""

import argparse
import contextlib
import inspect
import time

import numpy as np

from delay_lqr_ros.core.adaptive import adaptive_law
from delay_lqr_ros.core.adaptive_simulation import simulate_delay_profile
from delay_lqr_ros.core.blas import blas_single_threaded
from delay_lqr_ros.core.config import load_setup
from delay_lqr_ros.core.delay_estimation import DelayEstimator
from delay_lqr_ros.core.delay_information import delay_bound, delay_sensitivity
from delay_lqr_ros.core.delay_profile import DelayProfile
from delay_lqr_ros.core.estimator import DEFAULT_ACCEL_RMS
from delay_lqr_ros.core.sensors import REALISTIC_ACCEL_RMS, SensorNoise, Sensors
from delay_lqr_ros.core.ground_motion import episode_ground, STANDARD_GRAVITY
from delay_lqr_ros.core.lqr import design_gain
from delay_lqr_ros.core.simulation import simulate

SETUP = load_setup()
T = SETUP.sample_period
BUILDING = SETUP.building

ACCURACY_CASES = ((0.020, 0.016, 0.05), (0.0213, 0.020, 0.05), (0.100, 0.096, 0.15),
                  (0.1007, 0.100, 0.15), (0.200, 0.190, 0.30), (0.2031, 0.200, 0.30))
"""(true delay, initial estimate, largest delay searched) [s]."""


def ground(duration):
    """Return the paper's ground acceleration over ``duration`` [s] at kT."""
    return episode_ground(SETUP.record, SETUP.pga_g, duration, T)


def strong_motion_onset(acceleration):
    """Return the first time [s] |ag| reaches 0.05 g (the bracketed duration of Bolt 1973)."""
    return np.flatnonzero(np.abs(acceleration) >= 0.05 * STANDARD_GRAVITY)[0] * T


def design(delay):
    """Return the predictor design for ``delay`` [s]."""
    return design_gain(BUILDING, T, SETUP.Q, SETUP.R, delay)


NOISE_SEED = 11
"""Seed of the white accelerometer noise of :func:`accuracy_row`."""

MEMORY = inspect.signature(DelayEstimator).parameters['memory'].default
"""The estimator's default ``memory`` [s]."""
LONG_MEMORY = 8.0
"""A memory [s] as long as the episode: the most the accumulated cost can hold here."""

PROFILE_NOISES = (0.0, DEFAULT_ACCEL_RMS, REALISTIC_ACCEL_RMS)
"""Accelerometer noise rms [m/s^2] of the step's and the ramp's adaptive rows."""
SEEDS = range(1, 9)
"""Noise seeds of :func:`seed_spread_row`."""


def noisy_readings(result, noise, seed=NOISE_SEED):
    """Return the floor and ground readings of ``result`` with white noise of rms ``noise``.

    Every accelerometer, the ground's too, gets its own seeded noise (none if ``noise`` is 0).
    """
    if not noise:
        return result.accel, result.ground
    rng = np.random.default_rng(seed)
    return (result.accel + rng.normal(0.0, noise, result.accel.shape),
            result.ground + rng.normal(0.0, noise, result.ground.shape))


def estimation_errors(true, initial, largest, duration, noise=0.0, memory=MEMORY,
                      seed=NOISE_SEED, one_thread=True):
    """Return the estimator's errors [s] and standard errors [s] at kT, and its time per sample.

    ``noise`` [m/s^2] is the rms of white noise on every accelerometer (and the estimator's
    ``accel_noise``; 0 leaves the default and no noise), drawn from ``seed``; ``memory`` [s]
    is the estimator's.  The time per sample is (wall, process CPU) [s], the estimator run on
    one BLAS thread as the controller's estimator process runs it, or with ``one_thread``
    False on OpenBLAS's default threads.
    """
    result = simulate(BUILDING, T, ground(duration), design(true), true)
    accel, measured_ground = noisy_readings(result, noise, seed)
    options = {'accel_noise': noise} if noise else {}
    estimator = DelayEstimator(BUILDING, T, initial, largest, memory=memory, **options)
    estimates, errors = np.empty(len(result.time)), np.empty(len(result.time))
    start, cpu = time.perf_counter(), time.process_time()
    with blas_single_threaded() if one_thread else contextlib.nullcontext():
        for k in range(len(result.time)):
            estimate = estimator.update(result.command[k], accel[k], measured_ground[k])
            estimates[k], errors[k] = estimate.delay, estimate.std_error
    per_sample = ((time.perf_counter() - start) / len(result.time),
                  (time.process_time() - cpu) / len(result.time))
    return np.abs(estimates - true), errors, per_sample


def accuracy_row(true, initial, largest, duration, noise=0.0, memory=MEMORY):
    """Return the estimator's accuracy at a constant delay, and its time per sample [s].

    See :func:`estimation_errors`; a row with noise names it and the memory, and ends with
    the time the error stays within T/4 from.
    """
    error, _, per_sample = estimation_errors(true, initial, largest, duration, noise, memory)
    after = np.arange(len(error)) * T >= strong_motion_onset(ground(duration)) + 1.0
    row = (f'| {true:.4f} | {initial:.3f} | {settled_from(error, T / 10):.2f} | '
           f'{np.max(error[after]) / T:.4f} | {error[-1] / T:.5f} |')
    if noise:
        row = f'| {noise:g} | {memory:g} ' + row + f' {settled_from(error, T / 4):.2f} |'
    return row, per_sample


def seed_spread_row(true, initial, largest, duration, noise=DEFAULT_ACCEL_RMS):
    """Return the spread over :data:`SEEDS` of the time the error stays within T/4 from.

    The times are also given from the strong motion's onset; the largest error is that from
    the latest of those times on, over every seed.
    """
    onset = strong_motion_onset(ground(duration))
    errors = [estimation_errors(true, initial, largest, duration, noise, seed=seed)[0]
              for seed in SEEDS]
    times = [settled_from(error, T / 4) for error in errors]
    latest = max(times)
    after = np.arange(len(errors[0])) * T >= latest - 1e-9
    worst = max(np.max(error[after]) for error in errors)
    return (f'| {noise:g} | {true:.4f} | {initial:.3f} | {len(SEEDS)} | {min(times):.2f} - '
            f'{latest:.2f} | {min(times) - onset:.2f} - {latest - onset:.2f} | '
            f'{worst / T:.4f} |')


def window_information_row(true, initial, largest, duration, noise):
    """Return what one window (memory 0) carries from the strong motion's onset on.

    (h / se)^2 = m / s^2 is the first factor's odds of the confidence, m / (m + s^2), with se
    the window's standard error; J_min / (nu sigma^2) its minimum against its noise energy.
    """
    result = simulate(BUILDING, T, ground(duration), design(true), true)
    accel, measured_ground = noisy_readings(result, noise)
    estimator = DelayEstimator(BUILDING, T, initial, largest, accel_noise=noise, memory=0.0)
    window = round(inspect.signature(DelayEstimator).parameters['window'].default / T)
    dof = (window - 2) * BUILDING.n_stories
    onset = strong_motion_onset(ground(duration))
    odds, ratios = [], []
    for k in range(len(result.time)):
        estimate = estimator.update(result.command[k], accel[k], measured_ground[k])
        if estimate.evaluated and k * T >= onset:
            odds.append((T / 10 / estimate.std_error) ** 2)
            ratios.append(estimate.cost / (dof * noise ** 2))
    return (f'| {noise:g} | {true:.4f} | {np.median(odds):.3g} | {np.percentile(odds, 90):.3g} '
            f'| {np.median(ratios):.3f} |')


def information_row(true, initial, largest, duration, noise):
    """Return the Cramer-Rao bound [T] at onset + 1 s and at the end beside the estimator's.

    The bound (:mod:`delay_lqr_ros.core.delay_information`) grants the ground without noise;
    the estimator's standard error is its own, with every accelerometer noisy, and its error
    at the same instants.
    """
    result = simulate(BUILDING, T, ground(duration), design(true), true)
    bound = delay_bound(delay_sensitivity(BUILDING, T, true, result.command), noise)
    error, std_error, _ = estimation_errors(true, initial, largest, duration, noise)
    k = round((strong_motion_onset(ground(duration)) + 1.0) / T)
    return (f'| {noise:g} | {true:.4f} | {bound[k] / T:.3f} | {bound[-1] / T:.4f} | '
            f'{std_error[k] / T:.3f} | {std_error[-1] / T:.4f} | {error[k] / T:.3f} | '
            f'{error[-1] / T:.4f} |')


def settled_from(error, bound):
    """Return the time [s] from which ``error`` (at kT) stays within ``bound``."""
    late = np.flatnonzero(error > bound)
    return (late[-1] + 1) * T if len(late) else 0.0


def _peaks_cm(run):
    return np.array(run.result.peaks()['drift_m']) * 100


PROFILE_NOISE_SEED = 1
"""Seed of the accelerometer noise of the noisy step and ramp rows."""


def adaptive_run(acceleration, profile, design_delay, largest, noise=0.0):
    """Run the adaptive law under ``profile``; return its AdaptiveRun.

    Its estimator reads the accelerations with white noise of rms ``noise`` [m/s^2] on every
    accelerometer, the ground's too (0: none), seeded :data:`PROFILE_NOISE_SEED`.
    """
    options, readings = {}, None
    if noise:
        options = {'accel_noise': noise}
        readings = SensorNoise(Sensors(BUILDING, floor_rms=noise, ground_rms=noise),
                               PROFILE_NOISE_SEED)
    law = adaptive_law(BUILDING, T, SETUP.Q, SETUP.R, design_delay, largest, estimator=options)
    return simulate_delay_profile(BUILDING, T, acceleration, law.design, profile, law,
                                  noise=readings)


def _named(name, noise):
    return f'{name}, noise {noise:.4f} m/s^2' if noise else name


def step_rows(duration, at=3.0, noises=(0.0,)):
    """Return the rows of the step 0.020 -> 0.024 s at ``at`` [s] (designed for 0.020 s).

    One adaptive row for each accelerometer noise rms of ``noises`` (see :func:`adaptive_run`).
    """
    acceleration = ground(duration)
    profile = DelayProfile.step(0.020, 0.024, at)
    fixed = simulate_delay_profile(BUILDING, T, acceleration, design(0.020), profile)
    matched = simulate_delay_profile(BUILDING, T, acceleration, design(0.024),
                                     DelayProfile.constant(0.024))
    diverged = fixed.result.diverged_at
    rows = [f'| fixed (0.020 s) | {"at %.2f s" % (diverged * T) if diverged else "no"} | '
            f'{fixed.result.spectral_radius:.4f} | - | - | - |']
    for noise in noises:
        adaptive = adaptive_run(acceleration, profile, 0.020, 0.05, noise)
        diverged = adaptive.result.diverged_at
        worst = np.max(np.abs(_peaks_cm(adaptive) / _peaks_cm(matched) - 1)) * 100
        switches = ', '.join(f'{s.old_delay * 1e3:.3f} -> {s.new_delay * 1e3:.3f} ms at '
                             f'{s.sample * T:.3f} s' for s in adaptive.switches)
        rows.append(f'| {_named("adaptive", noise)} | '
                    f'{"at %.2f s" % (diverged * T) if diverged else "no"} | '
                    f'{adaptive.result.spectral_radius:.4f} | '
                    f'{" / ".join("%.3f" % p for p in _peaks_cm(adaptive))} | {worst:.1f} % | '
                    f'{switches} |')
    rows.append(f'| matched (0.024 s throughout) | no | {matched.result.spectral_radius:.4f} | '
                f'{" / ".join("%.3f" % p for p in _peaks_cm(matched))} | - | - |')
    return rows


def ramp_rows(duration, noises=(0.0,)):
    """Return the rows of the ramp 0.2 -> 0.3 s over the episode (designed for 0.2 s).

    One adaptive row for each accelerometer noise rms of ``noises`` (see :func:`adaptive_run`).
    """
    acceleration = ground(duration)
    profile = DelayProfile.ramp(0.2, 0.3, 0.0, duration)
    fixed = simulate_delay_profile(BUILDING, T, acceleration, design(0.2), profile)
    rows = []
    runs = [('fixed (0.2 s)', fixed)] + [
        (_named('adaptive', noise), adaptive_run(acceleration, profile, 0.2, 0.35, noise))
        for noise in noises]
    for name, run in runs:
        diverged = run.result.diverged_at
        after = run.result.time >= strong_motion_onset(acceleration) + 1.0
        lag = np.max(np.abs(run.actual_delay - run.design_delay)[after])
        rows.append(f'| {name} | {"at %.2f s" % (diverged * T) if diverged else "no"} | '
                    f'{run.design_delay[-1]:.4f} | {run.result.spectral_radius:.4f} | '
                    f'{" / ".join("%.3f" % p for p in _peaks_cm(run))} | '
                    f'{len(run.switches)} | {lag * 1e3:.2f} |')
    return rows


DRIFTS = ((0.0125, 8.0), (0.02, 5.0))
"""(rate [s/s], episode [s]) of :func:`drift_row`: 0.2 -> 0.3 s over the episode."""


def drift_row(rate, duration, noise=0.0):
    """Return the row of the adaptive law under a ramp from 0.2 s at ``rate`` [s/s].

    How often the estimator is confident (its default ``min_confidence``) from one second
    into strong motion on: the windows of a fast drift fit no constant delay, and the
    estimate is held.  ``noise`` as for :func:`adaptive_run`.
    """
    acceleration = ground(duration)
    profile = DelayProfile.ramp(0.2, 0.2 + rate * duration, 0.0, duration)
    run = adaptive_run(acceleration, profile, 0.2, 0.35, noise)
    after = run.result.time >= strong_motion_onset(acceleration) + 1.0
    least = inspect.signature(DelayEstimator).parameters['min_confidence'].default
    confident = np.mean(run.confidence[after] >= least)
    lag = run.actual_delay[-1] - run.design_delay[-1]
    return (f'| {noise:.4g} | {rate * 1e3:g} | {duration:g} | '
            f'{"yes" if run.result.stable else "no"} | '
            f'{run.result.spectral_radius:.4f} | {len(run.switches)} | {100 * confident:.0f} % | '
            f'{np.median(run.confidence[after]):.3f} | {lag * 1e3:.1f} |')


def matched_row(delay, duration):
    """Return the row of the adaptive law under a constant delay equal to its design."""
    acceleration = ground(duration)
    profile = DelayProfile.constant(delay)
    fixed = simulate_delay_profile(BUILDING, T, acceleration, design(delay), profile)
    law = adaptive_law(BUILDING, T, SETUP.Q, SETUP.R, delay, max(2 * delay, 0.05))
    adaptive = simulate_delay_profile(BUILDING, T, acceleration, law.design, profile, law)
    difference = np.max(np.abs(_peaks_cm(adaptive) / _peaks_cm(fixed) - 1)) * 100
    return (f'| {delay:.3f} | {" / ".join("%.3f" % p for p in _peaks_cm(fixed))} | '
            f'{" / ".join("%.3f" % p for p in _peaks_cm(adaptive))} | {difference:.3f} % | '
            f'{len(adaptive.switches)} |')


def main(argv=None):
    """Print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=8.0, help='episode length [s]')
    args = parser.parse_args(argv)
    d = args.duration
    onset = strong_motion_onset(ground(d))
    print(f'Estimator accuracy, constant delays (El Centro 0.12 g, {d:g} s, no sensor noise; '
          f'strong motion from {onset:.2f} s)\n')
    print('| true delay [s] | initial estimate [s] | within T/10 from [s] | '
          'max error from onset + 1 s [T] | final error [T] |')
    print('|---|---|---|---|---|')
    times = []
    for case in ACCURACY_CASES:
        row, per_sample = accuracy_row(*case, d)
        times.append(per_sample)
        print(row)
    print('\nEstimator accuracy with white accelerometer noise (seeded)\n')
    print('| noise rms [m/s^2] | memory [s] | true delay [s] | initial estimate [s] | '
          'within T/10 from [s] | max error from onset + 1 s [T] | final error [T] | '
          'within T/4 from [s] |')
    print('|---|---|---|---|---|---|---|---|')
    for noise, memory in ((0.001, MEMORY), (0.01, MEMORY), (DEFAULT_ACCEL_RMS, MEMORY),
                          (DEFAULT_ACCEL_RMS, 0.0), (REALISTIC_ACCEL_RMS, MEMORY),
                          (REALISTIC_ACCEL_RMS, LONG_MEMORY)):
        for case in (ACCURACY_CASES[1], ACCURACY_CASES[5]):
            print(accuracy_row(*case, d, noise, memory)[0])
    print('\nWhat one window carries (memory 0), from the onset of strong motion\n')
    print('| noise rms [m/s^2] | true delay [s] | median (h/se)^2 | 90th percentile | '
          'median J_min / (nu sigma^2) |')
    print('|---|---|---|---|---|')
    for noise in (0.001, 0.01, DEFAULT_ACCEL_RMS):
        for case in (ACCURACY_CASES[1], ACCURACY_CASES[5]):
            print(window_information_row(*case, d, noise))
    print('\nWhat the accelerations tell: the Cramer-Rao bound (ground without noise) and the '
          'estimator (every accelerometer noisy), in T\n')
    print('| noise rms [m/s^2] | true delay [s] | bound at onset + 1 s | bound at the end | '
          'standard error at onset + 1 s | at the end | error at onset + 1 s | at the end |')
    print('|---|---|---|---|---|---|---|---|')
    for noise in (DEFAULT_ACCEL_RMS, REALISTIC_ACCEL_RMS):
        for case in (ACCURACY_CASES[1], ACCURACY_CASES[5]):
            print(information_row(*case, d, noise))
    print(f'\nAt {DEFAULT_ACCEL_RMS:.4f} m/s^2 over {len(SEEDS)} seeds\n')
    print('| noise rms [m/s^2] | true delay [s] | initial estimate [s] | seeds | '
          'within T/4 from [s] | from onset + [s] | max error from then on [T] |')
    print('|---|---|---|---|---|---|---|')
    for case in (ACCURACY_CASES[1], ACCURACY_CASES[5]):
        print(seed_spread_row(*case, d))
    print('\nStep 0.020 -> 0.024 s at 3 s, designed for 0.020 s\n')
    print('| controller | diverged | final spectral radius | peak drift per story [cm] | '
          'worst story vs matched | switches |')
    print('|---|---|---|---|---|---|')
    print('\n'.join(step_rows(d, noises=PROFILE_NOISES)))
    print(f'\nRamp 0.2 -> 0.3 s over {d:g} s, designed for 0.2 s\n')
    print('| controller | diverged | last design delay [s] | final spectral radius | '
          'peak drift per story [cm] | switches | largest design lag from onset + 1 s [ms] |')
    print('|---|---|---|---|---|---|---|')
    print('\n'.join(ramp_rows(d, noises=PROFILE_NOISES)))
    print('\nDrifts from 0.2 s, designed for 0.2 s (the episode as given)\n')
    print('| noise rms [m/s^2] | drift [ms/s] | episode [s] | stable | final spectral radius | '
          'switches | confident from onset + 1 s | median confidence | '
          'design lag at the end [ms] |')
    print('|---|---|---|---|---|---|---|---|---|')
    for noise in PROFILE_NOISES:
        for rate, duration in DRIFTS:
            print(drift_row(rate, duration, noise))
    print('\nMatched constant delay: adaptive against fixed\n')
    print('| delay [s] | fixed peaks [cm] | adaptive peaks [cm] | largest difference | '
          'switches |')
    print('|---|---|---|---|---|')
    for delay in (0.02, 0.2):
        print(matched_row(delay, d))
    print("\nEstimator time per sample (this machine): one BLAS thread, as the controller's "
          "estimator process runs it, and OpenBLAS's default threads\n")
    print('| true delay [s] | largest delay searched [s] | one thread: wall [us] | CPU [us] | '
          'default threads: wall [us] | CPU [us] |')
    print('|---|---|---|---|---|---|')
    for (true, initial, largest), (wall, cpu) in zip(ACCURACY_CASES, times):
        threaded = estimation_errors(true, initial, largest, d, one_thread=False)[2]
        print(f'| {true:.4f} | {largest:.2f} | {wall * 1e6:.0f} | {cpu * 1e6:.0f} | '
              f'{threaded[0] * 1e6:.0f} | {threaded[1] * 1e6:.0f} |')


if __name__ == '__main__':
    main()
