"""Re-design and switch, refusals, and no change where nothing is to adapt.

The policy's threshold, hysteresis and dwell; the switch at a sample boundary, its jump and
its blend; estimates and designs that are refused.

The law's commands are checked against U = -L [Z; U(k-l); ...; U(k-1)] computed here from the
commands the law issued; the estimator is replaced by a script of estimates where the policy
alone is under test.
"""

import functools
import itertools

import numpy as np
import pytest

from delay_lqr_ros.core.adaptive import (
    adaptive_law, AdaptiveError, AdaptiveLaw, RedesignPolicy, RedesignSettings)
from delay_lqr_ros.core.adaptive_simulation import simulate_delay_profile
from delay_lqr_ros.core.config import load_setup
from delay_lqr_ros.core.delay_estimation import DelayEstimate
from delay_lqr_ros.core.discretization import decompose_delay
from delay_lqr_ros.core.estimator import DelayAwareEstimator
from delay_lqr_ros.core.delay_profile import DelayProfile, DelayProfileError
from delay_lqr_ros.core.ground_motion import episode_ground
from delay_lqr_ros.core.lqr import design_gain, WeightError
from delay_lqr_ros.core.sensors import SensorNoise, Sensors
from delay_lqr_ros.core.simulation import simulate

SETUP = load_setup()
T = SETUP.sample_period
BUILDING = SETUP.building
N_STATES, N_ACTUATORS = 2 * BUILDING.n_stories, BUILDING.n_actuators
designer = functools.partial(design_gain, BUILDING, T, SETUP.Q, SETUP.R)


class ScriptedEstimator:
    """Gives the estimates of a list, one per sample (a stand-in for DelayEstimator)."""

    def __init__(self, delays):
        self._delays = iter(delays)
        self.estimate = DelayEstimate(float('nan'), 0.0, False, float('nan'))

    def update(self, command, accel, ground, force=None):
        self.estimate = DelayEstimate(next(self._delays), 1.0, True, 0.0)
        return self.estimate


def run_policy(estimates, design_delay=0.02, **settings):
    """Return the samples at which the policy asks for a design, following its switches."""
    policy = RedesignPolicy(RedesignSettings(0.05, **settings), T)
    asked = []
    for k, estimate in enumerate(estimates):
        target = policy.update(k, estimate, design_delay)
        if target is not None:
            asked.append((k, target))
            design_delay = target
    return asked


def test_a_lasting_deviation_asks_after_the_dwell_and_a_short_one_never():
    settings = {'threshold': 0.001, 'hysteresis': 0.0005, 'dwell': 0.02}
    asked = run_policy([0.02] * 10 + [0.024] * 40, **settings)
    assert asked == [(19, pytest.approx(0.024))]   # the 10th sample (0.02 s) of the deviation
    assert run_policy([0.02] * 10 + [0.024] * 9 + [0.02] * 40, **settings) == []
    # Within the hysteresis band the dwell goes on: 0.0208 is inside (threshold - hysteresis,
    # threshold) of 0.02.
    asked = run_policy([0.0225] * 5 + [0.0208] * 10, **settings)
    assert [k for k, _ in asked] == [9]
    # Below the band the dwell ends.
    assert run_policy([0.0225] * 5 + [0.0203] * 10 + [0.0225] * 3, **settings) == []


def test_alternating_noise_asks_for_nothing_and_biased_noise_switches_once():
    sign = np.where(np.arange(5000) % 2, 1.0, -1.0)
    assert run_policy(0.02 + 0.003 * sign) == []
    # Around 0.024: one switch there, then the mean of the alternating estimates is the design.
    asked = run_policy(0.024 + 0.003 * sign)
    assert len(asked) == 1 and asked[0][1] == pytest.approx(0.024)


def test_the_dwell_bounds_the_switch_rate():
    rng = np.random.default_rng(7)
    # Random levels held for a random 1..30 samples: the worst a noisy estimate can do.
    levels = np.repeat(rng.uniform(0.0, 0.05, 2000), rng.integers(1, 30, 2000))[:10000]
    dwell = 0.02
    asked = run_policy(levels, dwell=dwell)
    assert len(asked) > 10
    gaps = np.diff([k for k, _ in asked]) * T
    assert np.min(gaps) >= dwell
    assert len(asked) <= len(levels) * T / dwell + 1


