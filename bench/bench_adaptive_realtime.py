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

    python bench/bench_adaptive_realtime.py [--duration S] [--step-at S] [--sample-period T]
                                            [--lose F,F] [--domain-id ID]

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
    domain_option, in_process, loop_cells, PATIENT_OVERRUN, print_table, use_domain)


LOSS_SEED = 7
"""Seed of the samples a run with lost samples loses."""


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


def run(setup, controller, delay, lose=0.0):
    """Run one real-time episode, a random ``lose`` fraction of its samples lost.

    Return its result, switches, samples behind, samples lost and samples made up.
    """

    @contextlib.contextmanager
    def adaptive(episode):
        found = {}
        decided = losing(episode.plant._stepper, lose, LOSS_SEED) if lose else {}
        yield found
        found.update(law=episode.controller.adaptive_law,
                     values=episode.controller.adaptive_values(), lost=sum(decided.values()),
                     made_up=episode.controller.samples_made_up)

    overrides = {'controller': controller, 'delay': delay, 'plant': dict(PATIENT_OVERRUN)}
    result, found = in_process(setup, overrides, around=adaptive, log_level='warn')
    law = found['law']
    switches = '-' if law is None else ', '.join(
        f'{1e3 * s.old_delay:.3f} -> {1e3 * s.new_delay:.3f} ms at '
        f'{s.sample * setup.sample_period:.3f} s' for s in law.switches) or 'none'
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
    domain_option(parser)
    args = parser.parse_args()
    use_domain(args.domain_id)
    from delay_lqr_ros.core.config import load_setup

    base = load_setup()
    setup = base.with_changes(duration=args.duration, design_delay=0.020, delay=0.020,
                              sample_period=args.sample_period or base.sample_period)
    adaptive = {'adaptive': True, 'max_design_delay': 0.04}
    step = {'drift': 'step', 'drift_delay': 0.024, 'drift_start': args.step_at}
    stepped = f'adaptive, step to 0.024 s at {args.step_at:g} s'
    runs = [('fixed, constant 0.020 s', {}, {}, 0.0),
            ('adaptive, constant 0.020 s', adaptive, {}, 0.0),
            (stepped, adaptive, step, 0.0)] + [
        (f'{stepped}, {100 * fraction:g} % of the samples lost', adaptive, step, fraction)
        for fraction in args.lose]
    print(f'real-time mode, T = {1e3 * setup.sample_period:g} ms, {setup.n_samples} samples, '
          f'{os.cpu_count()} cores, {time.strftime("%Y-%m-%d", time.gmtime())}')
    rows = []
    for name, controller, delay, lose in runs:
        load = os.getloadavg()[0]
        result, switches, behind, lost, made_up = run(setup, controller, delay, lose)
        rows.append([name + ('' if result.reason == 'completed' else f' ({result.reason})'),
                     f'{load:.1f}', *loop_cells(result.realtime, result.samples), switches,
                     str(behind), f'{lost} / {made_up}', final_estimate(result)])
    print_table(rows, ['run', 'load', 'jitter p50 [us]', 'p99 [us]', 'max [us]', 'late',
                       'missed ticks', 'switches', 'estimator behind at the end [samples]',
                       'samples lost / made up', 'last estimate [ms]'])


if __name__ == '__main__':
    main()
