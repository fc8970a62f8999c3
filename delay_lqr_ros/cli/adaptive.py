"""``--adaptive`` and ``--delay-profile`` of ``simulate`` and ``run``: a delay that changes.

``--delay-profile`` gives the actual delay against time (``constant:D``,
``step:INITIAL,FINAL,AT`` or ``ramp:INITIAL,FINAL,START,END``, seconds); ``--adaptive`` runs
the controller that estimates the delay online and re-designs for it (docs/adaptive.md).  The
core engine (``simulate``) runs
:func:`~delay_lqr_ros.core.adaptive_simulation.simulate_delay_profile` and shows the
estimate against the truth: ``--csv`` writes its history (time, actual delay, design delay,
estimate, confidence), ``--plot`` adds a panel of the delays.  The ROS engine
(``run``, ``simulate --engine ros``) gives them to the nodes: the controller's ``adaptive``
and the delay node's ``drift`` parameters.  With ``--feedback acceleration`` the law is fed
the delay-aware Kalman filter's estimate in both engines, and the adaptive controller's delay
estimator reads the same noisy accelerometers, told their noise (in the nodes, remapped onto
the plant's ``sensors/`` topics: :data:`SENSED`).
"""

import argparse

import numpy as np

from ..core.adaptive import adaptive_law
from ..core.adaptive_simulation import simulate_delay_profile
from ..core.delay_profile import DelayProfile, DelayProfileError
from ..core.estimator import DelayAwareEstimator
from ..core.lqr import design_gain
from ..core.sensors import SensorNoise
from ..experiments import setup_ground
from .common import CliError, seconds, write_csv

PROFILES = {'constant': 1, 'step': 3, 'ramp': 4}
"""Each form of ``--delay-profile`` and its number of values."""
HISTORY_HEADER = ['time_s', 'actual_delay_s', 'design_delay_s', 'estimate_s', 'confidence']
LARGEST_FACTOR = 1.5
"""Default ``--max-design-delay``: this times the largest delay of the profile and design."""
SENSED = {'controller': {'floor_acceleration': 'sensors/floor_acceleration',
                         'ground_acceleration': 'sensors/ground_acceleration'}}
"""The nodes' remapping of the adaptive controller's delay estimator onto the plant's noisy
accelerometers, those its filter reads (acceleration feedback)."""


def delay_profile(text):
    """Parse ``--delay-profile``: ``constant:D``, ``step:A,B,AT`` or ``ramp:A,B,START,END``."""
    kind, _, values = text.partition(':')
    if kind not in PROFILES:
        raise argparse.ArgumentTypeError(
            'expected constant:D, step:INITIAL,FINAL,AT or ramp:INITIAL,FINAL,START,END '
            f'(seconds), got {text!r}')
    try:
        numbers = [float(value) for value in values.split(',')] if values else []
    except ValueError:
        raise argparse.ArgumentTypeError(f'{kind}: expected numbers [s], got {values!r}') \
            from None
    if len(numbers) != PROFILES[kind]:
        raise argparse.ArgumentTypeError(
            f'{kind}: expected {PROFILES[kind]} numbers, got {len(numbers)} ({values!r})')
    try:
        return getattr(DelayProfile, kind)(*numbers)
    except DelayProfileError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_options(parser, csv=False):
    """Add ``--adaptive``, ``--delay-profile``, ``--max-design-delay`` (and ``--csv``)."""
    group = parser.add_argument_group('a delay that changes (docs/adaptive.md)')
    group.add_argument('--delay-profile', type=delay_profile, metavar='PROFILE',
                       help='actual delay against time, seconds: constant:D, '
                            'step:INITIAL,FINAL,AT or ramp:INITIAL,FINAL,START,END '
                            '(replaces --delay)')
    group.add_argument('--adaptive', action='store_true',
                       help='estimate the actual delay online and re-design the gain for it')
    group.add_argument('--max-design-delay', type=seconds, metavar='S',
                       help='largest design delay the adaptive controller may switch to, s '
                            f'(default {LARGEST_FACTOR:g} x the largest of the profile and '
                            'the design delay)')
    if csv:
        group.add_argument('--csv', metavar='FILE',
                           help='core engine, with --delay-profile or --adaptive: the delay '
                                'history (actual, design, estimate, confidence)')


def wanted(args):
    """Return True if the options ask for a changing delay or the adaptive controller."""
    changing = bool(args.adaptive or args.delay_profile is not None)
    if changing and args.no_control:
        raise CliError('--no-control: the uncontrolled building has no delay to change or '
                       'track; drop --adaptive and --delay-profile')
    return changing


def profile_of(args, setup):
    """Return the DelayProfile of the options (constant at the set-up's delay without one)."""
    if args.delay_profile is not None:
        if args.delay is not None:
            raise CliError('--delay-profile: replaces --delay; give one of them')
        return args.delay_profile
    return DelayProfile.constant(setup.delay)


