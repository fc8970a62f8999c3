"""Lockstep throughput: the four nodes against bare rclpy loops with the same traffic.

Prints one table of lockstep samples per second over the El Centro episode
(the paper's 8 s at T = 2 ms: 4000 samples) for

``stack``
    the plant, controller, delay and recorder nodes: in one process
    (``delay_lqr_ros.harness.Episode``) and as four processes
    (``python -m delay_lqr_ros.nodes.<node> --ros-args --params-file <yaml>``);
``loop (a)``
    four bare nodes with exactly the stack's traffic (topics, message types,
    QoS, publishers, subscribers, the loop messages serialized and taken by
    raw subscriptions, ``/clock`` every clock period and the use_sim_time
    ``/clock`` subscription of every node, the recorder on every loop topic,
    the episode-end and peaks topics) whose callbacks only forward
    (re-stamping prebuilt bytes): the middleware's ceiling for this topic
    design, in one and in four processes;
``loop (b)``
    a three-hop ping-pong plant -> controller -> delay -> plant, nothing else
    (message objects, no /clock, no recorder, no parameter services, no
    rosout).

each with the wall clock (``use_sim_time`` false) and with sim time where it
applies, and under every executor rclpy has: SingleThreadedExecutor,
``rclpy.experimental.EventsExecutor`` and MultiThreadedExecutor.  A run stops
when no sample completes for ``--stall`` seconds (the MultiThreadedExecutor can
stall) or after ``--timeout`` seconds.  Every node publishes only from its
callbacks and timers (the EventsExecutor deadlocks when another thread
publishes while it spins).

Samples/s is counted from the first sample to the recorder having the whole
episode (startup and DDS discovery excluded), best of ``--repeat`` runs taken in
turn.  ``% of (a)`` compares with the fastest correct loop (a) of the same
process count and clock; ``% of (b)`` with the fastest correct loop (b); the
targets also give the stack's ratio to loop (a) round by round (the two runs
of a round are made one after the other).  The check column says whether a
run delivered every sample exactly once with the expected stamps (loops) or
reproduced the core simulation's peaks (stack).

    python bench/bench_lockstep.py [--samples N] [--repeat R] [--distro-independent]
                                   [--executors events,single,multi] [--no-processes]
                                   [--profile] [--instructions]

``--distro-independent`` measures only what every rclpy the package supports
has (no ``rclpy.experimental``); the four-process stack still spins the
package's default executor, which its nodes choose themselves.  ``--profile``
runs one in-process stack episode under cProfile instead and prints where the
time goes per sample.  ``--instructions`` counts, instead of timing, the
instructions per sample of the one-process stack and loop (a) under
valgrind's callgrind: a count other tenants of the machine do not change
(the clock also sees the caches, which it cannot).  The benchmark confines
DDS to this machine and to a domain of its own (``--domain-id``) and stops
every process it starts.
"""

import argparse
import concurrent.futures
import contextlib
import cProfile
import gc
import itertools
import json
import os
import pathlib
import pstats
import queue
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import typing

import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Empty, String
import yaml

import delay_lqr_ros
from delay_lqr_ros.core.config import default_config_path, load_setup
from delay_lqr_ros.core.discretization import NS_PER_S, seconds_to_ns
from delay_lqr_ros.core.ground_motion import episode_ground
from delay_lqr_ros.core.lqr import design_gain
from delay_lqr_ros.core.simulation import simulate
from delay_lqr_ros.harness import Episode
from delay_lqr_ros.nodes import executor as executors
from delay_lqr_ros.nodes import topics, wire
from delay_lqr_ros.nodes.messages import (
    clock_message, force_message, set_stamp, stamp_ns, state_message)
from delay_lqr_ros.nodes.params import DEFAULT_CLOCK_PERIOD

IN_PROCESS_SETTLE = 0.05
"""Wait [s] after the loop's peers are matched in one process (as the harness's plant)."""
PROCESS_SETTLE = 0.5
"""Wait [s] after the peers are matched across processes (the plant's default)."""
STARTUP_POLL = 0.02
"""Period [s] at which a loop plant looks for its peers."""
STARTUP_TIMEOUT = 60.0
"""Longest wait [s] for processes to start and discover each other."""
NODE_ORDER = ('recorder', 'delay', 'controller', 'plant')
"""Order in which the nodes are added to an executor or started (as the harness does)."""
LOG_FORMAT = '[{severity}] [{time}] [{name}]: {message}'
EPISODE_START = re.compile(r'\[([0-9.]+)\] \[(?:[^\]]*\.)?plant\]: peers matched')
EPISODE_RECORDED = re.compile(r'\[([0-9.]+)\] \[(?:[^\]]*\.)?recorder\]: episode completed')
REPORT = 'BENCH '
"""Prefix of the lines a loop node process prints for the benchmark."""
MAX_DOMAIN_ID = 232
"""Highest ROS_DOMAIN_ID Fast DDS can open ports for (with its default port base)."""
INSTRUCTION_SAMPLES = (500, 2500)
"""Episode lengths counted with ``--instructions``: the difference of their counts, divided by
the difference of their samples, is a sample's count (startup and discovery cancel out)."""
_runs = itertools.count()


# -- the bare loops ----------------------------------------------------------------------------

