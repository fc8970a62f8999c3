"""Closed-loop stability of a delay-compensated design under an actual delay."""

import math

import numpy as np

from .discretization import decompose_delay, discretize
from .lqr import Design
from .model import ShearBuilding


def closed_loop_matrix(f: np.ndarray, ga: np.ndarray, gb: np.ndarray, actual_l: int,
                       design: Design) -> np.ndarray:
    """Return the closed-loop transition matrix of design and delayed plant.

    Parameters
    ----------
    f : ndarray, shape (N, N)
    ga, gb : ndarray, shape (N, r)
        Plant input weights for the actual delay (from ``discretize``).
    actual_l : int
        Whole periods of the actual delay.
    design : lqr.Design
        Controller over [Z; U(k-l_d); ...; U(k-1)].

    Returns
    -------
    ndarray, shape (N + p r, N + p r)
        For the state [Z(k); U(k-p); ...; U(k-1)], p = max(l_d, l_a, 1).
    """
    n, r = ga.shape
    p = max(design.l, actual_l, 1)
    dim = n + p * r

    def col(j):
        """Column of U(k-j), j = 1..p."""
        return n + (p - j) * r

    law = np.zeros((r, dim))
    law[:, :n] = -design.gain[:, :n]
    for i in range(design.l):
        block = design.gain[:, n + i * r:n + (i + 1) * r]
        law[:, col(design.l - i):col(design.l - i) + r] -= block
    closed = np.zeros((dim, dim))
    closed[:n, :n] = f
    for weight, j in ((ga, actual_l), (gb, actual_l - 1)):
        if j == 0:
            closed[:n] += weight @ law
        elif j > 0:
            closed[:n, col(j):col(j) + r] += weight
    closed[n:dim - r, n + r:] = np.eye((p - 1) * r)
    closed[dim - r:] = law
    return closed


def spectral_radius(building: ShearBuilding, sample_period: float, design: Design,
                    actual_delay: float) -> float:
    """Return the spectral radius of the closed loop (< 1: asymptotically stable).

    Parameters
    ----------
    building : ShearBuilding
    sample_period : float
        T [s].
    design : lqr.Design
        Controller designed for ``design.delay``.
    actual_delay : float
        Delay [s] with which the actuator really acts.

    Returns
    -------
    float
    """
    actual_l, mbar = decompose_delay(actual_delay, sample_period)
    a, b, _ = building.state_space()
    f, ga, gb = discretize(a, b, sample_period, mbar)
    closed = closed_loop_matrix(f, ga, gb, actual_l, design)
    return float(np.max(np.abs(np.linalg.eigvals(closed))))


def delay_margin(building: ShearBuilding, sample_period: float, design: Design,
                 resolution: float = 1e-6, search: float = 1.0) -> float:
    """Return the largest actual delay up to which the design stays stable.

    The loop is stable for every actual delay in [design.delay, margin).
    Delays are scanned upwards from the design delay in steps of T/10 until
    the spectral radius reaches 1, then the crossing is bisected.

    Parameters
    ----------
    building : ShearBuilding
    sample_period : float
        T [s].
    design : lqr.Design
    resolution : float
        Width [s] of the final bracket (default 1 us).
    search : float
        How far [s] beyond the design delay to look.

    Returns
    -------
    float
        Margin [s]; ``math.inf`` if no instability is found within ``search``;
        ``design.delay`` if the design is not stable even at its own delay.
    """
    def stable(delay):
        return spectral_radius(building, sample_period, design, delay) < 1.0

    low = design.delay
    if not stable(low):
        return low
    step = sample_period / 10
    high = low + step
    while not high > design.delay + search:
        if not stable(high):
            break
        low, high = high, high + step
    else:
        return math.inf
    while high - low > resolution:
        mid = (low + high) / 2
        if stable(mid):
            low = mid
        else:
            high = mid
    return low
