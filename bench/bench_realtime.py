"""Real-time mode: tick jitter, late samples, delays, CPU and memory of the four nodes.

Runs the El Centro episode of the paper (T = 2 ms, 500 Hz, by default; 4000 samples) in
real-time mode, in one process (``delay_lqr_ros.harness.Episode``) and as four processes
(``python -m delay_lqr_ros.nodes.<node>`` with a copy of paper.yaml), and prints one table:
the plant's period jitter |actual period - T| (p50, p99, max), late samples (period > 1.5 T)
and missed ticks as a rate, the delay node's release lateness (release - command stamp -
lambda, p50 / max), the release-to-arrival latency at the plant (p50 / max), the CPU time
per sample (user + system; see ``cpu_in_process`` and ``ProcessCpu``) of the stack and of
each node process, and the peak memory (VmHWM, max RSS) of each process after the episode.

``--sample-period T`` runs at any rate: the nodes discretize the model for T, the episode
has --samples samples of T.  ``--profile`` runs the one-process episode under cProfile on
the main thread's CPU clock and prints where its CPU time goes (see ``profile_table``).
``--cpu-affinity CPUS``, ``--realtime-priority P`` and ``--lock-memory`` set the nodes'
real-time options (``delay_lqr_ros.nodes.common.realtime_options``) in both runs, and the
table's header says what each node applied or was refused (in one process the options act on
the one thread running the four nodes).  Under the table: the plant's rate check before the
one-process episode (``delay_lqr_ros/nodes/plant/rate_check.py``).

``--against DIR`` runs the same episodes first with the nodes of another source tree (a
checkout of the code before a change, e.g. ``/work/main``: the benchmark runs again with
PYTHONPATH=DIR, its node processes too) and prints its rows above this tree's, so that a
change is measured side by side in one run, under the same load.

    python bench/bench_realtime.py [--samples N] [--sample-period T] [--delay S]
                                   [--no-processes] [--profile] [--domain-id ID]
                                   [--cpu-affinity CPUS] [--realtime-priority P] [--lock-memory]
                                   [--against DIR]

The lateness of the loop depends on what else the machine runs: the load average before
each run is printed with it, and on a virtual machine the CPU time its host took during the
run (steal, from /proc/stat), which no load average shows.  DDS stays on loopback in a
domain of its own; every process the benchmark starts is stopped.
"""

import argparse
import contextlib
import cProfile
import gc
import json
import os
import pathlib
import pstats
import resource
import signal
import subprocess
import sys
import tempfile
import time

import yaml

import delay_lqr_ros
from delay_lqr_ros.core.config import default_config_path, load_setup
from delay_lqr_ros.nodes.common.cpu_steal import cpu_times, steal_fraction

ROOT = pathlib.Path(delay_lqr_ros.__file__).resolve().parents[1]
"""The source tree of the nodes measured (PYTHONPATH decides it; see ``--against``)."""
NODES = ('recorder', 'delay', 'plant', 'controller')
PATIENT_WATCHDOG = 5.0
"""Watchdog timeout [s] of the benchmark: it measures the loop, not the safe force."""
PATIENT_OVERRUN = {'watchdog_timeout': PATIENT_WATCHDOG, 'max_late_fraction': 0.0}
"""The plant's parameters of the benchmark: a loop that falls behind is measured, not ended."""


def peak_memory_mib(pid='self'):
    """Return VmHWM (peak resident memory) of a process [MiB]."""
    for line in pathlib.Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmHWM:'):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f'/proc/{pid}/status has no VmHWM')


def cpu_seconds(pid):
    """Return the user + system CPU time [s] a process has used, from /proc/<pid>/stat."""
    # The fields after the command's closing parenthesis; utime and stime are fields 14, 15.
    fields = pathlib.Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