class LoopPlant(Node):
    """Plant of a bare loop: publishes sample k, and k + 1 once the force for k is back.

    With ``full`` (loop (a)) it publishes what the plant node publishes, as the
    plant node does: serialized (ground acceleration and state per sample, the
    floor accelerations when the force arrives, /clock every clock period of
    sim time, ``episode_end`` at the end) and takes the force serialized;
    without (loop (b)), the state only, as message objects.  Messages are
    built once and only re-stamped; ``errors`` counts forces whose stamp is not
    ``kT + delay``.
    """

    def __init__(self, spec, full, settle, **options):
        super().__init__('plant', **options)
        self.samples, self.k, self.errors = spec.samples, 0, 0
        self.t0 = self.t1 = self.epoch0 = None
        self.done = Future()
        """Completed when the last force is back (the end of a loop without a recorder)."""
        self._spec, self._full, self._settle = spec, full, settle
        self._state_pub = self.create_publisher(JointState, topics.STATE, topics.LOOP_QOS)
        n, r = spec.shape
        self._state = state_message(0, np.zeros(2 * n))
        if full:
            self._state_wire, self._force_wire = wire.state_format(n), wire.force_format(r)
            self._accel_wire, self._ground_wire = (
                wire.floor_acceleration_format(n), wire.ground_format())
            self._state = self._state_wire.encode(0, np.zeros(2 * n))
            self._accel = self._accel_wire.encode(0, np.zeros(n))
            self._ground = self._ground_wire.encode(0, (0.0,))
            self._clock_pub = self.create_publisher(ClockMsg, topics.CLOCK, topics.CLOCK_QOS)
            self._accel_pub = self.create_publisher(
                JointState, topics.FLOOR_ACCELERATION, topics.LOOP_QOS)
            self._ground_pub = self.create_publisher(
                Imu, topics.GROUND_ACCELERATION, topics.LOOP_QOS)
            self._end_pub = self.create_publisher(String, topics.EPISODE_END, topics.LATCHED_QOS)
            self._clock, self._next_clock_ns = clock_message(0), 0
        self._force_sub = self.create_subscription(
            JointState, topics.APPLIED_FORCE, self._on_force, topics.LOOP_QOS, raw=full)
        self._matched_since = None
        self._timer = self.create_timer(
            STARTUP_POLL, self._try_start, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _peers_matched(self):
        full = self._full
        matched = (self._state_pub.get_subscription_count() >= 1 + full
                   and self._force_sub.get_publisher_count() >= 1
                   and self.count_subscribers(topics.ACTUATOR_COMMAND) >= 1 + full
                   and self.count_publishers(topics.ACTUATOR_COMMAND) >= 1)
        if full:
            sim_time = self.get_parameter('use_sim_time').value
            matched = (matched and self._accel_pub.get_subscription_count() >= 1
                       and self._ground_pub.get_subscription_count() >= 1
                       and self.count_subscribers(topics.APPLIED_FORCE) >= 2
                       and self._clock_pub.get_subscription_count() >= 4 * sim_time)
        return matched

    def _try_start(self):
        if not self._peers_matched():
            self._matched_since = None
            return
        now = time.monotonic()
        self._matched_since = self._matched_since or now
        if now - self._matched_since < self._settle:
            return
        self._timer.cancel()
        self.t0, self.epoch0 = time.perf_counter(), time.time()
        self._publish_sample()

    def _publish_sample(self):
        time_ns = self.k * self._spec.period_ns
        if not self._full:
            set_stamp(self._state, time_ns)
            self._state_pub.publish(self._state)
            return
        if time_ns >= self._next_clock_ns:
            self._clock.clock.sec, self._clock.clock.nanosec = divmod(time_ns, NS_PER_S)
            self._clock_pub.publish(self._clock)
            self._next_clock_ns = time_ns + self._spec.clock_period_ns
        self._ground_pub.publish(self._ground_wire.restamp(self._ground, time_ns))
        self._state_pub.publish(self._state_wire.restamp(self._state, time_ns))

    def _on_force(self, msg):
        time_ns = self.k * self._spec.period_ns
        if self._full:
            stamp = self._force_wire.stamp(msg)
            self._accel_pub.publish(self._accel_wire.restamp(self._accel, time_ns))
        else:
            stamp = stamp_ns(msg.header.stamp)
        self.errors += stamp != time_ns + self._spec.delay_ns
        self.k += 1
        if self.k < self.samples:
            self._publish_sample()
            return
        self.t1 = time.perf_counter()
        if self._full:
            self._clock.clock.sec, self._clock.clock.nanosec = divmod(
                self.k * self._spec.period_ns, NS_PER_S)
            self._clock_pub.publish(self._clock)
            self._end_pub.publish(String(data=json.dumps(
                {'samples': self.k, 'reason': 'completed', 'saturated_samples': 0})))
        self.done.set_result(self.k)


class LoopController(Node):
    """Controller of a bare loop: answers each state with a command stamped like it.

    Loop (a) takes and sends them serialized, as the controller node does; loop
    (b) as message objects.
    """

    def __init__(self, shape, raw, **options):
        super().__init__('controller', **options)
        n, r = shape
        self._raw = raw
        if raw:
            self._state_wire, self._command_wire = wire.state_format(n), wire.force_format(r)
            self._command = self._command_wire.encode(0, np.zeros(r))
        else:
            self._command = force_message(0, np.zeros(r))
        self._pub = self.create_publisher(JointState, topics.ACTUATOR_COMMAND, topics.LOOP_QOS)
        self._sub = self.create_subscription(
            JointState, topics.STATE, self._on_state, topics.LOOP_QOS, raw=raw)

    def _on_state(self, msg):
        if self._raw:
            self._pub.publish(self._command_wire.restamp(
                self._command, self._state_wire.stamp(msg)))
            return
        self._command.header.stamp = msg.header.stamp
        self._pub.publish(self._command)


class LoopDelay(Node):
    """Delay node of a bare loop: re-stamps each command with ``+ delay_ns`` and forwards it."""

    def __init__(self, shape, delay_ns, raw, **options):
        super().__init__('delay', **options)
        self._delay_ns = delay_ns
        self._wire = wire.force_format(shape[1]) if raw else None
        self._pub = self.create_publisher(JointState, topics.APPLIED_FORCE, topics.LOOP_QOS)
        self._sub = self.create_subscription(
            JointState, topics.ACTUATOR_COMMAND, self._on_command, topics.LOOP_QOS, raw=raw)

    def _on_command(self, msg):
        if self._wire is not None:
            self._pub.publish(self._wire.restamp(msg, self._wire.stamp(msg) + self._delay_ns))
            return
        set_stamp(msg, stamp_ns(msg.header.stamp) + self._delay_ns)
        self._pub.publish(msg)


class LoopRecorder(Node):
    """Recorder of loop (a): counts every loop topic; done once the episode end and all are in.

    It takes the loop topics serialized, as the recorder node does.
    """

    def __init__(self, samples, **options):
        super().__init__('recorder', **options)
        self.samples = samples
        self.counts = {}
        self.t1 = self.epoch1 = None
        self.done = Future()
        """Completed with the counts when the whole episode is in."""
        self._end = False
        self._peaks_pub = self.create_publisher(String, topics.PEAKS, topics.LATCHED_QOS)
        inputs = ((JointState, topics.STATE), (JointState, topics.FLOOR_ACCELERATION),
                  (Imu, topics.GROUND_ACCELERATION), (JointState, topics.ACTUATOR_COMMAND),
                  (JointState, topics.APPLIED_FORCE))
        self._subs = [self.create_subscription(msg_type, topic, self._counter(topic),
                                               topics.LOOP_QOS, raw=True)
                      for msg_type, topic in inputs]
        self._subs.append(self.create_subscription(
            String, topics.EPISODE_END, self._on_end, topics.LATCHED_QOS))
        self._subs.append(self.create_subscription(
            Empty, topics.PEAKS_REQUEST, lambda msg: None, topics.LOOP_QOS))

    def _counter(self, topic):
        self.counts[topic] = 0

        def count(msg):
            self.counts[topic] += 1
            if self._end:
                self._try_finish()
        return count

    def _on_end(self, msg):
        self._end = True
        self._try_finish()

    def _try_finish(self):
        if self.t1 is not None or min(self.counts.values()) < self.samples:
            return
        self.t1, self.epoch1 = time.perf_counter(), time.time()
        self._peaks_pub.publish(String(data=json.dumps(self.counts)))
        self.done.set_result(dict(self.counts))


class LoopSpec(typing.NamedTuple):
    """What a bare loop needs of the set-up."""

    shape: tuple
    """Stories n and actuators r (the sizes of the messages)."""
    samples: int
    """Samples N of the episode."""
    period_ns: int
    """Sampling period T [ns]."""
    delay_ns: int
    """Delay [ns] the delay node adds to the stamps."""
    clock_period_ns: int = seconds_to_ns(DEFAULT_CLOCK_PERIOD)
    """Sim time [ns] between two /clock messages (the plant node's default)."""

    @classmethod
    def of(cls, setup):
        """Return the spec of a core Setup."""
        return cls((setup.building.n, setup.building.r), setup.n_samples,
                   seconds_to_ns(setup.sample_period), seconds_to_ns(setup.delay))


def loop_nodes(full, spec, settle, roles=NODE_ORDER, **options):
    """Return the nodes of a bare loop by role (no recorder in loop (b)).

    Parameters
    ----------
    full : bool
        True: loop (a), the stack's traffic; False: loop (b), the ping-pong.
    spec : LoopSpec
    settle : float
        Wait [s] of the plant after its peers are matched.
    roles : sequence of str
        Which nodes to create (a process runs one).
    **options
        Node keyword arguments (context, namespace, cli_args, ...).

    Returns
    -------
    dict
        Role -> Node, in :data:`NODE_ORDER`.
    """
    make = {
        'recorder': lambda: LoopRecorder(spec.samples, **options),
        'delay': lambda: LoopDelay(spec.shape, spec.delay_ns, full, **options),
        'controller': lambda: LoopController(spec.shape, full, **options),
        'plant': lambda: LoopPlant(spec, full, settle, **options),
    }
    return {role: make[role]() for role in NODE_ORDER
            if role in roles and (full or role != 'recorder')}


def loop_options(full, sim_time):
    """Return the Node keyword arguments of a loop's nodes (context and namespace aside)."""
    if full:
        return {'parameter_overrides': [Parameter('use_sim_time', value=sim_time)]}
    return {'start_parameter_services': False, 'enable_rosout': False}


# -- one process -------------------------------------------------------------------------------

class Outcome:
    """What one run measured.

    Attributes
    ----------
    rate : float
        Samples per second [1/s] from the first sample to the end; of a failed
        run, up to where it stopped (nan if unknown).
    check : str
        'ok' (in the table perhaps followed by the failures of other runs of the
        same configuration), or what went wrong.
    """

    def __init__(self, rate, check):
        self.rate, self.check = rate, check

    @classmethod
    def failed(cls, check, samples=0, seconds=None):
        """Return the outcome of a run that failed after ``samples`` in ``seconds``."""
        rate = samples / seconds if seconds else float('nan')
        return cls(rate, check)

    @property
    def ok(self):
        """True when the run completed correctly."""
        return self.check == 'ok' or self.check.startswith('ok;')


def spin_guarded(executor, done, progress, stall, timeout):
    """Spin until ``done`` completes, giving up at a stall or after ``timeout``.

    Parameters
    ----------
    executor : rclpy.executors.Executor
    done : rclpy.task.Future
        Completed at the end of the episode.
    progress : callable
        ``progress() -> int``: samples completed so far.
    stall : float
        Seconds without a completed sample that end the run.
    timeout : float
        Longest run [s].

    Returns
    -------
    str
        'ok', 'stalled at sample k' or 'timeout at sample k'.
    """
    deadline = time.monotonic() + timeout
    last = progress()
    while not done.done():
        executor.spin_until_future_complete(done, timeout_sec=stall)
        if done.done():
            break
        if progress() == last:
            return f'stalled at sample {last}'
        if time.monotonic() > deadline:
            return f'timeout at sample {progress()}'
        last = progress()
    return 'ok'


def run_loop_in_process(full, kind, sim_time, spec, stall, timeout,
                        measured=contextlib.nullcontext):
    """Run a bare loop in one process and return its Outcome (``measured()`` wraps the spin)."""
    context = Context()
    context.init(args=[])
    executor, nodes = None, {}
    try:
        executor = executors.make_executor(kind, context=context)
        namespace = f'/bench_lockstep_{os.getpid()}_{next(_runs)}'
        nodes = loop_nodes(full, spec, IN_PROCESS_SETTLE, context=context, namespace=namespace,
                           cli_args=['--ros-args', '-r', '/clock:=clock'],
                           **loop_options(full, sim_time))
        for node in nodes.values():
            executor.add_node(node)
        plant = nodes['plant']
        end = nodes['recorder'] if full else plant
        with measured():
            check = spin_guarded(executor, end.done, lambda: plant.k, stall, timeout)
        if check != 'ok':
            return Outcome.failed(check, plant.k, plant.t0 and time.perf_counter() - plant.t0)
        if full and any(n != spec.samples for n in end.counts.values()) or plant.errors:
            return Outcome.failed(f'wrong: {plant.errors} bad stamps, counts {end.counts}')
        return Outcome(spec.samples / (end.t1 - plant.t0), 'ok')
    finally:
        if executor is not None:
            executor.shutdown()
        for node in nodes.values():
            node.destroy_node()
        context.try_shutdown()


def reference_peaks(setup):
    """Return the core simulation's peaks for a set-up (what the stack must reproduce)."""
    ground = episode_ground(setup.record, setup.pga_g, setup.duration, setup.sample_period)
    design = design_gain(setup.building, setup.sample_period, setup.q, setup.r,
                         setup.design_delay)
    return simulate(setup.building, setup.sample_period, ground, design, setup.delay).peaks()


def check_peaks(peaks, reference, samples, expected_samples):
    """Return 'ok' when an episode's peaks equal the core's (rtol 1e-9), else what differs."""
    if samples != expected_samples:
        return f'wrong: {samples} samples'
    for key in ('drift_m', 'accel_m_s2', 'force_N'):
        if not np.allclose(peaks[key], reference[key], rtol=1e-9, atol=0.0):
            return f'wrong: {key} {peaks[key]} != {reference[key]}'
    return 'ok'


def run_stack_in_process(setup, reference, kind, sim_time, stall, timeout,
                         measured=contextlib.nullcontext):
    """Run the four nodes in one process (the harness's Episode) and return its Outcome.

    ``measured()`` wraps the spin from the first sample to the recorded episode.
    """
    with Episode(setup, executor=kind, use_sim_time=sim_time) as episode:
        plant, done = episode.plant, episode.recorder.done
        deadline = time.monotonic() + STARTUP_TIMEOUT
        while plant.sample < 1 and not done.done() and time.monotonic() < deadline:
            episode.executor.spin_once(timeout_sec=STARTUP_POLL)
        with measured():
            start, t0 = plant.sample, time.perf_counter()
            check = spin_guarded(episode.executor, done, lambda: plant.sample, stall, timeout)
            seconds = time.perf_counter() - t0
        if check != 'ok':
            return Outcome.failed(check, plant.sample - start, seconds)
        result = done.result()
        check = check_peaks(result.peaks(), reference, result.samples, setup.n_samples)
        return Outcome((setup.n_samples - start) / seconds if check == 'ok' else float('nan'),
                       check)


def profile_stack(setup, sim_time, lines):
    """Run one in-process stack episode under cProfile and print the costliest functions."""
    with Episode(setup, use_sim_time=sim_time) as episode:
        profiler = cProfile.Profile()
        profiler.enable()
        episode.executor.spin_until_future_complete(episode.recorder.done, timeout_sec=120.0)
        profiler.disable()
    samples = setup.n_samples
    stats = pstats.Stats(profiler)
    total = stats.total_tt
    print(f'stack, one process, {executors.DEFAULT_EXECUTOR} executor, use_sim_time '
          f'{sim_time}: {total:.3f} s of Python time in {samples} samples '
          f'({1e6 * total / samples:.0f} us per sample, startup included)')
    print(f'{"tottime us/sample":>17s} {"cumtime us/sample":>17s} {"calls/sample":>12s}  function')
    rows = sorted(stats.stats.items(), key=lambda item: item[1][2], reverse=True)[:lines]
    for (path, line, name), (_, calls, tottime, cumtime, _) in rows:
        where = f'{pathlib.Path(path).name}:{line}' if line else path
        print(f'{1e6 * tottime / samples:17.1f} {1e6 * cumtime / samples:17.1f} '
              f'{calls / samples:12.2f}  {name} ({where})')


# -- instructions ------------------------------------------------------------------------------

COUNT_STALL, COUNT_TIMEOUT = 60.0, 300.0
"""Stall and timeout [s] of an episode under callgrind, which runs it about 50 times slower."""
COUNT_LIMIT = 600.0
"""Longest run [s] of a process under callgrind, startup included (valgrind can hang)."""


@contextlib.contextmanager
def callgrind_counting():
    """Count instructions only inside the block (this process runs under callgrind)."""
    switch = ['callgrind_control', '--instr=on', str(os.getpid())]
    subprocess.run(switch, check=True, capture_output=True)
    try:
        yield
    finally:
        switch[1] = '--instr=off'
        subprocess.run(switch, check=True, capture_output=True)


def run_counted(loop, kind, sim_time, setup):
    """Be a ``--count`` child: one in-process episode, callgrind counting its spin only."""
    if loop == 'stack':
        outcome = run_stack_in_process(setup, reference_peaks(setup), kind, sim_time,
                                       COUNT_STALL, COUNT_TIMEOUT, measured=callgrind_counting)
    else:
        outcome = run_loop_in_process(True, kind, sim_time, LoopSpec.of(setup), COUNT_STALL,
                                      COUNT_TIMEOUT, measured=callgrind_counting)
    print(REPORT + json.dumps({'check': outcome.check}), flush=True)


def count_instructions(loop, kind, sim_time, samples, domain_id, wire_format='fast'):
    """Return the instructions callgrind counts in the spin of an episode, or what failed.

    Returns
    -------
    count : int or None
    check : str
        'ok', or why there is no count.
    """
    argv = ['valgrind', '--tool=callgrind', '--callgrind-out-file=/dev/null',
            '--instr-atstart=no', '--trace-children=yes',  # the ROS wheels re-exec Python
            '--trace-children-skip=*callgrind_control*', sys.executable,
            str(pathlib.Path(__file__).resolve()), '--count', loop, '--executor', kind,
            '--samples', str(samples), '--domain-id', str(domain_id)] + ['--sim-time'] * sim_time
    env = dict(child_env(wire_format), PYTHONHASHSEED='0')  # the same dict layouts in every run
    try:
        proc = subprocess.run(argv, env=env, stdin=subprocess.DEVNULL, capture_output=True,
                              text=True, timeout=COUNT_LIMIT)
    except subprocess.TimeoutExpired:
        return None, f'failed: no end within {COUNT_LIMIT:g} s (killed)'
    collected = re.findall(r'Collected : (\d+)', proc.stderr)
    check = reports(proc.stdout.splitlines()).get('check', 'no report')
    if proc.returncode or check != 'ok' or not collected:
        python = [line for line in proc.stderr.splitlines() if not line.startswith('==')]
        return None, f'failed (status {proc.returncode}): {check}; ' + ' | '.join(python[-3:])
    return int(collected[-1]), 'ok'


def print_instructions(kind, domain_id, wires=('fast',)):
    """Print callgrind's instructions per sample of the one-process stack and loop (a).

    The stack is counted with each wire format of ``wires`` (see ``--wire``).
    """
    loops = [('stack', wire_format) for wire_format in wires] + [('a', 'fast')]
    runs = [(loop, sim_time, samples) for sim_time in (False, True) for loop in loops
            for samples in INSTRUCTION_SAMPLES]
    workers = min(len(runs), os.cpu_count() or 1)
    domains = queue.SimpleQueue()  # one domain per child running at once
    for slot in range(workers):
        domains.put(domain_id + slot if domain_id + slot <= MAX_DOMAIN_ID else domain_id - slot)

    def count(run):
        domain = domains.get()
        try:
            (loop, wire_format), sim_time, samples = run
            return count_instructions(loop, kind, sim_time, samples, domain, wire_format)
        finally:
            domains.put(domain)

    with concurrent.futures.ThreadPoolExecutor(workers) as pool:
        counts = dict(zip(runs, pool.map(count, runs)))
    short, long = INSTRUCTION_SAMPLES
    print(f'instructions per sample counted by callgrind, one process, {kind} executor: '
          f'(count of {long} samples - count of {short}) / {long - short}, the spin only')
    print(f'{"configuration":22s} {"instructions/sample":>19s} {"(a) / stack":>11s}  check')
    for sim_time in (False, True):
        clock = 'sim time' if sim_time else 'wall clock'
        rows = {}
        for loop in loops:
            (first, check), (second, check_second) = (
                counts[(loop, sim_time, samples)] for samples in INSTRUCTION_SAMPLES)
            if first is None or second is None:
                rows[loop] = None, check if first is None else check_second
            else:
                rows[loop] = (second - first) / (long - short), 'ok'
        a = rows[('a', 'fast')][0]
        for loop in loops:
            value, check = rows[loop]
            shown = '' if loop[0] == 'a' else (
                f'{100 * a / value:.0f} %' if value and a else '-')
            name = 'loop (a)' if loop[0] == 'a' else stack_name(loop[1], wires)
            value = '-' if value is None else f'{value:,.0f}'
            print(f'{name + ", " + clock:22s} {value:>19s} {shown:>11s}  {check}')


# -- four processes ----------------------------------------------------------------------------

class Processes:
    """Child processes whose merged output is read line by line; stopped on exit.

    Parameters
    ----------
    commands : dict
        Name -> argv.
    env : dict
        Environment of every child.
    """

    def __init__(self, commands, env):
        self.lines = {name: [] for name in commands}
        self._procs = {}
        self._threads = []
        self._changed = threading.Condition()
        try:
            for name, argv in commands.items():
                proc = subprocess.Popen(argv, env=env, stdin=subprocess.DEVNULL,
                                        stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                        text=True, bufsize=1)
                self._procs[name] = proc
                thread = threading.Thread(target=self._read, args=(name, proc), daemon=True)
                thread.start()
                self._threads.append(thread)
        except BaseException:
            self.stop()
            raise

    def _read(self, name, proc):
        for line in proc.stdout:
            with self._changed:
                self.lines[name].append(line.rstrip('\n'))
                self._changed.notify_all()
        with self._changed:
            self._changed.notify_all()

    def wait_for(self, found, timeout):
        """Wait until ``found()`` is true or a child exits; return whether it was found."""
        deadline = time.monotonic() + timeout
        with self._changed:
            while not found():
                if self.exited():
                    return bool(found())
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._changed.wait(min(left, 0.1))
            return True

    def stop(self, timeout=10.0):
        """Interrupt every child (SIGINT), then kill those still running after ``timeout``."""
        for proc in self._procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + timeout
        for proc in self._procs.values():
            try:
                proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        for thread in self._threads:
            thread.join(timeout=1.0)

    def exited(self):
        """Return True when a child has exited."""
        return any(proc.poll() is not None for proc in self._procs.values())

    def tail(self, lines=5):
        """Return the last lines of every child's output (for an error message)."""
        return '; '.join(f'{name}: ' + ' | '.join(out[-lines:])
                         for name, out in self.lines.items())

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def child_env(wire_format='fast'):
    """Return the environment of a child process: this one's DDS confinement, no re-exec mark.

    ``wire_format`` is the nodes' wire format (``DELAY_LQR_WIRE``, see ``nodes.wire.WIRE``).
    """
    env = dict(os.environ, DELAY_LQR_WIRE=wire_format)
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)
    root = str(pathlib.Path(delay_lqr_ros.__file__).resolve().parents[1])
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [root, env.get('PYTHONPATH')]))
    env.update(RCUTILS_CONSOLE_OUTPUT_FORMAT=LOG_FORMAT, RCUTILS_COLORIZED_OUTPUT='0',
               PYTHONUNBUFFERED='1')
    return env


