"""Floods on the loop topics: what a dropped message costs, and the loop under a flood.

Two tables.  First, in this process, the cost of the input guard's verdict on one
``applied_force`` message of each kind (``delay_lqr_ros.nodes.common.faults.InputGuard.read``
with the plant's real-time reader): a valid one taken, a NaN in the loop's layout, a stamp out
of the real-time window or older than ``stale_tolerance`` (both judged from the header), bytes
that are no message (the deserializer's refusal), and a NaN in another layout (a frame_id).

Second, real-time episodes under a flood: a flooder process publishes ``--rate`` messages/s of
one kind on one loop topic for ``--flood`` s, from the first state it receives (its start-up
takes a second or two of the episode), while the loop runs in one process
(``delay_lqr_ros.harness.Episode``) and as four node processes.  Per run: the messages
the flooder sent, how the episode ended and whether every node is still up, the samples
under the watchdog's safe force (the loop's force was missing), the drops counted by each
node, the peak drift against the flood-free run.

    python bench/bench_floods.py [--rate R] [--flood S] [--duration S] [--delay S]
                                 [--floods LIST] [--no-processes] [--domain-id ID]

``--floods`` is a comma-separated list of ``topic:kind`` (topic state, actuator_command or
applied_force; kind valid, nan or late); default all of applied_force:nan, applied_force:valid,
actuator_command:nan, actuator_command:valid and state:nan.  The figures depend on what else the
machine runs (the load average is printed with each run); DDS stays on loopback in a domain of
its own, and every process the benchmark starts is stopped.
"""

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time
import timeit

import numpy as np

from bench_realtime import (
    child_env, domain_option, in_process, print_table, start_processes, stop_processes,
    use_domain, watchdog_samples, write_params)
from delay_lqr_ros.core.config import load_setup

KINDS = ('valid', 'nan', 'late')
TOPICS = ('state', 'actuator_command', 'applied_force')
DEFAULT_FLOODS = ('applied_force:nan', 'applied_force:valid', 'actuator_command:nan',
                  'actuator_command:valid', 'state:nan')
GUARD_HEADER = ('message', 'us per message', 'verdict')
FLOOD_HEADER = ('run', 'flood', 'sent /s', 'reason, samples', 'nodes', 'watchdog samples',
                'dropped', 'peak drift cm (vs none)')
"""The headers of the two tables (docs/realtime.md quotes them)."""
LATE_S = 1.0
"""Age [s] of a 'late' message: beyond the default stale_tolerance (0.5 s)."""


def guard_costs(number=2000, repeat=10):
    """Return [(kind, us per message, what the guard did)] for one applied_force message.

    The best of ``repeat`` runs of ``number`` calls: the least disturbed by other processes.
    """
    from delay_lqr_ros.nodes.common.faults import InputGuard, realtime_window
    from delay_lqr_ros.nodes.transport.messages import force_message, read_force
    from delay_lqr_ros.nodes.transport.wire import force_format
    from rclpy.serialization import serialize_message

    class Quiet:
        def warning(self, *args, **kwargs):
            pass

    wire = force_format(1)
    read = wire.reader(lambda msg: read_force(msg, 1))
    now = time.time_ns()
    other = force_message(now, np.array([float('nan')]))
    other.header.frame_id = 'elsewhere'
    kinds = [('valid', wire.encode(now, [1.0])), ('nan', wire.encode(now, [float('nan')])),
             ('out of window', wire.encode(now - 3600 * 10**9, [1.0])),
             ('late', wire.encode(now - round(LATE_S * 1e9), [1.0])),
             ('not a message', bytes(range(40))),
             ('nan, other layout', serialize_message(other))]
    rows = []
    for kind, data in kinds:
        guard = InputGuard(Quiet())
        window = realtime_window(now, 2_000_000)
        late = (now - 500_000_000, 'stale_tolerance')

        def once():
            guard.read('applied_force', read, data, order=None, window=window, late=late)
        seconds = min(timeit.repeat(once, number=number, repeat=repeat)) / number
        verdict = guard.dropped.get('applied_force') or {'taken': 1}
        rows.append((kind, 1e6 * seconds, ', '.join(verdict)))
    return rows


