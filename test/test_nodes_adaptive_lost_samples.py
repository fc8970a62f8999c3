"""A real-time adaptive controller tells its delay estimator of every sample, lost ones too.

A test node feeds a real-time adaptive controller the ground, floor accelerations and states
of 40 samples stamped start + kT, some of them lost: a state alone (its accelerations
arrive), a state with its accelerations, everything of a sample; and a few samples its
estimator worker is too far behind for.  What the controller sends its worker is kept (the
worker itself is not asked, so that no answer's timing matters) and laid out sample by
sample, each sample's gap first: one entry for every sample from the first to the last, in
order (a window of consecutive samples), each with the command that acted (the one issued,
or for a lost state the force the actuator held, the last command sent) and the
measurements that arrived, None for those that did not.  Before, a lost sample was skipped:
the window then took the next sample as the one after the last (core test:
test_core_delay_estimation_missing.py).  A sample the estimator refuses is not skipped by its
worker either: the estimates after it are those of a core estimator told it is missing.
"""

from dataclasses import astuple

import numpy as np
import pytest

from conftest import require_rclpy

require_rclpy()
pytestmark = pytest.mark.ros

from sensor_msgs.msg import Imu, JointState  # noqa: E402

from controller_rig import ControllerRig  # noqa: E402
from delay_lqr_ros.core.config import load_setup  # noqa: E402
from delay_lqr_ros.core.delay_estimation import DelayEstimator  # noqa: E402
from delay_lqr_ros.core.ground_motion import episode_ground  # noqa: E402
from delay_lqr_ros.core.lqr import design_gain  # noqa: E402
from delay_lqr_ros.core.simulation import simulate  # noqa: E402
from delay_lqr_ros.nodes.common.wall_clock import now_ns  # noqa: E402
from delay_lqr_ros.nodes.controller.adaptive_mode import KEEP_SAMPLES, UNKNOWN  # noqa: E402
from delay_lqr_ros.nodes.controller.estimator_worker import (  # noqa: E402
    EstimatorWorker, SAMPLE)
from delay_lqr_ros.nodes.transport.messages import (  # noqa: E402
    floor_acceleration_message, ground_message, state_message)

PERIOD_NS = 2_000_000
SAMPLES = 40
RNG = np.random.default_rng(5)
STATES = RNG.normal(0.0, 2e-4, (SAMPLES, 6))
STATES[0] = 0.0   # at rest: the episode's start
ACCEL = RNG.normal(0.0, 0.5, (SAMPLES, 3))
GROUND = RNG.normal(0.0, 0.5, SAMPLES)
STATE_LOST = {5, 17}
"""Samples whose state is lost (their accelerations and ground arrive)."""
MEASUREMENTS_LOST = {10, 11}
"""Samples whose state and floor accelerations are lost (their ground arrives)."""
ALL_LOST = {20, 26, 27}
"""Samples of which nothing arrives."""
BEHIND = {30, 31, 32}
"""Samples at which the worker is not ready (as when far behind): left out, told later."""


def spin_until(rig, condition):
    for _ in range(100):
        if condition():
            return
        rig.executor.spin_once(timeout_sec=0.05)
    raise AssertionError('the controller did not take the messages sent')


@pytest.fixture
def rig(ros_context):
    rig = ControllerRig(ros_context)
    yield rig
    rig.close()


def test_lost_and_left_out_samples_reach_the_estimator_in_order_with_what_is_known(rig):
    inputs = {'state': JointState, 'floor_acceleration': JointState,
              'ground_acceleration': Imu}
    controller, peer = rig.start('/adaptive_lost', {
        'mode': 'realtime', 'design_delay': 0.01, 'adaptive': True, 'max_design_delay': 0.02},
        inputs)
    worker = controller._worker
    worker.answers(30.0)   # its start-up (READY): then ready, nothing outstanding
    assert worker.ready and not worker.failure
    requests = []
    worker.send = lambda *request: requests.append(request)
    start = now_ns() - 5_000_000_000   # in the real-time window of the controller's clock
    issued = {}
    held = np.zeros(1)
    for k in range(SAMPLES):
        stamp = start + k * PERIOD_NS
        messages = []
        if k not in ALL_LOST:
            messages.append(('ground_acceleration', ground_message(stamp, GROUND[k])))
        if k not in ALL_LOST | MEASUREMENTS_LOST:
            messages.append(('floor_acceleration', floor_acceleration_message(stamp, ACCEL[k])))
        if k in STATE_LOST | MEASUREMENTS_LOST | ALL_LOST:
            if messages:
                rig.exchange(controller, peer, messages, answers=0, matched=messages[0][0])
                # Taken before the next state (they were sent before it).
                spin_until(rig, lambda: len(controller._samples.get(stamp, ())) == len(messages))
            issued[k] = held   # what acted: the force the actuator held
            continue
        worker.ready = k not in BEHIND
        messages.append(('state', state_message(stamp, STATES[k])))
        [(answered, u)] = rig.exchange(controller, peer, messages)
        assert answered == stamp
        issued[k] = held = np.asarray(u, dtype=float)
        # The sample's accelerations may be taken after its state: spin until they are.
        spin_until(rig, lambda: controller._sent == stamp)
    assert controller.health_values()['samples_made_up'] == len(
        STATE_LOST | MEASUREMENTS_LOST | ALL_LOST)
    assert controller.adaptive_values()['adaptive.samples_left_out'] == len(BEHIND)
    # Laid out sample by sample: each request's gap, then its sample.
    entries = []
    for request in requests:
        kind, k, command, accel, ground, force, gap = request
        assert kind == SAMPLE
        entries += [*gap, (command, accel, ground, force)]
    last = max(k for k in range(SAMPLES) if k not in STATE_LOST | MEASUREMENTS_LOST | ALL_LOST
               | BEHIND)
    assert requests[-1][1] == (start + last * PERIOD_NS) // PERIOD_NS
    assert len(entries) == last + 1, 'one entry per sample, from the first to the last'
    for k, (command, accel, ground, force) in enumerate(entries):
        # The load cell's force at kT (adaptive_load_cell, by default): none released here.
        np.testing.assert_array_equal(force, [0.0])
        np.testing.assert_array_equal(command, issued[k], err_msg=f'sample {k}')
        if k in MEASUREMENTS_LOST | ALL_LOST | BEHIND:
            assert accel is None, k
        else:
            np.testing.assert_allclose(accel, ACCEL[k], rtol=1e-12, err_msg=f'sample {k}')
        if k in ALL_LOST:
            assert ground is None, k
        else:
            assert ground == pytest.approx(GROUND[k], rel=1e-12), k


