"""Gain synthesis time: closed-form predictor against the augmented DARE.

Prints, for design delays of l = 10, 50, 100, 200 sampling periods of the
paper's building, the best-of-N wall time of each method, the speed-up and the
largest difference between the two gains relative to the largest entry.

    python bench/bench_gains.py [--repeat N]
"""

import argparse
import time

import numpy as np

from delay_lqr_ros.core.config import load_setup
from delay_lqr_ros.core.lqr import design_gain


def best_time(func, repeat):
    """Return the fastest of ``repeat`` runs [s] and the last result."""
    best = float('inf')
    for _ in range(repeat):
        start = time.perf_counter()
        result = func()
        best = min(best, time.perf_counter() - start)
    return best, result


def main():
    """Print the gain synthesis table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=7)
    args = parser.parse_args()
    setup = load_setup()
    print(f'{"l":>5} {"predictor [ms]":>15} {"DARE [ms]":>12} {"speed-up":>9} '
          f'{"max rel diff":>13}')
    for periods in (10, 50, 100, 200):
        delay = periods * setup.sample_period

        def synthesize(method):
            return design_gain(setup.building, setup.sample_period, setup.Q, setup.R, delay,
                               method)
        t_fast, fast = best_time(lambda: synthesize('predictor'), args.repeat)
        t_slow, slow = best_time(lambda: synthesize('dare'), args.repeat)
        diff = np.max(np.abs(fast.gain - slow.gain)) / np.max(np.abs(slow.gain))
        print(f'{periods:5d} {1e3 * t_fast:15.2f} {1e3 * t_slow:12.1f} {t_slow / t_fast:8.0f}x '
              f'{diff:13.1e}')


if __name__ == '__main__':
    main()
