"""Faults of the loop itself (issue 23): a silent controller, late commands, the health shown.

A real-time episode in one process whose controller stops answering right after the
start-up handshake (it is removed from the executor, as a SIGKILL would stop it): the
plant's watchdog trips on "no force ever arrived", /diagnostics says so at ERROR, and the
episode ends with reason 'peer_timeout', never 'completed'.
"""

import importlib.util
import pathlib
import sys
import time

import numpy as np
import pytest

from conftest import require_rclpy

require_rclpy()
pytestmark = pytest.mark.ros

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.impl.implementation_singleton import rclpy_implementation  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.publisher import Publisher  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from delay_lqr_ros.core.config import load_setup  # noqa: E402
from delay_lqr_ros.harness import Episode  # noqa: E402
from delay_lqr_ros.nodes.common import diagnostics  # noqa: E402
from delay_lqr_ros.nodes.common.params import DEFAULT_MAX_FORCE  # noqa: E402
from delay_lqr_ros.nodes.common.faults import PeerTimeoutError, PERSISTENT_FAILURE  # noqa: E402
from delay_lqr_ros.nodes.common.loop_publishers import GID_IN_MESSAGE_INFO  # noqa: E402
from delay_lqr_ros.nodes.plant.node import PlantNode  # noqa: E402
from delay_lqr_ros.nodes.transport import topics, wire  # noqa: E402
from delay_lqr_ros.nodes.transport.messages import force_message  # noqa: E402

T = 0.002
ROOT = pathlib.Path(__file__).resolve().parents[1]


def watch_diagnostics(episode, statuses):
    """Add a node to the episode that keeps every status on /diagnostics, by node name."""
    monitor = Node('monitor', context=episode.context)
    monitor.create_subscription(
        DiagnosticArray, diagnostics.TOPIC,
        lambda m: [statuses.setdefault(s.name.rsplit('/', 1)[-1], []).append(
            (s.level[0], s.message, {v.key: v.value for v in s.values})) for s in m.status],
        100)
    episode.add_node(monitor)


def test_a_controller_that_never_commands_trips_the_watchdog_and_ends_the_episode():
    first_wait, peer_timeout = 0.4, 1.0
    setup = load_setup().with_changes(duration=4.0, design_delay=0.02, delay=0.02)
    overrides = {'plant': {'first_force_timeout': first_wait, 'peer_timeout': peer_timeout}}
    statuses = {}
    with Episode(setup, mode='realtime', overrides=overrides) as episode:
        watch_diagnostics(episode, statuses)
        # Ready, then silent: gone once the plant has started the episode (its rate check
        # runs before sample 0, so no state has been answered yet).
        assert episode.spin_until(lambda: episode.plant._running, timeout=30.0)
        episode.remove_node(episode.controller)
        with pytest.raises(PeerTimeoutError, match='no applied_force ever arrived'):
            episode.run(timeout=30.0)
        end = episode.plant.done.result()
        assert episode.spin_until(episode.recorder.done.done, timeout=10.0)
        recorded = episode.recorder.done.result()
    assert end['reason'] == recorded.reason == 'peer_timeout'
    assert recorded.summary()['reason'] != 'completed'
    watchdog = end['realtime']['watchdog']
    assert watchdog['never_arrived'] and watchdog['events'] == 1
    [[tripped_at, back]] = watchdog['gaps']
    # Tripped at the first sample starting first_wait after sample 0 (a loaded machine may
    # publish a sample late, and the watchdog looks only at samples on time) ...
    assert back is None and round(first_wait / T) <= tripped_at < round(first_wait / T) + 50
    # ... and the episode ended peer_timeout later, long before its 2,000 samples.
    assert round((first_wait + peer_timeout) / T) <= end['samples'] < 2000
    plant = statuses['plant']
    errors = [message for level, message, _ in plant if level == diagnostics.ERROR]
    assert errors and all('watchdog tripped: no applied_force ever arrived' in message
                          for message in errors)
    assert [values['watchdog'] for level, _, values in plant
            if level == diagnostics.ERROR] == ['tripped'] * len(errors)