def first_match(lines, pattern):
    """Return the first group of the first line matching ``pattern`` as a float, or None."""
    for line in lines:
        match = pattern.search(line)
        if match:
            return float(match.group(1))
    return None


def reports(lines):
    """Return the merged JSON reports a loop node process printed."""
    merged = {}
    for line in lines:
        if line.startswith(REPORT):
            merged.update(json.loads(line[len(REPORT):]))
    return merged


def run_stack_processes(setup, reference, sim_time, workdir, timeout, wire_format='fast'):
    """Run the four node modules as processes on a params file and return the Outcome."""
    document = yaml.safe_load(default_config_path().read_text())
    document['/**']['ros__parameters']['use_sim_time'] = sim_time
    document['/**/plant']['ros__parameters'].update(duration=setup.duration,
                                                    wait_for_recorder=True)
    output = pathlib.Path(workdir) / f'stack_{next(_runs)}'
    document['/**/recorder']['ros__parameters']['output_dir'] = str(output)
    params = output.with_suffix('.yaml')
    params.write_text(yaml.safe_dump(document))
    commands = {name: [sys.executable, '-m', f'delay_lqr_ros.nodes.{name}', '--ros-args',
                       '--params-file', str(params)] for name in NODE_ORDER}
    with Processes(commands, child_env(wire_format)) as procs:
        if not procs.wait_for(lambda: first_match(procs.lines['plant'], EPISODE_START),
                              STARTUP_TIMEOUT):
            return Outcome.failed(f'not started: {procs.tail()}')
        if not procs.wait_for(lambda: first_match(procs.lines['recorder'], EPISODE_RECORDED),
                              timeout):
            return Outcome.failed(f'not recorded within {timeout:g} s: {procs.tail()}')
        t0 = first_match(procs.lines['plant'], EPISODE_START)
        t1 = first_match(procs.lines['recorder'], EPISODE_RECORDED)
        summary = output / 'summary.json'
        procs.wait_for(summary.exists, 10.0)
    summary = json.loads(summary.read_text())
    check = check_peaks(summary, reference, summary['samples'], setup.n_samples)
    return Outcome(setup.n_samples / (t1 - t0) if check == 'ok' else float('nan'), check)