def test_with_samples_missing_the_dwell_is_time_and_a_switch_carries_its_sample():
    # A worker's answers as a real-time node reviews them: every third sample lost, so the
    # estimates come for samples 0, 1, 3, 4, 6, ... and the states at every sample.  Before,
    # the dwell counted estimates (0.01 s took 7-8 samples here, not 5) and the switch was
    # labelled with the count of estimates (the bench's switch times then came before the
    # step they followed).
    old, new = designer(0.02), designer(0.05)
    law = AdaptiveLaw(old, N_STATES, N_ACTUATORS, None,
                      RedesignSettings(0.06, dwell=0.01, blend=0.0), T)
    deviation_from = 30
    z = np.zeros(N_STATES)
    for k in range(60):
        law.boundary(z, k)
        law.law.command(z)
        if k % 3 == 2:
            continue                    # lost: no estimate for it
        delay = 0.05 if k >= deviation_from else 0.02
        law.review(DelayEstimate(delay, 1.0, True, 0.0), k)
        if law.requested is not None:
            asked = k
            law.offer(new)
    # The deviation began at sample 30; 0.01 s = 5 samples later, at sample 34, it is asked
    # for (sample 32 was lost, counted all the same); the switch comes at the next state.
    assert asked == deviation_from + 4
    [switch] = law.switches
    assert switch.sample == asked + 1 and switch.new_delay == pytest.approx(0.05)


def test_switch_at_a_sample_boundary_with_the_commanded_history():
    old, new = designer(0.02), designer(0.05)
    delays = [0.02] * 5 + [0.05] * 100
    law = AdaptiveLaw(old, N_STATES, N_ACTUATORS, ScriptedEstimator(delays),
                      RedesignSettings(0.06, dwell=0.01, blend=0.0), T, designer)
    assert law.law.max_l == 30          # the longest design's history is kept from the start
    rng = np.random.default_rng(3)
    issued = []
    for k in range(40):
        z = rng.normal(0, 1e-3, N_STATES)
        before = law.design
        u = law.command(z)
        # The command of the design in use at the sample's start, on the commands issued.
        past = np.zeros((max(0, before.delay_periods - len(issued)),
                         N_ACTUATORS)).tolist() + issued[-before.delay_periods:]
        if law.switches and law.switches[-1].sample == k:
            design = new
            history = (np.zeros((design.delay_periods - len(issued),
                                 N_ACTUATORS)).tolist() + issued)[-design.delay_periods:]
            expected = -design.gain @ np.concatenate([z, np.ravel(history)])
            jump = np.max(np.abs(expected + before.gain @ np.concatenate([z, np.ravel(past)])))
            assert law.switches[-1].jump == pytest.approx(jump, rel=1e-9)
        else:
            expected = -before.gain @ np.concatenate([z, np.ravel(past)])
        np.testing.assert_allclose(u, expected, rtol=1e-12, atol=1e-9)
        issued.append(u.tolist())
        law.observe([0.0] * BUILDING.n_stories, 0.0)
    [switch] = law.switches
    assert (switch.old_delay, switch.new_delay, switch.blend_samples) == (
        0.02, pytest.approx(0.05), 0)
    # Asked at sample 9 (the 5th of 0.05: 0.01 s), used from sample 10 on.
    assert switch.sample == 10
    assert law.design is not old and law.design.delay == pytest.approx(0.05)
    assert law.status()['level'] == 'OK' and law.status()['switches'] == 1


def test_a_jump_above_max_jump_is_blended_linearly():
    old, new = designer(0.02), designer(0.024)
    blend = 0.01
    law = AdaptiveLaw(old, N_STATES, N_ACTUATORS, ScriptedEstimator([0.02] * 200),
                      RedesignSettings(0.05, blend=blend, max_jump=0.0), T)
    z = np.full(N_STATES, 1e-3)
    for _ in range(30):
        law.command(z)
        law.observe([0.0] * 3, 0.0)
    law.offer(new)
    samples = round(blend / T)
    for step in range(1, samples + 2):
        l = max(old.delay_periods, new.delay_periods)
        history = law.law.history(l).ravel()
        padded_old = np.zeros((N_ACTUATORS, N_STATES + l * N_ACTUATORS))
        padded_old[:, :N_STATES] = old.gain[:, :N_STATES]
        padded_old[:, N_STATES + (l - old.delay_periods) * N_ACTUATORS:] = old.gain[:, N_STATES:]
        u_old = -padded_old @ np.concatenate([z, history])
        u_new = -new.gain @ np.concatenate([z, history[(l - new.delay_periods) * N_ACTUATORS:]])
        weight = min(step / samples, 1.0)
        u = law.command(z)
        np.testing.assert_allclose(u, (1 - weight) * u_old + weight * u_new, rtol=1e-9)
        law.observe([0.0] * 3, 0.0)
    assert law.switches[0].blend_samples == samples
    assert law.law.design is new


