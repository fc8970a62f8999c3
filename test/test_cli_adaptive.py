"""``delay-lqr simulate|run --adaptive --delay-profile``: the estimate against the truth.

The core engine's CSV history and switches are checked against the core's reference run of
the same set-up, made here directly; ``run`` (the four nodes, lockstep) against the core
engine's peaks.
"""

import csv
import json

import numpy as np
import pytest

from delay_lqr_ros import plots
from delay_lqr_ros.cli.commands import main
from delay_lqr_ros.core.adaptive import adaptive_law
from delay_lqr_ros.core.adaptive_simulation import simulate_delay_profile
from delay_lqr_ros.core.config import load_setup
from delay_lqr_ros.core.delay_profile import DelayProfile
from delay_lqr_ros.core.estimator import DelayAwareEstimator
from delay_lqr_ros.core.ground_motion import episode_ground
from delay_lqr_ros.core.sensors import SensorNoise, Sensors
from delay_lqr_ros.nodes.common.params import DEFAULT_MAX_FORCE

plot_episode = plots.plot_episode
STEP = ['--design-delay', '0.02', '--delay-profile', 'step:0.02,0.024,3', '--duration', '4']


def run_json(capsys, *argv):
    code = main([*argv, '--json'])
    out = capsys.readouterr().out
    assert code == 0, out
    return json.loads(out)


def test_simulate_adaptive_writes_the_estimate_against_the_truth(capsys, tmp_path):
    history, picture = tmp_path / 'delays.csv', tmp_path / 'episode.png'
    output = run_json(capsys, 'simulate', *STEP, '--adaptive', '--max-design-delay', '0.04',
                      '--csv', str(history), '--plot', str(picture))
    setup = load_setup().with_changes(duration=4.0, design_delay=0.02, delay=0.02)
    T = setup.sample_period
    law = adaptive_law(setup.building, T, setup.Q, setup.R, 0.02, 0.04)
    ground = episode_ground(setup.record, setup.pga_g, setup.duration, T)
    reference = simulate_delay_profile(setup.building, T, ground, law.design,
                                       DelayProfile.step(0.02, 0.024, 3.0), law)
    with open(history, newline='') as stream:
        rows = list(csv.reader(stream))
    assert rows[0] == ['time_s', 'actual_delay_s', 'design_delay_s', 'estimate_s',
                       'confidence']
    table = np.array(rows[1:], dtype=float)
    assert table.shape == (2000, 5)
    np.testing.assert_allclose(table[:, 0], np.arange(2000) * T, rtol=0, atol=1e-12)
    expected = np.column_stack([reference.actual_delay, reference.design_delay,
                                reference.estimate, reference.confidence])
    np.testing.assert_allclose(table[:, 1:], expected, rtol=1e-12, atol=0)
    # The truth steps at 3 s, the design follows once, the estimate meets the truth.
    assert set(table[table[:, 0] < 3.0, 1]) == {0.02}
    assert set(table[table[:, 0] >= 3.0, 1]) == {0.024}
    assert [(s['old_delay'], s['sample']) for s in output['switches']] == [
        (0.02, s.sample) for s in reference.switches]
    assert abs(table[-1, 3] - 0.024) < T / 10
    assert picture.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    np.testing.assert_allclose(output['drift_cm'],
                               100 * np.max(np.abs(reference.result.drift), axis=0),
                               rtol=1e-12)


