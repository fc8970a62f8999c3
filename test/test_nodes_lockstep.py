"""Lockstep episodes through the four nodes equal the ROS-free core simulation.

Each 8 s El Centro episode of the paper's set-up runs through plant, controller, delay and
recorder in one process and is compared with core.simulation.simulate: the same peaks and
the same histories (command, drift, accelerations, applied force) to 1e-9 relative.  Under
acceleration feedback with the plant's sensor noise on, the same seed gives the core's run
bit for bit.
"""

import json

import numpy as np
import pytest

from conftest import require_rclpy

require_rclpy()
pytestmark = pytest.mark.ros

from rclpy.node import Node  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import Imu, JointState  # noqa: E402
from std_msgs.msg import Empty, String  # noqa: E402

from delay_lqr_ros.core.config import load_setup  # noqa: E402
from delay_lqr_ros.core.discretization import seconds_to_ns  # noqa: E402
from delay_lqr_ros.core.sensors import REALISTIC_ACCEL_RMS  # noqa: E402
from delay_lqr_ros.core.ground_motion import episode_ground  # noqa: E402
from delay_lqr_ros.core.lqr import design_gain  # noqa: E402
from delay_lqr_ros.core.sensors import Sensors  # noqa: E402
from delay_lqr_ros.core.simulation import simulate  # noqa: E402
from delay_lqr_ros.core.stability import spectral_radius  # noqa: E402
from delay_lqr_ros.harness import Episode, run_episode  # noqa: E402
from delay_lqr_ros.nodes.recorder import node as recorder_module  # noqa: E402
from delay_lqr_ros.nodes.recorder import channels as recorder_channels  # noqa: E402
from delay_lqr_ros.nodes.recorder.files import HISTORIES_FILE, SUMMARY_FILE  # noqa: E402
from delay_lqr_ros.nodes.transport.messages import (  # noqa: E402
    read_floor_acceleration, read_ground)

RTOL = 1e-9
UNLIMITED = {node: {'max_force': 1e12} for node in ('controller', 'delay', 'plant')}
"""An actuator of no practical capacity: what the core simulation (which has none) models,
for the unstable runs whose commands grow far beyond the default max_force."""
HISTORIES = ('drift', 'drift_velocity', 'accel', 'command', 'applied', 'ground')


@pytest.fixture(scope='module')
def setup():
    return load_setup()


def reference(setup, control=True, method='predictor'):
    """Run the core simulation of a set-up."""
    ground = episode_ground(setup.record, setup.pga_g, setup.duration, setup.sample_period)
    design = design_gain(setup.building, setup.sample_period, setup.Q, setup.R,
                         setup.design_delay, method) if control else None
    return simulate(setup.building, setup.sample_period, ground, design, setup.delay,
                    setup.force_limit)


def assert_same_history(got, expected, name):
    assert got.shape == expected.shape, name
    scale = max(float(np.max(np.abs(expected))), 1e-300)
    np.testing.assert_allclose(got, expected, rtol=0, atol=RTOL * scale, err_msg=name)


def assert_same_peaks(got, expected):
    assert got['stable'] == expected['stable']
    assert got['force_N'] == pytest.approx(expected['force_N'], rel=RTOL, abs=1e-300)
    for key in ('drift_m', 'accel_m_s2'):
        np.testing.assert_allclose(got[key], expected[key], rtol=RTOL, err_msg=key)


def assert_same_run(result, ref, histories=HISTORIES):
    assert_same_peaks(result.peaks(), ref.peaks())
    for name in histories:
        assert_same_history(getattr(result, name), getattr(ref, name), name)
    np.testing.assert_allclose(result.time, ref.time, rtol=0, atol=1e-12)
    assert result.diverged_at == ref.diverged_at
    assert result.spectral_radius == pytest.approx(ref.spectral_radius, rel=1e-12)


@pytest.mark.parametrize('control, design_delay, delay', [
    (False, 0.0, 0.0),        # uncontrolled building
    (True, 0.0, 0.0),         # DLQR, no delay
    (True, 0.16, 0.16),       # compensated, whole periods
    (True, 0.2, 0.2),         # 0.2 / 0.002 = 100.00000000000001
    (True, 0.159, 0.159),     # fractional: 80 T - 0.001 s
    (True, 0.199, 0.199),     # fractional: 100 T - 0.001 s
    (True, 0.0, 0.004),       # no-delay design, 4 ms actual delay: still stable
    (True, 0.0, 0.006),       # no-delay design, 6 ms: unstable, diverges
])
def test_episode_equals_core_simulation(setup, control, design_delay, delay):
    setup = setup.with_changes(design_delay=design_delay, delay=delay)
    result = run_episode(setup, control=control, overrides=UNLIMITED)
    ref = reference(setup, control)
    assert_same_run(result, ref)
    assert result.samples == ref.time.size
    if control:
        design = design_gain(setup.building, setup.sample_period, setup.Q, setup.R,
                             design_delay)
        rho = spectral_radius(setup.building, setup.sample_period, design, delay)
        assert result.stable == (rho < 1.0)
    else:
        assert not np.any(result.command)
    if result.stable:
        assert result.reason == 'completed' and result.samples == 4000
    print(f'{design_delay} / {delay}: {result.wall_time:.2f} s wall, {result.reason}')


