"""The adaptive controller in real time: the loop's period jitter with and without a switch.

Runs the paper's set-up (T = 2 ms) in real-time mode through the four nodes in one process
(``delay_lqr_ros.harness.Episode``), three times, and more with lost samples: the fixed
design (``adaptive: false``) under a constant delay of 0.020 s; the adaptive controller under
the same delay (its estimator process running, no switch); and the adaptive controller under a
delay step 0.020 -> 0.024 s at ``--step-at`` (the delay node's drift), which it re-designs
for and switches to.  It prints the plant's period jitter |actual period - T| (p50, p99,
max), late samples (period > 1.5 T), missed ticks, the switches (time and delays), and the
samples the estimator was behind at the end.  The estimator and the re-designs run in a
process of their own (``nodes/controller/estimator_worker.py``), so the loop's jitter should
not change with them.
The step runs again with a fraction of the samples lost on the way (``--lose``, each sample's
state and accelerations with that probability, seeded; the plant's publishes of them are
wrapped here): every subscriber misses them, the controller makes up for them and tells its
estimator they are missing.  Each run prints the samples lost and made up, and the last
estimate of the delay the recorder has.
With ``--feedback state,acceleration`` the runs are made again on acceleration feedback, what a
rig has: the plant's accelerometers read with noise (``ACCEL_RMS`` on every floor and the
ground, seeded), the controller's Kalman filter on them, and its delay estimator remapped onto
the same noisy topics.  For each feedback a last row gives the switch of the core's reference
run of the step (:func:`core.adaptive_simulation.simulate_delay_profile`, the same law,
filter and seeded noise, no time but the samples'): where lockstep switches, to compare.

    python bench/bench_adaptive_realtime.py [--duration S] [--step-at S] [--sample-period T]
                                            [--lose F,F] [--feedback LIST] [--domain-id ID]

``--sample-period T`` runs at another rate (the nodes discretize the model for it), for a
machine too loaded to keep 2 ms.

The jitter depends on what else the machine runs: the load average before each run is
printed with it.  DDS stays on loopback in a domain of its own.
"""

import argparse
import contextlib
import os
import time

import numpy as np

from bench_realtime import (
    domain_option, feedback_option, in_process, loop_cells, PATIENT_OVERRUN, print_table,
    use_domain)
from delay_lqr_ros.cli.adaptive import SENSED
from delay_lqr_ros.core.estimator import DEFAULT_ACCEL_RMS
from delay_lqr_ros.sensing import merge_overrides, Sensing


LOSS_SEED = 7
"""Seed of the samples a run with lost samples loses."""
ACCEL_RMS = DEFAULT_ACCEL_RMS
"""Accelerometer noise [m/s^2] of the acceleration-feedback runs (0.003 g), at which the
adaptive mode meets its goals (docs/adaptive.md)."""
SENSOR_SEED = 5
"""Seed of the plant's sensor noise in the acceleration-feedback runs (and of the core's)."""
DESIGN_DELAY, STEPPED, LARGEST = 0.020, 0.024, 0.04


def fractions(text):
    """Return the fractions of ``--lose`` ('0.05,0.2'), each in (0, 1)."""
    values = tuple(float(x) for x in text.split(',') if x.strip())
    if not all(0 < v < 1 for v in values):
        raise argparse.ArgumentTypeError(f'expected fractions in (0, 1), got {text!r}')
    return values


def losing(stepper, fraction, seed):
    """Make the plant's ``stepper`` lose samples on the way: every subscriber misses them.

    Each sample's state and accelerations are lost with probability ``fraction``, drawn from
    ``seed``.  Return ``{k: lost}`` of the samples decided so far (filled as they run).
    """
    rng = np.random.default_rng(seed)
    decided = {}

    def lose(publish):
        def maybe(msg):
            k = stepper.k
            if k not in decided:
                decided[k] = bool(rng.random() < fraction)
            if not decided[k]:
                publish(msg)
        return maybe

    for name in ('_publish_state', '_publish_accel', '_publish_ground'):
        setattr(stepper, name, lose(getattr(stepper, name)))
    return decided


def feedback_nodes(feedback, setup):
    """Return ``(overrides, remap)`` of the adaptive runs' nodes for ``feedback`` ('state': none).

    As ``delay-lqr run --feedback acceleration --adaptive`` sets them: the sensing, the
    estimator told the noise and remapped onto the sensors.
    """
    if feedback == 'state':
        return {}, None
    nodes = Sensing(ACCEL_RMS, True, SENSOR_SEED).node_overrides(setup.building)
    noise = {'controller': {'adaptive_accel_noise': ACCEL_RMS,
                            'adaptive_ground_noise': ACCEL_RMS}}
    return merge_overrides(nodes, noise), SENSED


def core_switches(setup, feedback, step_at):
    """Return the switches of the core's reference run of the step on ``feedback``."""
    from delay_lqr_ros.core.adaptive import adaptive_law
    from delay_lqr_ros.core.adaptive_simulation import simulate_delay_profile
    from delay_lqr_ros.core.delay_profile import DelayProfile
    from delay_lqr_ros.core.estimator import DelayAwareEstimator
    from delay_lqr_ros.core.ground_motion import episode_ground
    from delay_lqr_ros.core.sensors import SensorNoise, Sensors
    from delay_lqr_ros.nodes.common.params import DEFAULT_MAX_FORCE

    s = setup
    ground = episode_ground(s.record, s.pga_g, s.duration, s.sample_period)
    noisy = feedback == 'acceleration'
    law = adaptive_law(s.building, s.sample_period, s.Q, s.R, DESIGN_DELAY, LARGEST,
                       estimator={'accel_noise': ACCEL_RMS, 'ground_noise': ACCEL_RMS} if noisy
                       else None,
                       max_force=DEFAULT_MAX_FORCE)
    options = {}
    if noisy:
        sensors = Sensors(s.building, floor_rms=ACCEL_RMS, ground_rms=ACCEL_RMS)
        options = {'noise': SensorNoise(sensors, SENSOR_SEED),
                   'estimator': DelayAwareEstimator(sensors, s.sample_period, DESIGN_DELAY,
                                                    max_l=law.law.max_l)}
    run = simulate_delay_profile(s.building, s.sample_period, ground, law.design,
                                 DelayProfile.step(DESIGN_DELAY, STEPPED, step_at), law,
                                 load_cell=True, **options)
    return run.switches


