"""The delay estimator told of samples whose accelerations (or command) are missing.

A real-time controller that loses a measurement knows the command that acted (the force the
actuator held) but not the accelerations: the estimator predicts through such a sample and
leaves its rows out of the cost.  Skipping the sample instead (what the controller did before:
the next sample taken as if it followed at once) shifts every row before the gap by a period
against its commands.  The cost with missing rows is checked against a direct least squares
over the rows there are (numpy's lstsq on the building's free response), the prediction of
each candidate delay made independently, by the reference simulation of the commands under
that delay (:func:`core.adaptive_simulation.simulate_delay_profile`, force queue and exact
integration; not the estimator's recursion or projection).  The least squares is weighted
by the residual's covariance, the floors' noise and the ground sensor's through the
predictions, the latter by the reference simulation of the bare building under a ground
reading off at one sample (a generalized least squares, through a symmetric square root,
where the estimator whitens by a Cholesky factor).
"""

import pathlib

import numpy as np
import pytest
from scipy.linalg import eigh, expm

from delay_lqr_ros.core import delay_whitening
from delay_lqr_ros.core.delay_estimation import DelayEstimator
from delay_lqr_ros.core.discretization import decompose_delay
from delay_lqr_ros.core.lqr import design_gain
from delay_lqr_ros.core.simulation import simulate

from estimation_episode import BUILDING, GROUND, replayed_accel, SETUP, STRONG, T
TRUE = 0.0214
"""A delay on the estimator's grid (T / 10 = 0.2 ms), so that it is one of the candidates."""
WINDOW = 50   # samples: the default window of 0.1 s


def run(true=TRUE):
    return simulate(BUILDING, T, GROUND, design_gain(BUILDING, T, SETUP.Q, SETUP.R, true), true)


def feed(estimator, result, samples, missing=(), skipped=()):
    """Feed samples 0..samples-1: ``missing`` without accelerations, ``skipped`` not at all."""
    for k in range(samples):
        if k in skipped:
            continue
        accel = None if k in missing else result.accel[k]
        estimate = estimator.update(result.command[k], accel, result.ground[k])
    return estimate


def last_window_costs(result, samples, missing=(), skipped=(), ground_noise=None):
    """Return {grid step: cost} of the window ending at sample ``samples`` - 1 alone."""
    estimator = DelayEstimator(BUILDING, T, TRUE, 0.05, update_every=WINDOW, memory=0.0,
                               ground_noise=ground_noise)
    feed(estimator, result, samples, missing, skipped)
    delays, costs, _ = estimator.last_window
    return {round(d / (T / 10)): c for d, c in zip(delays, costs)}


def ground_response():
    """Return (W n, W): the bare building's floor accelerations under one ground reading off.

    At rest at the window's start, under a ground reading of 1 m/s^2 at one sample, linear to
    its neighbours.
    """
    columns = []
    for m in range(WINDOW):
        pulse = np.zeros(WINDOW + 1)
        pulse[m] = 1.0
        columns.append(simulate(BUILDING, T, pulse, None, 0.0).accel.reshape(-1))
    return np.stack(columns, axis=1)


def least_squares_cost(measured, predicted, present, noise_ratio=1.0):
    """Return the window's cost by numpy: min over z0 of the misfit over the rows present.

    Weighted by the inverse of its covariance over the floors' noise variance,
    I + noise_ratio^2 Psi Psi^T (Psi: :func:`ground_response`; noise_ratio: the ground
    sensor's rms over the floors').
    """
    a = BUILDING.state_space()[0]
    ca = BUILDING.absolute_acceleration_output()[0]
    f = expm(a * T)
    free = np.stack([ca @ np.linalg.matrix_power(f, j) for j in range(WINDOW)])
    kept = np.repeat(present, free.shape[1])
    psi = ground_response()[kept]
    values, vectors = eigh(np.eye(psi.shape[0]) + noise_ratio ** 2 * psi @ psi.T)
    root = vectors @ np.diag(values ** -0.5) @ vectors.T   # the symmetric inverse square root
    misfit = measured - predicted
    rows = root @ free.reshape(-1, free.shape[2])[kept]
    target = root @ misfit.reshape(-1)[kept]
    solution = np.linalg.lstsq(rows, target, rcond=None)[0]
    return float(np.sum((target - rows @ solution) ** 2))


@pytest.mark.parametrize('ground_noise, gap, dense', [
    (None, True, True), (0.05, True, True), (0.05, False, True), (0.05, False, False)])
def test_the_cost_with_missing_rows_is_the_least_squares_over_the_rows_present(
        ground_noise, gap, dense, monkeypatch):
    # The estimator's default accel_noise is 1e-3 m/s^2, its ground_noise then the same.  A
    # window with all its rows is whitened in one product, or (dense False) sample by sample,
    # as a window of more than DENSE_READINGS readings is; one with rows missing, sample by
    # sample.
    if not dense:
        monkeypatch.setattr(delay_whitening, 'DENSE_READINGS', 0)
    noise_ratio = 1.0 if ground_noise is None else ground_noise / 1e-3
    samples = round((STRONG + 1.0) / T) // WINDOW * WINDOW   # in strong motion
    result = run()
    start = samples - WINDOW
    missing = {start + 3, start + 17, start + 18, start + 40} if gap else set()
    costs = last_window_costs(result, samples, missing, ground_noise=ground_noise)
    present = np.ones(WINDOW, dtype=bool)
    present[[k - start for k in missing]] = False
    measured = result.accel[start:samples]
    # The true delay, whole and fractional candidates around it, and one a period off.
    steps = [107, 106, 108, 102, 112, 97, 117]
    scale = least_squares_cost(measured, 0.0 * measured, present, noise_ratio)   # the readings'
    for step in steps:
        predicted = replayed_accel(result, step * T / 10, samples)[start:samples]
        expected = least_squares_cost(measured, predicted, present, noise_ratio)
        assert costs[step] == pytest.approx(expected, rel=1e-9, abs=1e-12 * scale), step
    # Without noise the true delay fits the rows present exactly, the others do not.
    assert costs[107] <= 1e-10 * scale
    assert min(costs[s] for s in steps[1:]) > 1e-4 * scale