class ProcessCpu:
    """CPU time of processes sampled as they run, to take that of the episode alone.

    ``sample()`` reads each process's /proc/<pid>/stat; :meth:`during` returns the
    CPU used in the last ``seconds`` before the latest sample (interpolated between
    samples): the episode's, without the imports and discovery before it.
    """

    def __init__(self, processes):
        self.processes = processes
        self.samples = []

    def sample(self):
        """Record the time and every process's CPU time."""
        self.samples.append((time.monotonic(), {name: cpu_seconds(p.pid)
                                                for name, p in self.processes.items()}))

    def during(self, seconds):
        """Return each process's CPU time [s] in the last ``seconds`` sampled."""
        end, last = self.samples[-1]
        start = end - seconds
        times = [t for t, _ in self.samples]
        after = next((i for i, t in enumerate(times) if t >= start), 0)
        before = max(after - 1, 0)
        (t0, c0), (t1, c1) = self.samples[before], self.samples[after]
        share = 0.0 if t1 == t0 else min(max((start - t0) / (t1 - t0), 0.0), 1.0)
        return {name: last[name] - (c0[name] + share * (c1[name] - c0[name])) for name in last}


def rusage_cpu():
    """Return this process's user + system CPU time [s] (all its threads)."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def us(seconds):
    """Return a time in microseconds as a table's cell ('n/a' for None)."""
    return 'n/a' if seconds is None else f'{seconds * 1e6:,.0f}'


def rates(report, samples):
    """Return the cells of late samples and missed ticks of a real-time report, in %."""
    return [f"{100 * report['late_samples'] / samples:.2f} %",
            f"{100 * report['missed_ticks'] / samples:.2f} %"]


def loop_cells(report, samples):
    """Return the cells of the plant's period jitter (p50, p99, max [us]) and :func:`rates`."""
    jitter = report['period_jitter_s']
    return [us(jitter['p50_s']), us(jitter['p99_s']), us(jitter['max_s']),
            *rates(report, samples)]


def watchdog_samples(watchdog, samples):
    """Return the samples under the watchdog's safe force: a gap still open ends at ``samples``.

    ``watchdog`` is the real-time report's (``{'gaps': [[first, last or None], ...]}``).
    """
    return sum((samples if last is None else last) - first
               for first, last in watchdog.get('gaps', []))


def row(where, report, samples, delay, memory, cpu):
    """Return the table's cells for one run (``cpu``: its CPU cell)."""
    release = report['command_to_release_s']
    arrival = report['release_to_arrival_s']

    def late(seconds):
        return None if seconds is None else seconds - delay

    return [where, *loop_cells(report, samples),
            f"{us(late(release['p50_s']))} / {us(late(release['max_s']))}",
            f"{us(arrival['p50_s'])} / {us(arrival['max_s'])}",
            str(report['watchdog']['events']), cpu, memory]


@contextlib.contextmanager
def _nothing(episode):
    yield None


def in_process(setup, overrides=None, *, around=_nothing, timeout=60.0, log_level=None,
               peer_timeout_ends=False, remap=None):
    """Run a real-time episode in this process (``harness.Episode``).

    Parameters
    ----------
    setup : delay_lqr_ros.core.config.Setup
    overrides : dict, optional
        ``{node: {parameter: value}}`` of the nodes.
    around : callable
        ``around(episode)``: a context manager entered once the nodes are up and left after
        the run, in the episode (what a benchmark does about the run: start a storm, a
        profiler, read the controller); what it yields is returned.
    timeout : float
        Wall time [s] the run may take beyond ``setup.duration``.
    log_level : str, optional
        The nodes' log level.
    peer_timeout_ends : bool
        A peer's timeout ends the run with the recorder's result, not the error.
    remap : dict, optional
        ``{node: {topic: topic}}`` remappings (``harness.Episode``'s ``remap``).

    Returns
    -------
    tuple
        The episode's result and what ``around`` yielded.
    """
    from delay_lqr_ros.harness import Episode

    # Only what is asked for: --against runs older trees (no log_level, no PeerTimeoutError).
    extra = {} if log_level is None else {'log_level': log_level}
    if remap:
        extra['remap'] = remap
    ends = ()
    if peer_timeout_ends:
        from delay_lqr_ros.nodes.common.faults import PeerTimeoutError as ends
    with Episode(setup, mode='realtime', overrides=overrides, **extra) as episode:
        with around(episode) as found:
            try:
                result = episode.run(timeout=setup.duration + timeout)
            except ends:
                assert episode.spin_until(episode.recorder.done.done, timeout=30.0)
                result = episode.recorder.done.result()
    return result, found


