"""Studies of a delay that changes (delay_step, delay_drift) and of the adaptive method."""

import json

import numpy as np
import pytest

from delay_lqr_ros.core.adaptive import adaptive_law
from delay_lqr_ros.core.adaptive_simulation import simulate_delay_profile
from delay_lqr_ros.core.config import load_setup
from delay_lqr_ros.core.delay_profile import DelayProfile
from delay_lqr_ros.core.estimator import DelayAwareEstimator
from delay_lqr_ros.core.ground_motion import episode_ground
from delay_lqr_ros.core.lqr import design_gain
from delay_lqr_ros.core.sensors import SensorNoise, Sensors
from delay_lqr_ros.study.cases import expand
from delay_lqr_ros.study.methods import sensor_seed, STUDY_METHODS
from delay_lqr_ros.study.spec import parse_spec, SpecError
from study_runs import run_spec

SETUP = load_setup()
T = SETUP.sample_period


@pytest.mark.parametrize('text, message', [
    ('factors: {delay_step: 0.001, delay_drift: 0.01}',
     'factors.delay_drift: give delay_step or delay_drift'),
    ('factors: {delay_drift: 2.0}', 'factors.delay_drift: expected a value in [-1, 1], got 2'),
    ('factors: {delay_step: -20}', 'factors.delay_step: expected a value in [-10, 10], got -20'),
    ('duration: 2\nfactors: {design_delay: 0.02, delay_step: -0.03}',
     'factors.delay_step: an actual delay of 0.02 s changed by -0.03 ends at a negative delay'),
    ('duration: 2\nchange_at: 1\nfactors: {design_delay: 0.02, delay_drift: -0.05}',
     'factors.delay_drift: an actual delay of 0.02 s changed by -0.05 ends at a negative'),
    ('duration: 2\nchange_at: 3\nfactors: {delay_step: 0.001}',
     'change_at: expected a time within the episode [0, 2] s, got 3 s'),
    ('change_at: -1\nfactors: {}', 'change_at: expected a value in [0, 3600], got -1'),
    ('adaptive_margin: 0\nfactors: {}', 'adaptive_margin: expected a value > 0, got 0'),
    ('duration: 2\nfactors: {delay_step: 0.001, delay_jitter: [0, 0.001]}',
     'factors.delay_step: a study whose delay changes has no jitter'),
    ('duration: 2\nsampling: monte_carlo\nsamples: 50\n'
     'factors: {delay_step: [0, 0.001], delay_jitter: [0, 0.001]}',
     'factors.delay_step: a study whose delay changes has no jitter'),
    ('duration: 2\nmethods: [adaptive]\nfactors: {delay_jitter: 0.001}',
     'methods: adaptive runs without jitter'),
    ('duration: 2\nmethods: [augmented, adaptive-lqg]\nfactors: {delay_jitter: 0.001}',
     'methods: adaptive-lqg runs without jitter'),
])
def test_changing_delays_and_adaptive_specs_are_refused_naming_the_field(text, message):
    with pytest.raises(SpecError) as error:
        expand(parse_spec(text, 'my.yaml'))
    assert '\n' not in str(error.value) and str(error.value).startswith(f'my.yaml: {message}')


def test_a_spec_without_methods_leaves_the_adaptive_method_out():
    assert 'adaptive' in STUDY_METHODS
    assert 'adaptive' not in parse_spec('factors: {}').methods


