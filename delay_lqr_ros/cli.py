"""The ``delay-lqr`` command: gains, margins and episodes of the paper's set-up.

Every subcommand starts from the paper's set-up (or ``--config FILE``) and
takes the same building and ground-motion options.  ``--json`` prints
machine-readable output in SI units; the text output prints cm and cm/s^2
like the paper's Table 1.
"""

import argparse
import json
import math
import os
import sys

import numpy as np

from .core.config import load_setup
from .core.ground_motion import episode_ground
from .core.lqr import design_gain, METHODS, weight_matrix
from .core.simulation import simulate
from .core.stability import delay_margin

ENGINES = ('core', 'ros')


class CliError(Exception):
    """A command line that cannot be carried out; printed as one line."""


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, not a usage dump."""

    def error(self, message):
        self.exit(2, f'{self.prog}: error: {message} (see --help)\n')


def _seconds(text):
    """Parse a non-negative duration in seconds."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected seconds, got {text!r}') from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f'expected a finite number of seconds >= 0, got {text}')
    return value


def _positive(text):
    """Parse a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number, got {text!r}') from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f'expected a finite number > 0, got {text}')
    return value


def _common_options():
    """Options every subcommand takes: set-up, building, record, weights."""
    common = argparse.ArgumentParser(add_help=False)
    group = common.add_argument_group('set-up (defaults: the paper)')
    group.add_argument('--config', metavar='FILE',
                       help='ROS 2 parameters file with building, Q, R, T (default: paper.yaml)')
    group.add_argument('--record', metavar='NAME|PATH',
                       help='bundled record name, or a .AT2 or .csv file (default: El Centro NS)')
    group.add_argument('--pga', type=_positive, metavar='G',
                       help='peak ground acceleration over the episode, in g (default 0.12)')
    group.add_argument('--duration', type=_positive, metavar='S',
                       help='episode length in s (default 8)')
    group.add_argument('--q-diag', type=float, nargs='+', metavar='Q',
                       help='diagonal of Q (2n numbers)')
    group.add_argument('--r', type=float, nargs='+', metavar='R',
                       help='R: r diagonal entries or the r*r full matrix')
    group.add_argument('--method', choices=METHODS, default='predictor',
                       help='gain synthesis: closed-form predictor (default) or augmented DARE')
    group.add_argument('--json', action='store_true', help='print JSON (SI units)')
    return common


def build_parser():
    """Return the argument parser of ``delay-lqr``."""
    common = _common_options()
    parser = _Parser(prog='delay-lqr', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True, parser_class=_Parser)

    gain = sub.add_parser('gain', parents=[common], help='delay-compensated LQR gain')
    gain.add_argument('--design-delay', type=_seconds, metavar='S',
                      help='delay the controller compensates, s (default 0)')
    gain.set_defaults(handler=_gain)

    margin = sub.add_parser('margin', parents=[common],
                            help='largest actual delay for which a design stays stable')
    margin.add_argument('--design-delay', type=_seconds, metavar='S')
    margin.set_defaults(handler=_margin)

    sim = sub.add_parser('simulate', parents=[common], help='one episode, peak responses')
    _episode_options(sim)
    sim.add_argument('--engine', choices=ENGINES, default='core',
                     help='core: ROS-free reference simulation (default); ros: the four nodes')
    sim.set_defaults(handler=_simulate)

    run = sub.add_parser('run', parents=[common],
                         help='the four ROS 2 nodes in one process through the episode')
    _episode_options(run)
    run.set_defaults(handler=_run)
    return parser


def _episode_options(parser):
    parser.add_argument('--design-delay', type=_seconds, metavar='S',
                        help='delay the controller compensates, s (default 0)')
    parser.add_argument('--delay', type=_seconds, metavar='S',
                        help='actual actuator delay, s (default: the design delay)')
    parser.add_argument('--no-control', action='store_true', help='uncontrolled building')
    parser.add_argument('--force-limit', type=_seconds, metavar='N',
                        help='actuator force limit, N (0 = none)')


def setup_from_args(args):
    """Return the Setup that the options describe.

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    core.config.Setup
    """
    setup = load_setup(args.config)
    changes = {}
    for option, name in (('record', 'record'), ('pga', 'pga_g'), ('duration', 'duration'),
                         ('force_limit', 'force_limit'), ('design_delay', 'design_delay')):
        value = getattr(args, option, None)
        if value is not None:
            changes[name] = value
    if args.q_diag is not None:
        if len(args.q_diag) != 2 * setup.building.n:
            raise CliError(f'--q-diag: expected {2 * setup.building.n} numbers (2n for '
                           f'{setup.building.n} stories), got {len(args.q_diag)}')
        changes['q'] = np.diag(args.q_diag)
    if args.r is not None:
        changes['r'] = weight_matrix('--r', args.r, setup.building.r)
    if getattr(args, 'delay', None) is not None:
        changes['delay'] = args.delay
    elif 'design_delay' in changes:
        changes['delay'] = changes['design_delay']
    return setup.with_changes(**changes)


def _design(setup, method):
    return design_gain(setup.building, setup.sample_period, setup.q, setup.r,
                       setup.design_delay, method)


def _gain(args, setup):
    design = _design(setup, args.method)
    result = {'l': design.l, 'mbar': design.mbar, 'L': design.gain.tolist()}
    if args.json:
        return result
    lines = [f'design delay {design.delay:g} s = {design.l} x {setup.sample_period:g} s'
             f' - {design.mbar:g} s', 'U(k) = -L1 Z(k) - L2 U(k-l) - ... - L_{l+1} U(k-1)']
    for i, block in enumerate(design.partitions(2 * setup.building.n), start=1):
        lines.append(f'L{i} = ' + np.array2string(block, precision=6, max_line_width=200))
    return '\n'.join(lines)


def _margin(args, setup):
    margin = delay_margin(setup.building, setup.sample_period, _design(setup, args.method))
    if args.json:
        return {'margin_s': margin if math.isfinite(margin) else None}
    return (f'design delay {setup.design_delay:g} s: stable for actual delays from '
            f'{setup.design_delay:g} s up to {margin:.6f} s')


def peaks_json(peaks):
    """Convert SI peaks to the CLI's JSON (cm, cm/s^2, N)."""
    return {
        'drift_cm': [100 * v for v in peaks['drift_m']],
        'accel_cm_s2': [100 * v for v in peaks['accel_m_s2']],
        'force_N': peaks['force_N'],
        'stable': peaks['stable'],
    }