def run_in_process(setup, options, profiler=None, feedback=None):
    """Run the episode in this process.

    Returns its real-time report, peak memory, and the CPU times [s] of
    ``episode.run`` (start-up and shut-down excluded): of the process (every
    thread, ``resource.getrusage``), of the main thread (which spins the
    executor and runs the nodes' callbacks) and of garbage collection in it,
    with the number of collections, and what the plant did of the real-time
    ``options`` (parameter -> value, given to every node).  ``profiler`` (a
    cProfile.Profile) is enabled over the run.  ``feedback``: as for
    :func:`run_processes`.
    """
    collecting = {'cpu': 0.0, 'count': 0, 'start': 0.0}

    def on_gc(phase, info):
        if phase == 'start':
            collecting['start'] = time.thread_time()
        else:
            collecting['cpu'] += time.thread_time() - collecting['start']
            collecting['count'] += 1

    @contextlib.contextmanager
    def measured(episode):
        cpu = {'options': episode.plant.realtime_options}
        gc.callbacks.append(on_gc)
        process, main = rusage_cpu(), time.thread_time()
        if profiler is not None:
            profiler.enable()
        try:
            yield cpu
        finally:
            if profiler is not None:
                profiler.disable()
            cpu.update(process=rusage_cpu() - process, main=time.thread_time() - main)
            gc.callbacks.remove(on_gc)

    overrides = {node: dict(options) for node in NODES}
    overrides['plant'].update(PATIENT_OVERRUN)
    for node, values in (feedback or {}).items():
        overrides[node].update(values)
    result, cpu = in_process(setup, overrides, around=measured)
    cpu.update(gc=collecting['cpu'], collections=collecting['count'])
    return result.realtime, f'{peak_memory_mib():.0f} (all four)', {**cpu, 'reason': result.reason}


def child_env():
    """Return the environment of a node process (loopback DDS, no re-exec mark)."""
    env = dict(os.environ)
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(ROOT), env.get('PYTHONPATH')]))
    return env


def write_params(setup, workdir, common=None, plant=None, nodes=None):
    """Write the nodes' parameters of a real-time episode of ``setup`` into ``workdir``.

    Parameters
    ----------
    setup : delay_lqr_ros.core.config.Setup
        Its duration, design delay and delay are the episode's.
    workdir : str or pathlib.Path
    common, plant : dict, optional
        Further parameters of every node, of the plant.
    nodes : dict, optional
        Further parameters by node, ``{node: {parameter: value}}`` (after ``plant``).

    Returns
    -------
    tuple of pathlib.Path
        The parameters file and the recorder's output folder.
    """
    document = yaml.safe_load(default_config_path().read_text())
    document['/**']['ros__parameters'].update(mode='realtime', use_sim_time=False,
                                              **(common or {}))
    document['/**/plant']['ros__parameters'].update(
        duration=setup.duration, wait_for_recorder=True, **(plant or {}))
    document['/**/controller']['ros__parameters']['design_delay'] = setup.design_delay
    document['/**/delay']['ros__parameters']['delay'] = setup.delay
    for node, values in (nodes or {}).items():
        document[f'/**/{node}']['ros__parameters'].update(values)
    out = pathlib.Path(workdir) / 'out'
    document['/**/recorder'] = {'ros__parameters': {'output_dir': str(out)}}
    params = pathlib.Path(workdir) / 'params.yaml'
    params.write_text(yaml.safe_dump(document))
    return params, out