def test_a_gap_longer_than_the_samples_kept_goes_as_one_unknown_command_and_the_last_kept(
        rig):
    """Far behind for longer than KEEP_SAMPLES: the older samples go as one command not known.

    The estimator then waits until that command has left its window
    (test_core_delay_estimation_missing.py checks the estimates after such a gap).
    """
    controller, peer = rig.start('/adaptive_far_behind', {
        'mode': 'realtime', 'design_delay': 0.01, 'adaptive': True, 'max_design_delay': 0.02},
        {'state': JointState, 'floor_acceleration': JointState, 'ground_acceleration': Imu})
    worker = controller._worker
    worker.answers(30.0)
    assert worker.ready and not worker.failure
    requests = []
    worker.send = lambda *request: requests.append(request)
    behind = range(3, 3 + KEEP_SAMPLES + 10)
    samples = behind.stop + 2
    start = now_ns() - 5_000_000_000
    issued = []
    for k in range(samples):
        stamp = start + k * PERIOD_NS
        worker.ready = k not in behind
        k_data = k % SAMPLES
        [(answered, u)] = rig.exchange(controller, peer, [
            ('ground_acceleration', ground_message(stamp, GROUND[k_data])),
            ('floor_acceleration', floor_acceleration_message(stamp, ACCEL[k_data])),
            ('state', state_message(stamp, STATES[k_data]))])
        issued.append(np.asarray(u, dtype=float))
        spin_until(rig, lambda: controller._sent == stamp)
    assert controller.adaptive_values()['adaptive.samples_left_out'] == len(behind)
    first = start // PERIOD_NS
    sent = [*range(behind.start), *range(behind.stop, samples)]
    assert [r[1] - first for r in requests] == sent
    gap = requests[behind.start][6]
    assert [len(r[6]) for r in requests] == [0] * behind.start + [1 + KEEP_SAMPLES] + [0]
    assert gap[0] == UNKNOWN
    for k, (command, accel, ground, force) in zip(behind[-KEEP_SAMPLES:], gap[1:]):
        np.testing.assert_array_equal(command, issued[k], err_msg=f'sample {k}')
        assert accel is None, k
        assert ground == pytest.approx(GROUND[k % SAMPLES], rel=1e-12), k


def test_a_sample_the_estimator_refuses_is_taken_without_its_measurements():
    """The worker keeps the window aligned: as a core estimator told the sample is missing."""
    setup = load_setup()
    T = setup.sample_period
    true = 0.0213
    result = simulate(setup.building, T, episode_ground(setup.record, setup.pga_g, 2.0, T),
                      design_gain(setup.building, T, setup.Q, setup.R, true), true)
    settings = {'initial_delay': 0.020, 'max_delay': 0.05}
    reference = DelayEstimator(setup.building, T, **settings)
    worker = EstimatorWorker(setup.building, T, setup.Q, setup.R, settings)
    bad = 600   # in strong motion
    try:
        worker.answers(30.0)
        answers = []
        for k in range(len(result.time)):
            accel = np.full(3, np.nan) if k == bad else result.accel[k]
            worker.send(SAMPLE, k, result.command[k], accel, result.ground[k], None, [])
            [answer] = worker.answers(30.0)
            answers.append(answer)
            reference.update(result.command[k], None if k == bad else result.accel[k],
                             None if k == bad else result.ground[k])
            np.testing.assert_equal(astuple(answer[2]), astuple(reference.estimate), err_msg=k)
    finally:
        worker.close()
    assert [a[3] for a in answers if a[3]] == [
        f'sample {bad}: accel: expected 3 finite values, got [nan nan nan]']
    assert abs(answers[-1][2].delay - true) <= T / 10