def test_the_level_is_the_worst_problem_and_the_message_lists_them_worst_first():
    assert diagnostics.assess([]) == (diagnostics.OK, 'ok')
    problems = diagnostics.input_problems(
        {'state': {'nan': 3}}, {'actuator_command': 2}, {'applied_force': 1.25})
    assert [level for level, _ in problems] == [diagnostics.WARN, diagnostics.WARN,
                                                diagnostics.ERROR]
    level, message = diagnostics.assess(problems)
    assert level == diagnostics.ERROR
    stale, dropped, clipped = message.split('; ')
    assert stale == 'stale peer: nothing taken on applied_force for 1.2 s'
    assert dropped == "3 inputs dropped in the last 1 s: state {'nan': 3}"
    assert clipped.startswith('2 forces clipped to max_force')
    # A flood: DROP_ERROR drops between two statuses, over the topics and reasons.
    flood = {'state': {'nan': diagnostics.DROP_ERROR - 1}, 'applied_force': {'stale': 1}}
    [(level, message)] = diagnostics.input_problems(flood, {}, {})
    assert level == diagnostics.ERROR and '(a flood)' in message


class Sender(Node):
    """On each of ``count`` states from the 100th on, publishes ``messages(stamp)``.

    ``messages(stamp_ns)`` gives ``(topic, JointState)`` pairs; ``stamp_ns`` is the state's
    stamp, kT of ROS time (a real-time state is stamped with its sample's instant).  With
    ``as_loop`` each topic is published by a node under the name of the loop's own publisher
    of it (``controller``, ``delay``): its messages then meet the guard, where a stranger's are
    refused first (in real time on Kilted, :class:`..loop_publishers.PublisherCheck`).
    """

    def __init__(self, episode, count, messages, as_loop=False):
        super().__init__('sender', context=episode.context, namespace=episode.namespace)
        sent = (topics.ACTUATOR_COMMAND, topics.APPLIED_FORCE)
        publishers = {topic: episode.add_node(Node(
            topics.LOOP_PUBLISHER[topic], context=episode.context,
            namespace=episode.namespace)) if as_loop else self for topic in sent}
        self._pubs = {topic: publishers[topic].create_publisher(JointState, topic, topics.LOOP_QOS)
                      for topic in sent}
        self.create_subscription(JointState, topics.STATE, self._on_state, topics.LOOP_QOS,
                                 raw=True)
        self._states, self._count, self._messages = 0, count, messages

    def _on_state(self, data):
        self._states += 1
        if 100 <= self._states < 100 + self._count:
            for topic, msg in self._messages(wire.header_stamp(data)):
                self._pubs[topic].publish(msg)


def test_a_command_older_than_lambda_plus_the_tolerance_is_refused_and_counted():
    delay, tolerance, count, force = 0.02, 0.3, 10, 1e8
    setup = load_setup().with_changes(duration=1.0, design_delay=delay, delay=delay)
    # A capacity beyond the late force, which would reach the structure unclipped.
    tolerant = {'stale_tolerance': tolerance, 'max_force': 1e9}
    ages = round((delay + 3 * tolerance) * 1e9), round(3 * tolerance * 1e9)

    def too_old(stamp):
        """Return a command and a force, each 3 tolerances older than allowed."""
        return [(topics.ACTUATOR_COMMAND, force_message(stamp - ages[0], np.array([force]))),
                (topics.APPLIED_FORCE, force_message(stamp - ages[1], np.array([force])))]

    with Episode(setup, mode='realtime',
                 overrides={'plant': tolerant, 'delay': tolerant}) as episode:
        episode.add_node(Sender(episode, count, too_old, as_loop=True))
        assert episode.spin_until(episode.plant.done.done, timeout=60.0)
        end = episode.plant.done.result()
        delay_drops, plant_drops = episode.delay.dropped, episode.plant.dropped
    # Each late message is counted (on a loaded machine the loop's own may be late too).
    assert end['reason'] == 'completed'
    assert delay_drops[topics.ACTUATOR_COMMAND]['late'] >= count
    assert plant_drops[topics.APPLIED_FORCE]['late'] >= count
    # Never applied: the controller's own commands stay within its max_force, 50 kN.
    assert end['peak_received_force_N'] <= 50e3


@pytest.mark.skipif(not GID_IN_MESSAGE_INFO, reason="this rclpy's message info has no "
                    "publisher_gid (Jazzy): a stranger's messages meet the guard as the loop's")
