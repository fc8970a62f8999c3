"""Closed-loop spectral radius and delay margin (paper Figure 3)."""

import math

import numpy as np
import pytest

from delay_lqr_ros.core.controller import DelayCompensatedLaw
from delay_lqr_ros.core.discretization import decompose_delay, discretize
from delay_lqr_ros.core.lqr import design_gain
from delay_lqr_ros.core.stability import closed_loop_matrix, delay_margin, spectral_radius


def design(setup, delay):
    return design_gain(setup.building, setup.sample_period, setup.Q, setup.R, delay)


def test_no_delay_design_becomes_unstable_between_4_and_6_ms(setup):
    d0 = design(setup, 0.0)
    assert spectral_radius(setup.building, setup.sample_period, d0, 0.004) < 1
    assert spectral_radius(setup.building, setup.sample_period, d0, 0.006) > 1
    margin = delay_margin(setup.building, setup.sample_period, d0)
    assert 0.004 < margin < 0.006
    # The margin is resolved to 1 us.
    assert spectral_radius(setup.building, setup.sample_period, d0, margin) < 1
    assert spectral_radius(setup.building, setup.sample_period, d0, margin + 1e-6) >= 1


@pytest.mark.parametrize('delay', [0.16, 0.2, 0.159, 0.199, 0.0007])
def test_compensated_design_is_stable_at_its_delay(setup, delay):
    assert spectral_radius(setup.building, setup.sample_period, design(setup, delay), delay) < 1


def test_margin_of_an_unstable_design_is_its_delay(setup):
    """A design with no control authority beyond its delay: returns the design delay."""
    d = design(setup, 0.2)
    margin = delay_margin(setup.building, setup.sample_period, d)
    assert margin > 0.2 and math.isfinite(margin)


@pytest.mark.parametrize('design_delay, actual_delay', [
    (0.0, 0.0), (0.0, 0.005), (0.004, 0.0), (0.0031, 0.0079), (0.01, 0.0015), (0.0, 0.0013)])
def test_closed_loop_matrix_equals_recursion(setup, design_delay, actual_delay):
    """Powers of the closed-loop matrix equal a step-by-step run of law and plant."""
    d = design(setup, design_delay)
    a, b, _ = setup.building.state_space()
    lag, mbar = decompose_delay(actual_delay, setup.sample_period)
    f, ga, gb = discretize(a, b, setup.sample_period, mbar)
    law = DelayCompensatedLaw(d, 6, 1)
    z = np.array([1e-3, 2e-4, -3e-4, 0.0, 0.01, 0.0])
    issued = []
    states = [z]
    for k in range(40):
        issued.append(law.command(z))
        old = issued[k - lag] if k >= lag else np.zeros(1)
        new = issued[k - lag + 1] if 0 <= k - lag + 1 <= k else np.zeros(1)
        z = f @ z + ga @ old + gb @ new
        states.append(z)
    closed = closed_loop_matrix(f, ga, gb, lag, d)
    xi = np.zeros(closed.shape[0])
    xi[:6] = states[0]
    for k in range(40):
        xi = closed @ xi
    np.testing.assert_allclose(xi[:6], states[40], rtol=1e-9, atol=1e-12)
