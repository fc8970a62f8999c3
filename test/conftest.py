"""Shared test set-up: confine ROS 2 to this machine before anything starts it.

rcl reads the discovery settings when a context is initialised, so setting them here, when
pytest loads this file and before any test module runs, covers every ``rclpy.init`` in the
test process and, through :func:`subprocess_env`, in the processes the tests start.

Environment read by the tests:

``DELAY_LQR_REQUIRE_ROS=1``
    rclpy and the message packages must import; without it, tests that need ROS are skipped
    where rclpy is missing (CI sets it, so CI cannot pass by skipping them).
``DELAY_LQR_REQUIRE_INSTALLED=1``
    the package must be installed (pip or colcon), not only importable from the source tree.
``DELAY_LQR_TEST_DOMAIN_ID``
    the ROS domain id of this run (default: drawn in 42..87), to keep concurrent runs apart;
    pytest-xdist's workers (setup.cfg runs up to :data:`MAX_WORKERS`) add their index to it.
``DELAY_LQR_SKIP_ROS_FREE=1``
    skip the test modules that use neither ROS nor an install (the numerical core, the docs,
    plots and studies): CI runs them in its first stage and sets this in the later ones, whose
    venvs differ from the first only in their ROS distro or install.
``DELAY_LQR_ONLY_INSTALL=1``
    run only the test modules that test an install (their source reads
    ``DELAY_LQR_COLCON_PREFIX`` or ``DELAY_LQR_REQUIRE_ROS2_CLI``: the installed executables,
    the ament index, ``ros2 run``/``launch``); every other module, run from the repository
    root, imports the package (and starts its node processes) from the source tree whatever is
    installed. CI's colcon stage, in the Kilted pip stage's venv, sets it.
``DELAY_LQR_COLCON_PREFIX``
    the package's colcon install prefix (what ``ros2 pkg prefix delay_lqr_ros`` prints: the
    directory holding ``lib/delay_lqr_ros/`` and ``share/delay_lqr_ros/``); tests then check
    and run the executables installed there.
"""

import contextlib
import gc
import importlib
import os
import re
import sys

import numpy as np
import pytest

MAX_WORKERS = 4
"""Most pytest-xdist workers ``-n auto`` starts (setup.cfg): each runs four-node episodes."""


def worker_domain_id(environ):
    """
    Return the ROS domain id of this test process: one per run and pytest-xdist worker.

    Parameters
    ----------
    environ : mapping
        The process environment: ``DELAY_LQR_TEST_DOMAIN_ID`` (the run's first domain, fixed),
        ``PYTEST_XDIST_WORKER`` (``gw0``, ``gw1``, ...) and ``PYTEST_XDIST_TESTRUNUID`` (one
        value for all workers of a run) as pytest-xdist sets them.

    Returns
    -------
    int
        The run's first domain plus the worker's index. Without a fixed one, the first domain
        is drawn from the run's uid (or, without xdist, the pid) in 42..87 in steps of
        ``MAX_WORKERS``: clear of the default domain 0, and with the +100 of
        :func:`lone_subprocess_env` inside Fast DDS's valid range (0..232).

    """
    worker = int(environ.get('PYTEST_XDIST_WORKER', 'gw0')[2:])
    fixed = environ.get('DELAY_LQR_TEST_DOMAIN_ID')
    if fixed:
        return int(fixed) + worker
    run = environ.get('PYTEST_XDIST_TESTRUNUID')
    slot = (int(run, 16) if run else os.getpid()) % 12
    return 42 + MAX_WORKERS * slot + worker


# A private domain per test process (each pytest-xdist worker is one), so two test runs on one
# machine, or two workers of one run, never see each other.
# DELAY_LQR_TEST_DOMAIN_ID fixes the run's first one, for runs started side by side on purpose.
ROS_DOMAIN_ID = str(worker_domain_id(os.environ))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_DOMAIN_ID'] = ROS_DOMAIN_ID
# Static peers would be contacted whatever the range; the deprecated ROS_LOCALHOST_ONLY is
# superseded by the range above.
os.environ.pop('ROS_STATIC_PEERS', None)
os.environ.pop('ROS_LOCALHOST_ONLY', None)

REQUIRE_ROS = os.environ.get('DELAY_LQR_REQUIRE_ROS') == '1'
ROS_MODULES = ('rclpy', 'std_msgs.msg', 'sensor_msgs.msg', 'rosgraph_msgs.msg')


