"""The adaptive controller and the drifting delay node, in lockstep in one process.

The nodes are checked against the core's reference simulation under the same delay profile
(``core.adaptive_simulation.simulate_delay_profile``, the estimator and re-design inline): in
lockstep the controller waits for its estimator process before each state, so the switch
comes at the same sample and the whole command history is the core's.  The fixed design,
run through the same nodes, diverges after the step.  The delay node's drift is checked
against the release stamps written from the definition, kT + lambda(kT) without reordering.
"""

import csv
import json
import pathlib

import numpy as np
from mcap.reader import make_reader
import pytest

from conftest import require_rclpy

require_rclpy()
pytestmark = pytest.mark.ros

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from delay_lqr_ros.core.adaptive import adaptive_law  # noqa: E402
from delay_lqr_ros.core.adaptive_simulation import simulate_delay_profile  # noqa: E402
from delay_lqr_ros.core.config import load_setup  # noqa: E402
from delay_lqr_ros.core.delay_estimation import DelayEstimator  # noqa: E402
from delay_lqr_ros.core.delay_history import COLUMNS as DELAY_COLUMNS  # noqa: E402
from delay_lqr_ros.core.delay_profile import DelayProfile  # noqa: E402
from delay_lqr_ros.core.discretization import decompose_delay, seconds_to_ns  # noqa: E402
from delay_lqr_ros.core.estimator import DEFAULT_ACCEL_RMS, DelayAwareEstimator  # noqa: E402
from delay_lqr_ros.core.ground_motion import episode_ground  # noqa: E402
from delay_lqr_ros.core.sensors import SensorNoise, Sensors  # noqa: E402
from delay_lqr_ros.core.simulation import simulate  # noqa: E402
from delay_lqr_ros.core.stability import spectral_radius  # noqa: E402
from delay_lqr_ros.core.lqr import design_gain  # noqa: E402
from delay_lqr_ros.harness import Episode  # noqa: E402
from delay_lqr_ros.nodes.common.params import (  # noqa: E402
    DEFAULT_MAX_FORCE, DEFAULT_STALE_TOLERANCE)
from delay_lqr_ros.nodes.common.specs import defaults  # noqa: E402
from delay_lqr_ros.nodes.controller.adaptive_mode import MAX_BEHIND  # noqa: E402
from delay_lqr_ros.nodes.controller.adaptive_params import check_adaptive  # noqa: E402
from delay_lqr_ros.nodes.controller.estimator_worker import DESIGN  # noqa: E402
from delay_lqr_ros.nodes.controller.params import CONTROLLER_SPECS  # noqa: E402
from delay_lqr_ros.nodes.recorder.files import BAG_DIR, HISTORIES_FILE, SUMMARY_FILE  # noqa: E402

DESIGN_DELAY, STEPPED, STEP_AT = 0.020, 0.024, 3.0
LARGEST = 0.04
"""max_design_delay of the adaptive controller (the estimator searches to 1.25 times it)."""
ADAPTIVE = {'adaptive': True, 'max_design_delay': LARGEST}
STEP = {'drift': 'step', 'drift_delay': STEPPED, 'drift_start': STEP_AT}


def stamp_of(msg):
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


class Listener(Node):
    """Keeps the stamps of applied_force and the controller's /diagnostics statuses."""

    def __init__(self, episode):
        super().__init__('listener', namespace=episode.namespace, context=episode.context)
        self.applied = []
        self.statuses = []
        self.create_subscription(JointState, 'applied_force',
                                 lambda msg: self.applied.append(stamp_of(msg)), 1000)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 100)

    def _on_diagnostics(self, msg):
        self.statuses += [s for s in msg.status if s.name.endswith(
            f'{self.get_namespace()}/controller')]


