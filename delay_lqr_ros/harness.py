"""Run an episode through the four ROS 2 nodes in one process (lockstep or real time).

>>> from delay_lqr_ros.harness import run_episode
>>> result = run_episode(design_delay=0.2, delay=0.2)      # the paper's set-up otherwise
>>> result.peaks()                                          # like core SimulationResult.peaks()
>>> run_episode(mode='realtime').realtime                   # wall clock: 8 s, and its timing

The nodes share one executor and a private rclpy context; by default they
live in a namespace of their own (``/delay_lqr_<pid>_<n>``, /clock included),
so episodes running at the same time on one machine never see each other.
The nodes are managed nodes that configure and activate themselves as they are
made (``autostart``, see :mod:`.nodes.common.loop_node`): between two calls of
:meth:`Episode.spin_until`, ``episode.controller.trigger_deactivate()`` holds
zero force, and closing the episode takes each node through its shutdown.
A Ctrl-C during :meth:`Episode.run` ends the episode through the plant and the
recorder, then raises ``KeyboardInterrupt`` saying what was written (see
:mod:`.interruption`).
"""

from collections.abc import Callable
from dataclasses import replace
import gc
import itertools
import os
import threading
import time

from rclpy.context import Context
from rclpy.logging import get_logging_severity_from_string, set_logger_level
from rclpy.node import Node
from rclpy.parameter import Parameter

from .core.blas import blas_single_threaded
from .core.config import load_setup
from .core.setup import Setup
from .core.output_stability import output_feedback_spectral_radius
from .core.stability import spectral_radius
from .interruption import sigint_as_request, written_line
from .nodes.common.params import LOCKSTEP, REALTIME
from .nodes.controller.node import ControllerNode
from .nodes.controller.params import CONTROLLER_SPECS
from .nodes.delay.node import DelayNode
from .nodes.delay.params import DELAY_SPECS
from .nodes.common.executor import collection_frozen, make_executor
from .nodes.common.faults import PeerTimeoutError
from .nodes.common.specs import defaults
from .nodes.plant.params import PLANT_SPECS
from .nodes.plant.node import PlantNode
from .core.episode_log import EpisodeResult
from .nodes.recorder.node import RecorderNode
from .nodes.recorder.params import RECORDER_SPECS

__all__ = ['Episode', 'EpisodeResult', 'node_parameters', 'PeerTimeoutError', 'run_episode']

HARNESS_STARTUP_DELAY = 0.05
"""Settle time [s] after the peers are matched (one process: matching is immediate)."""
RECORDER_GRACE = 5.0
"""Shortest wait [s] for the recorder once the plant has ended the episode."""
PROGRESS_EVERY = 0.25
"""Wall time [s] between two progress reports of :meth:`Episode.run`."""

_episodes = itertools.count()


def node_parameters(setup: Setup, *, control: bool = True, method: str = 'predictor',
                    output_dir: str = '', use_sim_time: bool = True, mode: str = LOCKSTEP,
                    overrides: dict | None = None) -> dict[str, list[Parameter]]:
    """Return the parameters of each node for a set-up.

    Parameters
    ----------
    setup : core.setup.Setup
    control : bool
        False runs the controller disabled (zero force: the uncontrolled building).
    method : {'predictor', 'dare'}
        How the controller computes its gain (the same gain either way).
    output_dir : str
        Recorder output directory; '' writes nothing.
    use_sim_time : bool
        Run the nodes on the plant's /clock (default; docs/nodes.md, "Sim time").  Their
        stamps come from the sample index, not from their clocks, so False gives
        the same results and saves a /clock callback per node and sample.
    mode : {'lockstep', 'realtime'}
        Time base of every node; real time runs on the system
        clock (``use_sim_time`` is then false).
    overrides : dict, optional
        Node name -> {parameter: value} on top of these, e.g.
        ``{'plant': {'watchdog_timeout': 0.2}}``.

    Returns
    -------
    dict
        Node name -> list of rclpy.parameter.Parameter.
    """
    values = {
        'plant': {**defaults(PLANT_SPECS, setup), 'wait_for_recorder': True,
                  'startup_delay': HARNESS_STARTUP_DELAY, 'mode': mode},
        'controller': {**defaults(CONTROLLER_SPECS, setup), 'gain_method': method,
                       'enabled': bool(control), 'mode': mode},
        'delay': {**defaults(DELAY_SPECS, setup), 'mode': mode},
        'recorder': {**defaults(RECORDER_SPECS, setup), 'output_dir': str(output_dir),
                     'mode': mode},
    }
    for node, node_values in (overrides or {}).items():
        values[node].update(node_values)
    use_sim_time = bool(use_sim_time) and mode != REALTIME
    return {node: [Parameter('use_sim_time', value=use_sim_time)]
            + [Parameter(name, value=value) for name, value in node_values.items()]
            for node, node_values in values.items()}


