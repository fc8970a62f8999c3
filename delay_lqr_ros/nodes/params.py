"""Parameters of the nodes: descriptors, conversion and pure ``check_*`` validators.

Each node lists its parameters as :class:`Spec` entries and hands them to a
:class:`ParameterSet` together with a pure validator ``check(values)`` that
turns a complete set of values into what the node runs with (or raises a
``ValueError`` whose message is the reason given to ``ros2 param set``).

A double parameter also accepts an integer (``ros2 param set /delay delay 0``
sends integer 0) and a double array an integer array.  Every parameter is
declared with ``dynamic_typing`` and its type checked here, so a value of any
other type is refused with a reason that names the parameter (rclpy's own type
check does not name it).
"""

from dataclasses import dataclass
import math
import numbers

import numpy as np
from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult)

from .schedule import RELEASE_MARGIN, WATCHDOG_ACTIONS
from ..core.blas import blas_single_threaded
from ..core.config import load_setup
from ..core.discretization import decompose_delay, NS_PER_S, seconds_to_ns
from ..core.ground_motion import bundled_records, episode_ground, load_record
from ..core.lqr import design_gain, METHODS, weight_matrix
from ..core.model import ShearBuilding

DOUBLE = 'double'
DOUBLE_ARRAY = 'double_array'
INTEGER_ARRAY = 'integer_array'
STRING = 'string'
BOOL = 'bool'

DEFAULT_MAX_DELAY = 1.0
"""Default of ``max_delay`` and ``max_design_delay`` [s]."""
DEFAULT_STARTUP_TIMEOUT = 30.0
"""Default of the plant's ``startup_timeout`` [s, wall clock]."""
DEFAULT_CLOCK_PERIOD = 0.01
"""Default of the plant's ``clock_period`` [s of sim time]: /clock at 100 Hz of sim time."""
DEFAULT_PEER_TIMEOUT = 5.0
"""Default of the plant's ``peer_timeout`` [s, wall clock]."""

DEFAULT_WATCHDOG_TIMEOUT = 0.05
"""Default of the plant's ``watchdog_timeout`` [s, wall clock; real-time mode]."""

LOCKSTEP = 'lockstep'
REALTIME = 'realtime'
MODES = (LOCKSTEP, REALTIME)


class ParameterError(ValueError):
    """A parameter value of the wrong type or out of range."""


@dataclass(frozen=True)
class Spec:
    """One declared parameter.

    Attributes
    ----------
    name : str
    kind : str
        ``'double'``, ``'double_array'``, ``'integer_array'``, ``'string'`` or ``'bool'``.
    description : str
        Shown by ``ros2 param describe``; names the unit.
    read_only : bool
        Fixed once the node runs (a mid-run change would make no sense).
    low, high : float or None
        Closed range of a double (or of each entry of an array).
    constraints : str
        Further constraints, in words.
    """

    name: str
    kind: str
    description: str
    read_only: bool = False
    low: float = None
    high: float = None
    constraints: str = ''


def descriptor(spec):
    """Return the ParameterDescriptor of a spec."""
    desc = ParameterDescriptor(
        name=spec.name, description=spec.description, read_only=spec.read_only,
        additional_constraints=spec.constraints)
    desc.dynamic_typing = True
    if spec.kind == DOUBLE and (spec.low is not None or spec.high is not None):
        desc.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if spec.low is None else float(spec.low),
            to_value=math.inf if spec.high is None else float(spec.high), step=0.0)]
    elif spec.kind == INTEGER_ARRAY and spec.low is not None and spec.high is not None:
        desc.integer_range = [IntegerRange(
            from_value=int(spec.low), to_value=int(spec.high), step=1)]
    return desc


def _is_number(value):
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _type_name(value):
    if isinstance(value, (list, tuple)) or hasattr(value, 'typecode'):
        return 'an array'
    return {bool: 'a bool', str: 'a string'}.get(type(value), type(value).__name__)


def _check_range(spec, value):
    if not math.isfinite(value):
        raise ParameterError(f'{spec.name}: expected a finite number, got {value}')
    if spec.low is not None and value < spec.low or spec.high is not None and value > spec.high:
        low = '-inf' if spec.low is None else f'{spec.low:g}'
        high = 'inf' if spec.high is None else f'{spec.high:g}'
        raise ParameterError(f'{spec.name}: expected a value in [{low}, {high}], got {value:g}')