def run(setup, controller=None, delay=None, output_dir=''):
    """Run an episode; return (result, the controller's adaptive law, listener, diagnostics)."""
    overrides = {'controller': controller or {}, 'delay': delay or {}}
    with Episode(setup, overrides=overrides, log_level='warn',
                 output_dir=output_dir) as episode:
        listener = episode.add_node(Listener(episode))
        result = episode.run(timeout=600)
        law = episode.controller.adaptive_law
        episode.spin_until(lambda: False, timeout=0.2)  # the statuses published so far
        listener.statuses.clear()
        episode.controller.health.publish()
        episode.spin_until(lambda: listener.statuses, timeout=10.0)
        values = episode.controller.adaptive_values()
    return result, law, listener, values


@pytest.fixture(scope='module')
def step_setup():
    return load_setup().with_changes(duration=4.0, design_delay=DESIGN_DELAY, delay=DESIGN_DELAY)


@pytest.fixture(scope='module')
def core_step(step_setup):
    """Return the core's adaptive run of the step: the reference the nodes must reproduce."""
    s = step_setup
    ground = episode_ground(s.record, s.pga_g, s.duration, s.sample_period)
    law = adaptive_law(s.building, s.sample_period, s.Q, s.R, DESIGN_DELAY, LARGEST,
                       max_force=DEFAULT_MAX_FORCE)
    return simulate_delay_profile(s.building, s.sample_period, ground, law.design,
                                  DelayProfile.step(DESIGN_DELAY, STEPPED, STEP_AT), law,
                                  load_cell=True)


@pytest.fixture(scope='module')
def adaptive_step(step_setup, tmp_path_factory):
    """Return the nodes' adaptive run of the step (its files in ``result.files``' directory)."""
    out = tmp_path_factory.mktemp('adaptive_step')
    return (*run(step_setup, ADAPTIVE, STEP, str(out)), out)


def test_a_delay_step_is_followed_by_the_adaptive_nodes_as_by_the_core(
        step_setup, core_step, adaptive_step):
    result, law, listener, values, _ = adaptive_step
    assert result.reason == 'completed' and result.samples == 2000
    # One switch, 0.020 -> 0.024 s, soon after the step, at the core's sample.
    assert [(s.old_delay, s.new_delay) for s in law.switches] == [
        (DESIGN_DELAY, pytest.approx(STEPPED, abs=2e-4))]
    assert [s.sample for s in law.switches] == [s.sample for s in core_step.switches]
    sample = law.switches[0].sample
    assert STEP_AT < sample * step_setup.sample_period < STEP_AT + 0.3
    docs = (pathlib.Path(__file__).resolve().parents[1] / 'docs' / 'adaptive.md').read_text()
    assert (f'one switch at sample {sample} = {sample * step_setup.sample_period:.3f} s'
            in ' '.join(docs.split()))
    # The same command history as the core's, to round-off.
    reference = core_step.result.command
    np.testing.assert_allclose(result.command, reference, rtol=0,
                               atol=1e-9 * np.max(np.abs(reference)))
    # Stable, and every story's peak drift within 10 % of a design matched from the start.
    s = step_setup
    ground = episode_ground(s.record, s.pga_g, s.duration, s.sample_period)
    matched = simulate(s.building, s.sample_period, ground,
                       design_gain(s.building, s.sample_period, s.Q, s.R, STEPPED), STEPPED)
    peaks = np.max(np.abs(result.drift), axis=0)
    matched_peaks = np.max(np.abs(matched.drift), axis=0)
    assert np.all(np.abs(peaks - matched_peaks) <= 0.10 * matched_peaks), (peaks, matched_peaks)
    # /diagnostics: the switch, the estimate and its confidence, level OK.
    assert values['adaptive.switches'] == 1
    old, _, new = values['adaptive.last_switch'].split()[:3]
    assert float(old) == DESIGN_DELAY and float(new) == pytest.approx(STEPPED, abs=2e-4)
    assert abs(float(values['adaptive.estimate_s']) - STEPPED) < 2e-4
    assert float(values['adaptive.confidence']) > 0.5
    status = listener.statuses[-1]
    assert status.level == DiagnosticStatus.OK
    assert {kv.key: kv.value for kv in status.values}['adaptive.switches'] == '1'


