"""A subscriber under a flood: taken by the executor (spun) or in its own timer (polled).

A flooder process publishes ``--rate`` NaN forces a second (the loop's ``applied_force``
layout) on a private topic for ``--flood`` s, from ``--lead`` s after it starts; a subscriber
process, with one or two subscriptions to the topic and a 500 Hz wall-clock timer, spins
the stack's executor (``delay_lqr_ros.nodes.common.executor.make_executor``) for
``--seconds`` s.  Each subscription is either:

- ``spun``: an ordinary raw subscription, taken by the executor, one event a message;
- ``polled``: a subscription of :class:`delay_lqr_ros.nodes.common.polled.PolledInputs`,
  taken in the timer's callback (``take_polled``), as the real-time plant does;
- ``unread``: a subscription of a node no executor spins, never taken: what the middleware's
  reception costs alone (the KEEP_LAST depth overwritten).

Each message taken is judged as the nodes judge a NaN force (the wire format's check), so the
callbacks cost what the guard's cheapest verdict costs.  Per run: the CPU of the subscriber
process (all its threads, the middleware's included) as a share of one core, the messages it
took a second, the timer's calls a second (500 on time), its longest gap between two calls,
and the flooder's own CPU.  The runs alternate so that what else the machine runs is shared.

    python bench/bench_polled.py [--rate R] [--seconds S] [--repeat N]
"""

import argparse
import json
import os
import subprocess
import sys
import time

from bench_floods import publish_paced
from bench_realtime import child_env, domain_option, print_table, use_domain

TOPIC = 'bench_polled_flood'
TICK = 0.002
"""Period [s] of the subscriber's timer (500 Hz)."""
MODES = ('spun', 'polled', 'unread')
HEADER = ('subscriptions', 'taken by', 'flood sent /s', 'flooder CPU', 'subscriber CPU',
          'taken /s', 'timer calls /s (500)', 'longest gap ms')


def flooder(rate, lead, seconds):
    """Publish ``rate`` NaN forces a second for ``seconds`` after ``lead``; print what it sent."""
    import rclpy
    from sensor_msgs.msg import JointState
    from delay_lqr_ros.nodes.transport import topics
    from delay_lqr_ros.nodes.transport.wire import force_format

    rclpy.init()
    node = rclpy.create_node('bench_polled_flooder')
    pub = node.create_publisher(JointState, TOPIC, topics.LOOP_QOS)
    time.sleep(lead)
    cpu = time.process_time()
    sent, wall = publish_paced(pub, force_format(1), [float('nan')], rate, seconds)
    print(json.dumps({'sent_per_s': sent / wall, 'cpu': (time.process_time() - cpu) / wall}),
          flush=True)
    node.destroy_node()
    rclpy.shutdown()


def subscriber(mode, count, seconds):
    """Spin ``count`` subscriptions taken as ``mode`` says and a 500 Hz timer; print the run."""
    import rclpy
    from rclpy.node import Node
    from rclpy.task import Future
    from sensor_msgs.msg import JointState
    from delay_lqr_ros.nodes.common.executor import make_executor, timer_callback
    from delay_lqr_ros.nodes.common.faults import InputGuard
    from delay_lqr_ros.nodes.common.polled import PolledInputs
    from delay_lqr_ros.nodes.transport import topics
    from delay_lqr_ros.nodes.transport.wire import force_format

    class Subscriber(PolledInputs, Node):
        def __init__(self):
            super().__init__('bench_polled_subscriber')
            self.guard = InputGuard(self.get_logger())

    rclpy.init()
    node = Subscriber()
    nonfinite = force_format(1)._nonfinite
    counts = {'taken': 0, 'calls': 0, 'gap': 0.0, 'last': None}

    def judge(data, _received=None):
        counts['taken'] += 1
        nonfinite(data)

    unread = Node('bench_polled_unread')   # no executor spins it
    for _ in range(count):
        if mode == 'spun':
            node.create_subscription(JointState, TOPIC, judge, topics.LOOP_QOS, raw=True)
        elif mode == 'polled':
            node.create_polled_subscription(JointState, TOPIC, judge, topics.LOOP_QOS)
        else:
            unread.create_subscription(JointState, TOPIC, judge, topics.LOOP_QOS, raw=True)

    def tick():
        now = time.monotonic()
        if counts['last'] is not None:
            counts['gap'] = max(counts['gap'], now - counts['last'])
        counts['last'] = now
        counts['calls'] += 1
        if mode == 'polled':
            node.take_polled()

    node.create_timer(TICK, timer_callback(tick))
    executor = make_executor()
    executor.add_node(node)
    wall, cpu = time.monotonic(), time.process_time()
    while time.monotonic() - wall < seconds:
        executor.spin_until_future_complete(Future(), timeout_sec=0.1)
    wall, cpu = time.monotonic() - wall, time.process_time() - cpu
    print(json.dumps({'cpu': cpu / wall, 'taken_per_s': counts['taken'] / wall,
                      'calls_per_s': counts['calls'] / wall, 'gap_ms': 1e3 * counts['gap']}),
          flush=True)
    executor.shutdown()
    node.destroy_node()
    unread.destroy_node()
    rclpy.shutdown()


def run(mode, count, rate, seconds, lead):
    """Run one flooder and one subscriber side by side; return the row."""
    me = [sys.executable, __file__]
    flood = subprocess.Popen(me + ['--flooder', str(rate), str(lead), str(seconds)],
                             env=child_env(), stdout=subprocess.PIPE, text=True)
    sub = subprocess.run(me + ['--subscriber', mode, str(count), str(seconds + lead)],
                         env=child_env(), stdout=subprocess.PIPE, text=True, timeout=120)
    sent = json.loads(flood.communicate(timeout=60)[0].strip().splitlines()[-1])
    got = json.loads(sub.stdout.strip().splitlines()[-1])
    return (str(count), mode, f"{sent['sent_per_s']:,.0f}", f"{100 * sent['cpu']:.0f} %",
            f"{100 * got['cpu']:.0f} %", f"{got['taken_per_s']:,.0f}",
            f"{got['calls_per_s']:.0f}", f"{got['gap_ms']:.1f}")


def main():
    """Parse the options, run each mode with one and two subscriptions, print the table."""
    if len(sys.argv) > 1 and sys.argv[1] == '--flooder':
        flooder(*map(float, sys.argv[2:5]))
        return
    if len(sys.argv) > 1 and sys.argv[1] == '--subscriber':
        subscriber(sys.argv[2], int(sys.argv[3]), float(sys.argv[4]))
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rate', type=float, default=25000.0, help='flood, messages/s (25000)')
    parser.add_argument('--seconds', type=float, default=6.0, help='flood length, s (6)')
    parser.add_argument('--lead', type=float, default=1.5,
                        help='s between the start and the flood: discovery (1.5)')
    parser.add_argument('--repeat', type=int, default=2, help='rounds of every run (2)')
    domain_option(parser)
    args = parser.parse_args()
    use_domain(args.domain_id)
    rows = []
    for _ in range(args.repeat):
        for count in (1, 2):
            for mode in MODES:
                rows.append(run(mode, count, args.rate, args.seconds, args.lead))
    print(f'a subscriber under a flood of {args.rate:,.0f} NaN forces/s for {args.seconds:g} s '
          f'(its CPU over {args.seconds + args.lead:g} s); load {os.getloadavg()[0]:.1f}, '
          f'{os.cpu_count()} cores')
    print_table(rows, HEADER)


if __name__ == '__main__':
    main()