def run_loop_processes(kind, sim_time, samples, stall, timeout):
    """Run loop (a) as four processes (this script with ``--child``) and return the Outcome."""
    base = [sys.executable, str(pathlib.Path(__file__).resolve()), '--samples', str(samples),
            '--executor', kind, '--child-timeout', str(STARTUP_TIMEOUT + timeout)]
    commands = {role: base + ['--child', role] + ['--sim-time'] * sim_time
                for role in NODE_ORDER}
    with Processes(commands, child_env()) as procs:
        def plant():
            return reports(procs.lines['plant'])

        def recorded():
            return 't1' in reports(procs.lines['recorder'])

        check = 'ok'
        if not procs.wait_for(lambda: 't0' in plant(), STARTUP_TIMEOUT):
            check = f'not started: {procs.tail()}'
        start = since = time.monotonic()
        last = 0
        while check == 'ok' and not procs.wait_for(recorded, 0.5):
            now, k = time.monotonic(), plant().get('k', 0)
            if procs.exited():
                check = f'a process exited: {procs.tail()}'
            elif k != last:
                last, since = k, now
            elif now - since > stall:
                check = f'stalled at sample {k}'
            if now - start > timeout:
                check = f'timeout at sample {k}'
        procs.stop()
    plant, recorder = reports(procs.lines['plant']), reports(procs.lines['recorder'])
    if check != 'ok':
        received = recorder.get('received')
        return Outcome.failed(check + (f', recorder received {received}' if received else ''),
                              plant.get('k', 0), plant.get('at', 0) - plant.get('t0', 0))
    if plant.get('errors') or any(n != samples for n in recorder['counts'].values()):
        return Outcome.failed(f'wrong: {plant} {recorder}')
    return Outcome(samples / (recorder['t1'] - plant['t0']), 'ok')