def coerce(spec, value):
    """Convert a parameter value to the Python value a node uses.

    Parameters
    ----------
    spec : Spec
    value : bool, int, float, str or sequence
        As received (an integer is accepted for a double, integers for doubles).

    Returns
    -------
    float, tuple of float, tuple of int, str or bool

    Raises
    ------
    ParameterError
        For a wrong type, an empty array, or a value out of range.
    """
    if spec.kind == DOUBLE:
        if not _is_number(value):
            raise ParameterError(f'{spec.name}: expected a number, got {_type_name(value)}')
        value = float(value)
        _check_range(spec, value)
        return value
    if spec.kind in (DOUBLE_ARRAY, INTEGER_ARRAY):
        want = 'numbers' if spec.kind == DOUBLE_ARRAY else 'integers'
        if isinstance(value, (str, bool)) or not hasattr(value, '__len__'):
            raise ParameterError(
                f'{spec.name}: expected an array of {want}, got {_type_name(value)}')
        entries = list(value)
        is_entry = _is_number if spec.kind == DOUBLE_ARRAY else (
            lambda v: isinstance(v, numbers.Integral) and not isinstance(v, bool))
        if not entries or not all(is_entry(v) for v in entries):
            raise ParameterError(f'{spec.name}: expected a non-empty array of {want}, '
                                 f'got {entries!r}')
        convert = float if spec.kind == DOUBLE_ARRAY else int
        for entry in entries:
            _check_range(spec, convert(entry))
        return tuple(convert(v) for v in entries)
    expected, article = {STRING: (str, 'a string'), BOOL: (bool, 'a bool')}[spec.kind]
    if not isinstance(value, expected):
        raise ParameterError(f'{spec.name}: expected {article}, got {_type_name(value)}')
    return value


class ParameterSet:
    """The declared parameters of one node, validated as a whole on every change.

    The validator is registered (``add_on_set_parameters_callback``) before the
    parameters are declared; it converts each value it owns and lets any other
    parameter (``use_sim_time``, QoS overrides, ...) through untouched.  Once all
    are declared, every change is checked together with the current values by
    ``check``; the result is handed to ``apply`` after rclpy stored the values
    (a post-set callback), so a refused change never reaches the node.

    Parameters
    ----------
    node : rclpy.node.Node
    specs : sequence of Spec
    defaults : dict
        Default value of each spec (parameter overrides win).
    check : callable
        ``check(values) -> config``: pure; raises ValueError with the reason.
    apply : callable
        ``apply(config, changed)``: the node takes the new configuration;
        ``changed`` is the set of parameter names that changed.

    Raises
    ------
    ValueError
        When the initial values (defaults and overrides) fail ``check``.
    """

    def __init__(self, node, specs, defaults, check, apply):
        self._specs = {spec.name: spec for spec in specs}
        self._check = check
        self._apply = apply
        self._values = {}
        self._locked = {}
        self._accepted = None
        self._ready = False
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._on_post_set)
        for spec in specs:
            node.declare_parameter(spec.name, defaults[spec.name], descriptor(spec))
        self._ready = True
        self.config = check(dict(self._values))
        apply(self.config, set(self._values))

    def lock(self, names, reason):
        """Refuse further valid changes of ``names`` with ``reason``."""
        self._locked.update({name: reason for name in names})

    def _owned(self, parameters):
        return {p.name: coerce(self._specs[p.name], p.value)
                for p in parameters if p.name in self._specs}

    def _on_set(self, parameters):
        try:
            proposed = self._owned(parameters)
            if self._ready and proposed:
                config = self._check({**self._values, **proposed})
            else:
                config = None
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        locked = [name for name in proposed if name in self._locked]
        if self._ready and locked:
            return SetParametersResult(successful=False, reason=self._locked[locked[0]])
        self._accepted = (proposed, config)
        return SetParametersResult(successful=True)

    def _on_post_set(self, parameters):
        if self._accepted is None:
            return
        proposed, config = self._accepted
        self._accepted = None
        if not proposed:
            return
        self._values.update(proposed)
        if config is not None:
            self.config = config
            self._apply(config, set(proposed))


def flat_weight(matrix):
    """Return a weight matrix as the parameter list: its diagonal, or all entries row-major."""
    matrix = np.asarray(matrix, dtype=float)
    if np.array_equal(matrix, np.diag(np.diag(matrix))):
        return np.diag(matrix).tolist()
    return matrix.ravel().tolist()


# -- '/**': the building and the sampling period, needed by every node -------------------------

