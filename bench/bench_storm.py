"""The loop under load: parameter storms and a background design during a real-time episode.

Runs the paper's El Centro episode in real time in one process (``harness.Episode``; T = 2 ms
and 4000 samples by default), then the storms again with the four nodes as processes
(``--no-processes`` leaves them out), and prints one row a run, side by side.  The quiet and
stormed runs have design delay = actual delay = ``--delay`` (0.199 s = 100 T - 1 ms, as
``bench_realtime.py``: a real-time loop's delay is at least its latency, docs/realtime.md, so
a rig picks lambda above it; ``--delay 0`` runs the paper's set-up as it is, whose design for
no delay meets the loop's latency unmatched):

- ``quiet``: no storm, no design (the reference of the others, measured in the same minutes);
- ``storm invalid`` / ``storm valid``: ``bench/parameter_storm.py`` in a process of its own
  sends 200 set_parameters requests a second to the controller for the whole episode (an
  invalid ``q``, or ``q`` toggled by 1 %);
- ``dare design, niceness N``: the episode runs with design delay = delay = ``--design-delay``
  (1 s by default, l = 500), and a change of ``gain_method`` to ``dare`` starts the augmented
  DARE in the background (``nodes/controller/background.py``; about 18 s at 1 s) as the
  episode begins; N = 19 is what the controller does, N = 0 is the design process at the
  loop's priority, as before (the benchmark sets ``background.DESIGN_NICENESS``).

Each row: late samples and missed ticks of the plant, watchdog events and the samples they
covered, the peak drift (largest story) and its ratio to the quiet run's, and for the storms
the requests sent / answered / accepted, and how many answers came during the episode's
samples (a storm whose backlog the node worked off before the episode began would leave the
loop alone and prove nothing).  The watchdog is the plant's default (50 ms).  The
machine's load average before each run is printed with it: on a shared machine it moves the
real-time figures more than anything here.

In four processes the storm goes to the controller's own process, as a rig's would; its
figures come from the recorder's summary.

    python bench/bench_storm.py [--samples N] [--sample-period T] [--delay S] [--rate R]
                                [--design-delay S] [--runs storm,design] [--no-processes]
                                [--domain-id ID]
"""

import argparse
import contextlib
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

from rclpy.parameter import Parameter

from bench_realtime import (
    domain_option, in_process, print_table, rates, start_processes, stop_processes,
    use_domain, watchdog_samples, write_params)
from delay_lqr_ros.core.config import load_setup
from delay_lqr_ros.nodes.controller import background
from delay_lqr_ros.nodes.controller.params import flat_weight

STORM = pathlib.Path(__file__).resolve().parent / 'parameter_storm.py'
RATE_CHECK = 2.0
"""Wall time [s] the storm runs before the episode's samples (the plant's rate check)."""


def start_storm(controller, q, kind, rate, duration):
    """Start ``parameter_storm.py`` on the node ``controller``; return it once it storms."""
    process = subprocess.Popen(
        [sys.executable, str(STORM), controller, '--kind', kind, '--q', ','.join(map(repr, q)),
         '--rate', str(rate), '--duration', str(duration)], stdout=subprocess.PIPE, text=True)
    if process.stdout.readline().strip() != 'storming':
        process.kill()
        raise RuntimeError('the storm did not start')
    return process


def storm_counts(process):
    """Return the storm's counts (its JSON line) once it has ended."""
    return json.loads(process.communicate(timeout=60)[0])


def during(counts, report, samples, period):
    """Return how many of the storm's answers came in during the episode's samples."""
    begin = report['start_ns']
    end = begin + round(samples * period * 1e9)
    return sum(begin <= at <= end for at in counts['answered_ns'])


def episode(setup, *, storm=None, rate=200.0, design=None, overrides=None):
    """Run one real-time episode; return its row's figures."""

    @contextlib.contextmanager
    def stormed(run):
        counts, process = {}, None
        if storm is not None:
            process = start_storm(f'{run.namespace}/controller',
                                  list(run.controller.get_parameter('q').value), storm, rate,
                                  setup.duration + RATE_CHECK)
        if design is not None:
            background.DESIGN_NICENESS = design
            [outcome] = run.controller.set_parameters([Parameter('gain_method', value='dare')])
            if not outcome.successful:
                raise RuntimeError(outcome.reason)
        try:
            yield counts
            if process is not None:
                run.spin_until(lambda: process.poll() is not None, timeout=60.0)
                counts.update(storm_counts(process))
        finally:
            if process is not None:
                process.kill()
                process.wait()

    result, counts = in_process(setup, overrides, around=stormed, timeout=120.0)
    return row_figures(setup, result.realtime, result.samples, max(result.peaks()['drift_m']),
                       result.reason, counts or None)