def test_no_delay_design_is_unstable_at_6_ms_and_diverges(setup):
    result = run_episode(setup, design_delay=0.0, delay=0.006, overrides=UNLIMITED)
    assert not result.stable and result.reason == 'diverged'
    assert result.spectral_radius > 1.0
    assert np.max(np.abs(result.drift[-1])) > 0.1


@pytest.mark.parametrize('executor', ['single', 'events'])
def test_short_episode_with_either_executor(setup, executor):
    setup = setup.with_changes(duration=0.6, design_delay=0.159, delay=0.159)
    assert_same_run(run_episode(setup, executor=executor), reference(setup))


def test_sim_time_and_dare_gain_give_the_same_run(setup):
    setup = setup.with_changes(duration=0.6, design_delay=0.05, delay=0.05)
    result = run_episode(setup, method='dare', use_sim_time=True)
    assert_same_run(result, reference(setup, method='dare'))


def test_recorder_reads_as_it_goes_and_holds_at_most_read_every_messages(setup, monkeypatch):
    held = []
    read_channel = recorder_module.RecorderNode._read_channel

    def spy(node, channel):
        held.append(len(node._received[channel]))
        read_channel(node, channel)
    monkeypatch.setattr(recorder_channels, 'READ_EVERY', 64)
    monkeypatch.setattr(recorder_module.RecorderNode, '_read_channel', spy)
    setup = setup.with_changes(duration=0.6, design_delay=0.05, delay=0.05)
    assert_same_run(run_episode(setup), reference(setup))
    # 300 messages on each of the 5 topics: 4 full reads each while they come, the rest at the end.
    assert max(held) == 64 and held.count(64) >= 5 * 4


def test_force_limit_saturates_the_force_that_reaches_the_structure(setup):
    setup = setup.with_changes(duration=2.0, design_delay=0.2, delay=0.2, force_limit=1500.0)
    result = run_episode(setup)
    ref = reference(setup)
    assert_same_run(result, ref, histories=('drift', 'accel', 'command', 'ground'))
    # The recorder logs the force the delay node delivered; the plant clips it.
    assert_same_history(np.clip(result.applied, -1500.0, 1500.0), ref.applied, 'applied')
    assert result.saturated_samples == np.count_nonzero(np.abs(result.applied) > 1500.0) > 0


def test_recorder_writes_its_files(setup, tmp_path):
    setup = setup.with_changes(duration=0.2)
    result = run_episode(setup, output_dir=str(tmp_path / 'run'))
    summary = json.loads((tmp_path / 'run' / SUMMARY_FILE).read_text())
    ref = reference(setup)
    assert_same_peaks(summary, ref.peaks())
    assert summary['samples'] == 100 and summary['reason'] == 'completed'
    table = np.loadtxt(tmp_path / 'run' / HISTORIES_FILE, delimiter=',', skiprows=1)
    assert table.shape == (100, 1 + 3 * 3 + 1 + 2)
    assert_same_history(table[:, 11], ref.command[:, 0], 'command')
    assert_same_history(table[:, 1:4], result.drift, 'drift')


class PeaksListener(Node):
    """Asks for the peaks once mid-episode and keeps every peaks message."""

    def __init__(self, episode, ask_at):
        super().__init__('listener', namespace=episode.namespace, context=episode.context)
        self.summaries = []
        self._ask_at = ask_at * seconds_to_ns(episode.setup.sample_period)
        self._request = self.create_publisher(Empty, 'peaks_request', 10)
        self.create_subscription(JointState, 'state', self._on_state, 1000)
        self.create_subscription(
            String, 'peaks', lambda msg: self.summaries.append(json.loads(msg.data)), 10)

    def _on_state(self, msg):
        if msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == self._ask_at:
            self._request.publish(Empty())


