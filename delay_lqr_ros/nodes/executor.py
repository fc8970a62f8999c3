"""The one place that chooses the executor the nodes spin in.

The EventsExecutor is the default (the SingleThreadedExecutor where rclpy has
none): it runs the four nodes much faster than the SingleThreadedExecutor, and
the MultiThreadedExecutor stalls.  The rates, measured with
``bench/bench_lockstep.py``, are in docs/benchmarks.md ("Lockstep throughput").

The EventsExecutor deadlocks when another thread publishes while it spins, so
the nodes publish only from their callbacks and timers.  Its ``spin()`` busy-waits
without ever firing a timer on both wheels, so :func:`spin_node` loops over
``spin_once`` instead (which, like ``spin_until_future_complete``, works).
'multi' is kept for measurements only.
"""

import faulthandler
import sys

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.executors import SingleThreadedExecutor

try:
    from rclpy.experimental import EventsExecutor
except ImportError:  # rclpy older than Jazzy
    EventsExecutor = None

EXECUTORS = ('events', 'single', 'multi')
SPIN_TIMEOUT = 0.5
"""Longest wait [s] of one spin_once before the node checks for shutdown again."""
DEFAULT_EXECUTOR = 'events' if EventsExecutor is not None else 'single'
TEARDOWN_TIMEOUT = 5.0
"""Longest teardown [s] of a stopping node; a longer one ends the process with status 1."""


def make_executor(kind=None, *, context=None):
    """Return a new executor.

    Parameters
    ----------
    kind : {'events', 'single', 'multi'}, optional
        Default :data:`DEFAULT_EXECUTOR` (the EventsExecutor where rclpy has
        it); 'events' falls back to 'single' where it has not.
    context : rclpy.context.Context, optional
        Default: the global context.

    Returns
    -------
    rclpy.executors.Executor
    """
    kind = kind or DEFAULT_EXECUTOR
    if kind not in EXECUTORS:
        raise ValueError(f'executor: expected one of {EXECUTORS}, got {kind!r}')
    if kind == 'events' and EventsExecutor is not None:
        return EventsExecutor(context=context)
    if kind == 'multi':
        return MultiThreadedExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin_node(node_class, args=None):
    """Run one node until Ctrl-C or shutdown: the body of each node's ``main``.

    A node whose parameters are invalid does not start: the reason is logged
    and the process exits with status 1.  A node whose teardown (after Ctrl-C
    or shutdown) takes longer than :data:`TEARDOWN_TIMEOUT` prints the stacks
    of its threads and exits with status 1.  A node with an ``exit_status``
    attribute that is not 0 after its teardown exits with that status.

    Parameters
    ----------
    node_class : type
        A Node subclass constructed without arguments.
    args : list of str, optional
        Command-line arguments for ``rclpy.init`` (default ``sys.argv``).
    """
    rclpy.init(args=args)
    node = executor = None
    try:
        try:
            node = node_class()
        except (ParameterException, ValueError) as error:
            rclpy.logging.get_logger(node_class.__name__).fatal(f'cannot start: {error}')
            sys.exit(1)
        executor = make_executor()
        executor.add_node(node)
        while rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_TIMEOUT)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        # Fast DDS 3.2 has been seen to livelock in destroy_node when its peers stop at the
        # same time (one thread spinning a core for good). faulthandler's watchdog is a C
        # thread that needs no GIL: it prints where the teardown hangs and ends the process.
        faulthandler.dump_traceback_later(TEARDOWN_TIMEOUT, exit=True)
        try:
            # The executor lets go of the node before the node is destroyed (as the harness
            # does).
            if executor is not None:
                executor.shutdown()
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
        finally:
            faulthandler.cancel_dump_traceback_later()
    if getattr(node, 'exit_status', 0):
        sys.exit(node.exit_status)