def run_child(role, kind, sim_time, spec, timeout):
    """Be one node of loop (a) in a process of its own until interrupted or ``timeout``.

    The plant prints its start time, then its progress every second; the
    recorder prints when it has the whole episode.
    """
    rclpy.init(args=[])
    node = None
    try:
        node = loop_nodes(True, spec, PROCESS_SETTLE, roles=(role,),
                          **loop_options(True, sim_time))[role]
        executor = executors.make_executor(kind)
        executor.add_node(node)
        deadline = time.monotonic() + timeout
        next_report = 0.0
        while rclpy.ok() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=executors.SPIN_TIMEOUT)
            if role == 'plant' and node.t0 is not None and time.monotonic() >= next_report:
                print(REPORT + json.dumps({'t0': node.epoch0, 'k': node.k, 'at': time.time()}),
                      flush=True)
                next_report = time.monotonic() + 1.0
            if role == 'recorder' and node.t1 is not None and next_report == 0.0:
                print(REPORT + json.dumps({'t1': node.epoch1, 'counts': node.counts}),
                      flush=True)
                next_report = float('inf')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if role == 'plant' and node is not None:
            print(REPORT + json.dumps({'samples': node.k, 'errors': node.errors}), flush=True)
        if role == 'recorder' and node is not None:
            print(REPORT + json.dumps({'received': node.counts}), flush=True)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