COMMON_SPECS = (
    Spec('sample_period', DOUBLE, 'Sampling period T [s] of the control loop', read_only=True,
         low=1e-6, high=1.0, constraints='a whole number of nanoseconds'),
    Spec('masses', DOUBLE_ARRAY, 'Floor masses [kg], floor 1 (lowest) first', read_only=True,
         low=0.0, constraints='> 0; one per story'),
    Spec('stiffnesses', DOUBLE_ARRAY, 'Story stiffnesses [N/m], story 1 first', read_only=True,
         low=0.0, constraints='> 0; one per story'),
    Spec('dampings', DOUBLE_ARRAY, 'Story damping coefficients [N s/m], story 1 first',
         read_only=True, low=0.0, constraints='one per story'),
    Spec('actuator_stories', INTEGER_ARRAY, 'Story (1-based) of each actuator', read_only=True,
         low=1, high=1000),
)


@dataclass(frozen=True)
class Common:
    """What every node knows: the building and the sampling period."""

    building: ShearBuilding
    sample_period: float
    period_ns: int


def check_common(values):
    """Validate the '/**' parameters.

    Parameters
    ----------
    values : dict
        Converted values of :data:`COMMON_SPECS` (other keys are ignored).

    Returns
    -------
    Common
    """
    period = values['sample_period']
    period_ns = seconds_to_ns(period)
    if period_ns < 1 or abs(period_ns - period * NS_PER_S) > 1e-3:
        raise ParameterError(
            f'sample_period: expected a whole number of nanoseconds, got {period!r} s')
    building = ShearBuilding(values['masses'], values['stiffnesses'], values['dampings'],
                             values['actuator_stories'])
    return Common(building, period, period_ns)


def common_defaults(setup=None):
    """Return the defaults of :data:`COMMON_SPECS` from a core Setup (default: paper.yaml)."""
    setup = setup or load_setup()
    b = setup.building
    return {'sample_period': float(setup.sample_period), 'masses': list(b.masses),
            'stiffnesses': list(b.stiffnesses), 'dampings': list(b.dampings),
            'actuator_stories': list(b.actuator_stories)}


MODE_SPEC = Spec(
    'mode', STRING, "Time base: 'lockstep' (the plant owns the clock, sim time) or 'realtime' "
    '(wall clock at 1/T, stamps in ROS time = system time); the same for plant, delay and '
    'recorder', read_only=True, constraints=' or '.join(MODES))


def check_mode(values):
    """Return the validated ``mode`` of a set of converted values."""
    if values['mode'] not in MODES:
        raise ParameterError(f"mode: expected one of {MODES}, got {values['mode']!r}")
    return values['mode']


# -- plant -------------------------------------------------------------------------------------

PLANT_SPECS = COMMON_SPECS + (MODE_SPEC,) + (
    Spec('record', STRING, 'Ground motion: a bundled record name ({}) or a .AT2 / .csv file '
         'path (until the episode starts)'.format(', '.join(bundled_records()))),
    Spec('record_units', STRING, "Acceleration units of a .csv record: 'g', 'm/s2', 'cm/s2'; "
         "'' = from the file header (until the episode starts)"),
    Spec('pga_g', DOUBLE, 'Peak ground acceleration over the episode [g] (until the episode '
         'starts)', low=0.0, high=100.0, constraints='> 0'),
    Spec('duration', DOUBLE, 'Episode length [s] (until the episode starts)', low=0.0,
         constraints='> 0, a multiple of sample_period'),
    Spec('force_limit', DOUBLE, 'Actuator force limit [N] applied to the force reaching the '
         'structure; 0 = none (live)', low=0.0),
    Spec('clock_period', DOUBLE, 'Lockstep: sim time [s] between two /clock messages (ROS time '
         'of the nodes steps by it; the loop itself follows the stamps); 0 = every sample '
         '(live)', low=0.0, high=60.0),
    Spec('wait_for_recorder', BOOL, 'Start the episode only once a recorder subscribes',
         read_only=True),
    Spec('startup_delay', DOUBLE, 'Wall-clock wait [s] after all peers are matched before the '
         'first sample is published', read_only=True, low=0.0, high=60.0),
    Spec('startup_timeout', DOUBLE, 'Wall-clock wait [s] for the peers before the episode ends '
         "with reason 'startup_timeout'; 0 = wait forever (live)", low=0.0, high=86400.0),
    Spec('peer_timeout', DOUBLE, 'Lockstep: wall-clock wait [s] for the force answering a '
         "state before the episode ends with reason 'peer_timeout'; 0 = wait forever (live)",
         low=0.0, high=86400.0),
    Spec('watchdog_timeout', DOUBLE, 'Real-time mode: wall time [s] without an arriving force '
         'after which the plant applies watchdog_action (live)', low=0.0, high=60.0,
         constraints='> 0'),
    Spec('watchdog_action', STRING, "Real-time mode: safe force while no force arrives: 'zero' "
         "or 'hold' (the last force that arrived) (live)",
         constraints=' or '.join(WATCHDOG_ACTIONS)),
)
GROUND_PARAMETERS = ('record', 'record_units', 'pga_g', 'duration')


