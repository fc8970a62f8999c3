"""LoopNode: the managed (lifecycle) node that each of the four loop nodes is.

Each node is an ``rclpy.lifecycle.LifecycleNode`` (the ROS 2 managed-node state machine:
unconfigured, inactive, active, finalized; ``ros2 lifecycle set /controller deactivate``).
What every node does at each transition is here; what is its own, in its hooks:

- **configure** (:meth:`LoopNode.configure_loop`): declare and validate the parameters
  (a refusal leaves the node unconfigured, the reason logged), design the gain, create the
  publishers, subscriptions and timers;
- **activate** (:meth:`LoopNode.activate_loop`): start the loop, the matched-subscription
  handshake of :mod:`.readiness` included (a peer says it is ready only once active);
- **deactivate** (:meth:`LoopNode.deactivate_loop`);
- **cleanup**: destroy what configure created (:meth:`LoopNode.cleanup_loop` resets the
  node's own state); a later configure starts from the parameters then in force;
- **shutdown** (from any state; :meth:`LoopNode.shutdown_loop`): SIGINT, SIGTERM and the
  episode's end all end a node run by :func:`.executor.spin_node` through it.

With the parameter ``autostart`` (default true) the constructor configures and activates
the node itself, so that ``ros2 run`` and the in-process harness need no lifecycle manager;
invalid parameters then raise from the constructor, as before.

The base also owns what each node repeats: the input guard (drops and clips, see
:mod:`.faults`), ``dropped`` / ``clipped``, publishers whose failures are counted
(:meth:`LoopNode.guarded_publisher`), the health on ``/diagnostics`` (see
:mod:`.diagnostics`), the subscription to ``episode_end`` and the real-time options
(:mod:`.realtime_options`), applied once, at the first configure.
"""

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.task import Future
from std_msgs.msg import String

from ..transport import topics
from .check_budget import CheckBudget
from .diagnostics import Health
from .faults import GuardedPublisher, InputGuard
from .parameters import ParameterSet
from .params import AUTOSTART_SPEC
from .polled import PolledInputs
from .realtime_options import apply_options, OFF, REALTIME_OPTION_SPECS
from .ros_args import check_overrides

AUTOSTART = AUTOSTART_SPEC.name

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE


class LoopNode(PolledInputs, LifecycleNode):
    """A loop node: lifecycle transitions, input guard, counters, /diagnostics, episode end.

    Parameters
    ----------
    name : str
        The node's name.
    **kwargs
        rclpy Node keyword arguments (context, namespace, parameter_overrides...).

    Raises
    ------
    ValueError, rclpy.exceptions.ParameterException
        With ``autostart``, when the parameters are invalid.
    """

    def __init__(self, name, **kwargs):
        super().__init__(name, **kwargs)
        self.guard = InputGuard(self.get_logger())
        self._guarded = []
        self._params = None
        self._loop_entities = None
        self._command_line = None
        self._refused = None
        self._active = False
        self.readiness = None
        """The node's start-up handshake (:class:`.readiness.Readiness`), made by configure."""
        self.realtime_options = None
        """Real-time option -> 'off', 'applied: ...' or 'refused: ...', once configured."""
        self.episode_ended = False
        """True once the plant's ``episode_end`` has arrived."""
        self._ended = Future()
        # Read-only by refusal, not by rclpy's descriptor: `ros2 param load` of a dump then
        # sets it to the value it has, which rclpy refuses for a read-only descriptor.
        self.declare_parameter(AUTOSTART, AUTOSTART_SPEC.default, ParameterDescriptor(
            description=AUTOSTART_SPEC.description + ' (read-only)'))
        self.add_on_set_parameters_callback(self._refuse_autostart_change)
        if self.get_parameter(AUTOSTART).value:
            self._configure_once()
            self.trigger_configure()
            self.trigger_activate()

    def _refuse_autostart_change(self, parameters):
        """Refuse a new value of ``autostart``: it acts at start-up only."""
        for parameter in parameters:
            if (parameter.name == AUTOSTART
                    and parameter.value != self.get_parameter(AUTOSTART).value):
                return SetParametersResult(successful=False, reason=(
                    f'{AUTOSTART}: read-only, it acts at start-up; start the node with '
                    f'-p {AUTOSTART}:=VALUE to change it'))
        return SetParametersResult(successful=True)

    def set_parameters_atomically(self, parameter_list):
        """Set parameters as rclpy does, but take an unchanged rclpy read-only one as a no-op.

        rclpy declares ``start_type_description_service`` read-only in every node and refuses
        any set of it, even to the value it has, so that ``ros2 param load`` of a
        ``ros2 param dump`` would report a failure.  Setting a read-only parameter to its
        current value changes nothing, so it succeeds here; any other change of it is still
        refused by rclpy.
        """
        unchanged = [parameter for parameter in parameter_list
                     if self.has_parameter(parameter.name)
                     and self.describe_parameter(parameter.name).read_only
                     and parameter.value == self.get_parameter(parameter.name).value]
        if unchanged and len(unchanged) == len(parameter_list):
            return SetParametersResult(successful=True, reason='read-only; unchanged')
        return super().set_parameters_atomically(parameter_list)

    # Hooks of the nodes.

    def configure_loop(self):
        """Create the node's parameters (:meth:`parameters`), publishers and subscriptions."""
        raise NotImplementedError

    def activate_loop(self):
        """Start the loop (default: nothing to start)."""

    def deactivate_loop(self):
        """Stop the loop (default: nothing to stop)."""

    def cleanup_loop(self):
        """Reset the node's own state after its entities are destroyed (default: none)."""

    def shutdown_loop(self):
        """Stop the loop and finish before the node is destroyed (default: nothing to do)."""

    def health_values(self):
        """Return the node's own entries of its /diagnostics status (default: none)."""
        return {}

    def health_problems(self):
        """Return what is wrong now, ``[(severity, text)]`` (see :mod:`.diagnostics`)."""
        return []

    def on_publish_failure(self, topic, seconds):
        """Hear that publishing on ``topic`` has failed for ``seconds`` (default: counted only).

        See :class:`.faults.GuardedPublisher`; the plant ends its episode.
        """

    def health_warning(self):
        """Return why the node's /diagnostics status warns besides drops ('' for no reason)."""
        return ''

    def on_episode_end(self, msg):
        """Log the totals when the plant ends the episode (``episode_end``, std_msgs/String)."""
        self.get_logger().info(f'episode end: {self.guard.totals()}')

    def episode_over(self):
        """Return True once the episode has ended for this node.

        A node with a ``done`` future (the plant, the recorder) once it is complete, any other
        once the plant's ``episode_end`` is in.
        """
        done = getattr(self, 'done', None)
        return done.done() if done is not None else self.episode_ended

    def episode_future(self):
        """Return a future that completes when :meth:`episode_over` becomes True.

        The ``done`` future of a node that has one, else one that ``episode_end`` completes:
        what :func:`.executor.spin_node` spins on.
        """
        done = getattr(self, 'done', None)
        return done if done is not None else self._ended

    def in_episode(self):
        """Return True once the node has taken part in an episode (default: never)."""
        return False

    def ready_to_stop(self):
        """Return True once a stop request may go on to shutdown.

        By default once the plant's ``episode_end`` is in, or at once for a node that
        took no part in an episode: the node answers the loop until the plant has ended it.
        """
        return self.episode_ended or not self.in_episode()

    # What every node has.

    @property
    def active(self):
        """True while the node is in the lifecycle state 'active'."""
        return self._active

    @property
    def dropped(self):
        """Inputs dropped so far, ``{topic: {reason: count}}`` (see :mod:`.faults`)."""
        return self.guard.dropped

    @property
    def clipped(self):
        """Values clipped to ``max_force`` so far, ``{topic: count}``."""
        return self.guard.clipped

    def guarded_publisher(self, msg_type, topic, qos):
        """Create a publisher whose failed publish is counted, not raised (see :mod:`.faults`)."""
        publisher = GuardedPublisher(self.create_publisher(msg_type, topic, qos), self, topic)
        self._guarded.append(publisher)
        return publisher

    def failing_publishers(self, now):
        """Return ``{topic: seconds}`` of the publishers failing at ``now`` (time.monotonic)."""
        return {publisher.topic: publisher.failing_for(now) for publisher in self._guarded
                if publisher.failing_since is not None}

    def parameters(self, specs, check, apply):
        """Declare and validate the node's parameters the first time, then re-apply them.

        Parameters
        ----------
        specs, check, apply
            As :class:`.parameters.ParameterSet`; a configure after a cleanup calls
            ``apply`` again with the configuration in force (every name changed).  While
            the node takes part in an episode its handling of changes takes its time from a
            budget (:mod:`.check_budget`), so that a storm of changes cannot starve the loop.

        Returns
        -------
        parameters.ParameterSet
        """
        if self._params is None:
            self._params = ParameterSet(self, specs, check, apply)
            self._params.budget = CheckBudget(applies=self.in_loop)
        else:
            apply(self._params.config, {spec.name for spec in specs})
        return self._params

    def in_loop(self):
        """Return True while the node takes part in an episode: its changes share a budget.

        From the moment the node has told the plant it is ready, not only from its first
        sample: a storm that began before the episode would otherwise take the node's whole
        time with full checks, hold back its first sample behind the requests queued, and so
        keep the budget off (issue 23: the controller then answered its first state 2 s late).
        """
        ready = self.readiness is not None and self.readiness.ready
        return (ready or self.in_episode()) and not self.episode_over()

    def _configure_once(self):
        """Run configure_loop, keeping what it creates for a cleanup to destroy."""
        if self._loop_entities is not None:
            return
        before = self._entities()
        try:
            self.configure_loop()
            self._apply_realtime_options()
            self.health = Health(self, self.guard, self._health, self.health_warning)
            self.guard.on_new_drop = self.health.publish
            self.create_subscription(String, topics.EPISODE_END, self._on_episode_end,
                                     topics.LATCHED_QOS)
        finally:
            # Also what a refused configure made before it failed, for on_configure to destroy.
            self._loop_entities = [entity for entity in self._entities()
                                   if entity not in before]
        if self._command_line is not None:
            check_overrides(self, self._command_line)

    def _apply_realtime_options(self):
        """Apply the real-time options the first time; log what was applied or refused.

        A node that declares none of them (a LoopNode without the common specs) has them off.
        """
        if self.realtime_options is not None:
            return
        self.realtime_options = apply_options(
            {spec.name: self.get_parameter(spec.name).value if self.has_parameter(spec.name)
             else spec.default for spec in REALTIME_OPTION_SPECS})
        logger = self.get_logger()
        for name, outcome in self.realtime_options.items():
            if outcome.startswith('refused'):
                logger.warning(f'{name}: {outcome}')
            elif outcome != OFF:
                logger.info(f'{name}: {outcome}')

    def _health(self):
        """Return the node's /diagnostics entries, its real-time options included."""
        options = {f'realtime_options.{name}': outcome
                   for name, outcome in (self.realtime_options or {}).items()}
        return {**self.health_values(), **options}

    def watch_command_line(self, args):
        """Refuse an override of ``args`` that would not reach the node, once configured.

        Checked now if the node is configured (``autostart``), else by its configure, which
        then fails with the reason.

        Parameters
        ----------
        args : sequence of str
            The command line the node was started with (see :mod:`.ros_args`).

        Raises
        ------
        ros_args.OverrideError
            The node is configured and an override would not reach it.
        """
        self._command_line = args
        if self._loop_entities is not None:
            check_overrides(self, args)

    def _on_episode_end(self, msg):
        self.episode_ended = True
        self.on_episode_end(msg)
        self.health.publish()   # the final counts, for the recorder's summary
        if not self._ended.done():
            self._ended.set_result(True)

    def _entities(self):
        return [*self.publishers, *self.all_subscriptions, *self.timers]

    def _destroy_entities(self):
        if self.readiness is not None:
            self.readiness.close()
        for entity in self._loop_entities or ():
            if entity in self.publishers:
                self.destroy_publisher(entity)
            elif entity in self.all_subscriptions:
                self.destroy_subscription(entity)
            elif entity in self.timers:
                self.destroy_timer(entity)
        self._loop_entities = None
        self._guarded = []
        self.readiness = None

    # The lifecycle transitions.

    def on_configure(self, state):
        """Validate the parameters, design, create the publishers; FAILURE with the reason.

        The parameters are declared by the first configure, also when it refuses them, so a
        refused configure is final: the node is to be started again with valid parameters.
        """
        if self._refused is not None:
            self.get_logger().error(
                f'configure refused: the first configure refused the parameters '
                f'({self._refused}); start the node again with valid ones')
            return FAILURE
        try:
            self._configure_once()
        except (ParameterException, ValueError) as error:
            self._refused = str(error)
            self.get_logger().error(f'configure refused: {error}')
            self._destroy_entities()
            return FAILURE
        return SUCCESS

    def on_activate(self, state):
        """Start the loop."""
        try:
            self.activate_loop()
        except ValueError as error:
            self.get_logger().error(f'activate refused: {error}')
            return FAILURE
        self._active = True
        return super().on_activate(state)

    def on_deactivate(self, state):
        """Stop the loop."""
        self._active = False
        self.deactivate_loop()
        return super().on_deactivate(state)

    def on_cleanup(self, state):
        """Destroy what configure created; the parameters stay declared."""
        self._destroy_entities()
        self.cleanup_loop()
        return SUCCESS

    def on_shutdown(self, state):
        """Finish (the plant: end the episode; the recorder: its files), from any state."""
        self._active = False
        if self._loop_entities is not None:
            self.shutdown_loop()
        return SUCCESS

    def shutdown(self):
        """Take the shutdown transition, unless the node is finalized already."""
        if self._state_machine.current_state[1] != 'finalized':
            self.trigger_shutdown()

    def destroy_node(self):
        """Take the shutdown transition (if not taken yet), then destroy the node."""
        self.shutdown()
        super().destroy_node()
