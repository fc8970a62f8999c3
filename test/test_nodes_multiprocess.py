"""The four nodes as separate processes reproduce the core simulation, however they are started.

Three ways to start a node, each a separate process per node, started all at once and in any
order (the plant waits until its peers are matched, so no sample is lost to DDS discovery):

- ``python -m delay_lqr_ros.nodes.<node>`` from the source tree;
- the ``plant``, ``controller``, ``delay`` and ``recorder`` console scripts of a pip install (in
  the environment's scripts directory);
- the executables of a colcon install, ``<prefix>/lib/delay_lqr_ros/<node>``: what
  ``ros2 run delay_lqr_ros <node>`` starts (``DELAY_LQR_COLCON_PREFIX`` names the prefix).

Each is given the paper's params file (the installed one for the installs) and ``-p``
overrides.  A plain ``-p name:=value`` applies to every node, and a key that the params file sets
for a node by name wins over it, so it serves only for a key the file does not set per node
(``wait_for_recorder``); a key the file sets per node is overridden for that node with
``-p node:name:=value`` (``-p plant:duration:=1.0``).  The recorder's summary, histories and bag
must equal the core simulation of the same set-up.
"""

import datetime
import json
import os
import pathlib
import random
import signal
import subprocess
import sys
import sysconfig
import time

import numpy as np
import pytest
import yaml

from conftest import require_rclpy

require_rclpy()
pytestmark = pytest.mark.ros

from delay_lqr_ros.core.config import default_config_path, load_setup  # noqa: E402
from delay_lqr_ros.core.ground_motion import episode_ground  # noqa: E402
from delay_lqr_ros.core.lqr import design_gain  # noqa: E402
from delay_lqr_ros.core.sensors import Sensors  # noqa: E402
from delay_lqr_ros.core.simulation import simulate  # noqa: E402
from delay_lqr_ros.harness import run_episode  # noqa: E402
from delay_lqr_ros.nodes.common.executor import TEARDOWN_TIMEOUT  # noqa: E402
from delay_lqr_ros.nodes.recorder.files import BAG_DIR, HISTORIES_FILE, SUMMARY_FILE  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGE = 'delay_lqr_ros'
NODES = ('recorder', 'delay', 'plant', 'controller')
REQUIRE_INSTALLED = os.environ.get('DELAY_LQR_REQUIRE_INSTALLED') == '1'
COLCON_PREFIX = os.environ.get('DELAY_LQR_COLCON_PREFIX')
DURATION = 1.0
DELAY = 0.159
TIMEOUT = 90.0
START_ORDER_TRIALS = int(os.environ.get('DELAY_LQR_START_ORDER_TRIALS') or 3)
LOOP_TOPICS = ('state', 'floor_acceleration', 'ground_acceleration', 'actuator_command',
               'applied_force')


@pytest.fixture(scope='module')
def reference():
    """Return the core simulation and the in-process run of the episode (1 s, 0.159 s)."""
    setup = load_setup()
    ground = episode_ground(setup.record, setup.pga_g, DURATION, setup.sample_period)
    design = design_gain(setup.building, setup.sample_period, setup.Q, setup.R, DELAY)
    return (simulate(setup.building, setup.sample_period, ground, design, DELAY),
            run_episode(setup, duration=DURATION, design_delay=DELAY, delay=DELAY))


def without_source_tree(env):
    """Drop the checkout from PYTHONPATH, so a child runs the installed package."""
    entries = [entry for entry in env.get('PYTHONPATH', '').split(os.pathsep)
               if entry and not pathlib.Path(entry).resolve().is_relative_to(ROOT)]
    return {**env, 'PYTHONPATH': os.pathsep.join(entries)}