def test_in_real_time_a_strangers_forces_are_refused_by_their_publisher_and_counted():
    count = 10
    setup = load_setup().with_changes(duration=1.0, design_delay=0.02, delay=0.02)

    def released_now(stamp):
        """Return a force the guard alone would take: finite, within capacity, released now."""
        return [(topics.APPLIED_FORCE, force_message(time.time_ns(), np.array([1e3])))]

    with Episode(setup, mode='realtime') as episode:
        episode.add_node(Sender(episode, count, released_now))
        assert episode.spin_until(episode.recorder.done.done, timeout=60.0)
        end = episode.plant.done.result()
        summary = episode.recorder.done.result().summary()
        plant_drops = episode.plant.dropped
    assert end['reason'] == 'completed'
    # Each of the stranger's forces, before the guard: none reached the structure.
    assert plant_drops[topics.APPLIED_FORCE]['stranger'] == count
    assert summary['dropped']['recorder'][topics.APPLIED_FORCE]['stranger'] == count
    assert summary['dropped']['plant'][topics.APPLIED_FORCE]['stranger'] == count


def test_a_failed_publish_is_counted_and_one_that_persists_ends_the_episode(monkeypatch):
    """The RCLError "cannot publish data" on the plant's state: 10 once, then for good."""
    publish, calls = Publisher.publish, []

    def failing(self, msg):
        if self.topic_name.endswith('/' + topics.STATE):
            calls.append(None)
            if 100 <= len(calls) < 110 or len(calls) >= 300:
                raise rclpy_implementation.RCLError('failed to publish: cannot publish data')
        publish(self, msg)

    monkeypatch.setattr(Publisher, 'publish', failing)
    setup = load_setup().with_changes(duration=3.0, design_delay=0.02, delay=0.02)
    with Episode(setup, mode='realtime') as episode:
        assert episode.spin_until(episode.plant.done.done, timeout=60.0)
        end = episode.plant.done.result()
    failed = end['dropped'][topics.STATE]['publish_failed']
    assert failed == 10 + len(calls) - 299
    assert end['reason'] == 'publish_failed' and 'cannot publish data' in end['error']
    # It persisted PERSISTENT_FAILURE s of wall time (500 samples at 2 ms) before it ended;
    # the plant's sample is that of its last tick, which a loaded machine may delay some ms.
    assert 299 + round(0.9 * PERSISTENT_FAILURE / T) <= end['samples'] < 1500


def test_the_summary_reports_the_force_that_acted_after_the_clip_to_max_force():
    setup = load_setup().with_changes(duration=1.0, design_delay=0.02, delay=0.02)
    period = round(T * 1e9)

    def beyond_capacity(stamp):
        """Return a force stamped at the first sample after now (kT: a state's stamp)."""
        ahead = -(-(time.time_ns() - stamp) // period)
        return [(topics.APPLIED_FORCE, force_message(stamp + ahead * period, np.array([1e300])))]

    # It acts at that sample in the recording however late the delay node is: the force it
    # releases for that sample is stamped with the instant of release, after this one, and a
    # late one stamped before it and arriving after it is out of order (dropped).
    with Episode(setup, mode='realtime') as episode:
        episode.add_node(Sender(episode, 1, beyond_capacity, as_loop=True))
        result = episode.run(timeout=60.0)
        clipped = episode.plant.clipped
    assert result.reason == 'completed' and clipped == {topics.APPLIED_FORCE: 1}
    # The recorder saw 1e300 N on the wire; the structure felt max_force.
    assert np.nanmax(np.abs(result.applied)) == 1e300
    assert result.summary()['applied_force_N'] == DEFAULT_MAX_FORCE


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])   # real time: a polled input
def test_a_second_publisher_on_a_loop_topic_is_reported_at_error(mode):
    setup = load_setup().with_changes(duration=3.0)
    statuses = {}
    with Episode(setup, mode=mode) as episode:
        watch_diagnostics(episode, statuses)
        intruder = Node('intruder', context=episode.context, namespace=episode.namespace)
        intruder.create_publisher(JointState, topics.ACTUATOR_COMMAND, topics.LOOP_QOS)
        episode.add_node(intruder)
        assert episode.spin_until(
            lambda: any(level == diagnostics.ERROR for level, _, _ in statuses.get('delay', ())),
            timeout=30.0)
        namespace = episode.namespace
    [message, *_] = [message for level, message, _ in statuses['delay']
                     if level == diagnostics.ERROR]
    # (On a loaded machine a stale peer may be reported beside it.)
    assert (f'actuator_command has 2 publishers, the loop takes one: {namespace}/controller, '
            f'{namespace}/intruder (a second node publishes on the loop)') in message.split('; ')