# -- the table ---------------------------------------------------------------------------------

def stack_name(wire_format, wires):
    """Return the stack's name in the tables: 'stack', or 'stack <wire>' with two formats."""
    return 'stack' if len(wires) == 1 else f'stack {wire_format}'


def configurations(kinds, processes, wires=('fast',)):
    """Return the runs to make: (name, loop, processes, executor, use_sim_time, wire) tuples.

    The stack runs once with each wire format of ``wires``, the loops with the fast one.
    """
    runs = []
    for sim_time in (False, True):
        clock = 'sim time' if sim_time else 'wall clock'
        runs += [(f'{stack_name(w, wires)}, {clock}', 'stack', 1, kind, sim_time, w)
                 for kind in kinds for w in wires]
        runs += [(f'loop (a), {clock}', 'a', 1, kind, sim_time, 'fast') for kind in kinds]
    runs += [('loop (b)', 'b', 1, kind, False, 'fast') for kind in kinds]
    if processes:
        for sim_time in (False, True):
            clock = 'sim time' if sim_time else 'wall clock'
            runs += [(f'{stack_name(w, wires)}, {clock}', 'stack', 4,
                      executors.DEFAULT_EXECUTOR, sim_time, w) for w in wires]
            runs += [(f'loop (a), {clock}', 'a', 4, kind, sim_time, 'fast') for kind in kinds]
    return runs