def run_nodes(command, params_file, env, out):
    """Start the four nodes as ``command(node) + ROS arguments`` and wait for the recorder.

    The episode: 1 s, lambda = 0.159 s, the recorder's files in ``out``.  Returns the
    recorder's summary once its last file (the bag metadata) is written; every node must then
    stop with status 0 on SIGINT.
    """
    ros_args = ['--ros-args', '--params-file', str(params_file),
                '-p', 'wait_for_recorder:=true', '-p', f'plant:duration:={DURATION}',
                '-p', f'controller:design_delay:={DELAY}', '-p', f'delay:delay:={DELAY}',
                '-p', f'recorder:output_dir:={out}']
    processes = {
        name: subprocess.Popen(command(name) + ros_args, env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
        for name in NODES}
    last_file = out / BAG_DIR / 'metadata.yaml'
    try:
        deadline = time.monotonic() + TIMEOUT
        while not last_file.exists() and time.monotonic() < deadline:
            if any(p.poll() is not None for p in processes.values()):
                break
            time.sleep(0.2)
        time.sleep(0.5)  # metadata.yaml may be being written
    finally:
        for process in processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        logs = {name: stopped_output(p) for name, p in processes.items()}
    report = '\n'.join(f'--- {name} (exit status {process.returncode}):\n{logs[name]}'
                       for name, process in processes.items())
    assert last_file.exists(), report
    assert {name: stop_status(p.returncode, logs[name]) for name, p in processes.items()} == (
        dict.fromkeys(NODES, 0)), report
    return json.loads((out / SUMMARY_FILE).read_text())


def stop_status(returncode, output):
    """Return 0 for a node that stopped as it should, else its exit status.

    Status 1 with faulthandler's timeout report is a node whose middleware teardown hung
    past TEARDOWN_TIMEOUT (a Fast DDS livelock, see nodes.executor.spin_node): it still
    stopped, promptly and saying where it hung.
    """
    hung = f'Timeout ({datetime.timedelta(seconds=TEARDOWN_TIMEOUT)})!'
    return 0 if returncode == 1 and hung in output else returncode


def stopped_output(process, timeout=30.0):
    """Return the output of a node told to stop; one that does not is aborted, with a trace.

    SIGABRT makes the faulthandler that rclpy's EventsExecutor enables print the Python
    stack of every thread, so a failing run says where the node hung; a node that survives
    even that is killed, so that no test leaves one behind (a hung node spins a core).
    """
    try:
        return process.communicate(timeout=timeout)[0]
    except subprocess.TimeoutExpired:
        process.send_signal(signal.SIGABRT)
        try:
            output = process.communicate(timeout=timeout)[0]
        except subprocess.TimeoutExpired:
            process.kill()
            output = process.communicate()[0]
        return f'{output}\n(did not stop within {timeout:g} s of SIGINT: aborted)'


def check_episode(summary, out, reference):
    """Compare the recorder's files with the core simulation and the in-process run."""
    core, in_process = reference
    assert summary['samples'] == 500 and summary['reason'] == 'completed'
    # A recording with gaps has the peaks of what it holds: say so rather than compare them.
    assert summary['complete'], {key: summary.get(key) for key in (
        'incomplete', 'gaps', 'dropped', 'clipped')}
    for peaks, rtol in ((core.peaks(), 1e-9), (in_process.peaks(), 1e-12)):
        np.testing.assert_allclose(summary['drift_m'], peaks['drift_m'], rtol=rtol)
        np.testing.assert_allclose(summary['accel_m_s2'], peaks['accel_m_s2'], rtol=rtol)
        assert summary['force_N'] == pytest.approx(peaks['force_N'], rel=rtol)
    table = np.loadtxt(out / HISTORIES_FILE, delimiter=',', skiprows=1)
    np.testing.assert_allclose(table[:, 11], core.command[:, 0], rtol=0,
                               atol=1e-9 * np.max(np.abs(core.command)))
    bag = yaml.safe_load((out / BAG_DIR / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']
    assert {t['topic_metadata']['name']: t['message_count']
            for t in bag['topics_with_message_count']} == {
        **{f'/{topic}': 500 for topic in LOOP_TOPICS}, '/episode_end': 1}


def installed_or_skip(reason):
    """Skip for a missing install, or fail when an install is required and none is tested."""
    if REQUIRE_INSTALLED and not COLCON_PREFIX:
        pytest.fail('DELAY_LQR_REQUIRE_INSTALLED=1 but ' + reason)
    pytest.skip(reason)


def test_source_tree_modules(tmp_path, subprocess_env, reference):
    env = dict(subprocess_env)
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(ROOT), env.get('PYTHONPATH')]))
    summary = run_nodes(lambda name: [sys.executable, '-m', f'{PACKAGE}.nodes.{name}'],
                        default_config_path(), env, tmp_path / 'out')
    check_episode(summary, tmp_path / 'out', reference)