def flood(namespace, topic, kind, rate, seconds):
    """Publish ``rate`` messages/s of ``kind`` on ``topic`` for ``seconds`` (a child process).

    Starts at the first state it receives; prints ``{"sent": n, "seconds": s}``.
    """
    import rclpy
    from sensor_msgs.msg import JointState
    from delay_lqr_ros.nodes.transport import topics
    from delay_lqr_ros.nodes.transport.wire import force_format, state_format

    rclpy.init()
    node = rclpy.create_node('flooder', namespace=namespace)
    pub = node.create_publisher(JointState, topic, topics.LOOP_QOS)
    started = []
    node.create_subscription(JointState, topics.STATE, lambda data: started.append(1),
                             topics.LOOP_QOS, raw=True)
    while not started:
        rclpy.spin_once(node, timeout_sec=0.1)
    wire = state_format(3) if topic == topics.STATE else force_format(1)
    values = [float('nan')] * wire.width if kind == 'nan' else [1e-6] * wire.width
    age = round(LATE_S * 1e9) if kind == 'late' else 0
    sent, took = publish_paced(pub, wire, values, rate, seconds, age)
    print(json.dumps({'sent': sent, 'seconds': took}), flush=True)
    node.destroy_node()
    rclpy.shutdown()


def publish_paced(pub, wire, values, rate, seconds, age_ns=0):
    """Publish ``values`` in ``wire``'s layout at ``rate`` messages/s for ``seconds``.

    Each is stamped ``age_ns`` before now, strictly increasing (a valid flood is not dropped as
    a duplicate), 25 at a time between two looks at the clock.  Returns ``(sent, seconds it
    took)``; a publish the middleware refuses is the flooder's own loss, not counted.
    """
    sent, begin = 0, time.monotonic()
    while time.monotonic() - begin < seconds:
        stamp = time.time_ns() - age_ns
        for _ in range(25):
            stamp += 1
            try:
                pub.publish(wire.encode(stamp, values))
            except Exception:
                continue
            sent += 1
        ahead = sent / rate - (time.monotonic() - begin)
        if ahead > 0:
            time.sleep(ahead)
    return sent, time.monotonic() - begin


def start_flooder(namespace, spec, rate, seconds):
    """Start the flooder process of ``spec`` ('topic:kind')."""
    topic, kind = spec.split(':')
    return subprocess.Popen(
        [sys.executable, __file__, '--flooder', namespace, topic, kind, str(rate),
         str(seconds)], env=child_env(), stdout=subprocess.PIPE, text=True)


def flooder_sent(process):
    """Return the messages/s the flooder sent (after it ended)."""
    try:
        out = process.communicate(timeout=60)[0]
        report = json.loads(out.strip().splitlines()[-1])
        return report['sent'] / report['seconds']
    except (subprocess.TimeoutExpired, ValueError, IndexError, KeyError):
        process.kill()
        return float('nan')


def summary_row(where, spec, sent, summary, exits, reference):
    """Return one row of the flood table."""
    samples = summary.get('samples', 0)
    safe = watchdog_samples((summary.get('realtime') or {}).get('watchdog', {}), samples)
    dropped = {node: sum(sum(reasons.values()) for reasons in counts.values())
               for node, counts in (summary.get('dropped') or {}).items()}
    drift = max(summary.get('drift_m') or [float('nan')])
    return (where, spec, f'{sent:,.0f}', f"{summary.get('reason')}, {samples}", exits,
            f'{safe} ({100 * (1 - safe / max(samples, 1)):.1f} % commanded)',
            ', '.join(f'{node} {count:,}' for node, count in dropped.items()) or 'none',
            f'{100 * drift:.3f} ({100 * drift / reference - 100:+.0f} %)' if reference else
            f'{100 * drift:.3f}')