@contextlib.contextmanager
def wire_selected(wire_format):
    """Make the nodes created inside the block use ``wire_format`` (``nodes.wire.WIRE``)."""
    before, wire.WIRE = wire.WIRE, wire_format
    try:
        yield
    finally:
        wire.WIRE = before


def measure(run, setup, reference, args, workdir):
    """Make one run of a configuration and return its Outcome."""
    _, loop, processes, kind, sim_time, wire_format = run
    gc.collect()
    try:
        if processes == 1 and loop == 'stack':
            with wire_selected(wire_format):
                return run_stack_in_process(setup, reference, kind, sim_time, args.stall,
                                            args.timeout)
        if processes == 1:
            return run_loop_in_process(loop == 'a', kind, sim_time, LoopSpec.of(setup),
                                       args.stall, args.timeout)
        if loop == 'stack':
            return run_stack_processes(setup, reference, sim_time, workdir, args.timeout,
                                       wire_format)
        return run_loop_processes(kind, sim_time, setup.n_samples, args.stall, args.timeout)
    except (TimeoutError, ValueError, OSError) as error:
        return Outcome.failed(f'failed: {error}')


def percent(rate, ref):
    """Return ``rate`` as a percentage of ``ref`` for the table ('-' where undefined)."""
    return '-' if not ref or np.isnan(rate) else f'{100 * rate / ref:.0f} %'


def print_table(runs, best, rounds, wires=('fast',)):
    """Print the table of the best rates and the targets of the issue.

    ``rounds[run]`` holds the rate of each round of a run (NaN where it failed): the targets
    also give the median and the range of the stack's ratio to loop (a) round by round.  The
    targets are those of the stack with the first of ``wires``; with a second, the last lines
    compare the stack's rate with each.
    """
    def reference(loop, processes, sim_time, wire_format=wires[0]):
        """Return the fastest correct run of a loop (of the stack: with a wire format)."""
        candidates = [r for r in runs if r[1:3] == (loop, processes) and best[r].ok
                      and (loop == 'b' or r[4] == sim_time)
                      and (loop != 'stack' or r[5] == wire_format)]
        return max(candidates, key=lambda r: best[r].rate, default=None)

    def rate_of(run):
        return best[run].rate if run else None

    ref_b = rate_of(reference('b', 1, False))
    width = max(22, *(len(run[0]) for run in runs))
    print(f'{"configuration":{width}s} {"procs":>5s} {"executor":>8s} {"samples/s":>9s} '
          f'{"us/sample":>9s} {"% of (a)":>8s} {"% of (b)":>8s}  check')
    for run in runs:
        name, loop, processes, kind, sim_time, _ = run
        outcome = best[run]
        ok_rate = outcome.rate if outcome.ok else float('nan')
        if outcome.ok:
            rate, per = f'{outcome.rate:,.0f}', f'{1e6 / outcome.rate:.0f}'
        else:
            rate = '-' if np.isnan(outcome.rate) else f'({outcome.rate:,.0f})'
            per = '-'
        ref_a = rate_of(reference('a', processes, sim_time)) if loop != 'b' else None
        print(f'{name:{width}s} {processes:5d} {kind:>8s} {rate:>9s} {per:>9s} '
              f'{percent(ok_rate, ref_a):>8s} {percent(ok_rate, ref_b):>8s}  {outcome.check}')
    refs = [(f'(a) {processes} process(es), {"sim time" if sim_time else "wall clock"}',
             reference('a', processes, sim_time))
            for processes in (1, 4) for sim_time in (False, True)] + [
                ('(b)', reference('b', 1, False))]
    print('% of (a): of the fastest correct loop (a) with the same processes and clock; '
          '% of (b): of the fastest correct loop (b), one process; (rate): until the run '
          'stopped.  Fastest correct executor: '
          + ', '.join(f'{label} {run[3]}' for label, run in refs if run) + '.')
    for sim_time in (False, True):
        best_stack, best_a = reference('stack', 1, sim_time), reference('a', 1, sim_time)
        stack, ref_a = rate_of(best_stack), rate_of(best_a)
        if not stack or not ref_a or not ref_b:
            continue
        by_round = by_rounds(rounds[best_stack], rounds[best_a])
        print(f"targets, one process, {'sim time' if sim_time else 'wall clock'}: stack "
              f'{100 * stack / ref_a:.0f} % of (a) (target >= 75 %: '
              f"{'met' if stack >= 0.75 * ref_a else 'MISSED'}{by_round}), "
              f'{100 * stack / ref_b:.0f} % of (b) (target >= 45 %: '
              f"{'met' if stack >= 0.45 * ref_b else 'MISSED'})")
    for processes, sim_time in itertools.product((1, 4), (False, True)):
        first = reference('stack', processes, sim_time)
        for wire_format in wires[1:]:
            other = reference('stack', processes, sim_time, wire_format)
            if first and other:
                print(f"wire, {processes} process(es), {'sim time' if sim_time else 'wall clock'}"
                      f': stack {wires[0]} {100 * rate_of(first) / rate_of(other):.0f} % of '
                      f'stack {wire_format}{by_rounds(rounds[first], rounds[other])}')