def row_figures(setup, report, samples, drift, reason, counts):
    """Return a row's figures from an episode's real-time report and its storm's counts."""
    if counts:
        counts['during'] = during(counts, report, samples, setup.sample_period)
    return {'report': report, 'watchdog': report['watchdog']['events'],
            'watchdog_samples': watchdog_samples(report['watchdog'], samples),
            'drift': drift, 'samples': samples, 'reason': reason, 'storm': counts}


START_UP = 10.0
"""Wall time [s] a storm on four processes runs beyond the episode: the nodes' start-up and
handshake, then the rate check, come before the first sample."""


def episode_processes(setup, storm=None, rate=200.0):
    """Run one real-time episode as four node processes, stormed or not; its row's figures."""
    with tempfile.TemporaryDirectory(prefix='bench_storm_') as workdir:
        params, out = write_params(setup, workdir)
        namespace = f'/storm_{os.getpid()}'
        processes = start_processes(params, ['-r', f'__ns:={namespace}'])
        process = None
        try:
            if storm is not None:
                process = start_storm(f'{namespace}/controller', flat_weight(setup.Q), storm,
                                      rate, setup.duration + START_UP)
            summary_path = out / 'summary.json'
            deadline = time.monotonic() + setup.duration + 120.0
            while not summary_path.exists():
                if time.monotonic() > deadline or any(p.poll() is not None
                                                      for p in processes.values()):
                    raise RuntimeError('the four-process episode did not finish')
                time.sleep(0.2)
            time.sleep(1.0)   # the recorder writes its other files after summary.json
            summary = json.loads(summary_path.read_text())
            counts = storm_counts(process) if process is not None else None
        finally:
            if process is not None:
                process.kill()
                process.wait()
            stop_processes(processes)
    return row_figures(setup, summary['realtime'], summary['samples'], max(summary['drift_m']),
                       summary['reason'], counts)


def main():
    """Parse the options, run the episodes, print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--samples', type=int, default=4000, help='episode samples (4000)')
    parser.add_argument('--sample-period', type=float, default=None, help='T [s] (0.002)')
    parser.add_argument('--delay', type=float, default=0.199,
                        help='design delay = delay of the quiet and stormed runs, s (0.199)')
    parser.add_argument('--rate', type=float, default=200.0, help='storm requests a second')
    parser.add_argument('--design-delay', type=float, default=1.0,
                        help='design delay = delay of the design runs, s (1.0)')
    parser.add_argument('--runs', default='storm,design', help='storm, design or both')
    parser.add_argument('--no-processes', action='store_true',
                        help='leave out the four-process storms')
    domain_option(parser)
    args = parser.parse_args()
    use_domain(args.domain_id)
    base = load_setup()
    period = args.sample_period or base.sample_period
    setup = base.with_changes(sample_period=period, duration=args.samples * period,
                              design_delay=args.delay, delay=args.delay)
    storms = [(f'storm {kind}, {args.rate:g}/s', {'storm': kind, 'rate': args.rate})
              for kind in ('invalid', 'valid')] if 'storm' in args.runs else []
    runs = [('quiet', {}), *storms]
    if 'design' in args.runs:
        far = setup.with_changes(design_delay=args.design_delay, delay=args.design_delay)
        longest = {'controller': {'max_design_delay': args.design_delay}}
        runs += [(f'dare design at {args.design_delay:g} s, niceness {niceness}',
                  {'design': niceness, 'overrides': longest, 'setup': far})
                 for niceness in (0, background.DESIGN_NICENESS)]
        runs.insert(1, (f'quiet at {args.design_delay:g} s', {'overrides': longest,
                                                              'setup': far}))
    places = [('one process', episode, runs)]
    if storms and not args.no_processes:
        places.append(('four processes', episode_processes, [('quiet', {}), *storms]))
    rows = []
    for where, run_episode, place_runs in places:
        quiet = {}
        for name, options in place_runs:
            load = os.getloadavg()[0]
            at = options.pop('setup', setup)
            figures = run_episode(at, **options)
            reference = quiet.setdefault(at.design_delay, figures['drift'])
            storm = figures['storm']
            rows.append([f'{name}, {where}', f'{load:.1f}',
                         *rates(figures['report'], args.samples),
                         f"{figures['watchdog']} ({figures['watchdog_samples']})",
                         f"{figures['drift']:.4f}", f"{figures['drift'] / reference:.2f}",
                         '' if storm is None else
                         f"{storm['sent']} / {storm['answered']} / {storm['accepted']}",
                         '' if storm is None else str(storm['during']), figures['reason']])
    print(f'real time, T = {period * 1e3:g} ms, {args.samples} samples, design delay = delay '
          f'= {args.delay:g} s (the quiet and stormed runs), {os.cpu_count()} cores')
    print_table(rows, ['run', 'load', 'late', 'missed ticks', 'watchdog events (samples)',
                       'peak drift [m]', 'of quiet', 'requests sent / answered / accepted',
                       'answered during the episode', 'end'])


if __name__ == '__main__':
    main()
