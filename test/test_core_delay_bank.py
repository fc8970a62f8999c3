"""The delay estimator's bank of Kalman predictors, and the estimate under accelerometer noise.

Each candidate's cost is checked against a textbook Kalman filter run on its own (one
candidate, the covariance recursion written out, the innovations weighed by solving with
S); the bank's standard error against the Cramer-Rao bound of
:mod:`delay_lqr_ros.core.delay_information`; the estimate at two noise levels on El Centro.
"""

import math

import numpy as np
import pytest

from delay_lqr_ros.core.delay_bank import PredictorBank, UNKNOWN_STATE
from delay_lqr_ros.core.delay_bank_search import BankSearch
from delay_lqr_ros.core.delay_estimation import DelayEstimator
from delay_lqr_ros.core.delay_information import delay_bound, delay_sensitivity
from delay_lqr_ros.core.discretization import decompose_delay, discretize, SampleIntegrator
from delay_lqr_ros.core.estimator import DEFAULT_ACCEL_RMS
from delay_lqr_ros.core.lqr import design_gain
from delay_lqr_ros.core.sensors import REALISTIC_ACCEL_RMS
from delay_lqr_ros.core.simulation import simulate

from estimation_episode import BUILDING, GROUND, SETUP, STRONG, T


def noisy_run(true, sigma, seed=11):
    result = simulate(BUILDING, T, GROUND, design_gain(BUILDING, T, SETUP.Q, SETUP.R, true),
                      true)
    rng = np.random.default_rng(seed)
    return result, rng.normal(0.0, sigma, result.accel.shape), rng.normal(0.0, sigma,
                                                                          result.ground.shape)


def textbook_cost(delay, commands, accel, ground, sigma, factor):
    """Return the forgotten sum of e' S^-1 e of one Kalman filter that assumes ``delay``.

    Its state is [Z; n], n the noise of the ground reading (rms ``sigma``, like the floors').
    """
    a, b, e = BUILDING.state_space()
    ca, da = BUILDING.absolute_acceleration_output()
    l, lead = decompose_delay(delay, T)
    f, ga, gb = discretize(a, b, T, lead)
    integrator = SampleIntegrator(a, b, e, T)
    _, _, w_ground, w_slope = integrator.segment(integrator.period_ns)
    e0, e1 = w_ground - w_slope / T, w_slope / T
    transition = np.block([[f, -e0[:, None]], [np.zeros((1, 6)), np.zeros((1, 1))]])
    c = np.hstack([ca, np.zeros((3, 1))])
    shared = np.append(-e1, 1.0)
    w = sigma ** 2 * np.outer(shared, shared)
    v = sigma ** 2 * np.eye(3)
    drift, velocity = UNKNOWN_STATE
    p = np.diag([drift ** 2] * 3 + [velocity ** 2] * 3 + [sigma ** 2])
    x = np.zeros(7)
    u = np.vstack([np.zeros((l + 1, 1)), commands])   # u[j] = U(j - l - 1)
    cost = 0.0
    for k in range(len(accel)):
        if k:
            known = ga @ u[k] + gb @ u[k + 1] + e0 * ground[k - 1] + e1 * ground[k]
            x = transition @ x + np.append(known, 0.0)
            p = transition @ p @ transition.T + w
        s = c @ p @ c.T + v
        innovation = accel[k] - c @ x - da @ u[k + 1]
        cost = factor * cost + innovation @ np.linalg.solve(s, innovation)
        gain = p @ c.T @ np.linalg.inv(s)
        x = x + gain @ innovation
        p = (np.eye(7) - gain @ c) @ p
    return cost


def feed(estimator, result, noise, ground_noise):
    """Feed a noisy run to the estimator; return its estimates at kT."""
    return np.array([estimator.update(result.command[k], result.accel[k] + noise[k],
                                      result.ground[k] + ground_noise[k]).delay
                     for k in range(len(result.time))])


def test_each_candidates_cost_is_its_own_kalman_filters_innovations():
    true, sigma, memory = 0.0213, DEFAULT_ACCEL_RMS, 0.5
    result, noise, ground_noise = noisy_run(true, sigma)
    samples = round((STRONG + 0.5) / T)
    accel, ground = result.accel + noise, result.ground + ground_noise
    bank = PredictorBank(BUILDING, T, 10, 250, sigma, sigma)
    bank.place(np.arange(251))
    commands = np.zeros((200, 1))
    factor = np.exp(-T / memory)
    for k in range(samples):
        commands = np.vstack([commands[1:], result.command[k]])
        if k:
            bank.predict(commands[:-1], ground[k - 1], ground[k])
        bank.correct(commands, accel[k], factor)
    for step in (100, 106, 107, 110, 113, 150):
        expected = textbook_cost(step * T / 10, result.command[:samples], accel[:samples],
                                 ground[:samples], sigma, factor)
        assert bank.costs[step] == pytest.approx(expected, rel=1e-8), step
    assert bank.dof == pytest.approx(3 * (1 - factor ** samples) / (1 - factor), rel=1e-12)
    # The innovations of the delay closest to the true one are about white of unit variance.
    assert bank.costs[106] / bank.dof == pytest.approx(1.0, abs=4 * np.sqrt(2 / bank.dof))