ROS_FREE_MODULES = re.compile(
    r'test_(core_\w+|docs_\w+|experiments|plots|study(_\w+)?|'
    r'output_feedback_report|cli_benchmark|cli_bad_arguments|bench_docs|flake8)')
"""Test modules that start no ROS 2 and need no install (see DELAY_LQR_SKIP_ROS_FREE)."""
TESTS_INSTALL = re.compile(r'\bDELAY_LQR_(COLCON_PREFIX|REQUIRE_ROS2_CLI)\b')
"""What the source of a module that tests an install names (see DELAY_LQR_ONLY_INSTALL)."""


def tests_install(path):
    """Return True when the test module at ``path`` tests an install (see the docstring)."""
    with open(path, encoding='utf-8') as source:
        return TESTS_INSTALL.search(source.read()) is not None


def pytest_collection_modifyitems(config, items):
    """Skip what DELAY_LQR_SKIP_ROS_FREE and DELAY_LQR_ONLY_INSTALL leave to another stage."""
    skip_ros_free = os.environ.get('DELAY_LQR_SKIP_ROS_FREE') == '1'
    only_install = os.environ.get('DELAY_LQR_ONLY_INSTALL') == '1'
    ros_free = pytest.mark.skip(reason='ROS-free: tested in the first CI stage '
                                '(DELAY_LQR_SKIP_ROS_FREE=1)')
    source_tree = pytest.mark.skip(reason='tests the source tree, not an install: tested in '
                                   'the first CI stage (DELAY_LQR_ONLY_INSTALL=1)')
    install = {}
    for item in items:
        if skip_ros_free and ROS_FREE_MODULES.fullmatch(
                item.module.__name__.rpartition('.')[2]):
            item.add_marker(ros_free)
        elif only_install:
            path = item.module.__file__
            if path not in install:
                install[path] = tests_install(path)
            if not install[path]:
                item.add_marker(source_tree)


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_auto_num_workers(config):
    """Give ``-n auto`` one worker per usable core, at most :data:`MAX_WORKERS`."""
    return max(1, min(MAX_WORKERS, len(os.sched_getaffinity(0))))


def pytest_configure(config):
    """Fail the whole run at once when ROS is required but cannot be imported."""
    if not REQUIRE_ROS:
        return
    for name in ROS_MODULES:
        try:
            importlib.import_module(name)
        except ImportError as error:
            raise pytest.UsageError(
                'DELAY_LQR_REQUIRE_ROS=1 but {!r} cannot be imported ({}); install the ROS 2 '
                "wheels with pip install '.[kilted]' (or '.[jazzy]') or source a ROS 2 "
                'installation'.format(name, error)) from error