def test_the_fixed_design_goes_unstable_after_the_same_step(step_setup, adaptive_step, tmp_path):
    """Unstable under 0.024 s, its response grows after the step until the actuator saturates.

    (Without a capacity it diverges, as the core shows: docs/adaptive.md.)
    """
    result, law, _, values = run(step_setup, {}, STEP, str(tmp_path))
    assert law is None and values == {}
    # Nothing of the adaptive mode is recorded: no delay history, column, summary entry, topic.
    assert result.delays is None and 'adaptive' not in result.summary()
    with (tmp_path / HISTORIES_FILE).open() as stream:
        assert not set(next(csv.reader(stream))) & set(DELAY_COLUMNS)
    assert 'adaptive_delay' not in bag_topics(tmp_path)
    s = step_setup
    design = design_gain(s.building, s.sample_period, s.Q, s.R, DESIGN_DELAY)
    assert result.spectral_radius == pytest.approx(
        spectral_radius(s.building, s.sample_period, design, STEPPED))
    assert not result.stable and result.spectral_radius > 1.05
    step = round(STEP_AT / s.sample_period)
    saturated = np.flatnonzero(np.abs(result.command[:, 0]) >= DEFAULT_MAX_FORCE * (1 - 1e-12))
    assert saturated.size and saturated[0] > step
    last_second = slice(-round(1.0 / s.sample_period), None)
    adaptive = adaptive_step[0]
    assert np.max(np.abs(adaptive.command)) < 0.2 * DEFAULT_MAX_FORCE
    assert np.max(np.abs(result.drift[last_second])) > 2 * np.max(
        np.abs(adaptive.drift[last_second]))


SENSED = {'floor_acceleration': 'sensors/floor_acceleration',
          'ground_acceleration': 'sensors/ground_acceleration'}
"""The adaptive controller's remapping onto the plant's noisy accelerometers."""


def test_on_noisy_accelerometers_the_adaptive_nodes_follow_the_step_as_the_core(step_setup):
    """The estimator on the plant's noisy accelerometers: the core's run with the same noise.

    The controller is remapped onto the sensors/ topics, 0.0294 m/s^2 on every accelerometer,
    the ground's too.  The core's run with the same seeded noise
    (``simulate_delay_profile(noise=...)``) switches at the same sample, once, to within T/4
    of the stepped delay, and commands the same forces.
    """
    s, rms, seed = step_setup, DEFAULT_ACCEL_RMS, 5
    overrides = {'plant': {'floor_accel_rms': [rms], 'ground_accel_rms': rms,
                           'sensor_seed': seed},
                 'controller': {**ADAPTIVE, 'adaptive_accel_noise': rms}, 'delay': STEP}
    with Episode(s, overrides=overrides, remap={'controller': SENSED},
                 log_level='warn') as episode:
        result = episode.run(timeout=600)
        law = episode.controller.adaptive_law
    ground = episode_ground(s.record, s.pga_g, s.duration, s.sample_period)
    core_law = adaptive_law(s.building, s.sample_period, s.Q, s.R, DESIGN_DELAY, LARGEST,
                            estimator={'accel_noise': rms}, max_force=DEFAULT_MAX_FORCE)
    core = simulate_delay_profile(
        s.building, s.sample_period, ground, core_law.design,
        DelayProfile.step(DESIGN_DELAY, STEPPED, STEP_AT), core_law, load_cell=True,
        noise=SensorNoise(Sensors(s.building, floor_rms=rms, ground_rms=rms), seed))
    assert result.reason == 'completed' and result.samples == 2000
    [switch] = law.switches
    assert [(c.sample, c.old_delay) for c in core.switches] == [(switch.sample, DESIGN_DELAY)]
    assert abs(switch.new_delay - STEPPED) < s.sample_period / 4
    assert switch.new_delay == pytest.approx(core.switches[0].new_delay, abs=1e-9)
    reference = core.result.command
    np.testing.assert_allclose(result.command, reference, rtol=0,
                               atol=1e-9 * np.max(np.abs(reference)))
    # The noise reached the estimator: the noise-free run switches elsewhere, or to another
    # delay.
    exact = simulate_delay_profile(
        s.building, s.sample_period, ground, core_law.design,
        DelayProfile.step(DESIGN_DELAY, STEPPED, STEP_AT),
        adaptive_law(s.building, s.sample_period, s.Q, s.R, DESIGN_DELAY, LARGEST,
                     estimator={'accel_noise': rms}, max_force=DEFAULT_MAX_FORCE),
        load_cell=True)
    assert [(c.sample, c.new_delay) for c in exact.switches] != [
        (switch.sample, switch.new_delay)]