def test_a_second_plant_with_the_same_name_and_namespace_is_refused_at_start_up():
    setup = load_setup().with_changes(duration=0.2)
    with Episode(setup) as episode:
        # (A plant still in its start-up handshake refuses a namesake too: both would refuse.)
        assert episode.spin_until(lambda: episode.plant._running, timeout=30.0)
        with pytest.raises(ValueError, match=f'another node named {episode.namespace}/plant'):
            PlantNode(parameter_overrides=episode.parameters['plant'], **episode.node_options)
        # The first one runs its episode undisturbed.
        assert episode.run(timeout=30.0).reason == 'completed'


def test_the_delay_nodes_queue_full_drops_reach_the_recorders_summary():
    """150 valid commands at once: more than the delay node's queue holds (max_delay / T + 50).

    The flood 0.2 s into a 2 s episode: the delay node's periodic status (once a second)
    carries the final queue_full count long before the end, whatever the load.
    """
    setup = load_setup().with_changes(duration=2.0, design_delay=0.02, delay=0.02)
    overrides = {'delay': {'max_delay': 0.1}}   # 50 + 50 commands wait at most
    with Episode(setup, mode='realtime', overrides=overrides) as episode:
        episode.add_node(Sender(episode, 1, as_loop=True, messages=lambda now: [
            (topics.ACTUATOR_COMMAND, force_message(now + i, np.array([1.0])))
            for i in range(150)]))
        assert episode.spin_until(episode.recorder.done.done, timeout=60.0)
        summary = episode.recorder.done.result().summary()
        counted = episode.delay.dropped[topics.ACTUATOR_COMMAND]
    assert counted['queue_full'] >= 150 - episode.delay._config.capacity
    # (Final long before the end; in one loaded process, the flood's aftermath may make the
    # loop's own commands late for a while, and the last of those may follow the summary.)
    assert summary['dropped']['delay'][topics.ACTUATOR_COMMAND]['queue_full'] == (
        counted['queue_full'])


def bench_script(name):
    """Return the module of bench/``name``.py (its imports of the other scripts found)."""
    spec = importlib.util.spec_from_file_location(name, ROOT / 'bench' / f'{name}.py')
    sys.path.insert(0, str(ROOT / 'bench'))
    try:
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(ROOT / 'bench'))
    return module


def test_the_flood_tables_of_the_docs_are_those_the_benchmark_prints():
    bench = bench_script('bench_floods')
    text = (ROOT / 'docs' / 'realtime.md').read_text()
    section = text.split('\n## Floods and strangers on the loop', 1)[1].split('\n## ', 1)[0]
    headers = [line for line in section.splitlines()
               if line.split(' | ')[0] in ('| message', '| run')]
    # The guard's table, then the floods' on a shared machine, on a quiet one, on a quiet one
    # with the polled inputs (beside the code before), and with a stranger's refused.
    assert headers == ['| ' + ' | '.join(bench.GUARD_HEADER) + ' |'] + [
        '| ' + ' | '.join(bench.FLOOD_HEADER) + ' |'] * 4
    floods = {line.split(' | ')[1] for line in section.splitlines()
              if line.startswith('| one process') or line.startswith('| four processes')}
    assert floods and floods - {'none'} <= set(bench.DEFAULT_FLOODS)
    assert 'measured on a shared machine' in section and 'On a quiet machine' in section
    polled = section.split('\n### Polled inputs', 1)[1]
    assert '| ' + ' | '.join(bench_script('bench_polled').HEADER) + ' |' in polled.splitlines()
    assert '| ' + ' | '.join(bench.FLOOD_HEADER) + ' |' in polled.splitlines()


def test_a_lockstep_plant_waiting_for_its_force_reports_a_stale_peer_at_error():
    setup = load_setup().with_changes(duration=2.0)
    statuses = {}
    with Episode(setup, overrides={'plant': {'peer_timeout': 4.0}}) as episode:
        watch_diagnostics(episode, statuses)
        assert episode.spin_until(lambda: episode.plant.sample >= 100, timeout=30.0)
        episode.remove_node(episode.controller)
        with pytest.raises(PeerTimeoutError):
            episode.run(timeout=30.0)
        waiting = episode.plant.sample
    errors = [message for level, message, _ in statuses['plant'] if level == diagnostics.ERROR]
    assert errors and all(message.startswith(f'stale peer: sample {waiting} has waited ')
                          for message in errors)
