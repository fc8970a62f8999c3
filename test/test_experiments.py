"""The paper's experiments: Table 1 against direct simulations, the sweeps' stability claims."""

import math

import numpy as np
import pytest

from conftest import reference_peaks
from delay_lqr_ros import experiments, figures
from delay_lqr_ros.core.lqr import design_gain
from delay_lqr_ros.core.simulation import simulate
from delay_lqr_ros.core.stability import delay_margin, spectral_radius

T = 0.002


@pytest.fixture(scope='module')
def table(setup):
    return {row.case: row for row in experiments.table1(setup, engine='core')}


def test_table_has_the_papers_columns_in_order(table):
    assert list(table) == ['no control', 'DLQR', 'lambda 0.16 s', 'lambda 0.2 s',
                           'lambda 0.159 s', 'lambda 0.199 s', 'DLQR*']
    for row in table.values():
        assert row.paper is experiments.PAPER_TABLE1[row.case]
        assert len(row.paper['drift_cm']) == len(row.paper['accel_cm_s2']) == 3


@pytest.mark.parametrize('case, design_delay, delay', [
    ('no control', None, 0.0), ('DLQR', 0.0, 0.0), ('lambda 0.16 s', 0.16, 0.16),
    ('lambda 0.2 s', 0.2, 0.2), ('lambda 0.159 s', 0.159, 0.159),
    ('lambda 0.199 s', 0.199, 0.199)])
def test_table_rows_equal_direct_simulations(setup, ground, table, case, design_delay, delay):
    row = table[case]
    assert (row.design_delay, row.delay) == (design_delay, delay)
    assert row.peaks == reference_peaks(setup, design_delay, delay)


# The paper's Table 1 ("Maximum response quantities (x: cm, x'': cm/s^2)", section 6), copied
# from the paper, not from experiments.PAPER_TABLE1: story 1..3 peak interstory drift [cm],
# story 1..3 peak absolute floor acceleration [cm/s^2], and the peak force U [N] in the
# table's header (none for no control).  Columns (2)-(3), (4)-(5), (6)-(7), (8)-(9),
# (10)-(11), (12)-(13), (14)-(15).
PRINTED_TABLE1 = {
    'no control': ([1.37, 1.04, 0.61], [323, 487, 599], None),
    'DLQR': ([0.10, 0.37, 0.25], [150, 192, 246], 3920),
    'lambda 0.16 s': ([0.49, 0.52, 0.30], [164, 231, 297], 4299),
    'lambda 0.2 s': ([0.51, 0.46, 0.28], [362, 218, 278], 3804),
    'lambda 0.159 s': ([0.49, 0.52, 0.31], [166, 232, 300], 4297),
    'lambda 0.199 s': ([0.51, 0.46, 0.28], [366, 220, 279], 3817),
    'DLQR*': ([0.10, 0.38, 0.26], [143, 200, 257], 3804),
}
# Story-1 accelerations at lambda = 0.2 / 0.199 s: printed 362 / 366 cm/s^2, above the
# uncontrolled 323 that every controller here reduces; left out as a probable misprint (see
# docs/reproducing.md).
LEFT_OUT = {('lambda 0.2 s', 'accel', 1), ('lambda 0.199 s', 'accel', 1)}


def table1_deviations(table):
    """Return {(case, quantity, story): ours / printed - 1} over the printed cells."""
    deviations = {}
    for case, (drift, accel, force) in PRINTED_TABLE1.items():
        peaks = table[case].peaks
        for story in range(3):
            deviations[case, 'drift', story + 1] = 100 * peaks['drift_m'][story] / drift[story]
            deviations[case, 'accel', story + 1] = (100 * peaks['accel_m_s2'][story]
                                                    / accel[story])
        if force is not None:
            deviations[case, 'force', 0] = peaks['force_N'] / force
    return {cell: ratio - 1 for cell, ratio in deviations.items()}


def test_table1_matches_the_papers_printed_values(table):
    deviations = table1_deviations(table)
    assert len(deviations) == 7 * 6 + 6
    kept = {cell: abs(dev) for cell, dev in deviations.items() if cell not in LEFT_OUT}
    assert len(kept) == 46
    assert np.mean(list(kept.values())) <= 0.05
    worst = max(kept, key=kept.get)
    assert kept[worst] <= 0.10, (worst, kept[worst])


def test_table1_story_1_accelerations_left_out_are_far_off(table):
    # The two cells left out are not within the bounds: the exclusion is not hiding a match.
    deviations = table1_deviations(table)
    assert all(deviations[cell] < -0.5 for cell in LEFT_OUT)


def test_dlqr_star_has_the_peak_force_of_the_02_s_run(setup, ground, table):
    star = table['DLQR*']
    target = table['lambda 0.2 s'].peaks['force_N']
    assert star.peaks['force_N'] == pytest.approx(target, rel=1e-6)
    assert star.peaks == reference_peaks(setup, 0.0, 0.0, R=star.r)
    # A weaker controller than DLQR: the plain DLQR force is higher than the target.
    assert table['DLQR'].peaks['force_N'] > target and star.r[0, 0] > setup.R[0, 0]


