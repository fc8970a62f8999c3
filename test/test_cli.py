"""The delay-lqr command line: JSON contract, cross-checks with the core, one-line errors."""

import json

import numpy as np
import pytest

from delay_lqr_ros import cli
from delay_lqr_ros.core.config import load_setup
from delay_lqr_ros.core.lqr import design_gain
from delay_lqr_ros.core.stability import spectral_radius


def run(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def run_json(capsys, *argv):
    code, out, err = run(capsys, *argv, '--json')
    assert code == 0, err
    return json.loads(out)


def test_gain_json_is_the_full_augmented_row(capsys):
    result = run_json(capsys, 'gain', '--design-delay', '0.199')
    assert result['l'] == 100 and result['mbar'] == pytest.approx(0.001)
    gain = np.array(result['L'])
    assert gain.shape == (1, 6 + 100)
    setup = load_setup()
    d = design_gain(setup.building, 0.002, setup.Q, setup.R, 0.199, method='dare')
    assert np.max(np.abs(gain - d.gain)) < 1e-8 * np.max(np.abs(gain))


def test_gain_options_change_the_gain(capsys):
    base = np.array(run_json(capsys, 'gain')['L'])
    heavier = np.array(run_json(capsys, 'gain', '--r', '1e-9')['L'])
    assert np.max(np.abs(heavier)) < np.max(np.abs(base))
    q = run_json(capsys, 'gain', '--q-diag', '1e5', '1e4', '1e3', '1', '1', '1',
                 '--method', 'dare')
    np.testing.assert_allclose(q['L'], base, rtol=1e-7)


def test_margin_json(capsys):
    margin = run_json(capsys, 'margin')['margin_s']
    setup = load_setup()
    d0 = design_gain(setup.building, 0.002, setup.Q, setup.R, 0.0)
    assert spectral_radius(setup.building, 0.002, d0, margin) < 1
    assert spectral_radius(setup.building, 0.002, d0, margin + 2e-6) > 1


def test_simulate_json_contract(capsys):
    result = run_json(capsys, 'simulate', '--no-control', '--duration', '2')
    assert set(result) == {'drift_cm', 'accel_cm_s2', 'force_N', 'stable'}
    assert len(result['drift_cm']) == 3 and result['force_N'] == 0 and result['stable']
    controlled = run_json(capsys, 'simulate', '--duration', '2')
    assert controlled['drift_cm'][0] < result['drift_cm'][0]


def test_simulate_mismatch_is_unstable(capsys):
    assert not run_json(capsys, 'simulate', '--delay', '0.006', '--duration', '2')['stable']


def test_simulate_text_table(capsys):
    code, out, _ = run(capsys, 'simulate', '--design-delay', '0.02', '--duration', '1')
    assert code == 0
    assert 'story  drift [cm]' in out and 'stable: yes' in out


def test_user_building_and_record(capsys, tmp_path):
    record = tmp_path / 'pulse.csv'
    record.write_text('time,acc (m/s2)\n' + ''.join(
        f'{0.01 * i:.2f},{np.sin(0.3 * i):.6f}\n' for i in range(200)))
    config = tmp_path / 'one.yaml'
    config.write_text(
        '/**:\n  ros__parameters:\n    sample_period: 0.002\n    masses: [1000.0]\n'
        '    stiffnesses: [1.0e6]\n    dampings: [100.0]\n    actuator_stories: [1]\n'
        'controller:\n  ros__parameters:\n    q: [1.0e5, 1.0]\n    r: [1.0e-9]\n')
    result = run_json(capsys, 'simulate', '--config', str(config), '--record', str(record),
                      '--duration', '1', '--pga', '0.1')
    assert len(result['drift_cm']) == 1


@pytest.mark.parametrize('argv, message', [
    (['simulate', '--delay', '-0.1'], 'expected a finite number of seconds >= 0'),
    (['simulate', '--record', 'nowhere'], "unknown ground motion 'nowhere'"),
    (['simulate', '--record', '/nonexistent/x.AT2'], 'x.AT2'),
    (['gain', '--q-diag', '1', '2'], '--q-diag: expected 6 numbers'),
    (['gain', '--r', '-1'], 'R: must be positive definite'),
    (['gain', '--config', '/nonexistent.yaml'], 'cannot read the parameters file'),
    (['simulate', '--pga', '0'], 'expected a finite number > 0'),
    (['frobnicate'], 'invalid choice'),
])
def test_bad_arguments_exit_nonzero_with_one_line(capsys, argv, message):
    with pytest.raises(SystemExit) as exc:
        code = cli.main(argv)
        raise SystemExit(code)
    assert exc.value.code != 0
    err = capsys.readouterr().err
    assert message in err
    assert len(err.strip().splitlines()) == 1