def test_an_estimate_outside_the_allowed_range_keeps_the_design_and_warns():
    design = designer(0.02)
    law = AdaptiveLaw(design, N_STATES, N_ACTUATORS, ScriptedEstimator([0.09] * 100),
                      RedesignSettings(0.05, dwell=0.01), T, designer)
    for _ in range(50):
        law.command(np.zeros(N_STATES))
        law.observe([0.0] * 3, 0.0)
    assert law.switches == [] and law.design is design and law.law.design is design
    status = law.status()
    assert status['level'] == 'WARN' and status['refusals'] >= 1
    assert 'outside [0, 0.05]' in status['last_refusal']


def test_a_failed_design_keeps_the_design_and_warns():
    def failing(delay):
        raise WeightError(f'no design for {delay}')

    design = designer(0.02)
    law = AdaptiveLaw(design, N_STATES, N_ACTUATORS, ScriptedEstimator([0.03] * 100),
                      RedesignSettings(0.05, dwell=0.01), T, failing)
    for _ in range(50):
        law.command(np.zeros(N_STATES))
        law.observe([0.0] * 3, 0.0)
    assert law.switches == [] and law.law.design is design
    assert law.status()['level'] == 'WARN'
    assert 'failed: no design for' in law.status()['last_refusal']
    # A design offered from elsewhere (a worker) that does not fit the law is refused too.
    law.offer(designer(0.2))
    law.command(np.zeros(N_STATES))
    assert law.law.design is design and 'l <= 25' in law.refusals[-1].reason


def test_requests_wait_for_a_worker_without_a_designer():
    law = AdaptiveLaw(designer(0.02), N_STATES, N_ACTUATORS, ScriptedEstimator([0.03] * 100),
                      RedesignSettings(0.05, dwell=0.01), T)
    for _ in range(20):
        law.command(np.zeros(N_STATES))
        law.observe([0.0] * 3, 0.0)
    assert law.requested == pytest.approx(0.03) and law.switches == []
    law.offer(designer(law.requested))
    assert law.requested is None
    law.command(np.zeros(N_STATES))
    assert law.design.delay == pytest.approx(0.03) and len(law.switches) == 1


@pytest.mark.parametrize('kwargs, message', [
    ({'threshold': 0.0}, 'threshold'), ({'hysteresis': 0.001}, 'hysteresis'),
    ({'dwell': -1.0}, 'dwell'), ({'blend': float('nan')}, 'blend'),
    ({'max_design_delay': -0.1}, 'max_design_delay')])
def test_bad_settings_are_refused_by_name(kwargs, message):
    with pytest.raises(AdaptiveError, match=message):
        RedesignSettings(**{'max_design_delay': 0.05, 'threshold': 0.001, **kwargs})


def test_a_design_beyond_the_allowed_range_is_refused():
    with pytest.raises(AdaptiveError, match='max_design_delay'):
        AdaptiveLaw(designer(0.06), N_STATES, N_ACTUATORS, ScriptedEstimator([]),
                    RedesignSettings(0.05), T)


@pytest.mark.parametrize('args, message', [
    ((-0.01, 0.02), 'initial'), ((0.02, float('inf')), 'final'),
    ((0.02, 0.03, 2.0, 1.0), 'before start')])
def test_bad_delay_profiles_are_refused(args, message):
    with pytest.raises(DelayProfileError, match=message):
        DelayProfile(*args)


def test_delay_profiles():
    ramp = DelayProfile.ramp(0.2, 0.3, 1.0, 3.0)
    assert [ramp.at(t) for t in (0.0, 1.0, 2.0, 3.0, 9.0)] == pytest.approx(
        [0.2, 0.2, 0.25, 0.3, 0.3])
    step = DelayProfile.step(0.02, 0.024, 3.0)
    assert (step.at(2.999), step.at(3.0)) == (0.02, 0.024)


