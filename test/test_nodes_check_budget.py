"""The token bucket of a real-time node's parameter handling, on a clock the test sets."""

import pytest

from delay_lqr_ros.nodes.common.check_budget import CheckBudget


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_a_burst_passes_then_the_share_refills_it():
    clock = Clock()
    budget = CheckBudget(share=0.05, burst=0.025, clock=clock)
    for _ in range(5):                   # five 5 ms checks: the burst
        assert budget.refusal() == ''
        budget.charge(0.005)
    reason = budget.refusal()
    # Empty: the next 5 ms of handling come back after 0.005 / 0.05 = 100 ms of wall time.
    assert reason.startswith('not handled') and '5%' in reason and 'in 0 ms' in reason
    budget.charge(0.005)                 # a request already under way when it emptied
    reason = budget.refusal()
    assert 'try again in 100 ms' in reason and budget.refused == 2
    clock.now += 0.0999
    assert budget.refusal() != ''
    clock.now += 0.0002
    assert budget.refusal() == ''


def test_the_long_run_share_is_the_refill_rate():
    clock = Clock()
    budget = CheckBudget(share=0.05, burst=0.025, clock=clock)
    spent = 0.0
    for _ in range(100_000):             # a request every 5 ms, each costing 3 ms if handled
        clock.now += 0.005
        if not budget.refusal():
            budget.charge(0.003)
            spent += 0.003
    assert spent / 500.0 == pytest.approx(0.05, abs=0.025 / 500.0 + 0.003 / 500.0)


def test_nothing_is_refused_while_no_loop_runs():
    clock = Clock()
    running = [False]
    budget = CheckBudget(share=0.05, burst=0.025, applies=lambda: running[0], clock=clock)
    budget.charge(1.0)
    assert budget.refusal() == ''
    running[0] = True
    # What was handled before the loop was free: the loop starts with the whole burst.
    assert budget.refusal() == ''
    budget.charge(0.030)
    assert budget.refusal() != '' and budget.refused == 1
