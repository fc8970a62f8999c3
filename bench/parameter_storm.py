"""A storm of set_parameters requests on one node, as a hostile or unlucky rig sends them.

Sends ``--rate`` requests a second for ``--duration`` seconds to ``<node>/set_parameters``
(one request per tick of a wall-clock timer, never waiting for an answer), then waits up to
``--drain`` seconds for the answers still due and prints one JSON line: requests sent,
answered, accepted, refused, the first refusal's reason, and ``answered_ns``, the wall-clock
time (``time.time_ns``) each answer came in at, so that a caller can count those of its
episode (a node busy with the storm's backlog answers seconds after the request).  ``--kind``:

- ``invalid``: a ``q`` whose entries are all -1 (not positive semidefinite: refused, after the
  node has checked it);
- ``valid``: ``q`` toggled between the value it has and that value times 1.01.

``--q`` is the node's ``q`` as it is (the storm does not ask the node, which may not
spin yet).  It prints ``storming`` once the service is found and the storm begins, so that a
caller can start its episode then.  Loopback DDS: the caller sets ROS_DOMAIN_ID and the
discovery range.

    python bench/parameter_storm.py /NAMESPACE/controller --q Q1,Q2,... [--rate 200]
                                    [--duration 10] [--kind invalid|valid] [--drain 10]
"""

import argparse
import json
import sys
import time

import rclpy
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

KINDS = ('invalid', 'valid')
DISCOVERY_TIMEOUT = 30.0
"""Longest wait [s] for the node's parameter services."""


def q_request(values):
    """Return a SetParameters request setting ``q`` to ``values``."""
    request = SetParameters.Request()
    request.parameters = [Parameter(name='q', value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=list(values)))]
    return request


def storm(target, q, rate, duration, kind, drain):
    """Run the storm with the node's ``q`` as it is; return its counts (see the docstring)."""
    node = Node('parameter_storm')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    requests = ([q_request([-1.0] * len(q))] if kind == 'invalid'
                else [q_request([1.01 * v for v in q]), q_request(q)])
    client = node.create_client(SetParameters, f'{target}/set_parameters')
    if not client.wait_for_service(timeout_sec=DISCOVERY_TIMEOUT):
        raise RuntimeError(f'{target}/set_parameters: not found within {DISCOVERY_TIMEOUT:g} s')
    counts = {'sent': 0, 'answered': 0, 'accepted': 0, 'refused': 0, 'reason': None}
    pending, answered_ns = [], []

    def send():
        future = client.call_async(requests[counts['sent'] % len(requests)])
        future.add_done_callback(lambda _: answered_ns.append(time.time_ns()))
        pending.append(future)
        counts['sent'] += 1

    def answered(future):
        result = future.result()
        counts['answered'] += 1
        outcome = result.results[0]
        if outcome.successful:
            counts['accepted'] += 1
        else:
            counts['refused'] += 1
            counts['reason'] = counts['reason'] or outcome.reason
    print('storming', flush=True)
    timer = node.create_timer(1.0 / rate, send)
    end = time.monotonic() + duration
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
    timer.cancel()
    end = time.monotonic() + drain
    while any(not f.done() for f in pending) and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    for future in pending:
        if future.done() and future.result() is not None:
            answered(future)
    counts['duration_s'] = duration
    counts['answered_ns'] = sorted(answered_ns)
    executor.shutdown()
    node.destroy_node()
    return counts


def comma_separated(text):
    """Return the numbers of a comma-separated list."""
    return [float(value) for value in text.split(',')]


def main():
    """Parse the options, run the storm, print its counts."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('node', help='the node, with its namespace: /NAMESPACE/controller')
    parser.add_argument('--q', required=True, type=comma_separated,
                        help="the node's q as it is, comma-separated")
    parser.add_argument('--rate', type=float, default=200.0, help='requests a second (200)')
    parser.add_argument('--duration', type=float, default=10.0, help='storm length, s (10)')
    parser.add_argument('--kind', choices=KINDS, default='invalid', help='invalid or valid q')
    parser.add_argument('--drain', type=float, default=10.0,
                        help='longest wait for the last answers, s (10)')
    args = parser.parse_args()
    rclpy.init(args=sys.argv[:1])
    try:
        counts = storm(args.node, args.q, args.rate, args.duration, args.kind, args.drain)
        print(json.dumps(counts), flush=True)
    finally:
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