def bag_topics(out):
    """Return {topic suffix: message count} of the episode's bag in ``out``."""
    with (out / BAG_DIR / f'{BAG_DIR}.mcap').open('rb') as stream:
        summary = make_reader(stream).get_summary()
    return {channel.topic.rsplit('/', 1)[1]: summary.statistics.channel_message_counts[id_]
            for id_, channel in summary.channels.items()}


def test_the_recorder_keeps_the_delays_as_the_core_has_them(
        step_setup, core_step, adaptive_step):
    """The estimate, confidence and design delay of each sample, and the actual delay.

    The reference is the core's run of the same step (its estimator and re-design inline);
    the nodes' history comes from the recorder (``adaptive_delay`` and the releases).
    """
    result, law, _, _, out = adaptive_step
    delays = result.delays
    n = result.samples
    # The estimates of the last samples may come after the episode's end; the rest are in,
    # from sample 0 on, far past the switch.
    recorded = np.flatnonzero(np.isfinite(delays.estimate))
    assert recorded[0] == 0 and np.all(np.diff(recorded) == 1)
    assert recorded[-1] > law.switches[0].sample + 100
    np.testing.assert_allclose(delays.estimate[recorded], core_step.estimate[recorded],
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(delays.confidence[recorded], core_step.confidence[recorded],
                               rtol=0, atol=1e-6)
    np.testing.assert_array_equal(delays.design_delay[recorded],
                                  core_step.design_delay[recorded])
    # The design delay steps once, at the switch, from 0.020 s to the switched-to delay.
    assert delays.design_delay[law.switches[0].sample - 1] == DESIGN_DELAY
    assert delays.design_delay[law.switches[0].sample] == law.switches[0].new_delay
    # The actual delay: the delay node's, from its definition lambda(kT) (no reordering
    # on a step up), for every command.
    expected = np.where(np.arange(n) * step_setup.sample_period < STEP_AT, DESIGN_DELAY,
                        STEPPED)
    np.testing.assert_allclose(delays.actual_delay, expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(delays.actual_delay, core_step.actual_delay[:n], rtol=0,
                               atol=1e-9)
    # The files: the columns of histories.csv, the summary's entry, the topic in the bag.
    with (out / HISTORIES_FILE).open() as stream:
        rows = list(csv.reader(stream))
    assert rows[0][-4:] == list(DELAY_COLUMNS)
    table = np.array(rows[1:], dtype=float)
    np.testing.assert_array_equal(table[:, -4:], delays.columns())
    summary = json.loads((out / SUMMARY_FILE).read_text())['adaptive']
    assert summary['switches'] == 1
    assert summary['design_delay_s'] == law.switches[0].new_delay
    assert summary['estimated_samples'] == recorded.size
    assert bag_topics(out)['adaptive_delay'] == recorded.size


class AdaptiveDelayListener(Node):
    """Keeps the controller's ``adaptive_delay`` messages as sent: {stamp: (estimate, ...)}."""

    def __init__(self, episode):
        super().__init__('delay_listener', namespace=episode.namespace, context=episode.context)
        self.sent = {}
        self.create_subscription(JointState, 'adaptive_delay', self._on_delay, 1000)

    def _on_delay(self, msg):
        self.sent.setdefault(stamp_of(msg), tuple(msg.position))


def test_the_recorder_places_a_real_time_delay_history_by_its_wall_clock_stamps(tmp_path):
    """Real time: each sample's row holds what the controller sent for that sample's stamp.

    How many samples get an estimate depends on the machine (the estimator runs in its own
    process and a loaded machine delays it); where each one goes does not: the stamps are the
    wall clock's kT, placed from the plant's start.
    """
    setup = load_setup().with_changes(sample_period=0.01, duration=3.0,
                                      design_delay=DESIGN_DELAY, delay=DESIGN_DELAY)
    overrides = {'controller': ADAPTIVE,
                 'plant': {'watchdog_timeout': 5.0, 'max_late_fraction': 0.0}}
    with Episode(setup, mode='realtime', overrides=overrides, log_level='error',
                 output_dir=str(tmp_path)) as episode:
        listener = episode.add_node(AdaptiveDelayListener(episode))
        result = episode.run(timeout=120.0)
        episode.spin_until(lambda: False, timeout=0.5)  # the last messages to the listener
    delays, period = result.delays, round(setup.sample_period * 1e9)
    assert delays is not None, 'no delay history recorded'
    recorded = np.flatnonzero(np.isfinite(delays.estimate))
    assert recorded.size > 0
    start = result.realtime['start_ns']
    for k in recorded:
        sent = listener.sent.get(start + k * period)
        if sent is not None:  # the listener may have missed one the recorder has
            assert (delays.estimate[k], delays.confidence[k], delays.design_delay[k]) == sent
    assert sum(start + k * period in listener.sent for k in recorded) >= 0.9 * recorded.size
    # No stamp off the grid, none before the start: every message the recorder kept is placed.
    assert all((stamp - start) % period == 0 and stamp >= start for stamp in listener.sent)
    # The actual delay of each command applied, as measured: never before its release at
    # kT + lambda, never past the plant's stale_tolerance after it (such a force is refused).
    actual = delays.actual_delay[np.isfinite(delays.actual_delay)]
    assert actual.size > 0.5 * result.samples
    assert np.all(actual >= DESIGN_DELAY - 1e-9)
    assert np.all(actual <= DESIGN_DELAY + DEFAULT_STALE_TOLERANCE)
    summary = json.loads((tmp_path / SUMMARY_FILE).read_text())['adaptive']
    assert summary['estimated_samples'] == recorded.size
    assert bag_topics(tmp_path)['adaptive_delay'] >= recorded.size


def test_a_matched_design_is_not_made_worse():
    setup = load_setup().with_changes(duration=3.0, design_delay=DESIGN_DELAY,
                                      delay=DESIGN_DELAY)
    fixed, _, _, _ = run(setup)
    adaptive, law, _, _ = run(setup, ADAPTIVE)
    assert law.switches == [] and law.refusals == []
    fixed_peaks = np.max(np.abs(fixed.drift), axis=0)
    np.testing.assert_allclose(np.max(np.abs(adaptive.drift), axis=0), fixed_peaks,
                               rtol=0.005)


def test_an_estimate_beyond_the_largest_design_delay_keeps_the_design_and_warns():
    setup = load_setup().with_changes(duration=1.5, design_delay=DESIGN_DELAY, delay=0.03)
    result, law, listener, values = run(
        setup, {'adaptive': True, 'max_design_delay': 0.025})
    assert law.switches == [] and law.refusals
    assert law.design.delay == DESIGN_DELAY
    assert 'outside [0, 0.025] s' in law.refusals[-1].reason
    status = listener.statuses[-1]
    assert status.level == DiagnosticStatus.WARN
    assert 'outside [0, 0.025] s' in status.message
    assert int(values['adaptive.refusals']) == len(law.refusals)


def test_a_failed_design_keeps_the_design_and_warns(step_setup):
    with Episode(step_setup, overrides={'controller': ADAPTIVE}, log_level='error') as episode:
        controller = episode.controller
        assert controller.health_warning() == ''
        controller._take((DESIGN, 0.03, None, 'LinAlgError: no stabilizing solution'))
        assert controller.adaptive_law.design.delay == DESIGN_DELAY
        assert 'no stabilizing solution' in controller.health_warning()


@pytest.mark.parametrize('name, value', [
    ('design_delay', 0.03), ('q', [1.0] * 6), ('gain_method', 'dare'), ('enabled', False)])
def test_a_design_change_is_refused_in_adaptive_mode(step_setup, name, value):
    with Episode(step_setup, overrides={'controller': ADAPTIVE}, log_level='fatal') as episode:
        controller = episode.controller
        [outcome] = controller.set_parameters([Parameter(name, value=value)])
        assert not outcome.successful
        assert f'{name}: fixed in adaptive mode' in outcome.reason
        assert controller.adaptive_law.design.delay == DESIGN_DELAY
        [outcome] = controller.set_parameters([Parameter('rejoin_time', value=2.0)])
        assert outcome.successful, outcome.reason


def drifting_stamps(n_samples, period_ns, initial, final, start, end):
    """Release stamps from the definition: kT + lambda(kT), never before the previous one."""
    stamps = []
    for k in range(n_samples):
        t = k * period_ns / 1e9
        if t < start:
            delay = initial
        elif t >= end:
            delay = final
        else:
            delay = initial + (final - initial) * (t - start) / (end - start)
        stamp = k * period_ns + seconds_to_ns(delay)
        stamps.append(max(stamp, stamps[-1]) if stamps else stamp)
    return stamps


@pytest.mark.parametrize('drift', [
    {'drift': 'ramp', 'drift_delay': 0.01, 'drift_start': 0.2, 'drift_end': 0.8},
    {'drift': 'step', 'drift_delay': 0.004, 'drift_start': 0.5}])
def test_the_delay_node_drifts_as_its_profile_says_without_reordering(drift):
    setup = load_setup().with_changes(duration=1.0, design_delay=0.02, delay=0.02)
    result, _, listener, _ = run(setup, {}, drift)
    period_ns = seconds_to_ns(setup.sample_period)
    end = drift.get('drift_end', drift['drift_start'])
    expected = drifting_stamps(result.samples, period_ns, 0.02, drift['drift_delay'],
                               drift['drift_start'], end)
    assert listener.applied == expected
    assert all(b >= a for a, b in zip(listener.applied, listener.applied[1:]))


@pytest.mark.parametrize('values, reason', [
    ({'adaptive_hysteresis': 0.001}, 'adaptive_hysteresis: expected less than the threshold'),
    ({'adaptive_window': 0.01}, 'adaptive_window: expected at least 8 samples'),
    ({'enabled': False}, 'adaptive: true needs enabled: true')])
def test_adaptive_parameters_that_cannot_work_are_refused(step_setup, values, reason):
    with pytest.raises(ValueError, match=reason):
        Episode(step_setup, overrides={'controller': {**ADAPTIVE, **values}}, log_level='fatal')


def test_a_memory_out_of_range_is_refused_with_its_range(step_setup):
    from rclpy.exceptions import InvalidParameterValueException

    with pytest.raises(InvalidParameterValueException,
                       match=r'adaptive_memory: expected a value in \[0, 60\] s, got -1 s'):
        Episode(step_setup, overrides={'controller': {**ADAPTIVE, 'adaptive_memory': -1.0}},
                log_level='fatal')


def test_a_ramp_that_ends_before_it_starts_is_refused(step_setup):
    with pytest.raises(ValueError, match='drift_end: expected at least drift_start = 1 s'):
        Episode(step_setup, overrides={'delay': {'drift': 'ramp', 'drift_start': 1.0,
                                                 'drift_end': 0.5}}, log_level='fatal')


def test_a_controller_restarted_mid_episode_starts_from_its_design_delay():
    """Real time (a lockstep plant would wait for the state the new controller never saw).

    The new controller's law, estimator and history start from the configured design delay,
    not from what the old one had switched to.  Whether it switches again within the episode
    depends on the machine (in real time the loop's delay is the nominal one plus the
    releases' lateness, and windows a loaded machine's missed ticks disturb fit no delay):
    the tracking itself is the lockstep tests' part.
    """
    from delay_lqr_ros.nodes.controller.node import ControllerNode

    setup = load_setup().with_changes(sample_period=0.01, duration=4.0,
                                      design_delay=DESIGN_DELAY, delay=STEPPED)
    overrides = {'controller': ADAPTIVE,
                 'plant': {'watchdog_timeout': 5.0, 'max_late_fraction': 0.0}}
    with Episode(setup, mode='realtime', overrides=overrides, log_level='error') as episode:
        assert episode.spin_until(lambda: episode.plant.sample >= 200, timeout=60.0)
        first = episode.controller.adaptive_law
        episode.remove_node(episode.controller)
        episode.controller = episode.add_node(ControllerNode(
            parameter_overrides=episode.parameters['controller'], **episode.node_options))
        second = episode.controller.adaptive_law
        assert second is not first and second.switches == []
        assert second.design.delay == DESIGN_DELAY and second.estimate.delay == DESIGN_DELAY
        assert second.law.max_l == round(LARGEST / setup.sample_period)
        restarted = episode.plant.sample
        result = episode.run(timeout=60.0)
    assert result.samples == 400
    assert np.max(np.abs(result.command[restarted + 10:])) > 0.0  # the new one commands
    assert all(s.old_delay == DESIGN_DELAY for s in second.switches[:1])


@pytest.mark.parametrize('ground_noise, expected', [(0.0, None), (0.3, 0.3)])
def test_the_ground_accelerometers_noise_reaches_the_estimator(ground_noise, expected):
    # 0 is the floors' (the estimator's default); the estimator of the config must build.
    setup = load_setup()
    values = {**defaults(CONTROLLER_SPECS, setup), 'adaptive': True,
              'adaptive_ground_noise': ground_noise}
    config = check_adaptive(values, setup.building, setup.design_delay)
    assert config.estimator['ground_noise'] == expected
    DelayEstimator(setup.building, setup.sample_period, **config.estimator)


def test_on_acceleration_feedback_the_adaptive_nodes_follow_the_step_as_the_core(step_setup):
    """What a rig has: accelerometers only, and a delay that steps.

    The controller feeds its law the Kalman filter's estimate from the plant's noisy
    sensors/ topics (``feedback: acceleration``), and its delay estimator reads the same
    topics (remapped).  The core's run with the same filter, law and seeded noise
    (``simulate_delay_profile(estimator=...)``) switches at the same sample and commands the
    same forces; the switch retunes the node's filter to the new delay, as the core's.
    """
    s, rms, seed = step_setup, DEFAULT_ACCEL_RMS, 5
    overrides = {'plant': {'floor_accel_rms': [rms], 'ground_accel_rms': rms,
                           'sensor_seed': seed},
                 'controller': {**ADAPTIVE, 'adaptive_accel_noise': rms,
                                'feedback': 'acceleration', 'ground_rms': rms,
                                'measurement_covariance': [rms ** 2] * 3},
                 'delay': STEP}
    with Episode(s, overrides=overrides, remap={'controller': SENSED},
                 log_level='warn') as episode:
        result = episode.run(timeout=600)
        law, kalman = episode.controller.adaptive_law, episode.controller.estimator
    ground = episode_ground(s.record, s.pga_g, s.duration, s.sample_period)
    sensors = Sensors(s.building, floor_rms=rms, ground_rms=rms)
    core_law = adaptive_law(s.building, s.sample_period, s.Q, s.R, DESIGN_DELAY, LARGEST,
                            estimator={'accel_noise': rms}, max_force=DEFAULT_MAX_FORCE)
    core_kalman = DelayAwareEstimator(sensors, s.sample_period, DESIGN_DELAY,
                                      max_l=core_law.law.max_l)
    core = simulate_delay_profile(
        s.building, s.sample_period, ground, core_law.design,
        DelayProfile.step(DESIGN_DELAY, STEPPED, STEP_AT), core_law, load_cell=True,
        noise=SensorNoise(sensors, seed), estimator=core_kalman)
    assert result.reason == 'completed' and result.samples == 2000
    [switch] = law.switches
    assert [c.sample for c in core.switches] == [switch.sample]
    assert STEP_AT < switch.sample * s.sample_period and abs(switch.new_delay - STEPPED) < (
        s.sample_period / 4)
    reference = core.result.command
    np.testing.assert_allclose(result.command, reference, rtol=0,
                               atol=1e-9 * np.max(np.abs(reference)))
    assert (kalman.delay_periods, kalman.delay_lead) == (core_kalman.delay_periods,
                                                         core_kalman.delay_lead)
    assert core.result.stable


def test_in_real_time_on_acceleration_feedback_the_estimates_go_on_while_the_filter_settles():
    """Real time on accelerometers: the filter's settling hold keeps taking the estimates.

    A real-time start counts as joining a running episode: the controller holds zero force
    while its filter settles (here 167 samples at T = 10 ms), and its estimator's answers are
    taken all the same, so samples of the hold beyond the worker's ``MAX_BEHIND`` get
    estimates (before, the hold left the answers waiting: the worker fell 64 behind and every
    later sample of the hold was left out).  The filter follows the law's design delay.  How
    the estimate then tracks depends on the machine (real-time delays include the releases'
    lateness): that is the lockstep test's part.
    """
    rms = DEFAULT_ACCEL_RMS
    setup = load_setup().with_changes(sample_period=0.01, duration=3.0,
                                      design_delay=DESIGN_DELAY, delay=DESIGN_DELAY)
    overrides = {'plant': {'floor_accel_rms': [rms], 'ground_accel_rms': rms,
                           'sensor_seed': 5, 'watchdog_timeout': 5.0,
                           'max_late_fraction': 0.0},
                 'controller': {**ADAPTIVE, 'adaptive_accel_noise': rms,
                                'feedback': 'acceleration', 'ground_rms': rms,
                                'measurement_covariance': [rms ** 2] * 3}}
    with Episode(setup, mode='realtime', overrides=overrides, remap={'controller': SENSED},
                 log_level='error') as episode:
        listener = episode.add_node(AdaptiveDelayListener(episode))
        result = episode.run(timeout=120.0)
        episode.spin_until(lambda: False, timeout=0.5)  # the last messages to the listener
        controller = episode.controller
        law, kalman = controller.adaptive_law, controller.estimator
        held = controller.feedback_health()['filter_settling_held']
    assert result.reason == 'completed' and result.samples == 300
    hold = max(kalman.settling_samples, round(DESIGN_DELAY / setup.sample_period))
    assert held == hold > MAX_BEHIND + 20
    start, period = result.realtime['start_ns'], round(setup.sample_period * 1e9)
    during = [k for k in ((stamp - start) // period for stamp in listener.sent)
              if MAX_BEHIND + 10 <= k < hold]
    assert during, 'no estimate for the samples of the hold beyond MAX_BEHIND'
    assert (kalman.delay_periods, kalman.delay_lead) == decompose_delay(
        law.design.delay, setup.sample_period)


def test_a_remapping_of_a_node_the_episode_has_not_is_refused(step_setup):
    with pytest.raises(ValueError, match=r"remap: no node \['sensor'\]"):
        Episode(step_setup, remap={'sensor': SENSED})
