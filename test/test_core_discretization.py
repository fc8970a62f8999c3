"""Exact discretization against the paper's Appendix A series and a fine quadrature."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from delay_lqr_ros.core.config import load_setup
from delay_lqr_ros.core.discretization import (
    decompose_delay, DelayError, discretize, SampleIntegrator, transition)


def appendix_a_series(a, b, tau, terms=60):
    """F and G by the paper's recursion (A8): G1 = sum (A tau)^(k-1) tau / k!."""
    n = a.shape[0]
    term = tau * np.eye(n)
    g1 = term.copy()
    for k in range(2, terms):
        term = a @ term * tau / k
        g1 += term
    return np.eye(n) + g1 @ a, g1 @ b


def relative(x, y):
    return np.max(np.abs(x - y)) / np.max(np.abs(y))


@pytest.fixture(scope='module')
def paper():
    setup = load_setup()
    a, b, e = setup.building.state_space()
    return setup, a, b, e


@pytest.mark.parametrize('tau', [0.002, 0.001, 0.0013])
def test_transition_equals_appendix_series(paper, tau):
    _, a, b, _ = paper
    f, g = transition(a, b, tau)
    f_s, g_s = appendix_a_series(a, b, tau)
    assert relative(f, f_s) < 1e-10
    assert relative(g, g_s) < 1e-10


def test_transition_with_singular_a():
    # A double integrator plus an undamped oscillator: A is singular, (A4) cannot be used.
    a = np.array([[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1], [0, 0, -4.0, 0]])
    b = np.array([[0.0], [1.0], [0.0], [1.0]])
    assert np.linalg.matrix_rank(a) < 4
    f, g = transition(a, b, 0.01)
    f_s, g_s = appendix_a_series(a, b, 0.01)
    assert relative(f, f_s) < 1e-10
    assert relative(g, g_s) < 1e-10
    # Closed form of the double integrator part.
    assert g[0, 0] == pytest.approx(0.01 ** 2 / 2, rel=1e-12)


@pytest.mark.parametrize('delay, periods, mbar', [
    (0.0, 0, 0.0), (0.2, 100, 0.0), (0.16, 80, 0.0), (0.199, 100, 0.001), (0.159, 80, 0.001),
    (0.006, 3, 0.0), (0.0005, 1, 0.0015), (0.002 * 3 + 1e-13, 3, 0.0)])
def test_decompose_delay(delay, periods, mbar):
    got_l, got_m = decompose_delay(delay, 0.002)
    assert got_l == periods
    assert got_m == pytest.approx(mbar, abs=1e-12)
    assert 0 <= got_m < 0.002


@pytest.mark.parametrize('delay, period, message', [
    (-0.001, 0.002, 'delay must be a finite number >= 0'),
    (float('nan'), 0.002, 'delay must be a finite number >= 0'),
    (0.1, 0.0, 'sample period must be a finite number > 0'),
])
def test_decompose_delay_errors(delay, period, message):
    with pytest.raises(DelayError, match=message):
        decompose_delay(delay, period)


def test_fractional_weights_equal_the_paper_integrals(paper):
    _, a, b, _ = paper
    T, mbar = 0.002, 0.0007
    f, ga, gb = discretize(a, b, T, mbar)
    # Ga = int_mbar^T e^{A eta} d eta B, Gb = int_0^mbar e^{A eta} d eta B (eq. 15).
    _, g_t = transition(a, b, T)
    _, g_m = transition(a, b, mbar)
    np.testing.assert_allclose(ga, g_t - g_m, rtol=1e-10, atol=1e-16)
    np.testing.assert_allclose(gb, g_m, rtol=1e-12)
    f0, g0, z0 = discretize(a, b, T, 0.0)
    np.testing.assert_allclose(f0, f)
    assert not z0.any()


def test_discretize_rejects_mbar_outside_period(paper):
    _, a, b, _ = paper
    with pytest.raises(DelayError, match=r'mbar must lie in \[0, T\)'):
        discretize(a, b, 0.002, 0.002)


def test_sample_integrator_equals_ode_solution(paper):
    """Force switching inside the sample and a linear ground acceleration."""
    setup, a, b, e = paper
    T = setup.sample_period
    integ = SampleIntegrator(a, b, e, T)
    z0 = np.array([1e-3, -2e-4, 5e-4, 0.01, -0.02, 0.005])
    g0, g1 = 0.8, -0.3
    u1, u2 = np.array([1500.0]), np.array([-700.0])
    switch_ns = 1_300_000
    z1 = integ.step(z0, g0, g1, [(switch_ns, u1), (integ.period_ns - switch_ns, u2)])

    def rhs(t, z):
        force = u1 if t < switch_ns * 1e-9 else u2
        return a @ z + b @ force + e * (g0 + (g1 - g0) * t / T)
    first = solve_ivp(rhs, (0, switch_ns * 1e-9), z0, rtol=1e-12, atol=1e-15)
    second = solve_ivp(rhs, (switch_ns * 1e-9, T), first.y[:, -1], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(z1, second.y[:, -1], rtol=1e-8, atol=1e-12)


def test_advance_returns_the_output_at_the_start_of_the_sample(paper):
    """The output is C Z + D u with the force that acts first; the state as step() has it."""
    setup, a, b, e = paper
    c, d = setup.building.absolute_acceleration_output()
    integ = SampleIntegrator(a, b, e, setup.sample_period, c, d)
    plain = SampleIntegrator(a, b, e, setup.sample_period)
    z0 = np.array([1e-3, -2e-4, 5e-4, 0.01, -0.02, 0.005])
    u1, u2 = np.array([1500.0]), np.array([-700.0])
    period = integ.period_ns
    for segments in ([(period, u1)], [(400_000, u1), (period - 400_000, u2)],
                     [(0, u2), (period, u1)]):
        out = integ.advance(z0, 0.8, -0.3, segments)
        z1, y = out[:6], out[6:]
        np.testing.assert_allclose(y, c @ z0 + d @ u1, rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(z1, plain.step(z0, 0.8, -0.3, segments), rtol=1e-13,
                                   atol=1e-18)
        # The plant passes Python floats, the core simulation arrays: the very same numbers.
        floats = [(duration, tuple(force.tolist())) for duration, force in segments]
        np.testing.assert_array_equal(integ.advance(z0.tolist(), 0.8, -0.3, floats), out)
    assert plain.advance(z0, 0.8, -0.3, [(period, u1)]).shape == (6,)


def test_sample_integrator_rejects_incomplete_segments(paper):
    setup, a, b, e = paper
    integ = SampleIntegrator(a, b, e, setup.sample_period)
    with pytest.raises(DelayError, match='segment durations must add up'):
        integ.step(np.zeros(6), 0, 0, [(1000, np.zeros(1))])
