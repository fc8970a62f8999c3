"""The goals of issue 21 on the paper's set-up (El Centro at 0.12 g), in short episodes.

The full 8 s episodes are in ``bench/bench_adaptive.py``; docs/adaptive.md quotes its tables,
and the last test here recomputes some of its rows and finds them in the page.  The accuracy
goal (within T / 10 one second into strong motion) is in test_core_delay_estimation.py.
"""

import importlib.util
import pathlib

import numpy as np
import pytest

from delay_lqr_ros.core.adaptive import adaptive_law
from delay_lqr_ros.core.adaptive_simulation import simulate_delay_profile
from delay_lqr_ros.core.config import load_setup
from delay_lqr_ros.core.delay_profile import DelayProfile
from delay_lqr_ros.core.ground_motion import episode_ground
from delay_lqr_ros.core.lqr import design_gain
from delay_lqr_ros.core.stability import spectral_radius

ROOT = pathlib.Path(__file__).resolve().parents[1]
SETUP = load_setup()
T = SETUP.sample_period
BUILDING = SETUP.building


def design(delay):
    return design_gain(BUILDING, T, SETUP.Q, SETUP.R, delay)


def ground(duration):
    return episode_ground(SETUP.record, SETUP.pga_g, duration, T)


def peaks(run):
    return np.array(run.result.peaks()['drift_m'])


def test_a_step_breaks_the_fixed_design_and_the_adaptive_law_follows_it():
    acceleration = ground(5.0)
    profile = DelayProfile.step(0.020, 0.024, 3.0)
    # The fixed design is unstable under 0.024 s (eigenvalues), and its run diverges.
    assert spectral_radius(BUILDING, T, design(0.020), 0.024) > 1.05
    fixed = simulate_delay_profile(BUILDING, T, acceleration, design(0.020), profile)
    assert fixed.result.diverged_at is not None and fixed.result.diverged_at * T > 3.0
    law = adaptive_law(BUILDING, T, SETUP.Q, SETUP.R, 0.020, 0.05)
    adaptive = simulate_delay_profile(BUILDING, T, acceleration, law.design, profile, law)
    assert adaptive.result.diverged_at is None and adaptive.result.stable
    assert adaptive.switches and abs(adaptive.switches[-1].new_delay - 0.024) < T / 10
    matched = simulate_delay_profile(BUILDING, T, acceleration, design(0.024),
                                     DelayProfile.constant(0.024))
    np.testing.assert_array_less(np.abs(peaks(adaptive) / peaks(matched) - 1), 0.10)


def test_a_ramp_the_fixed_design_cannot_follow_leaves_the_adaptive_law_stable():
    # The rate of the bench's 0.2 -> 0.3 s over the 8 s episode (12.5 ms/s), in 4 s.
    duration = 4.0
    acceleration = ground(duration)
    profile = DelayProfile.ramp(0.2, 0.25, 0.0, duration)
    fixed = simulate_delay_profile(BUILDING, T, acceleration, design(0.2), profile)
    assert not fixed.result.stable and fixed.result.spectral_radius > 1
    law = adaptive_law(BUILDING, T, SETUP.Q, SETUP.R, 0.2, 0.35)
    adaptive = simulate_delay_profile(BUILDING, T, acceleration, law.design, profile, law)
    assert adaptive.result.diverged_at is None and adaptive.result.stable
    assert abs(adaptive.design_delay[-1] - 0.25) < 0.002
    assert np.max(peaks(adaptive)) < 0.01


@pytest.mark.parametrize('delay', [0.02, 0.2])
def test_a_matched_design_is_not_made_worse(delay):
    acceleration = ground(4.0)
    profile = DelayProfile.constant(delay)
    fixed = simulate_delay_profile(BUILDING, T, acceleration, design(delay), profile)
    law = adaptive_law(BUILDING, T, SETUP.Q, SETUP.R, delay, 2 * delay)
    adaptive = simulate_delay_profile(BUILDING, T, acceleration, law.design, profile, law)
    np.testing.assert_array_less(np.abs(peaks(adaptive) / peaks(fixed) - 1), 0.005)
    # The estimate stayed with the design: within the threshold.
    confident = adaptive.confidence >= 0.5
    assert np.max(np.abs(adaptive.estimate[confident] - delay)) < law.settings.threshold