@dataclass(frozen=True)
class PlantConfig:
    """What the plant runs with."""

    common: Common
    ground: np.ndarray
    force_limit: float
    clock_period: float
    wait_for_recorder: bool
    startup_delay: float
    startup_timeout: float
    peer_timeout: float
    mode: str
    watchdog_timeout: float
    watchdog_action: str


def check_plant(values):
    """Validate the plant parameters; load and scale the ground motion.

    Parameters
    ----------
    values : dict
        Converted values of :data:`PLANT_SPECS`.

    Returns
    -------
    PlantConfig
        With the ground acceleration (N + 1,) [m/s^2] at kT.
    """
    common = check_common(values)
    if values['pga_g'] <= 0.0:
        raise ParameterError(f"pga_g: expected a value > 0 g, got {values['pga_g']:g}")
    if values['duration'] <= 0.0:
        raise ParameterError(f"duration: expected a value > 0 s, got {values['duration']:g}")
    mode = check_mode(values)
    if values['watchdog_timeout'] <= 0.0:
        raise ParameterError(
            f"watchdog_timeout: expected a value > 0 s, got {values['watchdog_timeout']:g}")
    if values['watchdog_action'] not in WATCHDOG_ACTIONS:
        raise ParameterError(f'watchdog_action: expected one of {WATCHDOG_ACTIONS}, got '
                             f"{values['watchdog_action']!r}")
    record = load_record(values['record'], values['record_units'] or None)
    ground = episode_ground(record, values['pga_g'], values['duration'], common.sample_period)
    return PlantConfig(common, ground, values['force_limit'], values['clock_period'],
                       values['wait_for_recorder'],
                       values['startup_delay'], values['startup_timeout'],
                       values['peer_timeout'], mode, values['watchdog_timeout'],
                       values['watchdog_action'])


def plant_defaults(setup=None):
    """Return the defaults of :data:`PLANT_SPECS` from a core Setup (default: paper.yaml)."""
    setup = setup or load_setup()
    return {**common_defaults(setup), 'record': str(setup.record), 'record_units': '',
            'pga_g': float(setup.pga_g), 'duration': float(setup.duration),
            'force_limit': float(setup.force_limit), 'clock_period': DEFAULT_CLOCK_PERIOD,
            'wait_for_recorder': False,
            'startup_delay': 0.5, 'startup_timeout': DEFAULT_STARTUP_TIMEOUT,
            'peer_timeout': DEFAULT_PEER_TIMEOUT, 'mode': LOCKSTEP,
            'watchdog_timeout': DEFAULT_WATCHDOG_TIMEOUT, 'watchdog_action': WATCHDOG_ACTIONS[0]}


# -- controller --------------------------------------------------------------------------------

CONTROLLER_SPECS = COMMON_SPECS + (
    Spec('q', DOUBLE_ARRAY, 'State weight Q: 2n diagonal entries, or the (2n)^2 entries of the '
         'full matrix row-major (live)', constraints='symmetric positive semidefinite'),
    Spec('r', DOUBLE_ARRAY, 'Input weight R: r diagonal entries, or the r^2 entries of the full '
         'matrix row-major (live)', constraints='symmetric positive definite'),
    Spec('design_delay', DOUBLE, 'Delay [s] the controller compensates (live)', low=0.0,
         constraints='<= max_design_delay'),
    Spec('max_design_delay', DOUBLE, 'Longest design delay [s] (sizes the command history)',
         read_only=True, low=0.0, high=60.0),
    Spec('gain_method', STRING, "How the gain is computed: 'predictor' (fast) or 'dare' "
         '(augmented Riccati equation); both give the same gain (live)',
         constraints=' or '.join(METHODS)),
    Spec('enabled', BOOL, 'false: command zero force (the uncontrolled building) (live)'),
)
DESIGN_PARAMETERS = ('q', 'r', 'design_delay', 'gain_method')