def test_fixed_designs_under_steps_and_drifts_are_the_reference_per_case():
    pytest.importorskip('pyarrow')   # the study extra, for the summary
    from delay_lqr_ros.study.summary import summarise

    ground = episode_ground(SETUP.record, SETUP.pga_g, 2.0, T)
    for factor, levels, profile in (
            ('delay_step', '[0.0013, -0.0021]',
             lambda d, x: DelayProfile.step(d, d + x, 0.5)),
            ('delay_drift', '[0.004, -0.003]',
             lambda d, x: DelayProfile.ramp(d, d + 1.5 * x, 0.5, 2.0))):
        rows = run_spec(f'duration: 2\nchange_at: 0.5\nmethods: [augmented, none]\n'
                        f'factors: {{design_delay: [0.02, 0.2], {factor}: {levels}}}')
        assert len(rows) == 8
        for row in rows:
            design = design_gain(SETUP.building, T, SETUP.Q, SETUP.R,
                                 row['design_delay'] if row['method'] == 'augmented' else 0.0)
            run = simulate_delay_profile(SETUP.building, T, ground, design,
                                         profile(row['delay'], row[factor]))
            peaks = run.result.peaks()
            np.testing.assert_allclose(row['drift_m'], peaks['drift_m'], rtol=1e-9)
            np.testing.assert_allclose(row['accel_m_s2'], peaks['accel_m_s2'], rtol=1e-9)
            assert row['peak_command_N'] == pytest.approx(peaks['force_N'], rel=1e-9)
            assert row['stable'] == peaks['stable']
            assert row['spectral_radius'] == pytest.approx(run.result.spectral_radius, rel=1e-12)
            assert row['switches'] == 0 and row['last_design_delay'] == design.delay
        summary = summarise({k: np.array([row[k] for row in rows], dtype=object)
                             if k in ('method', 'motion') else np.array([row[k] for row in rows])
                             for k in rows[0] if not isinstance(rows[0][k], list)})
        rows_of = {(r[1], r[2]): r for r in summary if r[0] == factor}
        assert sorted({level for level, _ in rows_of}) == sorted(json.loads(levels))
        assert rows_of[json.loads(levels)[0], 'none'][3] == 2  # cases: two design delays


def test_the_adaptive_method_follows_a_step_that_breaks_the_fixed_design():
    rows = run_spec('duration: 2.5\nchange_at: 0.5\nadaptive_margin: 0.008\n'
                    'methods: [augmented, adaptive]\n'
                    'factors: {design_delay: 0.02, delay_step: 0.004}')
    fixed, adaptive = rows
    # The reference adaptive run of the same case, built here from the core.
    ground = episode_ground(SETUP.record, SETUP.pga_g, 2.5, T)
    law = adaptive_law(SETUP.building, T, SETUP.Q, SETUP.R, 0.02, 0.028)
    run = simulate_delay_profile(SETUP.building, T, ground, law.design,
                                 DelayProfile.step(0.02, 0.024, 0.5), law)
    np.testing.assert_allclose(adaptive['drift_m'], run.result.peaks()['drift_m'], rtol=1e-12)
    assert adaptive['switches'] == len(run.switches) == 1
    assert adaptive['last_design_delay'] == pytest.approx(0.024, abs=law.settings.threshold)
    assert adaptive['stable'] and not adaptive['diverged']
    assert fixed['diverged'] and not fixed['stable']
    # Matched to 0.024 s throughout, a fixed design's peaks are close to the adaptive one's.
    matched = simulate_delay_profile(SETUP.building, T, ground,
                                     design_gain(SETUP.building, T, SETUP.Q, SETUP.R, 0.024),
                                     DelayProfile.step(0.02, 0.024, 0.5)).result.peaks()
    assert np.max(np.array(adaptive['drift_m']) / matched['drift_m']) < 1.1


def test_an_adaptive_case_reads_the_noise_of_its_factors():
    rows = run_spec('duration: 1.5\nchange_at: 0.5\nadaptive_margin: 0.008\nseed: 3\n'
                    'methods: [adaptive]\nfactors: {design_delay: 0.02, delay_step: 0.004, '
                    'floor_noise_rms: [0.0, 0.0294], ground_noise_rms: 0.05}')
    noisy = {row['floor_noise_rms']: row for row in rows}
    ground = episode_ground(SETUP.record, SETUP.pga_g, 1.5, T)
    profile = DelayProfile.step(0.02, 0.024, 0.5)
    for floor_rms, row in noisy.items():
        # The reference: the core's run, its estimator reading the same seeded noise.
        sensors = Sensors(SETUP.building, floor_rms=floor_rms, ground_rms=0.05)
        options = {'ground_noise': 0.05, **({'accel_noise': floor_rms} if floor_rms else {})}
        law = adaptive_law(SETUP.building, T, SETUP.Q, SETUP.R, 0.02, 0.028, estimator=options)
        run = simulate_delay_profile(
            SETUP.building, T, ground, law.design, profile, law,
            noise=SensorNoise(sensors, sensor_seed(3, row['scenario'])))
        np.testing.assert_allclose(row['drift_m'], run.result.peaks()['drift_m'], rtol=1e-12)
        assert row['switches'] == len(run.switches)
        assert row['last_design_delay'] == law.design.delay
    # Without noise on any accelerometer the run is another one.
    exact = adaptive_law(SETUP.building, T, SETUP.Q, SETUP.R, 0.02, 0.028)
    clean = simulate_delay_profile(SETUP.building, T, ground, exact.design, profile, exact)
    assert [s.sample for s in clean.switches] != [s.sample for s in run.switches]