def bench_adaptive():
    """Return bench/bench_adaptive.py as a module (the script the docs quote)."""
    spec = importlib.util.spec_from_file_location('bench_adaptive',
                                                  ROOT / 'bench' / 'bench_adaptive.py')
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench


def test_docs_quote_the_bench_script():
    bench = bench_adaptive()
    page = (ROOT / 'docs' / 'adaptive.md').read_text(encoding='utf-8')
    noisy = [bench.accuracy_row(0.2031, 0.200, 0.3, 8.0, bench.DEFAULT_ACCEL_RMS, memory)[0]
             for memory in (bench.MEMORY, 0.0)]
    rows = [bench.accuracy_row(0.0213, 0.020, 0.05, 8.0)[0],
            bench.accuracy_row(0.0213, 0.020, 0.05, 8.0, 0.001)[0],
            bench.accuracy_row(0.0213, 0.020, 0.05, 8.0, bench.DEFAULT_ACCEL_RMS)[0],
            *noisy,
            bench.window_information_row(0.0213, 0.020, 0.05, 8.0, bench.DEFAULT_ACCEL_RMS),
            # At the benchmark's level the short delay is found 1.25 s into strong motion,
            # with the default memory and one as long as the episode.
            *(bench.accuracy_row(0.0213, 0.020, 0.05, 8.0, bench.REALISTIC_ACCEL_RMS, memory)[0]
              for memory in (bench.MEMORY, bench.LONG_MEMORY))]
    for row in rows:
        assert row in page
    # 'Within T/4 from 2.15 s (0.2031 s) ... 0.74 s after the onset': with the bank; each
    # window alone never (8.00 s).
    onset = bench.strong_motion_onset(bench.ground(8.0))
    within = [float(row.strip('|').split('|')[-1]) for row in noisy]
    assert within[0] - onset < 1.0 and within[1] == 8.0


def test_docs_quote_the_step_the_ramp_and_the_matched_delay():
    """The profile tables of the bench script, with noise on what the estimator reads too."""
    bench = bench_adaptive()
    page = (ROOT / 'docs' / 'adaptive.md').read_text(encoding='utf-8')
    for row in (bench.matched_row(0.02, 8.0), *bench.step_rows(8.0, noises=bench.PROFILE_NOISES),
                *bench.ramp_rows(8.0, noises=bench.PROFILE_NOISES)):
        assert row in page


def test_docs_quote_what_the_accelerations_can_tell():
    bench = bench_adaptive()
    page = (ROOT / 'docs' / 'adaptive.md').read_text(encoding='utf-8')
    for true, initial, largest in ((0.0213, 0.020, 0.05), (0.2031, 0.200, 0.3)):
        row = bench.information_row(true, initial, largest, 8.0, bench.REALISTIC_ACCEL_RMS)
        assert row in page
        # 'the bound is 0.080 T and 0.126 T there, below T/4', and the estimator's own
        # standard error above the grid step its confidence asks for.
        cells = [float(c) for c in row.strip('|').split('|')[2:]]
        assert cells[0] < 0.25 and cells[0] < cells[2] and cells[2] > 0.1


def test_docs_quote_the_noise_seeds_of_the_long_delay():
    bench = bench_adaptive()
    row = bench.seed_spread_row(0.2031, 0.200, 0.3, 8.0)
    assert row in (ROOT / 'docs' / 'adaptive.md').read_text(encoding='utf-8')
    # '0.76-0.97 s' after the onset over the seeds: the goal (under 1 s) in every seed, and
    # from then on within T/4.  (1.51 s in seed 5 while the bank's band could not move up
    # past a whole period: test_core_delay_bank's band tests.)
    cells = [c.strip() for c in row.strip('|').split('|')]
    latest = float(cells[5].split(' - ')[1])
    assert latest < 1.0 and float(cells[6]) < 0.25


def test_docs_quote_the_fast_drift_the_law_follows():
    bench = bench_adaptive()
    page = (ROOT / 'docs' / 'adaptive.md').read_text(encoding='utf-8')
    for noise, behind in ((0.0, 1.0), (bench.DEFAULT_ACCEL_RMS, 1.0)):
        row = bench.drift_row(0.02, 5.0, noise)
        assert row in page
        # 'the law stays stable and ends 0.6 ms behind' (0.7 ms under noise).
        cells = [c.strip() for c in row.strip('|').split('|')]
        assert cells[3] == 'yes' and float(cells[4]) < 1 and float(cells[8]) < behind
