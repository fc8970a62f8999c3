"""Real-time mode: tick jitter, late samples, delays and memory of the four nodes.

Runs the El Centro episode of the paper (T = 2 ms, 500 Hz; 4000 samples = 8 s of wall
time by default) in real-time mode, in one process (``delay_lqr_ros.harness.Episode``) and
as four processes (``python -m delay_lqr_ros.nodes.<node>`` with a copy of paper.yaml), and
prints one table: the plant's period jitter |actual period - T| (p50, p99, max), late
samples (period > 1.5 T) and missed ticks as a rate, the delay node's release lateness
(release - command stamp - lambda, p50 / max), the release-to-arrival latency at the plant
(p50 / max), and the peak memory (VmHWM, max RSS) of each process after the episode.

    python bench/bench_realtime.py [--samples N] [--delay S] [--no-processes]
                                   [--domain-id ID]

The lateness of the loop depends on what else the machine runs: the load average before
each run is printed with it.  DDS stays on loopback in a domain of its own; every process the
benchmark starts is stopped.
"""

import argparse
import json
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

import yaml

from delay_lqr_ros.core.config import default_config_path, load_setup

ROOT = pathlib.Path(__file__).resolve().parents[1]
NODES = ('recorder', 'delay', 'plant', 'controller')
PATIENT_WATCHDOG = 5.0
"""Watchdog timeout [s] of the benchmark: it measures the loop, not the safe force."""


def peak_memory_mib(pid='self'):
    """Return VmHWM (peak resident memory) of a process [MiB]."""
    for line in pathlib.Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmHWM:'):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f'/proc/{pid}/status has no VmHWM')


def row(where, report, samples, delay, memory):
    """Return the table's cells for one run."""
    jitter = report['period_jitter_s']
    release = report['command_to_release_s']
    arrival = report['release_to_arrival_s']

    def us(seconds):
        return f'{seconds * 1e6:,.0f}'

    return [where, us(jitter['p50_s']), us(jitter['p99_s']), us(jitter['max_s']),
            f"{100 * report['late_samples'] / samples:.2f} %",
            f"{100 * report['missed_ticks'] / samples:.2f} %",
            f"{us(release['p50_s'] - delay)} / {us(release['max_s'] - delay)}",
            f"{us(arrival['p50_s'])} / {us(arrival['max_s'])}",
            str(report['watchdog']['events']), memory]


def run_in_process(setup, delay):
    """Run the episode in this process; return its real-time report and peak memory."""
    from delay_lqr_ros.harness import Episode

    overrides = {'plant': {'watchdog_timeout': PATIENT_WATCHDOG}}
    with Episode(setup, mode='realtime', overrides=overrides) as episode:
        result = episode.run(timeout=setup.duration + 60.0)
    return result.realtime, f'{peak_memory_mib():.0f} (all four)'


def child_env():
    """Return the environment of a node process (loopback DDS, no re-exec mark)."""
    env = dict(os.environ)
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(ROOT), env.get('PYTHONPATH')]))
    return env


def run_processes(setup, delay, workdir):
    """Run the episode as four node processes; return the report and each one's peak memory."""
    document = yaml.safe_load(default_config_path().read_text())
    document['/**']['ros__parameters'].update(mode='realtime', use_sim_time=False)
    document['/**/plant']['ros__parameters'].update(
        duration=setup.duration, wait_for_recorder=True, watchdog_timeout=PATIENT_WATCHDOG)
    document['/**/controller']['ros__parameters']['design_delay'] = delay
    document['/**/delay']['ros__parameters']['delay'] = delay
    out = pathlib.Path(workdir) / 'out'
    document['/**/recorder'] = {'ros__parameters': {'output_dir': str(out)}}
    params = pathlib.Path(workdir) / 'params.yaml'
    params.write_text(yaml.safe_dump(document))
    processes = {
        name: subprocess.Popen(
            [sys.executable, '-m', f'delay_lqr_ros.nodes.{name}', '--ros-args',
             '--params-file', str(params)],
            env=child_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for name in NODES}
    summary = out / 'summary.json'
    try:
        deadline = time.monotonic() + setup.duration + 90.0
        while not summary.exists():
            if time.monotonic() > deadline or any(p.poll() is not None for p in
                                                  processes.values()):
                raise RuntimeError('the four-process episode did not finish')
            time.sleep(0.2)
        time.sleep(1.0)   # the recorder writes its other files after summary.json
        memory = ', '.join(f'{name} {peak_memory_mib(p.pid):.0f}'
                           for name, p in processes.items())
    finally:
        for process in processes.values():
            process.send_signal(signal.SIGINT)
        for process in processes.values():
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
    return json.loads(summary.read_text())['realtime'], memory


def print_table(rows):
    """Print the rows under their header, as a Markdown table."""
    header = ['run', 'jitter p50 [us]', 'p99 [us]', 'max [us]', 'late', 'missed ticks',
              'release late p50 / max [us]', 'arrival p50 / max [us]', 'watchdog',
              'max RSS [MiB]']
    print('| ' + ' | '.join(header) + ' |')
    print('|' + '|'.join('---' for _ in header) + '|')
    for cells in rows:
        print('| ' + ' | '.join(cells) + ' |')


def main():
    """Parse the options, run the episodes and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--samples', type=int, default=4000, help='episode samples (4000)')
    parser.add_argument('--delay', type=float, default=0.199,
                        help='actual = design delay, s (0.199 = 100 T - 1 ms)')
    parser.add_argument('--no-processes', action='store_true',
                        help='only the one-process run')
    parser.add_argument('--domain-id', type=int, default=120 + os.getpid() % 100,
                        help='private ROS_DOMAIN_ID (default 120 + pid %% 100)')
    args = parser.parse_args()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)
    os.environ.pop('ROS_STATIC_PEERS', None)
    setup = load_setup().with_changes(
        duration=args.samples * load_setup().sample_period, design_delay=args.delay,
        delay=args.delay)
    rows = []
    load = os.getloadavg()[0]
    report, memory = run_in_process(setup, args.delay)
    rows.append(row(f'one process (load {load:.1f})', report, args.samples, args.delay, memory))
    if not args.no_processes:
        with tempfile.TemporaryDirectory(prefix='bench_realtime_') as workdir:
            load = os.getloadavg()[0]
            report, memory = run_processes(setup, args.delay, workdir)
        rows.append(row(f'four processes (load {load:.1f})', report, args.samples,
                        args.delay, memory))
    print(f'real-time mode, T = {setup.sample_period * 1e3:g} ms ({1 / setup.sample_period:g} '
          f'Hz), {args.samples} samples, lambda = {args.delay:g} s, '
          f'{os.cpu_count()} cores')
    print_table(rows)


if __name__ == '__main__':
    main()