def test_a_sample_skipped_instead_misaligns_the_window_a_missing_one_does_not():
    samples = round((STRONG + 1.0) / T) // WINDOW * WINDOW
    result = run()
    lost = samples - WINDOW // 2   # in the middle of the last window
    scale = float(np.sum(result.accel[samples - WINDOW:samples] ** 2))
    told = last_window_costs(result, samples, missing={lost})
    assert told[107] <= 1e-10 * scale
    # Skipped, the rows before the gap meet the commands of a period later: the true delay
    # no longer fits, and the best candidate of the window is not the true delay.
    skipped = last_window_costs(result, samples + 1, skipped={lost})
    assert skipped[107] > 1e3 * told[107] + 1e-6 * scale
    best = min(skipped, key=skipped.get)
    assert best != 107
    off = abs(best - 107) * T / 10
    docs = (pathlib.Path(__file__).resolve().parents[1] / 'docs' / 'adaptive.md').read_text()
    assert f'({off * 1e3:.1f} ms, {off / T:.1f} T, off for one sample skipped' in ' '.join(
        docs.split())


@pytest.mark.parametrize('true, initial, largest', [(0.0213, 0.020, 0.05), (0.1007, 0.100, 0.15)])
def test_a_few_missing_samples_keep_the_estimate_within_a_tenth_of_a_period(
        true, initial, largest):
    result = run(true)
    rng = np.random.default_rng(7)
    n = len(result.time)
    # About 4 % of the samples without accelerations (runs of one to three), a third of
    # those without the ground too.
    starts = rng.choice(n, size=n // 50, replace=False)
    missing = {k + j for k, length in zip(starts, rng.integers(1, 4, starts.size))
               for j in range(length) if k + j < n}
    no_ground = set(rng.choice(sorted(missing), size=len(missing) // 3, replace=False))
    estimator = DelayEstimator(BUILDING, T, initial, largest)
    estimates = []
    for k in range(n):
        estimates.append(estimator.update(
            result.command[k], None if k in missing else result.accel[k],
            None if k in no_ground else result.ground[k]).delay)
    after = result.time >= STRONG + 1.0
    assert np.max(np.abs(np.array(estimates)[after] - true)) <= T / 10


def test_a_command_not_known_holds_the_evaluations_until_it_has_left_the_window():
    result = run()
    estimator = DelayEstimator(BUILDING, T, 0.020, 0.05)
    unknown = round((STRONG + 0.5) / T)
    history = decompose_delay(0.05, T)[0]
    evaluated = []
    for k in range(len(result.time)):
        command = None if k == unknown else result.command[k]
        estimate = estimator.update(command, result.accel[k], result.ground[k])
        if estimate.evaluated:
            evaluated.append(k)
    evaluated = np.array(evaluated)
    # None from the sample with the unknown command until it has left the window and the
    # commands it draws on (W + l_max samples), then every update_every samples again.
    resumed = evaluated[evaluated >= unknown][0]
    assert 0 <= resumed - (unknown + WINDOW + history) < 5
    assert np.all(np.diff(evaluated[evaluated >= resumed]) == 5)
    assert abs(estimate.delay - TRUE) <= T / 10


@pytest.mark.parametrize('kept', [1, 64])
def test_a_long_gap_told_as_one_unknown_command_and_its_last_samples_gives_the_same_estimates(
        kept):
    """A long gap told as one unknown command, then its last samples: the estimates told each.

    A worker far behind: the controller tells a long gap as one command not known, then the
    ``kept`` last samples without accelerations (``adaptive_mode.KEEP_SAMPLES`` of them).  The
    estimator counts fewer samples than passed, yet once the unknown command has left its
    window its estimates are those of the gap told sample by sample (each with its command,
    the accelerations missing), and within a tenth of a period of the delay.
    """
    result = run()
    n = len(result.time)
    gap = range(round((STRONG + 0.3) / T), round((STRONG + 0.3) / T) + 300)
    history = decompose_delay(0.05, T)[0]
    told = DelayEstimator(BUILDING, T, 0.020, 0.05)
    compressed = DelayEstimator(BUILDING, T, 0.020, 0.05)
    both = []
    for k in range(n):
        if k in gap:
            told.update(result.command[k], None, result.ground[k])
            if k == gap.stop - kept - 1:
                compressed.update(None, None, None)
            elif k >= gap.stop - kept:
                compressed.update(result.command[k], None, result.ground[k])
            continue
        both.append((k, told.update(result.command[k], result.accel[k], result.ground[k]),
                     compressed.update(result.command[k], result.accel[k], result.ground[k])))
    # The compressed estimator evaluates again once the unknown command has left its window
    # and the commands it draws on, and half of its window has accelerations.
    resumed = next(k for k, _, estimate in both if k > gap.stop and estimate.evaluated)
    earliest = max(gap.stop - kept + WINDOW + history, gap.stop + WINDOW // 2 - 1)
    assert 0 <= resumed - earliest < 5
    after = [(a.delay, b.delay) for k, a, b in both if k >= resumed + WINDOW]
    assert len(after) > 300
    np.testing.assert_allclose(*zip(*after), rtol=0, atol=T / 100)
    assert np.max(np.abs(np.array(after) - TRUE)) <= T / 10