class Episode:
    """The four nodes of one episode in a private context, sharing one executor.

    Use it directly to add nodes of your own (e.g. a parameter client) before
    running; :func:`run_episode` is the one-call version.

    Parameters
    ----------
    setup : core.setup.Setup
    control : bool
        False: controller disabled (zero force).
    method : {'predictor', 'dare'}
        Gain computation of the controller.
    executor : {'events', 'single', 'multi'}, optional
        See :func:`delay_lqr_ros.nodes.common.executor.make_executor`.
    namespace : str, optional
        Namespace of the nodes; default a fresh private one.
    output_dir : str
        Recorder output directory; '' writes nothing.
    use_sim_time : bool
        Run the nodes on the plant's /clock (default; False: same results, faster).
    mode : {'lockstep', 'realtime'}
        Real time: the plant ticks at 1/T of wall time (an 8 s episode takes 8 s).
    overrides : dict, optional
        Node name -> {parameter: value} on top of the set-up's.
    log_level : str, optional
        Lowest severity the nodes log ('debug', 'info', 'warn', 'error', 'fatal');
        default rcutils' (info).
    remap : dict, optional
        Node name -> {topic: topic} remappings of that node, e.g. ``{'controller':
        {'floor_acceleration': 'sensors/floor_acceleration'}}`` (as ``-r`` in ``--ros-args``).

    Attributes
    ----------
    plant, controller, delay, recorder : rclpy.node.Node
    context : rclpy.context.Context
    executor : rclpy.executors.Executor
    parameters : dict
        Node name -> the parameters the episode's nodes are made with.
    node_options : dict
        Keyword arguments (context, namespace, remapping) of the episode's nodes:
        ``ControllerNode(parameter_overrides=episode.parameters['controller'],
        **episode.node_options)`` makes another controller for this episode.
    """

    def __init__(self, setup: Setup, *, control: bool = True, method: str = 'predictor',
                 executor: str | None = None, namespace: str | None = None,
                 output_dir: str = '', use_sim_time: bool = True, mode: str = LOCKSTEP,
                 overrides: dict | None = None, log_level: str | None = None,
                 remap: dict | None = None):
        self.setup = setup
        if namespace is None:
            namespace = f'/delay_lqr_{os.getpid()}_{next(_episodes)}'
        self.namespace = namespace
        self.output_dir = str(output_dir)
        if log_level is not None:
            # Before the nodes exist: their constructors log too.
            severity = get_logging_severity_from_string(log_level)
            prefix = '.'.join(part for part in namespace.split('/') if part)
            for name in ('plant', 'controller', 'delay', 'recorder'):
                set_logger_level('.'.join(filter(None, [prefix, name])), severity)
        self.context = Context()
        self.context.init(args=[])
        self._nodes = []
        self._removed = []
        try:
            self.executor = make_executor(executor, context=self.context)
            self.parameters = parameters = node_parameters(
                setup, control=control, method=method, output_dir=output_dir,
                use_sim_time=use_sim_time, mode=mode, overrides=overrides)
            # /clock is private too: the nodes' sim time follows this episode's plant only.
            self.node_options = options = {
                'context': self.context, 'namespace': namespace,
                'cli_args': ['--ros-args', '-r', '/clock:=clock']}
            unknown = set(remap or {}) - set(parameters)
            if unknown:
                raise ValueError(f'remap: no node {sorted(unknown)} (nodes: {sorted(parameters)})')

            def made(kind, name):
                rules = [arg for old, new in (remap or {}).get(name, {}).items()
                         for arg in ('-r', f'{old}:={new}')]
                return self.add_node(kind(parameter_overrides=parameters[name], **{
                    **options, 'cli_args': options['cli_args'] + rules}))
            self.recorder = made(RecorderNode, 'recorder')
            self.delay = made(DelayNode, 'delay')
            self.controller = made(ControllerNode, 'controller')
            self.plant = made(PlantNode, 'plant')
        except BaseException:
            self.close()
            raise

    def add_node(self, node: Node) -> Node:
        """Spin ``node`` with the episode's nodes (create it with ``context=episode.context``)."""
        self._nodes.append(node)
        self.executor.add_node(node)
        return node

    def remove_node(self, node: Node) -> None:
        """Stop spinning ``node`` (a node failing mid-episode); it is destroyed on close.

        The executor may still run the callbacks of events that came in
        before, so the node stays alive (silent) until the episode closes.
        """
        self.executor.remove_node(node)
        self._nodes.remove(node)
        self._removed.append(node)

    def spin_until(self, condition: Callable[[], bool], timeout: float = 60.0) -> bool:
        """Spin until ``condition()`` is true; return False if ``timeout`` [s] passed first."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline or not self.context.ok():
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def run(self, timeout: float = 60.0, progress=None) -> EpisodeResult:
        """Spin until the recorder has the whole episode.

        Parameters
        ----------
        timeout : float
            Wall-clock limit [s].
        progress : callable, optional
            Called with the number of samples the plant has done, about every
            PROGRESS_EVERY seconds of wall time.

        Returns
        -------
        EpisodeResult
            ``stable`` and ``spectral_radius`` as in core.simulation.simulate,
            for the design, delay (and filter, under acceleration feedback) in use
            at the end; ``wall_time`` [s];
            ``dropped``: the messages each node dropped (see nodes.faults).

        Raises
        ------
        nodes.faults.PeerTimeoutError
            If the plant ended the episode because a peer was missing or did
            not answer (its message says which).
        TimeoutError
            If the episode is not over within ``timeout``.
        KeyboardInterrupt
            After SIGINT (Ctrl-C): the plant ended the episode ('interrupted') and
            the recorder recorded it; the message says what was written
            (:func:`.interruption.written_line`).
        """
        start = time.perf_counter()
        with sigint_as_request() as interrupt, collection_frozen():
            self._spin_until(self.plant.done, timeout, interrupt, progress)
            if not interrupt.is_set() and self.plant.error is not None:
                raise PeerTimeoutError(self.plant.error)
            remaining = max(timeout - (time.perf_counter() - start), RECORDER_GRACE)
            self._spin_until(self.recorder.done, remaining, interrupt)
            if interrupt.is_set():
                raise KeyboardInterrupt(self._stop())
        wall_time = time.perf_counter() - start
        if not self.recorder.done.done():
            if not self.context.ok():
                raise KeyboardInterrupt('episode interrupted')
            raise TimeoutError(
                f'episode not over after {timeout:g} s: the plant is at sample '
                f'{self.plant.sample} (finished: {self.plant.finished})')
        result = self.recorder.done.result()
        design, estimator = self.controller.design, self.controller.estimator
        with blas_single_threaded():  # no BLAS worker left spinning into the next episode
            rho = 0.0 if design is None else spectral_radius(
                self.setup.building, self.setup.sample_period, design, self.delay.delay) \
                if estimator is None else output_feedback_spectral_radius(
                    self.setup.sample_period, design, estimator, self.delay.delay)
        return replace(result, stable=result.diverged_at is None and rho < 1.0,
                       spectral_radius=rho, wall_time=wall_time, dropped=self.dropped)

    def _spin_until(self, future, timeout, interrupt, progress=None):
        """Spin until ``future`` is done, ``timeout`` [s] passed or ``interrupt`` is set."""
        deadline = time.monotonic() + timeout
        while not future.done() and self.context.ok() and not interrupt.is_set():
            left = deadline - time.monotonic()
            if left <= 0:
                return
            self.executor.spin_until_future_complete(future, timeout_sec=min(left,
                                                                             PROGRESS_EVERY))
            if progress is not None:
                progress(self.plant.sample)

    def _stop(self):
        """End the episode after a Ctrl-C as a stopped node does; return what was written.

        The plant ends the episode ('interrupted'), the recorder records what it
        announces within RECORDER_GRACE, or what it has (incomplete).
        """
        self.plant.shutdown()
        self._spin_until(self.recorder.done, RECORDER_GRACE, threading.Event())
        if not self.recorder.done.done():
            self.recorder.shutdown()
        return written_line(self.recorder.result, self.output_dir)

    @property
    def dropped(self) -> dict:
        """Messages dropped so far, ``{node: {topic: {reason: count}}}`` (nodes with drops)."""
        nodes = {'plant': self.plant, 'controller': self.controller, 'delay': self.delay,
                 'recorder': self.recorder}
        return {name: node.dropped for name, node in nodes.items() if node.dropped}

    def close(self) -> None:
        """Destroy the nodes and shut the context down."""
        executor = getattr(self, 'executor', None)
        if executor is not None:
            executor.shutdown()
        for node in self._nodes + self._removed:
            node.destroy_node()
        self._nodes = []
        self._removed = []
        self.context.try_shutdown()
        # Let the context's DDS participant go as soon as nothing uses it (see run_episode).
        self.context.destroy()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def run_episode(setup: Setup | None = None, *, control: bool = True, method: str = 'predictor',
                executor: str | None = None, timeout: float = 60.0, namespace: str | None = None,
                output_dir: str = '', use_sim_time: bool = True, mode: str = LOCKSTEP,
                overrides: dict | None = None, log_level: str | None = None, progress=None,
                remap: dict | None = None, **changes) -> EpisodeResult:
    """Run one episode through the plant, controller, delay and recorder nodes.

    Parameters
    ----------
    setup : core.setup.Setup, optional
        Default: the bundled paper set-up (core.config.load_setup()).
    control : bool
        False runs the controller disabled: zero force, the uncontrolled building
        (core.simulation.simulate with design=None).
    method : {'predictor', 'dare'}
        How the controller computes its gain (the same gain either way).
    executor : {'events', 'single', 'multi'}, optional
        Default: the EventsExecutor where rclpy has it.
    timeout : float
        Wall-clock limit [s].
    namespace : str, optional
        Default: a fresh private namespace.
    output_dir : str
        If set, the recorder writes summary.json and histories.csv there.
    use_sim_time : bool
        Run the nodes on the plant's /clock (default; False: same results, faster).
    mode : {'lockstep', 'realtime'}
        'realtime': on the wall clock at 1/T (the episode takes its duration).
    overrides : dict, optional
        Node name -> {parameter: value} on top of the set-up's.
    log_level : str, optional
        Lowest severity the nodes log (e.g. 'warn'); default rcutils' (info).
    progress : callable, optional
        See :meth:`Episode.run`.
    remap : dict, optional
        Node name -> {topic: topic} remappings (see :class:`Episode`).
    **changes
        Setup fields to replace, e.g. ``design_delay=0.2, delay=0.2, record='x.AT2'``.

    Returns
    -------
    EpisodeResult
        Histories at kT, k = 0..N-1 (time (N,), drift, drift_velocity, accel
        (N, n), command, applied (N, r), ground (N,)), ``peaks()`` like the
        core's, ``stable``, ``diverged_at``, ``spectral_radius``, ``reason``,
        ``saturated_samples``, ``wall_time``, ``dropped`` (lockstep); in real-time mode a
        an EpisodeResult whose ``realtime`` dict has the timing.
    """
    setup = load_setup() if setup is None else setup
    if changes:
        setup = setup.with_changes(**changes)
    with Episode(setup, control=control, method=method, executor=executor,
                 namespace=namespace, output_dir=output_dir,
                 use_sim_time=use_sim_time, mode=mode, overrides=overrides,
                 log_level=log_level, remap=remap) as episode:
        result = episode.run(timeout, progress)
    # The nodes' reference cycles hold the context, and with it a DDS participant, until the
    # collector finds them (rarely, once a start-up is frozen: see collection_frozen); a
    # process that runs many episodes (a sweep, a test session) would otherwise keep one
    # participant per episode and exhaust its DDS domain.
    del episode
    gc.collect()
    return result
