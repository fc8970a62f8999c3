"""The four nodes as separate processes (what ros2 run starts) reproduce the core simulation.

Started all at once, in any order: the plant waits until its peers are matched, so no
sample is lost to DDS discovery, and the recorder writes the episode's files.
"""

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from conftest import require_rclpy

require_rclpy()

from delay_lqr_ros.core.config import default_config_path, load_setup  # noqa: E402
from delay_lqr_ros.core.ground_motion import episode_ground  # noqa: E402
from delay_lqr_ros.core.lqr import design_gain  # noqa: E402
from delay_lqr_ros.core.simulation import simulate  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
NODES = ('recorder', 'delay', 'plant', 'controller')


@pytest.fixture
def params_file(tmp_path):
    """Write the paper set-up with a 1 s episode, lambda = 0.159 s and recorder files."""
    document = yaml.safe_load(default_config_path().read_text())
    document['plant']['ros__parameters'].update(duration=1.0, wait_for_recorder=True)
    document['controller']['ros__parameters']['design_delay'] = 0.159
    document['delay']['ros__parameters']['delay'] = 0.159
    document['recorder']['ros__parameters']['output_dir'] = str(tmp_path / 'out')
    path = tmp_path / 'params.yaml'
    path.write_text(yaml.safe_dump(document))
    return path


def test_separate_processes_equal_the_core_simulation(params_file, tmp_path, subprocess_env):
    env = dict(subprocess_env)
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(ROOT), env.get('PYTHONPATH')]))
    processes = {
        name: subprocess.Popen(
            [sys.executable, '-m', f'delay_lqr_ros.nodes.{name}', '--ros-args', '--params-file',
             str(params_file)],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        for name in NODES}
    summary_path = tmp_path / 'out' / 'summary.json'
    try:
        deadline = time.monotonic() + 90.0
        while not summary_path.exists() and time.monotonic() < deadline:
            assert all(p.poll() is None for p in processes.values()), 'a node exited early'
            time.sleep(0.2)
        time.sleep(0.5)  # histories.csv is written right after summary.json
    finally:
        for process in processes.values():
            process.send_signal(signal.SIGINT)
        logs = {name: p.communicate(timeout=30)[0] for name, p in processes.items()}
    assert summary_path.exists(), logs
    assert {name: p.returncode for name, p in processes.items()} == dict.fromkeys(NODES, 0), logs

    setup = load_setup()
    ground = episode_ground(setup.record, setup.pga_g, 1.0, setup.sample_period)
    design = design_gain(setup.building, setup.sample_period, setup.q, setup.r, 0.159)
    ref = simulate(setup.building, setup.sample_period, ground, design, 0.159)
    summary = json.loads(summary_path.read_text())
    assert summary['samples'] == 500 and summary['reason'] == 'completed'
    np.testing.assert_allclose(summary['drift_m'], ref.peaks()['drift_m'], rtol=1e-9)
    np.testing.assert_allclose(summary['accel_m_s2'], ref.peaks()['accel_m_s2'], rtol=1e-9)
    assert summary['force_N'] == pytest.approx(ref.peaks()['force_N'], rel=1e-9)
    table = np.loadtxt(tmp_path / 'out' / 'histories.csv', delimiter=',', skiprows=1)
    np.testing.assert_allclose(table[:, 11], ref.command[:, 0], rtol=0,
                               atol=1e-9 * np.max(np.abs(ref.command)))