def start_processes(params, ros_args=()):
    """Start the four nodes as processes with the parameters file ``params``; return them."""
    return {name: subprocess.Popen(
        [sys.executable, '-m', f'delay_lqr_ros.nodes.{name}', '--ros-args', '--params-file',
         str(params), *ros_args], env=child_env(),
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for name in NODES}


def stop_processes(processes):
    """Stop node processes: a SIGINT to each, then wait for each (20 s, then kill it)."""
    for process in processes.values():
        process.send_signal(signal.SIGINT)
    for process in processes.values():
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def run_processes(setup, workdir, options, feedback=None):
    """Run the episode as four node processes.

    Returns the report, each one's peak memory and each one's CPU time [s]
    over the episode's last ``setup.duration`` seconds (:class:`ProcessCpu`,
    sampled every 0.1 s until the recorder's summary appears).  ``feedback``: the
    plant's and controller's parameters of acceleration feedback (:func:`sensing`).
    """
    params, out = write_params(setup, workdir, {'sample_period': setup.sample_period, **options},
                               PATIENT_OVERRUN, feedback)
    processes = start_processes(params)
    summary = out / 'summary.json'
    usage = ProcessCpu(processes)
    try:
        deadline = time.monotonic() + setup.duration + 90.0
        while not summary.exists():
            if time.monotonic() > deadline or any(p.poll() is not None for p in
                                                  processes.values()):
                raise RuntimeError('the four-process episode did not finish')
            usage.sample()
            time.sleep(0.1)
        usage.sample()
        cpu = usage.during(setup.duration)
        time.sleep(1.0)   # the recorder writes its other files after summary.json
        memory = ', '.join(f'{name} {peak_memory_mib(p.pid):.0f}'
                           for name, p in processes.items())
    finally:
        stop_processes(processes)
    return json.loads(summary.read_text())['realtime'], memory, cpu


CATEGORIES = (
    ('plant node', ('delay_lqr_ros/nodes/plant/',)),
    ('controller node', ('delay_lqr_ros/nodes/controller/',)),
    ('delay node', ('delay_lqr_ros/nodes/delay/',)),
    ('recorder node', ('delay_lqr_ros/nodes/recorder/',)),
    ('shared node code (common, transport)', ('delay_lqr_ros/nodes/',)),
    ('core and harness (integrator, law, schedule)', ('delay_lqr_ros/',)),
    ('timers and clock (rclpy)', ('rclpy/timer', 'rclpy/clock', 'rclpy/time', 'Timer', 'Clock',
                                  'Time')),
    ('executor (rclpy, C++ spin)', ('rclpy/executors', 'rclpy/experimental', 'Executor',
                                    'rclpy/task', 'spin')),
    ('rcl / DDS calls (publish, take)', ('rclpy',)),
    ('numpy', ('numpy',)),
)
"""Categories of the profile, first match wins: a function's own time goes to the first
whose marks its file name or (for C functions) its name contains."""


def category(filename, function):
    """Return the category of a profiled function (see CATEGORIES), or None."""
    where = function if filename == '~' else filename.replace(os.sep, '/')
    return next((name for name, marks in CATEGORIES if any(m in where for m in marks)), None)


def shares(stats, key, seen=()):
    """Return {category: share} of a function: its own, else its callers', by calls.

    The standard library's and the builtins' time (``inspect`` for rclpy's
    callback signatures, ``enum``, ``isinstance``, ...) goes to whoever called
    them; what no categorized caller reaches is 'other Python'.
    """
    own = category(key[0], key[2])
    if own is not None:
        return {own: 1.0}
    callers = {caller: calls[1] for caller, calls in stats[key][4].items()
               if caller in stats and caller not in seen}
    total = sum(callers.values())
    if not total or len(seen) > 20:
        return {'other Python': 1.0}
    result = {}
    for caller, calls in callers.items():
        for name, share in shares(stats, caller, seen + (key,)).items():
            result[name] = result.get(name, 0.0) + share * calls / total
    return result


def largest_functions(profiler, samples, count=20):
    """Return the rows of the ``count`` functions of most own CPU time, with their category."""
    stats = pstats.Stats(profiler).stats
    rows = []
    for (filename, line, function), (_, calls, own, _, _) in sorted(
            stats.items(), key=lambda item: -item[1][2])[:count]:
        where = function if filename == '~' else (
            f'{function} ({"/".join(pathlib.Path(filename).parts[-2:])}:{line})')
        parts = shares(stats, (filename, line, function))
        names = sorted(parts, key=parts.get, reverse=True)
        rows.append([where, ', '.join(names[:2]) + (', ...' if len(names) > 2 else ''),
                     f'{calls:,}',
                     f'{1e6 * own / samples:,.1f}'])
    return rows


def profile_table(profiler, cpu, samples):
    """Return the profile's rows: category, CPU [s], per sample [us], share of the process.

    cProfile runs on the main thread's CPU clock (``time.thread_time``), so
    waiting in the executor costs nothing; the process's other threads
    (DDS's receive and event threads, rcl logging) are the process CPU less
    the main thread's.  Each function's own time goes to its category in
    :data:`CATEGORIES` (see :func:`shares`); garbage collection (``gc.callbacks``) is measured
    apart and is already inside the others.
    """
    totals = {name: 0.0 for name, _ in CATEGORIES}
    totals['other Python'] = 0.0
    stats = pstats.Stats(profiler).stats
    for key, (_, _, own, _, _) in stats.items():
        for name, share in shares(stats, key).items():
            totals[name] += share * own
    rows = [(name, seconds) for name, seconds in totals.items()]
    rows.append(('main thread, unattributed (profiler, C between calls)',
                 cpu['main'] - sum(totals.values())))
    rows.append(('other threads (DDS, rcl)', cpu['process'] - cpu['main']))
    rows.append(('whole process', cpu['process']))
    rows.append((f'garbage collection ({cpu["collections"]} runs, inside the above)',
                 cpu['gc']))
    return [[name, f'{seconds:.3f}', f'{1e6 * seconds / samples:,.1f}',
             f'{100 * seconds / cpu["process"]:.1f} %'] for name, seconds in rows]


def print_table(rows, header=None):
    """Print the rows under their header, as a Markdown table."""
    header = header or ['run', 'jitter p50 [us]', 'p99 [us]', 'max [us]', 'late',
                        'missed ticks', 'release late p50 / max [us]',
                        'arrival p50 / max [us]', 'watchdog', 'CPU per sample [us]',
                        'max RSS [MiB]']
    print('| ' + ' | '.join(header) + ' |')
    print('|' + '|'.join('---' for _ in header) + '|')
    for cells in rows:
        print('| ' + ' | '.join(cells) + ' |')


def domain_option(parser):
    """Add the option ``--domain-id``: the benchmark's private ROS_DOMAIN_ID."""
    parser.add_argument('--domain-id', type=int, default=120 + os.getpid() % 100,
                        help='private ROS_DOMAIN_ID (default 120 + pid %% 100)')


def feedback_option(parser, acceleration):
    """Add ``--feedback``: the controller's feedbacks in turn (``acceleration``: what they read).

    Its value stays the comma-separated text (``--against`` passes it on as it is).
    """
    parser.add_argument('--feedback', type=_feedbacks, default='state', metavar='LIST',
                        help="the controller's feedback in turn, comma-separated: state, "
                             f'acceleration ({acceleration}); default state')


def _feedbacks(text):
    """Return ``--feedback``'s text once each of its entries is state or acceleration."""
    if not set(text.split(',')) <= {'state', 'acceleration'}:
        raise argparse.ArgumentTypeError(f'expected state and/or acceleration, got {text!r}')
    return text


def use_domain(domain_id):
    """Keep the DDS of this process and of those it starts on loopback, in ``domain_id``."""
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    os.environ.pop('ROS_STATIC_PEERS', None)


def against(args):
    """Return the table's rows of the same episodes with the nodes of the tree ``args.against``."""
    tree = pathlib.Path(args.against).resolve()
    command = [sys.executable, __file__, '--rows-only', '--against', '']
    for name in ('samples', 'delay', 'sample_period', 'domain_id', 'cpu_affinity',
                 'realtime_priority', 'feedback'):
        value = getattr(args, name)
        if value not in (None, ''):
            command += [f'--{name.replace("_", "-")}', str(value)]
    command += ['--no-processes'] * args.no_processes + ['--lock-memory'] * args.lock_memory
    env = child_env()
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(tree), os.environ.get('PYTHONPATH')]))
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def sensing(feedback, setup):
    """Return the nodes' parameters of ``feedback`` ('state': none), ``{node: {...}}``."""
    if feedback == 'state':
        return {}
    from delay_lqr_ros.core.sensors import REALISTIC_ACCEL_RMS
    from delay_lqr_ros.sensing import Sensing

    return Sensing(REALISTIC_ACCEL_RMS).node_overrides(setup.building)