def test_fractional_and_whole_period_designs_perform_alike(table):
    # Paper sect. 6: lambda = 0.2 vs 0.199 s and 0.16 vs 0.159 s give close control efficiency.
    for whole, fractional in (('lambda 0.2 s', 'lambda 0.199 s'),
                              ('lambda 0.16 s', 'lambda 0.159 s')):
        a, b = table[whole].peaks, table[fractional].peaks
        np.testing.assert_allclose(a['drift_m'], b['drift_m'], rtol=0.03)
        np.testing.assert_allclose(a['accel_m_s2'], b['accel_m_s2'], rtol=0.03)
        assert a['force_N'] == pytest.approx(b['force_N'], rel=0.03)


def test_compensated_designs_stable_for_all_201_delays_up_to_04_s(setup, ground):
    delays = figures.sweep_delays(*figures.MATCHED_SWEEP)
    assert len(delays) == 201 and delays[-1] == pytest.approx(0.4)
    runs = figures.delay_sweep(setup, delays, matched=True)
    assert all(run['stable'] for run in runs)
    uncontrolled = reference_peaks(setup, None, 0.0)
    # Every compensated run reduces the first-story drift of the uncontrolled building.
    assert max(run['drift_m'][0] for run in runs) < uncontrolled['drift_m'][0]
    at_02 = runs[int(np.argmin(np.abs(delays - 0.2)))]
    direct = reference_peaks(setup, 0.2, 0.2)
    for key in ('drift_m', 'accel_m_s2', 'force_N'):
        np.testing.assert_allclose(at_02[key], direct[key], rtol=1e-9)


def test_no_delay_design_unstable_from_0006_s_on(setup):
    delays = figures.sweep_delays(*figures.FIXED_SWEEP)
    runs = figures.delay_sweep(setup.with_changes(design_delay=0.0), delays, matched=False)
    stable = np.array([run['stable'] for run in runs])
    assert not stable[delays >= 0.006 - 1e-12].any()
    assert stable[0]
    margin = figures.design_margin(setup)
    assert margin == delay_margin(setup.building, T, design_gain(setup.building, T, setup.Q,
                                                                 setup.R, 0.0))
    np.testing.assert_array_equal(stable, delays < margin)


def test_fractional_sweep_delays():
    delays = figures.sweep_delays(0.0, 0.4, 201, fractional=0.001, sample_period=T)
    # lambda = l T - 0.001 s for l = 1..200; the negative first one is left out.
    np.testing.assert_allclose(delays, np.arange(1, 201) * T - 0.001, atol=1e-15)
    assert 0.199 == pytest.approx(delays[99])


@pytest.mark.parametrize('arguments, message', [
    ((0.1, 0.0, 5), 'expected delays 0 <= from <= to'),
    ((-0.1, 0.0, 5), 'expected delays 0 <= from <= to'),
    ((0.0, 0.1, 0), 'whole number of delays >= 1'),
    ((0.0, 0.1, 2.5), 'whole number of delays >= 1'),
    ((0.0, 0.0, 1, 0.001), 'is negative'),
])
def test_bad_sweeps_are_refused(arguments, message):
    with pytest.raises(experiments.ExperimentError, match=message):
        figures.sweep_delays(*arguments, sample_period=T)


def test_fractional_part_must_be_below_one_period():
    with pytest.raises(experiments.ExperimentError, match='0 <= mbar < T = 0.002 s'):
        figures.sweep_delays(0.0, 0.4, 3, fractional=0.002, sample_period=T)


@pytest.mark.parametrize('target, message', [
    (1e-6, r'force stays above it for R from the given R to e\^\+2 times it'),
    (1e6, r'force stays below it for R from the given R to e\^-2 times it')])
def test_tune_r_reports_an_unreachable_force(setup, target, message):
    short = setup.with_changes(duration=0.2)
    with pytest.raises(experiments.ExperimentError, match=message):
        experiments.tune_r(short, target, bracket_steps=2)


def test_time_histories_compare_equal_force_runs(setup, ground):
    runs = figures.time_histories(setup.with_changes(duration=4.0), delay=0.2)
    assert [name for name, _, _ in runs] == ['no_control', 'dlqr', 'compensated']
    forces = [run.peaks()['force_N'] for _, _, run in runs]
    assert forces[0] == 0 and forces[1] == pytest.approx(forces[2], rel=1e-6)
    compensated = runs[2][2]
    short = ground[:2001]
    design = design_gain(setup.building, T, setup.Q, setup.R, 0.2)
    np.testing.assert_array_equal(compensated.drift,
                                  simulate(setup.building, T, short, design, 0.2).drift)
    plain = figures.time_histories(setup.with_changes(duration=4.0), 0.2, tuned=False)
    np.testing.assert_array_equal(
        plain[1][2].command, simulate(setup.building, T, short, design_gain(
            setup.building, T, setup.Q, setup.R, 0.0), 0.0).command)


def test_stability_map_is_spectral_radius_and_margin(setup):
    designs, actuals = np.array([0.0, 0.004]), np.array([0.0, 0.003, 0.0045, 0.006])
    radius, margin = figures.stability_map(setup, designs, actuals)
    assert radius.shape == (2, 4) and margin.shape == (2,)
    for i, d in enumerate(designs):
        design = design_gain(setup.building, T, setup.Q, setup.R, d)
        for j, x in enumerate(actuals):
            assert radius[i, j] == spectral_radius(setup.building, T, design, x)
        assert margin[i] == delay_margin(setup.building, T, design)
        assert math.isfinite(margin[i]) and margin[i] > d