def test_peaks_topic_at_the_end_and_on_request(setup):
    setup = setup.with_changes(duration=1.0)
    with Episode(setup) as episode:
        listener = episode.add_node(PeaksListener(episode, ask_at=200))
        result = episode.run()
        # The final summary is published once the recorder has everything; spin it out.
        for _ in range(50):
            if listener.summaries and listener.summaries[-1]['complete']:
                break
            episode.executor.spin_once(timeout_sec=0.1)
    partial, final = listener.summaries[0], listener.summaries[-1]
    assert not partial['complete'] and 200 <= partial['samples'] < 500
    assert partial['reason'] == 'running'
    assert final['complete'] and final['samples'] == 500 and final['reason'] == 'completed'
    assert_same_peaks(final, result.peaks())
    ref = reference(setup)
    # The partial peaks are those of the samples recorded by then.
    k = partial['samples']
    np.testing.assert_allclose(partial['drift_m'], np.max(np.abs(ref.drift[:k]), axis=0),
                               rtol=RTOL)


@pytest.mark.parametrize('clock_period, every', [(0.0, 1), (0.003, 2), (0.01, 5)])
def test_clock_steps_by_clock_period_and_reaches_the_episode_end(setup, clock_period, every):
    setup = setup.with_changes(duration=0.1)
    samples, period_ns = setup.n_samples, seconds_to_ns(setup.sample_period)
    ticks = []
    with Episode(setup, overrides={'plant': {'clock_period': clock_period}}) as episode:
        listener = episode.add_node(Node('clock_listener', **episode.node_options))
        listener.create_subscription(
            Clock, '/clock', lambda msg: ticks.append(msg.clock.sec * 10**9 + msg.clock.nanosec),
            1000)
        result = episode.run()
        episode.spin_until(lambda: ticks and ticks[-1] == samples * period_ns, timeout=5.0)
    # /clock at sample 0, then at the first sample clock_period after the previous tick, and
    # the end time N T; the loop itself does not depend on it.
    assert ticks == [k * period_ns for k in range(0, samples, every)] + [samples * period_ns]
    assert_same_peaks(result.summary(), reference(setup).peaks())


# -- acceleration feedback: the plant's noisy accelerometers, the controller's Kalman filter --

NOISE_SEED = 20


def noisy_overrides(rms, seed=NOISE_SEED):
    """Return the overrides: accelerometers of noise ``rms`` [m/s^2], a controller fed by them.

    The controller's filter is told the noise (V = rms^2 on each floor, the ground's rms), as
    the core's is by its sensors.
    """
    overrides = {node: dict(values) for node, values in UNLIMITED.items()}
    overrides['plant'].update(floor_accel_rms=[rms], ground_accel_rms=rms, sensor_seed=seed)
    overrides['controller'].update(feedback='acceleration', ground_rms=rms,
                                   measurement_covariance=[rms ** 2] * 3)
    return overrides


def filtered_reference(setup, rms, seed=NOISE_SEED):
    """Run the core's acceleration-feedback simulation with the same sensors and seed."""
    ground = episode_ground(setup.record, setup.pga_g, setup.duration, setup.sample_period)
    design = design_gain(setup.building, setup.sample_period, setup.Q, setup.R,
                         setup.design_delay)
    sensors = Sensors(setup.building, floor_rms=rms, ground_rms=rms)
    return simulate(setup.building, setup.sample_period, ground, design, setup.delay,
                    feedback='acceleration', sensors=sensors, sensor_seed=seed)


@pytest.mark.parametrize('delay, duration', [
    (0.0, 2.0), (0.16, 2.0), (0.159, 2.0),
    (0.2, 8.0),   # the paper's whole episode
])
def test_acceleration_feedback_with_sensor_noise_equals_core_bit_for_bit(
        setup, delay, duration):
    setup = setup.with_changes(duration=duration, design_delay=delay, delay=delay)
    result = run_episode(setup, overrides=noisy_overrides(REALISTIC_ACCEL_RMS))
    ref = filtered_reference(setup, REALISTIC_ACCEL_RMS)
    assert result.reason == 'completed' and result.samples == ref.time.size == 500 * duration
    for name in HISTORIES:
        np.testing.assert_array_equal(getattr(result, name), getattr(ref, name), err_msg=name)
    assert result.peaks()['drift_m'] == ref.peaks()['drift_m']
    assert result.stable and result.spectral_radius == pytest.approx(ref.spectral_radius,
                                                                     rel=1e-12)
    # The noise is in the loop: another seed commands other forces; full state differs too.
    other = filtered_reference(setup, REALISTIC_ACCEL_RMS, seed=NOISE_SEED + 1)
    assert not np.array_equal(other.command, result.command)
    assert not np.array_equal(reference(setup).command, result.command)