def test_without_adaptation_the_run_is_the_reference_simulation_exactly():
    ground = episode_ground(SETUP.record, SETUP.pga_g, 2.0, T)
    for delay in (0.0, 0.02, 0.0213):
        design = designer(delay)
        reference = simulate(BUILDING, T, ground, design, delay)
        run = simulate_delay_profile(BUILDING, T, ground, design, DelayProfile.constant(delay))
        for name in ('drift', 'drift_velocity', 'accel', 'command', 'applied'):
            np.testing.assert_array_equal(getattr(run.result, name), getattr(reference, name))
        assert run.result.spectral_radius == reference.spectral_radius
        assert np.all(np.isnan(run.estimate)) and run.switches == []


def test_releases_never_reorder_when_the_delay_steps_down():
    ground = episode_ground(SETUP.record, SETUP.pga_g, 2.0, T)
    profile = DelayProfile.step(0.2, 0.19, 1.0)
    run = simulate_delay_profile(BUILDING, T, ground, designer(0.2), profile)
    # From the step on, the commands issued during the last 10 ms of the longer delay arrive
    # together with the first one under the shorter delay: the applied force never goes back
    # to an older command.
    applied = run.result.applied[:, 0]
    command = run.result.command[:, 0]
    index = [int(np.flatnonzero(command == f)[0]) if f != 0 else -1 for f in applied]
    assert np.all(np.diff(index) >= 0)
    assert index[-1] == len(command) - 1 - 95


def test_a_delay_beyond_the_allowed_designs_is_seen_and_refused_in_the_loop():
    ground = episode_ground(SETUP.record, SETUP.pga_g, 3.0, T)
    law = adaptive_law(BUILDING, T, SETUP.Q, SETUP.R, 0.020, 0.022)
    assert law.estimator.max_delay == pytest.approx(1.25 * 0.022)
    profile = DelayProfile.step(0.020, 0.024, 2.0)
    run = simulate_delay_profile(BUILDING, T, ground, law.design, profile, law)
    assert run.switches == [] and np.all(run.design_delay == 0.020)
    assert run.refusals and all('outside [0, 0.022]' in r.reason for r in run.refusals)
    assert abs(run.estimate[-1] - 0.024) < T / 10 and law.status()['level'] == 'WARN'


class RecordingEstimator(ScriptedEstimator):
    """Keeps what the law hands it each sample; estimates the design delay throughout."""

    def __init__(self, delay):
        super().__init__(itertools.repeat(delay))
        self.readings = []

    def update(self, command, accel, ground, force=None):
        self.readings.append((np.array(accel), ground))
        return super().update(command, accel, ground, force)


def test_sensor_noise_reaches_the_estimator_and_nothing_else():
    ground = episode_ground(SETUP.record, SETUP.pga_g, 1.0, T)
    design = designer(0.02)
    profile = DelayProfile.constant(0.02)
    sensors = Sensors(BUILDING, floor_rms=0.03, ground_rms=0.05)
    runs = {}
    for name, noise in (('none', None), ('noisy', SensorNoise(sensors, 4)),
                        ('silent', SensorNoise(Sensors(BUILDING), 4))):
        estimator = RecordingEstimator(0.02)
        law = AdaptiveLaw(design, N_STATES, N_ACTUATORS, estimator,
                          RedesignSettings(0.05), T, designer)
        runs[name] = (simulate_delay_profile(BUILDING, T, ground, design, profile, law,
                                             noise=noise), estimator.readings)
    # The structure's response is the same: the noise is only in what the estimator reads.
    for name in ('drift', 'accel', 'command', 'applied'):
        np.testing.assert_array_equal(getattr(runs['noisy'][0].result, name),
                                      getattr(runs['none'][0].result, name))
    # What it reads: the accelerations plus the draws of the same seeded noise, floors first.
    run, readings = runs['noisy']
    draws = SensorNoise(sensors, 4).draws(len(readings))
    np.testing.assert_array_equal(np.array([accel for accel, _ in readings]),
                                  run.result.accel + draws[:, :BUILDING.n_stories])
    np.testing.assert_array_equal([g for _, g in readings], ground[:len(readings)] + draws[:, -1])
    # Noise of rms 0 reads the accelerations as they are.
    assert all(np.array_equal(a, b) and g == h for (a, g), (b, h)
               in zip(runs['silent'][1], runs['none'][1]))