def describe(switches, sample_period):
    """Return the switches as a cell: old -> new delay [ms] at the time [s] of each."""
    return ', '.join(f'{1e3 * s.old_delay:.3f} -> {1e3 * s.new_delay:.3f} ms at '
                     f'{s.sample * sample_period:.3f} s' for s in switches) or 'none'


def run(setup, controller, delay, lose=0.0, remap=None):
    """Run one real-time episode, a random ``lose`` fraction of its samples lost.

    ``controller`` holds every node's overrides but the delay node's (``{node: {...}}``);
    ``remap`` the nodes' remappings.  Return its result, switches, samples behind, samples
    lost and samples made up.
    """

    @contextlib.contextmanager
    def adaptive(episode):
        found = {}
        decided = losing(episode.plant._stepper, lose, LOSS_SEED) if lose else {}
        yield found
        found.update(law=episode.controller.adaptive_law,
                     values=episode.controller.adaptive_values(), lost=sum(decided.values()),
                     made_up=episode.controller.samples_made_up)

    overrides = merge_overrides({'plant': dict(PATIENT_OVERRUN)}, controller,
                                {'delay': delay})
    result, found = in_process(setup, overrides, around=adaptive, log_level='warn',
                               remap=remap)
    law = found['law']
    switches = '-' if law is None else describe(law.switches, setup.sample_period)
    return (result, switches, found['values'].get('adaptive.samples_behind', '-'),
            found['lost'], found['made_up'])


def final_estimate(result):
    """Return the controller's last recorded estimate of the delay [ms] as a cell, or '-'."""
    if result.delays is None:
        return '-'
    known = result.delays.estimate[np.isfinite(result.delays.estimate)]
    return f'{1e3 * known[-1]:.3f}' if known.size else '-'


def main():
    """Parse the options, run the three episodes and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=5.0, help='episode time, s (5)')
    parser.add_argument('--step-at', type=float, default=3.0,
                        help='time of the delay step, s (3)')
    parser.add_argument('--sample-period', type=float, default=None,
                        help='T [s] (default 0.002, as paper.yaml)')
    parser.add_argument('--lose', type=fractions, default=(0.05, 0.2),
                        help='fractions of the samples lost in the step runs added, comma-'
                             'separated (0.05,0.2; empty: none)')
    feedback_option(parser, 'noisy accelerometers, the estimator on them too')
    domain_option(parser)
    args = parser.parse_args()
    use_domain(args.domain_id)
    from delay_lqr_ros.core.config import load_setup

    base = load_setup()
    setup = base.with_changes(duration=args.duration, design_delay=DESIGN_DELAY,
                              delay=DESIGN_DELAY,
                              sample_period=args.sample_period or base.sample_period)
    adaptive = {'adaptive': True, 'max_design_delay': LARGEST}
    step = {'drift': 'step', 'drift_delay': STEPPED, 'drift_start': args.step_at}
    stepped = f'adaptive, step to {STEPPED:g} s at {args.step_at:g} s'
    print(f'real-time mode, T = {1e3 * setup.sample_period:g} ms, {setup.n_samples} samples, '
          f'{os.cpu_count()} cores, {time.strftime("%Y-%m-%d", time.gmtime())}')
    rows = []
    for feedback in args.feedback.split(','):
        nodes, remap = feedback_nodes(feedback, setup)
        on = '' if feedback == 'state' else f', {feedback} feedback'
        runs = [(f'fixed, constant {DESIGN_DELAY:g} s', {}, {}, 0.0),
                (f'adaptive, constant {DESIGN_DELAY:g} s', adaptive, {}, 0.0),
                (stepped, adaptive, step, 0.0)] + [
            (f'{stepped}, {100 * fraction:g} % of the samples lost', adaptive, step, fraction)
            for fraction in args.lose]
        for name, controller, delay, lose in runs:
            load = os.getloadavg()[0]
            result, switches, behind, lost, made_up = run(
                setup, merge_overrides(nodes, {'controller': controller}), delay, lose,
                remap if controller else None)
            rows.append([name + on + ('' if result.reason == 'completed'
                                      else f' ({result.reason})'),
                         f'{load:.1f}', *loop_cells(result.realtime, result.samples), switches,
                         str(behind), f'{lost} / {made_up}', final_estimate(result)])
        rows.append([f'{stepped}{on}: the core (where lockstep switches)', '-', '-', '-', '-', '-',
                     '-', describe(core_switches(setup, feedback, args.step_at),
                                   setup.sample_period), '-', '-', '-'])
    print_table(rows, ['run', 'load', 'jitter p50 [us]', 'p99 [us]', 'max [us]', 'late',
                       'missed ticks', 'switches', 'estimator behind at the end [samples]',
                       'samples lost / made up', 'last estimate [ms]'])


if __name__ == '__main__':
    main()