def test_pip_console_scripts(tmp_path, subprocess_env, reference):
    scripts = pathlib.Path(sysconfig.get_path('scripts'))
    params_file = pathlib.Path(sysconfig.get_path('data')) / 'share' / PACKAGE / 'config' / (
        'paper.yaml')
    missing = [name for name in NODES if not (scripts / name).is_file()]
    if missing or not params_file.is_file():
        installed_or_skip(f'{PACKAGE} is not pip-installed in {sys.prefix} (no '
                          f"{', '.join(str(scripts / name) for name in missing) or params_file})")
    summary = run_nodes(lambda name: [str(scripts / name)], params_file,
                        without_source_tree(subprocess_env), tmp_path / 'out')
    check_episode(summary, tmp_path / 'out', reference)


@pytest.mark.skipif(not COLCON_PREFIX, reason='DELAY_LQR_COLCON_PREFIX is not set')
def test_colcon_executables(tmp_path, subprocess_env, reference):
    prefix = pathlib.Path(COLCON_PREFIX)
    summary = run_nodes(lambda name: [str(prefix / 'lib' / PACKAGE / name)],
                        prefix / 'share' / PACKAGE / 'config' / 'paper.yaml',
                        without_source_tree(subprocess_env), tmp_path / 'out')
    check_episode(summary, tmp_path / 'out', reference)


def test_acceleration_feedback_in_four_processes_equals_the_core(tmp_path, subprocess_env):
    """The plant's noisy sensors reach a controller in another process: the core's run."""
    env = dict(subprocess_env)
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(ROOT), env.get('PYTHONPATH')]))
    out, rms, seed = tmp_path / 'out', 0.03, 9
    ros_args = ['--ros-args', '--params-file', str(default_config_path()),
                '-p', 'wait_for_recorder:=true', '-p', 'exit_on_episode_end:=true',
                '-p', 'plant:duration:=0.4', '-p', f'controller:design_delay:={DELAY}',
                '-p', f'delay:delay:={DELAY}', '-p', f'recorder:output_dir:={out}',
                '-p', 'controller:feedback:=acceleration',
                '-p', f'plant:floor_accel_rms:=[{rms}]', '-p', f'plant:ground_accel_rms:={rms}',
                '-p', f'plant:sensor_seed:={seed}',
                '-p', f'controller:measurement_covariance:=[{rms ** 2}, {rms ** 2}, {rms ** 2}]',
                '-p', f'controller:ground_rms:={rms}']
    processes = {name: subprocess.Popen(
        [sys.executable, '-m', f'{PACKAGE}.nodes.{name}'] + ros_args, env=env,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) for name in NODES}
    logs = {name: stopped_output(p, timeout=TIMEOUT) for name, p in processes.items()}
    report = '\n'.join(f'--- {name} (exit status {p.returncode}):\n{logs[name]}'
                       for name, p in processes.items())
    assert {name: stop_status(p.returncode, logs[name]) for name, p in processes.items()} == (
        dict.fromkeys(NODES, 0)), report
    summary = json.loads((out / SUMMARY_FILE).read_text())
    assert summary['samples'] == 200 and summary['complete'], report
    setup = load_setup().with_changes(duration=0.4, design_delay=DELAY, delay=DELAY)
    ground = episode_ground(setup.record, setup.pga_g, setup.duration, setup.sample_period)
    design = design_gain(setup.building, setup.sample_period, setup.Q, setup.R, DELAY)
    core = simulate(setup.building, setup.sample_period, ground, design, DELAY,
                    feedback='acceleration', sensor_seed=seed,
                    sensors=Sensors(setup.building, floor_rms=rms, ground_rms=rms))
    table = np.loadtxt(out / HISTORIES_FILE, delimiter=',', skiprows=1)
    np.testing.assert_array_equal(table[:, 11], core.command[:, 0])
    assert summary['drift_m'] == core.peaks()['drift_m']


