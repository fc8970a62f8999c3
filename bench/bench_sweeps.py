"""Sweep and margin wall time: the batched core against a loop of simulate calls.

Prints, for the sweeps of the paper's Figure 3 (no-delay design, 101 actual
delays 0..0.01 s) and Figure 4 (design = actual, 201 delays 0..0.4 s), the wall
time of the batched sweep (gains included, best of --repeat) and of a loop of
core.simulation.simulate over the same cases (same gains, one run each), the
speed-up, the cases per second and the largest relative difference between
the two sets of peaks.  Both run with single-threaded BLAS, as the batched
sweep does.

Then, for designs of 0, 0.2 and 1 s, the wall time of ``delay-lqr margin``'s
core.stability.delay_margin (best of --repeat) against the same scan and
bisection with the eigenvalues of the whole closed-loop matrix at every step
(what delay_margin did before its Nyquist test), and the two margins'
difference.

    python bench/bench_sweeps.py [--repeat N] [--loop-every K]

--loop-every K times the loop on every K-th case only and scales its time up
(a quick run; the difference column then covers those cases).
"""

import argparse
import time

import numpy as np

from delay_lqr_ros import figures
from delay_lqr_ros.core.batch import design_gains
from delay_lqr_ros.core.blas import blas_single_threaded
from delay_lqr_ros.core.config import load_setup
from delay_lqr_ros.core.ground_motion import episode_ground
from delay_lqr_ros.core.lqr import design_gain
from delay_lqr_ros.core.simulation import simulate
from delay_lqr_ros.core.stability import delay_margin, spectral_radius

MARGIN_DESIGNS = (0.0, 0.2, 1.0)


def best_time(func, repeat):
    """Return the fastest of ``repeat`` runs [s] and the last result."""
    best = float('inf')
    for _ in range(repeat):
        start = time.perf_counter()
        result = func()
        best = min(best, time.perf_counter() - start)
    return best, result


def largest_difference(batched, single):
    """Return the largest relative difference of two peak summaries."""
    worst = 0.0
    for key in ('drift_m', 'accel_m_s2', 'force_N'):
        a, b = np.atleast_1d(batched[key]), np.atleast_1d(single[key])
        scale = np.where(b == 0, 1.0, np.abs(b))
        worst = max(worst, float(np.max(np.abs(a - b) / scale)))
    return worst


def eigenvalue_margin(setup, design):
    """Return delay_margin's answer from the whole matrix's eigenvalues at every step."""
    return delay_margin(setup.building, setup.sample_period, design, stable=lambda delay: (
        spectral_radius(setup.building, setup.sample_period, design, delay) < 1.0))


def margins(setup, repeat):
    """Time delay_margin against eigenvalue_margin; print their table."""
    print(f'\n{"margin of a design":26s} {"margin [s]":>10s} {"fast [s]":>9s} '
          f'{"eigenvalues [s]":>15s} {"speed-up":>8s} {"difference [s]":>14s}')
    with blas_single_threaded():
        for delay in MARGIN_DESIGNS:
            design = design_gain(setup.building, setup.sample_period, setup.Q, setup.R, delay)
            t_fast, fast = best_time(
                lambda: delay_margin(setup.building, setup.sample_period, design), repeat)
            t_eig, slow = best_time(lambda: eigenvalue_margin(setup, design), 1)
            print(f'{f"design delay {delay:g} s":26s} {fast:10.6f} {t_fast:9.3f} {t_eig:15.1f} '
                  f'{t_eig / t_fast:7.0f}x {abs(fast - slow):14.1e}')


def main():
    """Time both sweeps both ways and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--loop-every', type=int, default=1, metavar='K')
    args = parser.parse_args()
    setup = load_setup()
    ground = episode_ground(setup.record, setup.pga_g, setup.duration, setup.sample_period)
    print(f'{"sweep":26s} {"cases":>5s} {"samples":>7s} {"batched [s]":>11s} '
          f'{"loop [s]":>9s} {"speed-up":>8s} {"batched cases/s":>15s} '
          f'{"loop cases/s":>12s} {"max rel diff":>12s}')
    for name, grid, matched in (('Figure 3 (fixed design)', figures.FIXED_SWEEP, False),
                                ('Figure 4 (matched design)', figures.MATCHED_SWEEP, True)):
        delays = figures.sweep_delays(*grid)
        t_batch, batched = best_time(
            lambda: figures.delay_sweep(setup, delays, matched), args.repeat)
        picked = range(0, len(delays), args.loop_every)
        start = time.perf_counter()
        with blas_single_threaded():
            design_delays = [delays[i] for i in picked] if matched else [0.0]
            designs = design_gains(setup.building, setup.sample_period, setup.Q, setup.R,
                                   design_delays)
            single = [simulate(setup.building, setup.sample_period, ground,
                               designs[j] if matched else designs[0], delays[i]).peaks()
                      for j, i in enumerate(picked)]
        t_loop = (time.perf_counter() - start) * len(delays) / len(picked)
        diff = max(largest_difference(batched[i], s) for i, s in zip(picked, single))
        print(f'{name:26s} {len(delays):5d} {setup.n_samples:7d} {t_batch:11.2f} '
              f'{t_loop:9.1f} {t_loop / t_batch:7.0f}x {len(delays) / t_batch:15.0f} '
              f'{len(delays) / t_loop:12.1f} {diff:12.1e}')
    margins(setup, args.repeat)


if __name__ == '__main__':
    main()
