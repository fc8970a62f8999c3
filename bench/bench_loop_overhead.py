"""What the EventsExecutor and the clock cost a real-time sample, per call, before and after.

Prints one table, best of ``--repeat`` timings of ``--calls`` calls each, on this thread:

- ``inspect.signature`` of a timer callback, which the EventsExecutor calls at every timer call:
  of a bound method (the nodes' timers before), and of the same method through
  ``nodes.common.executor.timer_callback`` (its signature cached);
- reading the wall clock: ``Clock(SYSTEM_TIME).now().nanoseconds`` (before) and
  ``nodes.common.wall_clock.now_ns`` (``time.time_ns``: the same clock);
- one BLAS thread for a block: threadpoolctl's ``threadpool_limits`` (before: it reads the
  loaded libraries each time) and ``core.blas.blas_single_threaded`` (they are found once);
- the controller's check of a ``q`` change (``check_controller``, what each request of a
  parameter storm costs the loop; it opens a BLAS block of its own): an invalid ``q`` (all
  -1) and a valid one (times 1.01, its design cached).

The slow calls run ``--calls`` / 200 times a timing.

    python bench/bench_loop_overhead.py [--calls N] [--repeat R]
"""

import argparse
import inspect
import os
import timeit

from rclpy.clock import Clock, ClockType
from threadpoolctl import threadpool_limits

from delay_lqr_ros.core.blas import blas_single_threaded
from delay_lqr_ros.core.config import load_setup
from delay_lqr_ros.nodes.common.executor import timer_callback
from delay_lqr_ros.nodes.common.specs import defaults
from delay_lqr_ros.nodes.common.wall_clock import now_ns
from delay_lqr_ros.nodes.controller.params import check_controller, CONTROLLER_SPECS


class _Node:
    def tick(self):
        """Stand for a node's timer callback."""


def _one_thread_before():
    threadpool_limits(limits=1, user_api='blas').restore_original_limits()


def _one_thread_now():
    with blas_single_threaded():
        pass


def _q_checks():
    """Return calls checking an invalid and a valid change of the controller's q."""
    values = defaults(CONTROLLER_SPECS, load_setup())
    invalid = {**values, 'q': [-1.0] * len(values['q'])}
    valid = {**values, 'q': [1.01 * x for x in values['q']]}
    check_controller(dict(valid))   # its design cached, as in a storm of toggles

    def check_invalid():
        try:
            check_controller(dict(invalid))
        except ValueError:
            pass
    return check_invalid, lambda: check_controller(dict(valid))


def main():
    """Time the calls and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--calls', type=int, default=20000, help='calls per timing (20000)')
    parser.add_argument('--repeat', type=int, default=5, help='timings, best taken (5)')
    args = parser.parse_args()
    node = _Node()
    wrapped = timer_callback(node.tick)
    clock = Clock(clock_type=ClockType.SYSTEM_TIME)
    check_invalid, check_valid = _q_checks()
    slow = max(args.calls // 200, 1)
    rows = [
        ('timer callback signature', 'bound method', lambda: inspect.signature(node.tick),
         args.calls),
        ('timer callback signature', 'timer_callback', lambda: inspect.signature(wrapped),
         args.calls),
        ('wall clock', 'Clock.now().nanoseconds', lambda: clock.now().nanoseconds,
         args.calls),
        ('wall clock', 'wall_clock.now_ns', now_ns, args.calls),
        ('one BLAS thread for a block', 'threadpool_limits (before)', _one_thread_before, slow),
        ('one BLAS thread for a block', 'blas_single_threaded', _one_thread_now, slow),
        ('check of a q change', 'invalid q', check_invalid, slow),
        ('check of a q change', 'valid q, design cached', check_valid, slow),
    ]
    print(f'per call, best of {args.repeat} x {args.calls:,} calls, '
          f'load average {os.getloadavg()[0]:.1f}')
    print('| what | how | per call [us] |')
    print('|---|---|---|')
    for what, how, call, calls in rows:
        best = min(timeit.repeat(call, number=calls, repeat=args.repeat)) / calls
        print(f'| {what} | {how} | {1e6 * best:.2f} |')


if __name__ == '__main__':
    main()
