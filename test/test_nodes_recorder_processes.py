"""The recorder as a process: stopped mid-bag, and under a flood of commands.

- A recorder stopped with SIGINT or SIGTERM while it writes its bag leaves a whole bag (MCAP
  footer, ``metadata.yaml``) or none, says which, writes what it has as incomplete and exits
  with status 1.
- A recorder killed (SIGKILL) while it writes its bag leaves no ``bag/`` that is not whole.
- A flood of valid and of invalid commands on ``actuator_command`` for 10 s during a real-time
  episode: the recorder still writes its files, its summary says what was lost and dropped, and
  the resident memory of every node stays within a bound (read from /proc).
"""

import json
import signal
import subprocess
import sys
import time

import pytest
import yaml

from conftest import require_rclpy

require_rclpy()

from node_processes import (  # noqa: E402
    node_env, NODES, rss_kb, start_mid_bag, start_nodes, stop, wait_for)
from delay_lqr_ros.core.config import default_config_path  # noqa: E402
from delay_lqr_ros.nodes.common.loop_publishers import GID_IN_MESSAGE_INFO  # noqa: E402
from delay_lqr_ros.nodes.recorder.bag import (  # noqa: E402
    bag_files, MCAP_MAGIC, METADATA_FILE, partial_path)
from delay_lqr_ros.nodes.recorder.files import (  # noqa: E402
    BAG_DIR, prepare_output_dir, ResultExists, SUMMARY_FILE)

FLOOD_SECONDS = 10.0
RSS_GROWTH_BOUND_KB = 150_000
"""Most resident memory a node may gain while flooded [kB] (DDS histories are 1000 deep)."""

FLOODER_START = r"""
import sys, time
import numpy as np
import rclpy
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from delay_lqr_ros.nodes.transport import topics, wire
rclpy.init()
node = Node('flooder')
r = int(sys.argv[1])
layout = wire.force_format(r)
pub = node.create_publisher(layout.msg_type, topics.{topic}, topics.LOOP_QOS)
found = time.monotonic() + 60.0
while pub.get_subscription_count() < 2:  # {subscribers} and the recorder
    if time.monotonic() > found:  # say so, rather than hang the test run
        sys.exit(f'no subscribers: {{pub.get_subscription_count()}} of 2 after 60 s')
    time.sleep(0.05)
"""
"""A flooder process's start: a publisher of forces on ``topic`` (the number of actuators its
first argument), once the loop's subscriber and the recorder are there."""

FLOODER = FLOODER_START.format(topic='ACTUATOR_COMMAND', subscribers='the delay node') + r"""
valid = [layout.encode(k * 2_000_000 + 1, np.full(r, 1e3)) for k in range(1000)]
invalid = [layout.encode(k, np.full(r, np.nan)) for k in range(1000)] + [b'\0' * 40]
end = time.monotonic() + float(sys.argv[2])
sent = refused = 0
while time.monotonic() < end:
    for data in (valid[sent % 1000], invalid[sent % 1001]):
        try:
            pub.publish(data)
        except _rclpy.RCLError:  # a reliable writer whose readers lag: backpressure
            refused += 1
    sent += 1
print('sent', 2 * sent - refused, 'refused by the writer', refused, flush=True)
node.destroy_node()
rclpy.shutdown()
"""


@pytest.mark.parametrize('stop_signal', [signal.SIGINT, signal.SIGTERM])
def test_a_recorder_stopped_mid_bag_leaves_a_whole_bag_or_none_and_fails(
        stop_signal, tmp_path, subprocess_env):
    out = tmp_path / 'out'
    mcap = out / BAG_DIR / f'{BAG_DIR}.mcap'
    processes = start_mid_bag(node_env(subprocess_env), default_config_path(), out,
                              bag_files(partial_path(out / BAG_DIR))[0])
    try:
        processes['recorder'].send_signal(stop_signal)
        recorder_log = processes['recorder'].communicate(timeout=30)[0]
    finally:
        logs = stop(processes)
    assert processes['recorder'].returncode == 1, recorder_log
    bag = out / BAG_DIR
    if bag.exists():
        data = mcap.read_bytes()
        assert data.startswith(MCAP_MAGIC) and data.endswith(MCAP_MAGIC), recorder_log
        info = yaml.safe_load((bag / METADATA_FILE).read_text())['rosbag2_bagfile_information']
        assert info['message_count'] > 0
        assert f'wrote {out / SUMMARY_FILE}' in recorder_log and 'bag.mcap' in recorder_log
    else:
        assert 'the bag was removed' in recorder_log, recorder_log
    summary = json.loads((out / SUMMARY_FILE).read_text())
    assert summary['complete'] is False and summary['reason'] == 'interrupted', logs
    assert 'the recorder was stopped before the episode ended' in recorder_log


def test_a_recorder_killed_mid_bag_leaves_no_bag_that_is_not_whole(tmp_path, subprocess_env):
    # SIGKILL runs no code: the bag is whole by construction, written under bag.partial/ and
    # renamed to bag/ once closed. The next recorder into the folder refuses the leftover as
    # it refuses a result, and removes it with overwrite.
    out = tmp_path / 'out'
    processes = start_nodes(node_env(subprocess_env), default_config_path(), out,
                            ['plant:duration:=30.0'])
    bag = out / BAG_DIR
    writing = [bag_files(partial_path(bag))[0], bag / f'{BAG_DIR}.mcap']

    def in_the_middle():
        return any(path.exists() and path.stat().st_size > 50_000 for path in writing)
    try:
        assert wait_for(in_the_middle, processes)
        processes['recorder'].send_signal(signal.SIGKILL)
        processes['recorder'].communicate(timeout=30)
    finally:
        stop(processes)
    assert processes['recorder'].returncode == -signal.SIGKILL
    assert not bag.exists() or (bag / METADATA_FILE).is_file(), sorted(bag.iterdir())
    assert not (out / SUMMARY_FILE).exists()
    with pytest.raises(ResultExists, match='bag.partial is the unfinished bag') as refused:
        prepare_output_dir(out, overwrite=False)
    assert refused.value.found == [partial_path(bag).parent.name]
    prepare_output_dir(out, overwrite=True)
    assert sorted(path.name for path in out.iterdir()) == []