def machine(load, before):
    """Return the load average at a run's start and the CPU steal during it, for its label."""
    steal = steal_fraction(before, cpu_times())
    return f'load {load:.1f}' + ('' if steal is None else f', steal {100 * steal:.0f} %')


def main():
    """Parse the options, run the episodes and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--samples', type=int, default=4000, help='episode samples (4000)')
    parser.add_argument('--delay', type=float, default=0.199,
                        help='actual = design delay, s (0.199 = 100 T - 1 ms)')
    parser.add_argument('--sample-period', type=float, default=None,
                        help='T [s] (default 0.002, as paper.yaml); the model is discretized for '
                             'it')
    parser.add_argument('--no-processes', action='store_true',
                        help='only the one-process run')
    parser.add_argument('--profile', action='store_true',
                        help='profile the one-process run: where its CPU time goes')
    domain_option(parser)
    parser.add_argument('--cpu-affinity', default='', metavar='CPUS',
                        help="the nodes' cpu_affinity, e.g. 1 or 0-1 (default: any CPU)")
    parser.add_argument('--realtime-priority', type=int, default=0, metavar='P',
                        help="the nodes' SCHED_FIFO realtime_priority, 1..99 (default 0: off)")
    parser.add_argument('--lock-memory', action='store_true', help="the nodes' lock_memory")
    parser.add_argument('--against', metavar='DIR', default=None,
                        help='first run the same episodes with the nodes of the source tree DIR '
                             '(the code before a change), side by side')
    feedback_option(parser, "the benchmark's noise on every accelerometer and the ground")
    parser.add_argument('--rows-only', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args()
    options = {'cpu_affinity': args.cpu_affinity, 'realtime_priority': args.realtime_priority,
               'lock_memory': args.lock_memory}
    use_domain(args.domain_id)
    base = load_setup()
    period = args.sample_period or base.sample_period
    setup = base.with_changes(sample_period=period, duration=args.samples * period,
                              design_delay=args.delay, delay=args.delay)
    rows = against(args) if args.against else []
    label = f' ({ROOT.name})' if args.against or args.rows_only else ''
    check = None
    for feedback in args.feedback.split(','):
        extra = sensing(feedback, setup)
        named = label if feedback == 'state' else f'{label}, {feedback} feedback'
        load, before = os.getloadavg()[0], cpu_times()
        report, memory, cpu = run_in_process(setup, options, feedback=extra)
        applied, check = cpu['options'], check or report.get('rate_check')
        ended = '' if cpu['reason'] == 'completed' else f", {cpu['reason']}"
        rows.append(row(f'one process{named} ({machine(load, before)}{ended})', report,
                        args.samples, args.delay, memory,
                        f'{1e6 * cpu["process"] / args.samples:,.0f} (all four)'))
        if args.no_processes:
            continue
        with tempfile.TemporaryDirectory(prefix='bench_realtime_') as workdir:
            load, before = os.getloadavg()[0], cpu_times()
            report, memory, node_cpu = run_processes(setup, workdir, options, extra)
        each = ', '.join(f'{name} {1e6 * seconds / args.samples:,.0f}'
                         for name, seconds in node_cpu.items())
        total = 1e6 * sum(node_cpu.values()) / args.samples
        rows.append(row(f'four processes{named} ({machine(load, before)})', report,
                        args.samples, args.delay, memory, f'{total:,.0f}: {each}'))
    if args.rows_only:
        print(json.dumps(rows))
        return
    print(f'real-time mode, T = {period * 1e3:g} ms ({1 / period:g} Hz), {args.samples} '
          f'samples, lambda = {args.delay:g} s, {os.cpu_count()} cores')
    print('real-time options (the plant, one process): ' + '; '.join(
        f'{name} {outcome}' for name, outcome in applied.items()))
    print_table(rows)
    if check:
        print(f"\nthe plant's rate check before the one-process episode: {check['ticks']} ticks, "
              f"{100 * check['late_fraction']:.1f} % late, p99 jitter "
              f"{1e6 * check['jitter_p99_s']:,.0f} us, p99 step {1e6 * check['work_p99_s']:,.0f} "
              f"us: safe from T = {1e3 * check['safe_period_s']:g} ms"
              + ('' if check['ok'] else ' (a warning at this T)'))
    if args.profile:
        profiler = cProfile.Profile(time.thread_time)
        load = os.getloadavg()[0]
        _, _, cpu = run_in_process(setup, options, profiler)
        print(f'\none process again, under cProfile (load {load:.1f}): '
              f'{1e6 * cpu["process"] / args.samples:,.0f} us of CPU per sample with the '
              f'profiler; where it goes ({args.samples} samples):')
        print_table(profile_table(profiler, cpu, args.samples),
                    ['part', 'CPU [s]', 'per sample [us]', 'of the process'])
        print('\nthe functions of most own CPU time:')
        print_table(largest_functions(profiler, args.samples),
                    ['function', 'part', 'calls', 'per sample [us]'])


if __name__ == '__main__':
    main()