def test_any_start_order_with_gaps_runs_the_same_episode(tmp_path, subprocess_env):
    """Seeded random start orders, with random gaps: complete, identical episodes.

    20 in CI's colcon stage (``DELAY_LQR_START_ORDER_TRIALS=20``), 3 by default (each costs
    about 10 s of four process start-ups).
    """
    rng = random.Random(14)
    env = dict(subprocess_env)
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(ROOT), env.get('PYTHONPATH')]))
    summaries = []
    for trial in range(START_ORDER_TRIALS):
        out = tmp_path / str(trial)
        order = rng.sample(NODES, len(NODES))
        gaps = [rng.uniform(0.0, 1.5) for _ in order]
        ros_args = ['--ros-args', '--params-file', str(default_config_path()),
                    '-p', 'wait_for_recorder:=true', '-p', 'exit_on_episode_end:=true',
                    '-p', 'plant:duration:=0.2', '-p', 'plant:startup_delay:=0.0',
                    '-p', f'controller:design_delay:={DELAY}', '-p', f'delay:delay:={DELAY}',
                    '-p', f'recorder:output_dir:={out}']
        processes = {}
        for name, gap in zip(order, gaps):
            time.sleep(gap)
            processes[name] = subprocess.Popen(
                [sys.executable, '-m', f'{PACKAGE}.nodes.{name}'] + ros_args, env=env,
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        logs = {name: stopped_output(p, timeout=TIMEOUT) for name, p in processes.items()}
        report = f'order {order}, gaps {gaps}:\n' + '\n'.join(
            f'--- {name} (exit status {p.returncode}):\n{logs[name]}'
            for name, p in processes.items())
        assert {name: stop_status(p.returncode, logs[name]) for name, p in processes.items()} == (
            dict.fromkeys(NODES, 0)), report
        summary = json.loads((out / SUMMARY_FILE).read_text())
        assert summary['samples'] == 100 and summary['reason'] == 'completed', report
        summaries.append((summary, f'order {order}, gaps {gaps}'))
    first, started = summaries[0]
    differences = [f'trial {trial} ({how}) against trial 0 ({started}): ' + ', '.join(
        f'{key}: {summary.get(key)!r} != {first.get(key)!r}'
        for key in sorted(set(summary) | set(first)) if summary.get(key) != first.get(key))
        for trial, (summary, how) in enumerate(summaries) if summary != first]
    assert not differences, '\n'.join(differences)
    # ... and the same episode is the core simulation's, not only one common to every order.
    setup = load_setup()
    design = design_gain(setup.building, setup.sample_period, setup.Q, setup.R, DELAY)
    core = simulate(setup.building, setup.sample_period,
                    episode_ground(setup.record, setup.pga_g, 0.2, setup.sample_period),
                    design, DELAY).peaks()
    np.testing.assert_allclose(first['drift_m'], core['drift_m'], rtol=1e-9)
    np.testing.assert_allclose(first['accel_m_s2'], core['accel_m_s2'], rtol=1e-9)
    assert first['force_N'] == pytest.approx(core['force_N'], rel=1e-9)