def pytest_report_header(config):
    """Show the DDS confinement and where the package under test comes from."""
    import delay_lqr_ros

    workers = getattr(config.option, 'numprocesses', None)
    domain = (f'one per pytest-xdist worker ({workers}: the first of the run + its index)'
              if workers else ROS_DOMAIN_ID)
    return [
        'ROS_AUTOMATIC_DISCOVERY_RANGE={} ROS_DOMAIN_ID={} DELAY_LQR_REQUIRE_ROS={}'.format(
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'], domain, int(REQUIRE_ROS)),
        'delay_lqr_ros imported from {}'.format(os.path.dirname(delay_lqr_ros.__file__)),
    ]


def require_rclpy():
    """
    Return the rclpy module, skipping the calling test where ROS 2 is not installed.

    Returns
    -------
    module
        ``rclpy``. With ``DELAY_LQR_REQUIRE_ROS=1`` a missing rclpy raises instead of skipping.

    """
    if REQUIRE_ROS:
        return importlib.import_module('rclpy')
    return pytest.importorskip('rclpy')


@contextlib.contextmanager
def spinning(context, *nodes):
    """Yield an executor of the stack spinning ``nodes``; then shut it down and destroy them."""
    from delay_lqr_ros.nodes.common.executor import make_executor

    executor = make_executor(context=context)
    for node in nodes:
        executor.add_node(node)
    try:
        yield executor
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()


def _subprocess_env():
    env = dict(os.environ)
    # The ROS wheels re-exec Python once and mark it with this variable; a child started with
    # another interpreter must do its own re-exec, so it must not inherit the mark.
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = ROS_DOMAIN_ID
    return env


@pytest.fixture
def lone_subprocess_env():
    """
    Give the environment for a child process that needs no ROS peer, in a domain of its own.

    Its participant then never meets the test process's: Jazzy's Fast DDS (2.14) was seen to
    deadlock creating a node in the test process while a short-lived node process of the same
    domain came and went.

    Returns
    -------
    dict
        As :func:`subprocess_env`, with another domain id (this run's + 100).

    """
    env = _subprocess_env()
    env['ROS_DOMAIN_ID'] = str(int(ROS_DOMAIN_ID) + 100)
    return env


@pytest.fixture
def subprocess_env():
    """
    Give the environment for a child process (a node, the CLI, another interpreter).

    Returns
    -------
    dict
        A fresh copy of ``os.environ`` with the loopback discovery range and this run's domain
        id, without the ROS wheels' re-exec mark. Safe to modify.

    """
    return _subprocess_env()


@pytest.fixture(autouse=True)
def _collect_ros_cycles(request):
    """After a test that may have run ROS, collect its nodes' cycles: each holds a participant.

    Uncollected, the participants of a session's many episodes exhaust the test domain, and
    the node processes of later tests cannot discover each other (see harness.run_episode).
    The ROS-free modules' tests are left out: a full collection of the session's heap costs
    about 0.1 s, which they would pay for nothing.
    """
    yield
    if 'rclpy' in sys.modules and not ROS_FREE_MODULES.fullmatch(
            request.node.module.__name__.rpartition('.')[2]):
        gc.collect()


@pytest.fixture(scope='session')
def ros_context():
    """
    Provide a dedicated, initialised rclpy context shared by the session's ROS tests.

    Yields
    ------
    rclpy.context.Context
        Pass it as ``context=`` to nodes and executors; destroy them before the session ends.
        Shut down after the last test.

    """
    rclpy = require_rclpy()
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        context.try_shutdown()


@pytest.fixture(scope='module')
def cli_env(tmp_path_factory):
    """Give a module's ``ros2`` commands their environment, its daemon running (ros2_cli.py)."""
    from ros2_cli import cli_environment

    yield from cli_environment(tmp_path_factory)


@pytest.fixture(scope='session', autouse=True)
def one_blas_thread():
    """Run the whole suite on one BLAS thread: threaded BLAS is slower on these small matrices."""
    from delay_lqr_ros.core.blas import blas_single_threaded

    with blas_single_threaded():
        yield


@pytest.fixture(scope='session')
def setup():
    """Return the paper's set-up (the bundled ``config/paper.yaml``)."""
    from delay_lqr_ros.core.config import load_setup

    return load_setup()


@pytest.fixture(scope='session')
def ground(setup):
    """Return the paper's ground motion at the sample instants: El Centro NS, 0.12 g, 8 s."""
    from delay_lqr_ros.core.ground_motion import episode_ground

    return episode_ground(setup.record, setup.pga_g, setup.duration, setup.sample_period)


def reference_peaks(setup, design_delay, delay, *, duration=None, R=None):
    """
    Return the peaks of one episode by the core's exact simulation: the tests' reference run.

    Parameters
    ----------
    setup : delay_lqr_ros.core.setup.Setup
        Building, sample period, weights and ground motion.
    design_delay : float or None
        Delay the gain is designed for [s]; None for no control.
    delay : float
        Actual delay [s].
    duration : float, optional
        Episode length [s] (default: the set-up's).
    R : array_like, optional
        Control weight used instead of the set-up's.

    Returns
    -------
    dict
        ``simulate(...).peaks()``, in SI units.

    """
    from delay_lqr_ros.core.ground_motion import episode_ground
    from delay_lqr_ros.core.lqr import design_gain
    from delay_lqr_ros.core.simulation import simulate

    ground = episode_ground(setup.record, setup.pga_g,
                            setup.duration if duration is None else duration, setup.sample_period)
    design = None if design_delay is None else design_gain(
        setup.building, setup.sample_period, setup.Q, setup.R if R is None else np.asarray(R),
        design_delay)
    return simulate(setup.building, setup.sample_period, ground, design, delay).peaks()


@pytest.fixture(scope='session')
def floor_model():
    """Return a function giving the textbook floor-coordinate M, C, K of a shear building."""
    def model(masses, stiffnesses, dampings):
        n = len(masses)
        k_mat = np.zeros((n, n))
        c_mat = np.zeros((n, n))
        for mat, story in ((k_mat, stiffnesses), (c_mat, dampings)):
            for i in range(n):
                mat[i, i] += story[i]
                if i + 1 < n:
                    mat[i, i] += story[i + 1]
                    mat[i, i + 1] = mat[i + 1, i] = -story[i + 1]
        return np.diag(masses), c_mat, k_mat
    return model