def test_a_flood_of_commands_for_10_s_and_the_recorder_still_writes_its_files(
        setup, tmp_path, subprocess_env):
    env = node_env(subprocess_env)
    out = tmp_path / 'out'
    duration = FLOOD_SECONDS + 2.0
    processes = start_nodes(env, default_config_path(), out, [
        'mode:=realtime', 'use_sim_time:=false', f'plant:duration:={duration}',
        'plant:watchdog_timeout:=5.0'])
    flooder = None
    try:
        assert wait_for(bag_files(partial_path(out / BAG_DIR))[0].exists, processes)
        time.sleep(0.5)
        before = {name: rss_kb(p.pid) for name, p in processes.items()}
        flooder = subprocess.Popen(
            [sys.executable, '-c', FLOODER, str(setup.building.n_actuators), str(FLOOD_SECONDS)],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        peak = dict(before)
        while flooder.poll() is None:
            for name, process in processes.items():
                if process.poll() is None:
                    peak[name] = max(peak[name], rss_kb(process.pid))
            time.sleep(0.5)
        flood_log = flooder.communicate()[0]
        written = wait_for((out / SUMMARY_FILE).exists, {})
        time.sleep(0.5)
    finally:
        if flooder is not None and flooder.poll() is None:
            flooder.kill()
            flooder.communicate()
        logs = stop(processes)
    assert written, '\n'.join(f'=== {name}\n{log[-2500:]}' for name, log in logs.items())
    assert 'sent' in flood_log, flood_log
    growth = {name: peak[name] - before[name] for name in NODES}
    assert all(kb < RSS_GROWTH_BOUND_KB for kb in growth.values()), (growth, logs)
    summary = json.loads((out / SUMMARY_FILE).read_text())
    # What was lost is said: the samples missing per topic (none or some) and, when any, why.
    assert summary['complete'] == (not summary['lost']), summary
    assert (summary['incomplete'] is None) == summary['complete']
    # The invalid commands reached the recorder and were counted, not recorded.
    assert summary['dropped']['recorder']['actuator_command'], (summary, logs['recorder'][-3000:])
    assert summary['samples'] > 0 and (out / BAG_DIR / METADATA_FILE).exists()


FORCE_FLOODER = FLOODER_START.format(topic='APPLIED_FORCE', subscribers='the plant') + r"""
print('flooding', flush=True)
sent = 0
while True:  # until killed: well-formed forces of 1 N, stamped now
    try:
        pub.publish(layout.encode(time.time_ns(), np.full(r, 1.0)))
    except _rclpy.RCLError:  # a reliable writer whose readers lag: backpressure
        pass
    sent += 1
"""


def test_a_recorder_stopped_during_a_flood_of_forces_leaves_its_summary_and_a_whole_bag(
        setup, tmp_path, subprocess_env):
    # The recorder is flooded with applied forces while it records a real-time episode; a
    # SIGINT comes while the flood goes on. It keeps a bounded number of the forces (the
    # others dropped and counted as a flood, or all refused as a stranger's), so that it still
    # writes its summary and closes or removes its bag before the teardown watchdog, and exits
    # 1 (incomplete).
    env = node_env(subprocess_env)
    out = tmp_path / 'out'
    processes = start_nodes(env, default_config_path(), out, [
        'mode:=realtime', 'use_sim_time:=false', 'plant:duration:=30.0',
        'plant:watchdog_timeout:=5.0'])
    mcap = out / BAG_DIR / f'{BAG_DIR}.mcap'
    flooder = None
    try:
        assert wait_for(bag_files(partial_path(out / BAG_DIR))[0].exists, processes)
        flooder = subprocess.Popen(
            [sys.executable, '-c', FORCE_FLOODER, str(setup.building.n_actuators)],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        assert flooder.stdout.readline().strip() == 'flooding'
        time.sleep(FLOOD_SECONDS / 2)
        processes['recorder'].send_signal(signal.SIGINT)
        recorder_log = processes['recorder'].communicate(timeout=60)[0]
    finally:
        if flooder is not None:
            flooder.kill()
            flooder.communicate()
        logs = stop(processes)
    assert processes['recorder'].returncode == 1, recorder_log[-3000:]
    assert 'Traceback' not in recorder_log and '[FATAL]' not in recorder_log, recorder_log
    summary = json.loads((out / SUMMARY_FILE).read_text())
    assert summary['reason'] == 'interrupted' and summary['complete'] is False, logs
    # Refused as a stranger's where a message says who published it (Kilted), else capped.
    refused = 'stranger' if GID_IN_MESSAGE_INFO else 'flood'
    assert summary['dropped']['recorder']['applied_force'][refused] > 0, summary['dropped']
    bag = out / BAG_DIR
    if BAG_DIR in summary['files']:
        data = mcap.read_bytes()
        assert data.startswith(MCAP_MAGIC) and data.endswith(MCAP_MAGIC)
        assert (bag / METADATA_FILE).is_file()
    else:
        assert not bag.exists() and 'the bag was removed' in summary['unwritten'][BAG_DIR]