def test_the_banks_standard_error_is_near_the_cramer_rao_bound():
    # A ground accelerometer almost without noise: the bank is the maximum-likelihood
    # estimator of the delay, whose standard error the bound gives at the end.
    true, sigma = 0.0213, REALISTIC_ACCEL_RMS
    result, noise, _ = noisy_run(true, sigma)
    estimator = DelayEstimator(BUILDING, T, 0.02, 0.05, accel_noise=sigma, ground_noise=1e-6,
                               memory=1e6, min_confidence=0.01)
    feed(estimator, result, noise, np.zeros(len(result.ground)))
    bound = delay_bound(delay_sensitivity(BUILDING, T, true, result.command), sigma)[-1]
    assert bound <= estimator.estimate.std_error <= 1.5 * bound
    assert abs(estimator.estimate.delay - true) <= 4 * bound


@pytest.mark.parametrize('true, initial, largest', [(0.0213, 0.020, 0.05), (0.2031, 0.200, 0.3)])
def test_noise_of_0_003_g_keeps_the_error_within_t_over_4_a_second_into_strong_motion(
        true, initial, largest):
    # Every accelerometer noisy, the ground's too.
    sigma = DEFAULT_ACCEL_RMS
    result, noise, ground_noise = noisy_run(true, sigma)
    estimator = DelayEstimator(BUILDING, T, initial, largest, accel_noise=sigma)
    error = np.abs(feed(estimator, result, noise, ground_noise) - true)
    # Until the bank is confident the estimate stays where it started: it never moves away
    # from the true delay.
    assert np.max(error) <= abs(initial - true) + 1e-12
    after = result.time >= STRONG + 1.0
    assert np.max(error[after]) <= T / 4


def test_at_the_benchmarks_noise_a_short_delay_is_found_and_a_long_one_held():
    # 0.17 m/s^2 on every accelerometer: 0.0213 s is within T / 4 from about 1.3 s into
    # strong motion (1.25-1.37 s over three seeds); 0.2031 s is never confident in these
    # 4 s, and the estimate stays where it started (docs/adaptive.md: the information).
    sigma = REALISTIC_ACCEL_RMS
    result, noise, ground_noise = noisy_run(0.0213, sigma)
    estimator = DelayEstimator(BUILDING, T, 0.020, 0.05, accel_noise=sigma)
    error = np.abs(feed(estimator, result, noise, ground_noise) - 0.0213)
    assert np.max(error) <= 0.0013 + 1e-12
    assert np.max(error[result.time >= STRONG + 1.5]) <= T / 4
    result, noise, ground_noise = noisy_run(0.2031, sigma)
    estimator = DelayEstimator(BUILDING, T, 0.200, 0.3, accel_noise=sigma)
    assert np.all(feed(estimator, result, noise, ground_noise) == 0.200)


def test_at_that_noise_a_long_delay_needs_the_bank():
    # Each window alone (memory 0: no bank) is not confident once in the episode: the
    # estimate stays at its initial value, 1.55 T off.
    true, initial = 0.2031, 0.200
    result, noise, ground_noise = noisy_run(true, DEFAULT_ACCEL_RMS)
    alone = DelayEstimator(BUILDING, T, initial, 0.3, accel_noise=DEFAULT_ACCEL_RMS,
                           memory=0.0)
    assert np.all(feed(alone, result, noise, ground_noise) == initial)


def confident_search(minimum_step, curvature):
    """Return a BankSearch around 0.2 s, and a window's answer without confidence.

    The bank's costs are a parabola in the grid step, lowest at ``minimum_step``, of 1,000
    degrees of freedom.
    """
    search = BankSearch(BUILDING, T, 10, 1500, 0.2, DEFAULT_ACCEL_RMS, DEFAULT_ACCEL_RMS, 1.0)
    bank = search.bank
    bank.dof = 1000.0
    bank.costs = bank.dof + curvature * (bank.steps - minimum_step) ** 2.0
    window = (0.2, 0.0, 1.0, bank.dof, math.inf, True)   # a window without confidence
    return search, window


@pytest.mark.parametrize('minimum_step', [896, 1095])
def test_a_confident_minimum_in_an_end_period_of_the_band_moves_the_band(minimum_step):
    # The band around 0.2 s holds the whole periods l = 90..110, grid steps 891..1100 (T/10
    # each).  Steps 896 and 1095 lie inside the band's first and last periods, a few steps
    # from its ends: the bank's answer is bracketed there, but the cost may fall further in
    # the period beyond, so the band moves to centre on it.  (Before, only a minimum at the
    # band's last candidate moved it, and a band ending at a whole period never moved up.)
    search, window = confident_search(minimum_step, 4.0)
    assert (search.bank.steps[0], search.bank.steps[-1]) == (891, 1100)
    answer = search.combined(window, 0.5)
    assert answer[1] >= 0.5 and answer[0] == pytest.approx(minimum_step * T / 10, abs=1e-12)
    l = decompose_delay(answer[0], T)[0]
    assert search.bank.steps[0] == (l - 11) * 10 + 1 and search.bank.steps[-1] == (l + 10) * 10
    assert search.bank.dof == 0.0                      # restarted: costs from zero


@pytest.mark.parametrize('minimum_step, curvature', [(896, 0.001), (1095, 0.001), (1005, 4.0)])
def test_the_band_stays_for_a_minimum_without_confidence_or_inside_it(minimum_step, curvature):
    search, window = confident_search(minimum_step, curvature)
    answer = search.combined(window, 0.5)
    assert (answer[1] < 0.5) == (curvature < 1)
    assert (search.bank.steps[0], search.bank.steps[-1]) == (891, 1100)
    assert search.bank.dof == 1000.0