class SensorListener(Node):
    """Keeps the plant's sensors/ messages and its truth: stamps and values."""

    def __init__(self, episode):
        super().__init__('sensor_listener', **episode.node_options)
        self.got = {topic: [] for topic in ('sensors/floor_acceleration',
                                            'sensors/ground_acceleration',
                                            'floor_acceleration', 'ground_acceleration')}
        for topic in self.got:
            kind = Imu if topic.endswith('ground_acceleration') else JointState
            self.create_subscription(kind, topic, lambda msg, t=topic: self.got[t].append(
                read_ground(msg) if t.endswith('ground_acceleration') else
                read_floor_acceleration(msg, 3)), 1000)


def test_the_sensor_topics_carry_the_truth_plus_seeded_noise_the_truth_topics_none(setup):
    """The noise of each sensor message, against draws of a generator made in the test."""
    setup = setup.with_changes(duration=0.4, design_delay=0.16, delay=0.16)
    rms = np.array([0.01, 0.02, 0.03, 0.05])   # floors 1-3, then the ground
    overrides = {'plant': {'floor_accel_rms': rms[:3].tolist(), 'ground_accel_rms': rms[3],
                           'sensor_seed': 3}}
    with Episode(setup, overrides=overrides) as episode:
        listener = episode.add_node(SensorListener(episode))
        result = episode.run()
        episode.spin_until(lambda: all(len(v) == 200 for v in listener.got.values()), 5.0)
    got = {topic: (np.array([s for s, _ in v]), np.array([np.atleast_1d(x) for _, x in v]))
           for topic, v in listener.got.items()}
    period_ns = seconds_to_ns(setup.sample_period)
    for stamps, _ in got.values():
        assert stamps.tolist() == [k * period_ns for k in range(200)]
    draws = np.random.Generator(np.random.PCG64(3)).standard_normal((200, 4)) * rms
    # The truth: unchanged (the recorder's), and at lambda >= T the floor accelerations just
    # after kT are those the accelerometers see.
    np.testing.assert_array_equal(got['floor_acceleration'][1], result.accel)
    np.testing.assert_array_equal(got['ground_acceleration'][1][:, 0], result.ground)
    np.testing.assert_allclose(got['sensors/floor_acceleration'][1] - result.accel,
                               draws[:, :3], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(got['sensors/ground_acceleration'][1][:, 0],
                                  result.ground + draws[:, 3])


class LateSensorListener(Node):
    """Subscribes to sensors/floor_acceleration once the state of sample ``at`` arrived."""

    def __init__(self, episode, at):
        super().__init__('late_sensor_listener', **episode.node_options)
        self.got, self._at, self._subscribed = [], at, False
        self.create_subscription(JointState, 'state', self._on_state, 1000)

    def _on_state(self, msg):
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if not self._subscribed and stamp >= self._at:
            self._subscribed = True
            self.create_subscription(JointState, 'sensors/floor_acceleration',
                                     lambda m: self.got.append(read_floor_acceleration(m, 3)),
                                     1000)


def test_a_sensor_topic_no_one_reads_is_not_published_and_its_noise_goes_on(setup):
    """A sensors/ topic without a subscription is not computed: it would reach no one.

    A subscriber that joins mid-episode reads the seed's noise of the samples from then on.
    """
    # 500 samples, the listener subscribing at the 100th: the rest leaves time for matching.
    setup = setup.with_changes(duration=1.0, design_delay=0.16, delay=0.16)
    rms = np.array([0.01, 0.02, 0.03, 0.05])   # floors 1-3, then the ground
    overrides = {'plant': {'floor_accel_rms': rms[:3].tolist(), 'ground_accel_rms': rms[3],
                           'sensor_seed': 3}}
    period_ns = seconds_to_ns(setup.sample_period)
    with Episode(setup, overrides=overrides) as episode:
        published = {'accel': 0, 'ground': 0}
        for name in published:
            publisher = getattr(episode.plant._outputs, f'sensor_{name}')
            publisher.publish = (lambda msg, name=name, publish=publisher.publish:
                                 published.__setitem__(name, published[name] + 1)
                                 or publish(msg))
        listener = episode.add_node(LateSensorListener(episode, at=100 * period_ns))
        result = episode.run()
        episode.spin_until(lambda: listener.got and listener.got[-1][0] == 499 * period_ns,
                           5.0)
    assert result.samples == 500
    assert published['ground'] == 0          # never subscribed
    stamps = np.array([stamp for stamp, _ in listener.got])
    first = stamps[0] // period_ns
    assert 100 < first < 500 and published['accel'] == 500 - first
    assert stamps.tolist() == [k * period_ns for k in range(first, 500)]
    draws = np.random.Generator(np.random.PCG64(3)).standard_normal((500, 4)) * rms
    np.testing.assert_allclose(np.array([x for _, x in listener.got]) - result.accel[first:],
                               draws[first:, :3], rtol=0, atol=1e-12)