def test_sensor_noise_of_another_sensor_set_is_refused_by_name():
    ground = episode_ground(SETUP.record, SETUP.pga_g, 0.1, T)
    design = designer(0.02)
    law = AdaptiveLaw(design, N_STATES, N_ACTUATORS, RecordingEstimator(0.02),
                      RedesignSettings(0.05), T, designer)
    noise = SensorNoise(Sensors(BUILDING, floors=(1, 3), ground=False), 0)
    with pytest.raises(ValueError, match=r'noise: expected the channels of every floor and the '
                                         r'ground \(4\), got 2'):
        simulate_delay_profile(BUILDING, T, ground, design, DelayProfile.constant(0.02), law,
                               noise=noise)


@pytest.mark.parametrize('ground_rms, seed', [(0.0294, 1), (0.05, 2)])
def test_a_noisy_ground_sensor_told_moves_no_design(ground_rms, seed):
    # Exact floors, a noisy ground (a shake table's accelerometer), the estimator told both.
    # The ground's noise reaches every later prediction of a window; a window that took it
    # for white floor noise was confident of delays milliseconds off, and the law switched
    # again and again.
    ground = episode_ground(SETUP.record, SETUP.pga_g, 3.0, T)
    law = adaptive_law(BUILDING, T, SETUP.Q, SETUP.R, 0.020, 0.05,
                       estimator={'accel_noise': 1e-3, 'ground_noise': ground_rms})
    noise = SensorNoise(Sensors(BUILDING, floor_rms=0.0, ground_rms=ground_rms), seed)
    run = simulate_delay_profile(BUILDING, T, ground, law.design, DelayProfile.constant(0.020),
                                 law, noise=noise)
    assert run.switches == []
    assert np.nanmax(np.abs(run.estimate[round(1.0 / T):] - 0.020)) < T / 10


def filtered_step(profile, adaptive=True, rms=0.0294, seed=3, duration=5.0):
    """Run the paper's building under ``profile`` on acceleration feedback.

    Every floor and the ground are read at ``rms``; the adaptive law (or the fixed 0.02 s
    design) is fed the Kalman filter's estimate.
    """
    ground = episode_ground(SETUP.record, SETUP.pga_g, duration, T)
    sensors = Sensors(BUILDING, floor_rms=rms, ground_rms=rms)
    law = adaptive_law(BUILDING, T, SETUP.Q, SETUP.R, 0.02, 0.05,
                       estimator={'accel_noise': rms})
    kalman = DelayAwareEstimator(sensors, T, 0.02, max_l=law.law.max_l)
    run = simulate_delay_profile(BUILDING, T, ground, law.design, profile,
                                 law if adaptive else None, noise=SensorNoise(sensors, seed),
                                 estimator=kalman)
    return run, law, kalman, ground, sensors


def test_on_acceleration_feedback_a_matched_adaptive_law_is_the_fixed_filtered_loop():
    # The reference: simulate(feedback='acceleration') with the same sensors and seed.
    run, law, _, ground, sensors = filtered_step(DelayProfile.constant(0.02), duration=3.0)
    reference = simulate(BUILDING, T, ground, law.design, 0.02, feedback='acceleration',
                         sensors=sensors, sensor_seed=3)
    assert law.switches == []
    np.testing.assert_allclose(run.result.command, reference.command, rtol=0,
                               atol=1e-9 * np.max(np.abs(reference.command)))
    assert run.result.spectral_radius == pytest.approx(reference.spectral_radius, rel=1e-12)


def test_on_acceleration_feedback_the_adaptive_law_follows_a_step_and_retunes_the_filter():
    # 0.020 -> 0.024 s at 3 s: the fixed filtered loop goes unstable; the adaptive one
    # switches once, to within T/4 of 0.024 s, and its filter then models that delay.
    step = DelayProfile.step(0.020, 0.024, 3.0)
    run, law, kalman, _, _ = filtered_step(step)
    [switch] = law.switches
    assert 3.0 < switch.sample * T < 3.5 and abs(switch.new_delay - 0.024) < T / 4
    assert (kalman.delay_periods, kalman.delay_lead) == decompose_delay(switch.new_delay, T)
    assert run.result.stable and run.result.spectral_radius < 1.0
    fixed = filtered_step(step, adaptive=False)[0]
    assert not fixed.result.stable and fixed.result.spectral_radius > 1.0