def largest_design_delay(args, setup, profile):
    """Return the adaptive controller's max_design_delay [s]."""
    if args.max_design_delay is not None:
        if args.max_design_delay < setup.design_delay:
            raise CliError(f'--max-design-delay: expected at least the design delay '
                           f'{setup.design_delay:g} s, got {args.max_design_delay:g} s')
        return args.max_design_delay
    return max(LARGEST_FACTOR * max(profile.largest, setup.design_delay),
               10 * setup.sample_period)


def node_overrides(args, setup, sensing=None):
    """Return the nodes' parameters of the options (controller adaptive, delay drift).

    ``sensing`` (acceleration feedback): the adaptive controller's estimator is told the
    sensors' noise.
    """
    profile = profile_of(args, setup)
    delay = {'delay': profile.initial}
    if profile.initial != profile.final:
        delay.update(drift='step' if profile.start == profile.end else 'ramp',
                     drift_delay=profile.final, drift_start=profile.start,
                     drift_end=profile.end)
    largest = max(profile.largest, largest_design_delay(args, setup, profile))
    delay['max_delay'] = largest
    controller = {'max_design_delay': largest}
    if args.adaptive:
        controller['adaptive'] = True
        if sensing is not None and sensing.noise:
            controller.update(adaptive_accel_noise=sensing.noise,
                              adaptive_ground_noise=sensing.noise)
    return {'controller': controller, 'delay': delay}


def node_remap(args, sensing):
    """Return the nodes' remappings of the options: :data:`SENSED` if adaptive on sensors."""
    return SENSED if args.adaptive and sensing is not None else None


def simulate_changing(args, setup, sensing=None):
    """Run the core engine under the options' profile; return the AdaptiveRun.

    ``sensing`` (acceleration feedback, a :class:`..sensing.Sensing`): the law is fed the
    delay-aware Kalman filter's estimate from those sensors, and the adaptive law's estimator
    reads the same noisy readings, told their noise.
    """
    profile = profile_of(args, setup)
    building, period = setup.building, setup.sample_period
    if sensing is not None and not sensing.ground:
        raise CliError('--no-ground-sensor: the core engine runs a changing delay on every '
                       'floor and the ground accelerometer; drop it, or give --engine ros')
    design = design_gain(building, period, setup.Q, setup.R, setup.design_delay, args.method)
    law, options = None, {}
    if args.adaptive:
        noise = sensing.noise if sensing is not None else 0.0
        law = adaptive_law(building, period, setup.Q, setup.R, setup.design_delay,
                           largest_design_delay(args, setup, profile),
                           estimator={'accel_noise': noise, 'ground_noise': noise} if noise
                           else None)
        design = law.design
    if sensing is not None:
        sensors = sensing.sensors(building)
        options = {'noise': SensorNoise(sensors, sensing.seed),
                   'estimator': DelayAwareEstimator(sensors, period, design.delay,
                                                    max_l=law.law.max_l if law else 0)}
    # The load cell, as the nodes' controller has it by default (adaptive_load_cell).
    return simulate_delay_profile(building, period, setup_ground(setup), design, profile, law,
                                  setup.force_limit, load_cell=law is not None, **options)


def write_history(path, run):
    """Write the delay history of an AdaptiveRun as CSV (an empty cell: no estimate)."""
    columns = (run.result.time, run.actual_delay, run.design_delay, run.estimate,
               run.confidence)
    rows = [[None if not np.isfinite(value) else float(value) for value in row]
            for row in zip(*columns)]
    write_csv(path, HISTORY_HEADER, rows)


def switches_text(run):
    """Return the switches of an AdaptiveRun in one line."""
    if not run.switches:
        return 'switches: none'
    period = run.result.time[1] - run.result.time[0] if len(run.result.time) > 1 else 0.0
    return 'switches: ' + ', '.join(
        f'{1e3 * s.old_delay:.3f} -> {1e3 * s.new_delay:.3f} ms at {s.sample * period:.3f} s'
        for s in run.switches) + (f'; refused: {len(run.refusals)}' if run.refusals else '')


def title(args, setup):
    """Return what ran under a changing delay, for the plot's title."""
    p = profile_of(args, setup)
    actual = (f'{1e3 * p.initial:g} ms' if p.initial == p.final else
              f'{1e3 * p.initial:g} -> {1e3 * p.final:g} ms '
              + (f'at {p.start:g} s' if p.start == p.end else f'over {p.start:g}-{p.end:g} s'))
    design = 'adaptive from' if args.adaptive else 'design delay'
    return f'{design} {1e3 * setup.design_delay:g} ms, actual {actual}'