def peak_table(peaks):
    """Format peaks as the per-story table printed by ``simulate`` and ``run``."""
    rows = ['story  drift [cm]  accel [cm/s^2]']
    for i, (x, a) in enumerate(zip(peaks['drift_cm'], peaks['accel_cm_s2']), start=1):
        rows.append(f'{i:5d}  {x:10.3f}  {a:14.1f}')
    rows.append(f'peak force {peaks["force_N"]:.0f} N, stable: '
                f'{"yes" if peaks["stable"] else "no"}')
    return '\n'.join(rows)


def episode_peaks(setup, control=True, method='predictor', engine='core'):
    """Run one episode and return its peaks in SI units.

    Parameters
    ----------
    setup : core.config.Setup
    control : bool
        False runs the uncontrolled building.
    method : {'predictor', 'dare'}
    engine : {'core', 'ros'}
        The reference simulation, or the four ROS 2 nodes in one process.

    Returns
    -------
    dict
        As ``SimulationResult.peaks()``.
    """
    if engine == 'ros':
        # Keep DDS discovery on this host unless the user chose otherwise.
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        from .harness import run_episode
        return run_episode(setup, control=control).peaks
    ground = episode_ground(setup.record, setup.pga_g, setup.duration, setup.sample_period)
    design = _design(setup, method) if control else None
    return simulate(setup.building, setup.sample_period, ground, design, setup.delay,
                    setup.force_limit).peaks()


def _simulate(args, setup):
    peaks = peaks_json(episode_peaks(setup, not args.no_control, args.method, args.engine))
    return peaks if args.json else peak_table(peaks)


def _run(args, setup):
    peaks = peaks_json(episode_peaks(setup, not args.no_control, args.method, 'ros'))
    return peaks if args.json else peak_table(peaks)


def main(argv=None):
    """Run ``delay-lqr``; return the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        setup = setup_from_args(args)
        output = args.handler(args, setup)
    except (CliError, ValueError) as exc:
        print(f'delay-lqr {args.command}: error: {exc}', file=sys.stderr)
        return 2
    print(json.dumps(output) if args.json else output)
    return 0


if __name__ == '__main__':
    sys.exit(main())