def by_rounds(rates, references):
    """Return '; round by round <median> % median, <min>-<max> %' of rates / references."""
    paired = np.array(rates) / np.array(references)
    paired = 100 * paired[np.isfinite(paired)]
    return (f'; round by round {np.median(paired):.0f} % median, '
            f'{paired.min():.0f}-{paired.max():.0f} %' if paired.size else '')


def confine_dds(domain_id):
    """Keep DDS on loopback and in a private domain (before any rclpy context starts)."""
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    os.environ.pop('ROS_STATIC_PEERS', None)
    os.environ.pop('ROS_LOCALHOST_ONLY', None)


def main():
    """Parse the options, run every configuration --repeat times in turn, print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--samples', type=int, default=None,
                        help='samples per episode (default: the paper set-up, 4000)')
    parser.add_argument('--repeat', type=int, default=3, help='runs of each configuration')
    parser.add_argument('--distro-independent', action='store_true',
                        help='only executors every supported rclpy has (no EventsExecutor)')
    parser.add_argument('--executors', default='events,single,multi',
                        help='executors to measure, comma-separated (default: all three)')
    parser.add_argument('--no-processes', dest='processes', action='store_false',
                        help='skip the four-process runs')
    parser.add_argument('--profile', action='store_true',
                        help='profile one in-process stack episode instead')
    parser.add_argument('--instructions', action='store_true',
                        help='count instructions per sample under callgrind instead of timing '
                             '(one process, stack and loop (a); needs valgrind)')
    parser.add_argument('--wire', default='fast',
                        help="the stack's wire formats, comma-separated: fast (nodes.wire's "
                             "layouts, the default), rclpy (rclpy's serializer); with both, "
                             'the stack runs with each in every round')
    parser.add_argument('--stall', type=float, default=5.0,
                        help='seconds without a sample that end a run as stalled')
    parser.add_argument('--timeout', type=float, default=60.0,
                        help='longest run [s], startup excluded')
    parser.add_argument('--domain-id', type=int, default=120 + os.getpid() % 100,
                        help='private ROS_DOMAIN_ID (default 120 + pid %% 100)')
    parser.add_argument('--child', choices=NODE_ORDER, help=argparse.SUPPRESS)
    parser.add_argument('--count', choices=('stack', 'a'), help=argparse.SUPPRESS)
    parser.add_argument('--executor', choices=executors.EXECUTORS, help=argparse.SUPPRESS)
    parser.add_argument('--sim-time', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--child-timeout', type=float, default=60.0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if not 0 <= args.domain_id <= MAX_DOMAIN_ID:
        parser.error(f'--domain-id: expected 0 to {MAX_DOMAIN_ID}, got {args.domain_id}')
    setup = load_setup()
    if args.samples is not None:
        setup = setup.with_changes(duration=args.samples * setup.sample_period)
    if args.child:
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        run_child(args.child, args.executor, args.sim_time, LoopSpec.of(setup),
                  args.child_timeout)
        return
    confine_dds(args.domain_id)
    if args.count:
        run_counted(args.count, args.executor, args.sim_time, setup)
        return
    wires = args.wire.split(',')
    if not set(wires) <= {'fast', 'rclpy'} or len(set(wires)) != len(wires):
        parser.error(f'--wire: expected fast and/or rclpy, got {args.wire}')
    if args.profile:
        for sim_time in (False, True):
            with wire_selected(wires[0]):
                profile_stack(setup, sim_time, lines=30)
            print()
        return
    chosen = args.executors.split(',')
    if not set(chosen) <= {'events', 'single', 'multi'}:
        parser.error(f'--executors: expected events, single or multi, got {args.executors}')
    kinds = [kind for kind in ('events', 'single', 'multi') if kind in chosen and not (
        kind == 'events' and (args.distro_independent or executors.EventsExecutor is None))]
    if args.instructions:
        if not (shutil.which('valgrind') and shutil.which('callgrind_control')):
            parser.error('--instructions: valgrind not found (e.g. apt install valgrind)')
        if not kinds:
            parser.error('--instructions: no executor left to measure')
        print_instructions(kinds[0], args.domain_id, wires)
        return
    runs = configurations(kinds, args.processes, wires)
    reference = reference_peaks(setup)
    best = {}
    print(f'rclpy from {pathlib.Path(rclpy.__file__).parent}, RMW '
          f"{os.environ.get('RMW_IMPLEMENTATION', 'default')}, {setup.n_samples} samples, best of "
          f'{args.repeat}, ROS_DOMAIN_ID {args.domain_id}, {os.cpu_count()} CPUs, load '
          f'{os.getloadavg()[0]:.2f}', flush=True)
    failures = {run: [] for run in runs}
    rounds = {run: [] for run in runs}
    with tempfile.TemporaryDirectory(prefix='bench_lockstep_') as workdir:
        for repeat in range(args.repeat):
            for run in runs:
                if run in best and not best[run].ok:
                    rounds[run].append(float('nan'))
                    continue  # every run so far failed: do not wait for it again
                outcome = measure(run, setup, reference, args, workdir)
                rounds[run].append(outcome.rate if outcome.ok else float('nan'))
                print(f'  run {repeat + 1}: {run[0]}, {run[2]} process(es), {run[3]}: '
                      f'{outcome.rate:,.0f} samples/s, {outcome.check}', file=sys.stderr,
                      flush=True)
                if not outcome.ok:
                    failures[run].append(outcome.check)
                    best.setdefault(run, outcome)
                elif run not in best or not best[run].ok or outcome.rate > best[run].rate:
                    best[run] = outcome
    for run, failed in failures.items():
        if failed and best[run].ok:
            best[run] = Outcome(best[run].rate, f'ok; {len(failed)} run(s) failed: {failed[0]}')
    print_table(runs, best, rounds, wires)
    print(f'load average at the end: {os.getloadavg()[0]:.2f}')


if __name__ == '__main__':
    main()