def test_adaptive_lqg_at_its_design_delay_is_augmented_lqg():
    """Accelerometers only, the delay the design assumed: nothing to adapt.

    The ``adaptive-lqg`` case, run one by one through the reference simulation with its
    filter, equals the batched ``augmented-lqg`` case of the same scenario (the same filter,
    noise and seed), without a switch.
    """
    rows = run_spec('duration: 1.5\nseed: 4\nmethods: [augmented-lqg, adaptive-lqg]\n'
                    'factors: {design_delay: [0.02, 0.2], floor_noise_rms: [0.0, 0.0294], '
                    'ground_noise_rms: 0.0294}')
    assert len(rows) == 8
    by_method = {(r['design_delay'], r['floor_noise_rms'], r['method']): r for r in rows}
    for (design, floor, method), row in by_method.items():
        if method != 'adaptive-lqg':
            continue
        batched = by_method[design, floor, 'augmented-lqg']
        assert row['scenario'] == batched['scenario']
        assert row['switches'] == 0 and row['last_design_delay'] == design
        np.testing.assert_allclose(row['drift_m'], batched['drift_m'], rtol=1e-9)
        np.testing.assert_allclose(row['accel_m_s2'], batched['accel_m_s2'], rtol=1e-9)
        assert row['peak_command_N'] == pytest.approx(batched['peak_command_N'], rel=1e-9)
        assert row['stable'] == batched['stable']
        assert row['spectral_radius'] == pytest.approx(batched['spectral_radius'], rel=1e-9)


def test_adaptive_lqg_follows_a_step_on_accelerometers_as_the_core():
    """What a rig has: the step's case equals the core's run with the filter and the noise."""
    rows = run_spec('duration: 2.5\nchange_at: 0.5\nadaptive_margin: 0.008\nseed: 3\n'
                    'methods: [augmented, adaptive-lqg]\n'
                    'factors: {design_delay: 0.02, delay_step: 0.004, floor_noise_rms: 0.0294, '
                    'ground_noise_rms: 0.0294}')
    fixed, row = rows
    assert row['method'] == 'adaptive-lqg'
    ground = episode_ground(SETUP.record, SETUP.pga_g, 2.5, T)
    sensors = Sensors(SETUP.building, floor_rms=0.0294, ground_rms=0.0294)
    law = adaptive_law(SETUP.building, T, SETUP.Q, SETUP.R, 0.02, 0.028,
                       estimator={'accel_noise': 0.0294, 'ground_noise': 0.0294})
    run = simulate_delay_profile(
        SETUP.building, T, ground, law.design, DelayProfile.step(0.02, 0.024, 0.5), law,
        noise=SensorNoise(sensors, sensor_seed(3, row['scenario'])),
        estimator=DelayAwareEstimator(sensors, T, 0.02, max_l=law.law.max_l))
    np.testing.assert_allclose(row['drift_m'], run.result.peaks()['drift_m'], rtol=1e-12)
    assert row['switches'] == len(run.switches) >= 1
    assert row['last_design_delay'] == pytest.approx(0.024, abs=T / 4)
    assert row['stable'] and not row['diverged']
    assert fixed['diverged'] and not fixed['stable']