@dataclass(frozen=True)
class ControllerConfig:
    """What the controller runs with."""

    common: Common
    design: object
    capacity: int
    enabled: bool


def check_controller(values):
    """Validate the controller parameters and design the gain.

    Parameters
    ----------
    values : dict
        Converted values of :data:`CONTROLLER_SPECS`.

    Returns
    -------
    ControllerConfig
        With the lqr.Design for the design delay and the number of past
        commands to keep (enough for ``max_design_delay``).
    """
    common = check_common(values)
    building, period = common.building, common.sample_period
    delay, longest = values['design_delay'], values['max_design_delay']
    if delay > longest:
        raise ParameterError(
            f'design_delay: expected at most max_design_delay = {longest:g} s, got {delay:g} s')
    if values['gain_method'] not in METHODS:
        raise ParameterError(
            f"gain_method: expected one of {METHODS}, got {values['gain_method']!r}")
    q = weight_matrix('q', values['q'], 2 * building.n)
    r = weight_matrix('r', values['r'], building.r)
    # On OpenBLAS's threads, a design leaves a worker spinning for about 0.1 s, on a core the
    # loop needs (a gain retuned mid-episode, or the episode that starts right after).
    with blas_single_threaded():
        design = design_gain(building, period, q, r, delay, values['gain_method'])
    capacity, _ = decompose_delay(longest, period)
    return ControllerConfig(common, design, capacity, values['enabled'])


def controller_defaults(setup=None):
    """Return the defaults of :data:`CONTROLLER_SPECS` from a core Setup (default: paper.yaml)."""
    setup = setup or load_setup()
    return {**common_defaults(setup), 'q': flat_weight(setup.q), 'r': flat_weight(setup.r),
            'design_delay': float(setup.design_delay),
            'max_design_delay': max(DEFAULT_MAX_DELAY, float(setup.design_delay)),
            'gain_method': METHODS[0], 'enabled': True}


# -- delay -------------------------------------------------------------------------------------

DELAY_SPECS = COMMON_SPECS + (MODE_SPEC,) + (
    Spec('delay', DOUBLE, 'Actual actuator delay [s], fractional periods included (live)',
         low=0.0, constraints='<= max_delay'),
    Spec('max_delay', DOUBLE, 'Longest delay [s] the node accepts', read_only=True, low=0.0,
         high=60.0),
)


@dataclass(frozen=True)
class DelayConfig:
    """What the delay node runs with."""

    common: Common
    delay: float
    delay_ns: int
    mode: str
    capacity: int


def check_delay(values):
    """Validate the delay parameters.

    Parameters
    ----------
    values : dict
        Converted values of :data:`DELAY_SPECS`.

    Returns
    -------
    DelayConfig
    """
    common = check_common(values)
    delay, longest = values['delay'], values['max_delay']
    if delay > longest:
        raise ParameterError(f'delay: expected at most max_delay = {longest:g} s, got {delay:g} s')
    capacity = decompose_delay(longest, common.sample_period)[0] + RELEASE_MARGIN
    return DelayConfig(common, delay, seconds_to_ns(delay), check_mode(values), capacity)


def delay_defaults(setup=None):
    """Return the defaults of :data:`DELAY_SPECS` from a core Setup (default: paper.yaml)."""
    setup = setup or load_setup()
    return {**common_defaults(setup), 'delay': float(setup.delay),
            'max_delay': max(DEFAULT_MAX_DELAY, float(setup.delay)), 'mode': LOCKSTEP}


# -- recorder ----------------------------------------------------------------------------------

RECORDER_SPECS = COMMON_SPECS + (MODE_SPEC,) + (
    Spec('output_dir', STRING, 'Directory for summary.json, histories.csv and (if set when the '
         "node starts) the MCAP bag at the end of the episode; '' = write nothing (live)"),
)


@dataclass(frozen=True)
class RecorderConfig:
    """What the recorder runs with."""

    common: Common
    output_dir: str
    mode: str


def check_recorder(values):
    """Validate the recorder parameters.

    Parameters
    ----------
    values : dict
        Converted values of :data:`RECORDER_SPECS`.

    Returns
    -------
    RecorderConfig
    """
    return RecorderConfig(check_common(values), values['output_dir'], check_mode(values))


def recorder_defaults(setup=None):
    """Return the defaults of :data:`RECORDER_SPECS` from a core Setup (default: paper.yaml)."""
    setup = setup or load_setup()
    return {**common_defaults(setup), 'output_dir': '', 'mode': LOCKSTEP}
