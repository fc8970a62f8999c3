"""Real-time scheduling and timing, without ROS: plant timeline, release queue, statistics."""

import numpy as np
import pytest

from delay_lqr_ros.nodes.recorder.log import pair_releases, RealtimeLog, runs
from delay_lqr_ros.nodes.schedule import ForceTimeline, ReleaseQueue, RESOLUTION_NS
from delay_lqr_ros.nodes.timing import period_timing, spread

T = 2_000_000
START = 1_700_000_000_000_000_000
MS = 1_000_000


def timeline(timeout=10 * MS, action='zero'):
    return ForceTimeline(1, T, START, timeout, action)


def force(value):
    return np.array([float(value)])


def as_plain(segments):
    return [(duration, float(f[0])) for duration, f in segments]


def test_a_force_acts_from_its_arrival_rounded_up_to_the_resolution():
    line = timeline()
    assert float(line.begin(0)[0]) == 0.0
    line.arrive(START + 700_001, START + 600_000, force(5))
    line.arrive(START + 1_500_000, START + 1_400_000, force(7))
    # 700_001 ns rounds up to the next multiple of the resolution; 1_500_000 is one already.
    first = -(-700_001 // RESOLUTION_NS) * RESOLUTION_NS
    assert as_plain(line.segments(0)) == [
        (first, 0.0), (1_500_000 - first, 5.0), (T - 1_500_000, 7.0)]
    assert float(line.begin(1)[0]) == 7.0
    assert as_plain(line.segments(1)) == [(T, 7.0)]
    assert line.latencies_ns == [100_001, 100_000]


def test_a_force_arriving_after_the_end_of_a_sample_acts_in_the_next():
    line = timeline()
    line.begin(0)
    line.arrive(START + T + 300_000, START + T, force(3))
    assert as_plain(line.segments(0)) == [(T, 0.0)]
    line.begin(1)
    assert as_plain(line.segments(1)) == [(300_000, 0.0), (T - 300_000, 3.0)]


def test_a_force_arriving_exactly_at_a_sample_start_acts_from_it():
    line = timeline()
    line.begin(0)
    line.arrive(START + T, START + T, force(4))
    assert as_plain(line.segments(0)) == [(T, 0.0)]
    assert float(line.begin(1)[0]) == 4.0


def test_an_older_force_after_a_newer_one_is_ignored():
    line = timeline()
    line.begin(0)
    assert line.arrive(START + 500_000, START + 400_000, force(1))
    assert not line.arrive(START + 600_000, START + 300_000, force(9))
    assert line.stale == 1
    assert as_plain(line.segments(0)) == [(500_000, 0.0), (T - 500_000, 1.0)]


def test_the_watchdog_applies_zero_force_and_lifts_when_a_force_arrives():
    line = timeline(timeout=3 * T)
    line.begin(0)
    line.arrive(START + 1_000_000, START + 1_000_000, force(6))
    line.segments(0)
    # Last arrival at 1 ms: the sample starting 3 T = 6 ms after it (at 8 ms, sample 4) trips.
    for k in range(1, 4):
        assert float(line.begin(k)[0]) == 6.0 and not line.tripped
        line.segments(k)
    assert float(line.begin(4)[0]) == 0.0 and line.tripped
    assert line.gaps == [[4, None]]
    assert as_plain(line.segments(4)) == [(T, 0.0)]
    line.begin(5)
    line.arrive(START + 5 * T + 200_000, START + 5 * T + 100_000, force(2))
    assert as_plain(line.segments(5)) == [(200_000, 0.0), (T - 200_000, 2.0)]
    assert line.gaps == [[4, 5]] and not line.tripped


def test_the_watchdog_can_hold_the_last_force():
    line = timeline(timeout=T, action='hold')
    line.begin(0)
    line.arrive(START + 100_000, START, force(-3))
    line.segments(0)
    line.begin(1)        # 1.9 ms after the last arrival: not yet
    line.segments(1)
    assert not line.tripped
    assert float(line.begin(2)[0]) == -3.0   # 3.9 ms after it: held
    assert line.gaps == [[2, None]]


def test_the_watchdog_waits_for_the_first_force():
    line = timeline(timeout=T)
    for k in range(100):
        line.begin(k)
        line.segments(k)
    assert line.gaps == []


def test_an_unknown_watchdog_action_is_refused():
    with pytest.raises(ValueError, match='watchdog_action'):
        timeline(action='brake')


def test_the_release_queue_keeps_order_and_its_bound():
    queue = ReleaseQueue(3)
    assert queue.push(10, 'a') and queue.push(30, 'b')
    assert queue.push(20, 'c')          # would overtake 'b': released with it
    assert not queue.push(40, 'd')      # full
    assert queue.dropped == 1 and len(queue) == 3
    assert queue.next_release == 10
    assert queue.due(9) == []
    assert queue.due(10) == ['a']
    assert queue.next_release == 30
    assert queue.due(100) == ['b', 'c']
    assert queue.next_release is None


def test_spread_and_period_timing_match_a_hand_count():
    # Published at 0, 2, 4.5 (late), 6.5, 8 and 12 ms (a missed tick at 10 ms).
    published = [START + t for t in (0, T, 4_500_000, 6_500_000, 8 * MS, 12 * MS)]
    timing = period_timing(published, T)
    deviations = [0, 500_000, 0, 500_000, 2 * MS]   # |period - T|
    assert timing['period_jitter_s']['max_s'] == pytest.approx(2e-3)
    assert timing['period_jitter_s']['p50_s'] == pytest.approx(np.median(deviations) / 1e9)
    assert timing['period_jitter_s']['count'] == 5
    assert timing['late_samples'] == 1          # the 4 ms period > 1.5 T
    assert timing['lateness_s']['max_s'] == pytest.approx(2e-3)   # sample 5 at 12 ms, not 10
    assert timing['lateness_s']['p50_s'] == pytest.approx(0.25e-3)
    assert spread([]) == {'count': 0, 'p50_s': None, 'p99_s': None, 'max_s': None}


def test_applied_forces_are_paired_with_the_commands_they_forward():
    commands = [(0, force(1)), (T, force(2)), (2 * T, force(3)), (3 * T, force(4))]
    # The recorder missed the release of 2; the others were released after 5, 6 and 7 ms.
    applied = [(5 * MS, force(1)), (2 * T + 6 * MS, force(3)), (3 * T + 7 * MS, force(4))]
    assert pair_releases(commands, applied) == [(0, 0), (2, 1), (3, 2)]


def test_runs_of_consecutive_samples():
    assert runs([]) == []
    assert runs([3, 4, 5, 9, 11, 12]) == [[3, 5], [9, 9], [11, 12]]


def make_log(samples, commanded):
    log = RealtimeLog(1, 1, T)
    for k in range(samples):
        log.add('state', START + k * T, np.array([0.1 * k, 0.0]))
        log.add('accel', START + k * T, np.array([k + 0.5]))
        log.add('ground', START + k * T, -1.0 * k)
        if k in commanded:
            log.add('command', START + k * T, force(10 * k))
            log.add('applied', START + k * T + 3 * MS, force(10 * k))
    return log


def test_the_realtime_log_is_episode_relative_with_command_gaps():
    commanded = [0, 1, 2, 6, 7]
    latencies = [100_000 * (i + 1) for i in range(len(commanded))]
    result = make_log(8, commanded).result(
        8, realtime={'start_ns': START, 'arrival_latencies_ns': latencies})
    np.testing.assert_array_equal(result.time, np.arange(8) * 0.002)
    np.testing.assert_array_equal(result.drift[:, 0], 0.1 * np.arange(8))
    expected = [10.0 * k if k in commanded else 0.0 for k in range(8)]
    np.testing.assert_array_equal(result.command[:, 0], expected)
    # Force released 3 ms = 1.5 T after U(k): U(k) acts from sample k + 2 on.
    acting = [0.0, 0.0, 0.0, 10.0, 20.0, 20.0, 20.0, 20.0]
    np.testing.assert_array_equal(result.applied[:, 0], acting)
    assert result.realtime['command_gaps'] == [[3, 5]]
    assert result.realtime['command_to_release_s']['max_s'] == pytest.approx(0.003)
    assert result.realtime['command_to_release_s']['count'] == len(commanded)
    assert result.summary()['realtime']['start_ns'] == START
    assert 'arrival_latencies_ns' not in result.realtime
    # Command-to-arrival: 3 ms to the release, then the plant's latency of that arrival.
    arrived = np.full(8, np.nan)
    arrived[commanded] = [0.003 + latency / 1e9 for latency in latencies]
    np.testing.assert_allclose(result.applied_delay, arrived, rtol=0, atol=1e-15)
    assert result.realtime['command_to_arrival_s']['max_s'] == pytest.approx(0.0035)


def test_a_real_time_sample_off_its_instant_is_a_gap():
    log = make_log(3, [0, 1, 2])
    log.add('state', START + 3 * T + 1, np.array([0.0, 0.0]))
    log.add('accel', START + 3 * T, np.array([0.0]))
    log.add('ground', START + 3 * T, 0.0)
    result = log.result(4, realtime={'start_ns': START})
    assert result.gaps == {'state': [[3, 3]]} and not result.complete
    assert np.isnan(result.drift[3]).all()
    # A missing command is no gap of the recording: the plant had none to apply (zero).
    assert result.realtime['command_gaps'] == [[3, 3]]
    assert result.realtime['command_gap_samples'] == 1