def test_run_adaptive_in_the_nodes_gives_the_core_engines_peaks(capfd, tmp_path, monkeypatch):
    """And the core engine's delay history, in histories.csv and in the plot's delay panel."""
    pytest.importorskip('rclpy')
    history, out, picture = tmp_path / 'delays.csv', tmp_path / 'run', tmp_path / 'run.png'
    core = run_json(capfd, 'simulate', *STEP, '--adaptive', '--max-design-delay', '0.04',
                    '--csv', str(history))
    drawn = {}

    def spy(run, path, title=None, delays=None):
        drawn['delays'] = delays
        return plot_episode(run, path, title, delays)
    monkeypatch.setattr(plots, 'plot_episode', spy)
    nodes = run_json(capfd, 'run', *STEP, '--adaptive', '--max-design-delay', '0.04',
                     '--output-dir', str(out), '--plot', str(picture))
    assert nodes['reason'] == 'completed' and nodes['samples'] == 2000
    for key in ('drift_cm', 'accel_cm_s2'):
        np.testing.assert_allclose(nodes[key], core[key], rtol=1e-9)
    with open(history, newline='') as stream:
        reference = np.array([[float(v) if v else np.nan for v in row]
                              for row in list(csv.reader(stream))[1:]])
    with open(out / 'histories.csv', newline='') as stream:
        rows = list(csv.reader(stream))
    assert rows[0][-4:] == ['actual_delay_s', 'design_delay_s', 'estimate_s', 'confidence']
    recorded = np.array(rows[1:], dtype=float)[:, -4:]
    estimated = np.isfinite(recorded[:, 2])
    assert estimated[:1900].all()  # the last few may come after the episode's end
    # The core engine's history, sample by sample (its estimator inline; both have the load
    # cell).
    np.testing.assert_allclose(recorded[:, 0], reference[:, 1], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(recorded[estimated, 1], reference[estimated, 2])
    np.testing.assert_allclose(recorded[estimated, 2], reference[estimated, 3], rtol=0,
                               atol=1e-9)
    assert picture.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    np.testing.assert_array_equal(drawn['delays'].estimate, recorded[:, 2])


@pytest.mark.parametrize('profile, reason', [
    ('step:0.02,0.024', 'step: expected 3 numbers, got 2'),
    ('wobble:1', 'expected constant:D, step:INITIAL,FINAL,AT or ramp'),
    ('ramp:0.02,0.03,2,1', 'end (1.0 s) is before start (2.0 s)'),
    ('step:0.02,x,3', 'step: expected numbers')])
def test_a_delay_profile_that_cannot_be_run_is_refused(capsys, profile, reason):
    with pytest.raises(SystemExit) as exit_:
        main(['simulate', '--delay-profile', profile])
    assert exit_.value.code == 2
    assert reason in capsys.readouterr().err


def test_delay_and_delay_profile_together_are_refused(capsys):
    assert main(['simulate', '--delay', '0.02', '--delay-profile', 'constant:0.02',
                 '--adaptive']) == 2
    assert '--delay-profile: replaces --delay' in capsys.readouterr().err


def test_no_control_with_a_delay_profile_is_refused(capsys):
    assert main(['simulate', '--no-control', '--delay-profile', 'step:0.02,0.024,3']) == 2
    assert '--no-control: the uncontrolled building has no delay' in capsys.readouterr().err


NOISE = 0.0294
SENSING = ['--feedback', 'acceleration', '--noise', str(NOISE), '--sensor-seed', '5']


def accelerometer_reference():
    """Return the core's adaptive run of STEP on the noisy accelerometers (filter and noise).

    With the load cell, as the nodes' controller (``adaptive_load_cell``) and the core engine.
    """
    setup = load_setup().with_changes(duration=4.0, design_delay=0.02, delay=0.02)
    T = setup.sample_period
    sensors = Sensors(setup.building, floor_rms=NOISE, ground_rms=NOISE)
    law = adaptive_law(setup.building, T, setup.Q, setup.R, 0.02, 0.04,
                       estimator={'accel_noise': NOISE, 'ground_noise': NOISE},
                       max_force=DEFAULT_MAX_FORCE)
    return simulate_delay_profile(
        setup.building, T, episode_ground(setup.record, setup.pga_g, setup.duration, T),
        law.design, DelayProfile.step(0.02, 0.024, 3.0), law, load_cell=True,
        noise=SensorNoise(sensors, 5),
        estimator=DelayAwareEstimator(sensors, T, 0.02, max_l=law.law.max_l))


def test_simulate_adaptive_on_accelerometers_feeds_the_filter_and_reads_the_noise(capsys):
    """Before, the core engine dropped --feedback acceleration under a changing delay."""
    output = run_json(capsys, 'simulate', *STEP, *SENSING, '--adaptive',
                      '--max-design-delay', '0.04')
    reference = accelerometer_reference()
    np.testing.assert_allclose(output['drift_cm'],
                               100 * np.max(np.abs(reference.result.drift), axis=0),
                               rtol=1e-12)
    assert [(s['sample'], s['new_delay']) for s in output['switches']] == [
        (s.sample, s.new_delay) for s in reference.switches]
    assert len(reference.switches) >= 1
    state = run_json(capsys, 'simulate', *STEP, '--adaptive', '--max-design-delay', '0.04')
    assert state['drift_cm'] != output['drift_cm']


def test_run_adaptive_on_accelerometers_reads_the_sensors_in_the_nodes(capfd, tmp_path):
    """The nodes: the estimator remapped onto the noisy sensors/ topics, told their noise.

    Their estimates and design delays, sample by sample, are the core's with the same filter
    and noise.
    Read off the noise-free topics instead, the estimates differ by up to a quarter of a
    millisecond; the design delays, on the estimator's grid, and the peaks, before the step,
    would not tell.
    """
    pytest.importorskip('rclpy')
    nodes = run_json(capfd, 'run', *STEP, *SENSING, '--adaptive', '--max-design-delay', '0.04',
                     '--output-dir', str(tmp_path / 'run'))
    assert nodes['reason'] == 'completed' and nodes['samples'] == 2000
    reference = accelerometer_reference()
    with open(tmp_path / 'run' / 'histories.csv', newline='') as stream:
        rows = list(csv.reader(stream))
    designed, estimate = (np.array([float(row[rows[0].index(name)] or np.nan)
                                    for row in rows[1:]])
                          for name in ('design_delay_s', 'estimate_s'))
    known = np.isfinite(estimate)
    assert known[:1900].all()  # the last few may come after the episode's end
    np.testing.assert_allclose(estimate[known], reference.estimate[known], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(designed[known], reference.design_delay[known])
    assert len(reference.switches) >= 1
    np.testing.assert_allclose(nodes['drift_cm'],
                               100 * np.max(np.abs(reference.result.drift), axis=0),
                               rtol=1e-9)


def test_a_changing_delay_on_the_core_engine_needs_the_ground_sensor(capsys):
    assert main(['simulate', *STEP, '--feedback', 'acceleration', '--no-ground-sensor',
                 '--adaptive']) == 2
    assert '--no-ground-sensor: the core engine runs a changing delay' in (
        capsys.readouterr().err)
