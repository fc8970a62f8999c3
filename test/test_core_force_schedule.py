"""Which force acts when: the core force schedule against a nanosecond-by-nanosecond count."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from delay_lqr_ros.core.force_schedule import (
    acting_durations, delay_ns, delay_window, ForceQueue)
from delay_lqr_ros.core.discretization import DelayError

P = 1_000


def acting_at(releases, t):
    """Return the index of the newest force released by t (None: none yet)."""
    released = [i for i, release in enumerate(releases) if release <= t]
    return max(released) if released else None


def counted_durations(releases, period):
    """Count, instant by instant, how long each force acts within [0, period)."""
    counts = [0] * len(releases)
    for t in range(period):
        i = acting_at(releases, t)
        if i is not None:
            counts[i] += 1
    return counts


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(-2 * P, 2 * P), min_size=1, max_size=6))
def test_acting_durations_equal_an_instant_by_instant_count(releases):
    assert acting_durations(releases, P).tolist() == counted_durations(releases, P)


def test_acting_durations_are_vectorised_over_cases():
    releases = np.array([[-300, 700], [0, P], [-5, -3], [200, 100]])
    expected = [counted_durations(row, P) for row in releases.tolist()]
    assert acting_durations(releases, P).tolist() == expected
    assert expected == [[700, 300], [P, 0], [0, P], [0, 900]]


def segments_of(queue, start):
    return [(duration, force) for duration, force in queue.segments(start, start + P)]


def test_the_queue_switches_at_the_release_instants():
    queue = ForceQueue('zero')
    for release, force in [(-10, 'a'), (2_000, 'b'), (2_250, 'c'), (2_250, 'd'), (3_000, 'e')]:
        queue.push(release, force)
    assert queue.begin(0) == 'a' and queue.last_release == -10
    assert segments_of(queue, 1_000) == [(P, 'a')]
    # 'c' and 'd' are released at the same instant: 'c' never acts.
    assert segments_of(queue, 2_000) == [(250, 'b'), (0, 'c'), (750, 'd')]
    assert segments_of(queue, 3_000) == [(P, 'e')] and len(queue) == 0
    assert queue.acting == 'e' and queue.last_release == 3_000


@settings(max_examples=100, deadline=None)
@given(st.lists(st.integers(0, 5 * P), min_size=0, max_size=8))
def test_the_queue_agrees_with_the_count_sample_by_sample(instants):
    releases = sorted(instants)
    queue = ForceQueue(-1)
    for i, release in enumerate(releases):
        queue.push(release, i)
    for k in range(5):
        start = k * P
        acting = [0] * (len(releases) + 1)   # index 0: the initial force
        for duration, force in queue.segments(start, start + P):
            acting[force + 1] += duration
        relative = [-1] + [release - start for release in releases]  # initial: released before
        assert acting == counted_durations(relative, P)


def test_the_queue_rounds_switches_up_to_its_resolution():
    queue = ForceQueue(0.0, resolution_ns=100)
    queue.push(1_001, 1.0)
    queue.push(1_950, 2.0)
    assert segments_of(queue, 1_000) == [(100, 0.0), (P - 100, 1.0), (0, 2.0)]


def test_the_queue_refuses_a_release_before_the_last_one():
    queue = ForceQueue(0.0)
    queue.push(500, 1.0)
    with pytest.raises(ValueError, match='release_ns: 499 ns is before'):
        queue.push(499, 2.0)
    assert len(queue) == 1


@pytest.mark.parametrize('delay, lag, releases', [
    (0, 0, [0, P]), (P, 1, [0, P]), (1, 1, [1 - P, 1]), (2_500, 3, [-500, 500])])
def test_the_delay_window_under_a_constant_delay(delay, lag, releases):
    got_lag, got = delay_window(delay, P)
    assert got_lag == lag and got.tolist() == releases
    lags, many = delay_window([delay, delay], P)
    assert lags.tolist() == [lag] * 2 and many.tolist() == [releases] * 2
    # U(k - l) acts from the start: U(j) is released at jT + lambda.
    assert lag * P + releases[0] == delay


def test_a_bad_delay_is_refused():
    assert delay_ns(0.0015, 0.002) == 1_500_000
    with pytest.raises(DelayError, match='delay must be a finite number >= 0'):
        delay_ns(-0.001, 0.002)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.integers(0, 5 * P), min_size=0, max_size=8), st.sampled_from([1, 7, 100, P]))
def test_rounded_durations_agree_with_the_rounding_queue(instants, resolution):
    releases = sorted(instants)
    queue = ForceQueue(-1, resolution_ns=resolution)
    for i, release in enumerate(releases):
        queue.push(release, i)
    for k in range(5):
        start = k * P
        acting = [0] * (len(releases) + 1)
        for duration, force in queue.segments(start, start + P):
            acting[force + 1] += duration
        relative = [-P] + [release - start for release in releases]
        assert acting_durations(relative, P, resolution).tolist() == acting