def run_in_process(setup, spec, rate, seconds):
    """Run a real-time episode in this process under the flood ``spec``; return a row's parts."""

    @contextlib.contextmanager
    def flooded(episode):
        found = {'flooder': start_flooder(episode.namespace, spec, rate, seconds)
                 if spec else None}
        yield found
        found['dropped'] = episode.dropped

    result, found = in_process(setup, around=flooded, timeout=120.0, peer_timeout_ends=True)
    summary = {**result.summary(), 'dropped': found['dropped']}
    sent = flooder_sent(found['flooder']) if found['flooder'] else 0.0
    return sent, summary, 'all up'


def run_processes(setup, spec, rate, seconds, workdir):
    """Run the episode as four node processes under the flood; return a row's parts."""
    params, out = write_params(setup, workdir)
    namespace = f'/floods_{os.getpid()}'
    processes = start_processes(params, ['-r', f'__ns:={namespace}'])
    flooder = start_flooder(namespace, spec, rate, seconds) if spec else None
    summary_path = out / 'summary.json'
    try:
        deadline = time.monotonic() + setup.duration + 120.0
        while not summary_path.exists() and time.monotonic() < deadline:
            if any(p.poll() is not None for p in processes.values()):
                break
            time.sleep(0.2)
        time.sleep(1.0)
        exited = [name for name, p in processes.items() if p.poll() is not None]
        summary = json.loads(summary_path.read_text()) if summary_path.exists() else {
            'reason': 'no summary'}
    finally:
        stop_processes(processes)
    sent = flooder_sent(flooder) if flooder else 0.0
    return sent, summary, ('exited: ' + ', '.join(exited)) if exited else 'all up'


def main():
    """Parse the options, measure, print the tables."""
    if len(sys.argv) > 1 and sys.argv[1] == '--flooder':
        namespace, topic, kind, rate, seconds = sys.argv[2:7]
        flood(namespace, topic, kind, float(rate), float(seconds))
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rate', type=float, default=25000.0,
                        help='messages/s of the flood (25000)')
    parser.add_argument('--flood', type=float, default=10.0, help='flood length, s (10)')
    parser.add_argument('--duration', type=float, default=20.0, help='episode length, s (20)')
    parser.add_argument('--delay', type=float, default=0.02,
                        help='actual = design delay, s (0.02: a no-delay design is unstable '
                             "under real time's own latency)")
    parser.add_argument('--floods', default=','.join(DEFAULT_FLOODS),
                        help='topic:kind,... (see the module docstring)')
    parser.add_argument('--no-processes', action='store_true', help='only the one-process runs')
    domain_option(parser)
    args = parser.parse_args()
    specs = args.floods.split(',')
    for spec in specs:
        topic, _, kind = spec.partition(':')
        if topic not in TOPICS or kind not in KINDS:
            parser.error(f'--floods: expected topic:kind with topic in {TOPICS} and kind in '
                         f'{KINDS}, got {spec!r}')
    use_domain(args.domain_id)
    print('the input guard, one applied_force message (real-time reader):')
    print_table([(kind, f'{us:.1f}', verdict) for kind, us, verdict in guard_costs()],
                GUARD_HEADER)
    setup = load_setup().with_changes(duration=args.duration, design_delay=args.delay,
                                      delay=args.delay)
    runs = [('one process', run_in_process)]
    if not args.no_processes:
        runs.append(('four processes', None))
    rows = []
    for where, runner in runs:
        reference = None
        for spec in [None] + specs:
            load = os.getloadavg()[0]
            if runner is not None:
                sent, summary, exits = runner(setup, spec, args.rate, args.flood)
            else:
                with tempfile.TemporaryDirectory(prefix='bench_floods_') as workdir:
                    sent, summary, exits = run_processes(setup, spec, args.rate, args.flood,
                                                         workdir)
            if spec is None:
                reference = max(summary.get('drift_m') or [0.0]) or None
            rows.append(summary_row(f'{where} (load {load:.1f})', spec or 'none', sent,
                                    summary, exits, reference))
    print(f'\nreal-time episodes of {args.duration:g} s (lambda = design delay = {args.delay:g} '
          f's), floods of {args.rate:,.0f} messages/s '
          f"for {args.flood:g} s from the flooder's first state; {os.cpu_count()} cores")
    print_table(rows, FLOOD_HEADER)


if __name__ == '__main__':
    main()
