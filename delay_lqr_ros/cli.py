"""The ``delay-lqr`` command: gains, margins, episodes and the paper's results.

Every subcommand starts from the paper's set-up (or ``--config FILE``) and
takes the same building and ground-motion options.  ``--json`` prints
machine-readable output in SI units, except peaks, which keep the units of the
paper's Table 1 named in their keys (``drift_cm``, ``accel_cm_s2``,
``force_N``); the text output prints cm and cm/s^2 like Table 1.  ``table``,
``sweep``, ``history`` and ``map`` reproduce Table 1 and Figures 3-5 of the
paper (see :mod:`delay_lqr_ros.experiments`).
"""

import argparse
import contextlib
import csv
import json
import math
import os
import sys
import warnings

import numpy as np

from . import experiments
from .core.config import load_setup
from .core.ground_motion import load_record
from .core.lqr import design_gain, METHODS, weight_matrix
from .core.setup_check import check_delays, check_setup
from .core.simulation import saturate
from .core.stability import delay_margin
from .experiments import ENGINES, episode_run
from .study.command import add_commands as add_study_commands

MAX_GRID = 10_000
"""Most delays of a ``sweep`` or of each axis of a ``map``."""
PROGRESS_AFTER = 2.0
"""Wall time [s] after which a command shows its progress bar (on a terminal only)."""
INTERRUPTED = 130
"""Exit status after Ctrl-C (128 + SIGINT)."""


class CliError(Exception):
    """A command line that cannot be carried out; printed as one line."""


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, not a usage dump."""

    def error(self, message):
        self.exit(2, f'{self.prog}: error: {message} (see --help)\n')


def _non_negative(what, unit):
    """Return a parser of a finite number >= 0 of ``unit``, named ``what`` in its errors."""
    def parse(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'expected {what}, got {text!r}') from None
        if not (math.isfinite(value) and value >= 0):
            raise argparse.ArgumentTypeError(f'expected a finite {unit} >= 0, got {text}')
        return value

    return parse


_seconds = _non_negative('seconds', 'number of seconds')
_newtons = _non_negative('a force in N', 'force in N')


def _positive(text):
    """Parse a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number, got {text!r}') from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f'expected a finite number > 0, got {text}')
    return value


def _count(text):
    """Parse a whole number from 1 to MAX_GRID."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a whole number, got {text!r}') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'expected a whole number >= 1, got {value}')
    if value > MAX_GRID:
        raise argparse.ArgumentTypeError(f'expected at most {MAX_GRID}, got {value}')
    return value


def _plot_path(text):
    """Parse the name of a picture to write (.png or .svg)."""
    from .plots import check_plot_path, PlotError
    try:
        return check_plot_path(text)
    except PlotError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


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
    group.add_argument('--verbose', action='store_true',
                       help="show the ROS 2 nodes' INFO logs (default: WARN and above)")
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
    run.add_argument('--output-dir', metavar='DIR',
                     help="the recorder's summary.json, histories.csv and MCAP bag go here")
    run.set_defaults(handler=_run)
    _paper_commands(sub, common)
    add_study_commands(sub)
    return parser


def _paper_commands(sub, common):
    """Add the subcommands that reproduce the paper's table and figures."""
    table = sub.add_parser('table', parents=[common],
                           help="Table 1: peak responses of the paper's controllers, beside "
                                "the paper's values")
    table.add_argument('--engine', choices=ENGINES, default='ros',
                       help='ros: the four nodes (default); core: the reference simulation')
    table.add_argument('--csv', metavar='FILE', help='also write the table as CSV')
    table.set_defaults(handler=_table)

    sweep = sub.add_parser('sweep', parents=[common],
                           help='peaks against the actual delay (Figures 3 and 4)')
    sweep.add_argument('--design', choices=('fixed', 'matched'), default='fixed',
                       help='fixed: one controller for --design-delay (Figure 3, default); '
                            'matched: each designed for its actual delay (Figure 4)')
    sweep.add_argument('--design-delay', type=_seconds, metavar='S',
                       help='delay the fixed design compensates, s (default 0)')
    sweep.add_argument('--from', dest='start', type=_seconds, metavar='S',
                       help='first delay, s (default 0)')
    sweep.add_argument('--to', dest='stop', type=_seconds, metavar='S',
                       help='last delay, s (default 0.01 fixed, 0.4 matched)')
    sweep.add_argument('--count', type=_count, metavar='N',
                       help='number of delays (default 101 fixed, 201 matched)')
    sweep.add_argument('--fractional', type=_seconds, default=0.0, metavar='S',
                       help='mbar: subtract S from every delay (0.001: lambda = l T - 0.001 s)')
    sweep.add_argument('--plot', type=_plot_path, metavar='FILE.png|svg')
    sweep.add_argument('--csv', metavar='FILE')
    sweep.set_defaults(handler=_sweep)

    history = sub.add_parser('history', parents=[common],
                             help='Figure 5: time histories of story 3 and the control force')
    history.add_argument('--delay', type=_seconds, default=0.2, metavar='S',
                         help='design = actual delay of the compensated controller, s '
                              '(default 0.2)')
    history.add_argument('--dlqr', choices=('tuned', 'plain'), default='tuned',
                         help="DLQR curve: R scaled to the compensated run's peak force, as in "
                              "the paper (tuned, default), or the set-up's R (plain)")
    history.add_argument('--plot', type=_plot_path, metavar='FILE.png|svg')
    history.add_argument('--csv', metavar='FILE')
    history.set_defaults(handler=_history)

    stability = sub.add_parser('map', parents=[common],
                               help='stability map: spectral radius over design x actual '
                                    'delay, with the delay margins')
    stability.add_argument('--design-delays', type=float, nargs=3,
                           default=experiments.MAP_DESIGN_DELAYS, metavar=('FROM', 'TO', 'N'),
                           help='design delays, s (default 0 0.04 41)')
    stability.add_argument('--actual-delays', type=float, nargs=3,
                           default=experiments.MAP_ACTUAL_DELAYS, metavar=('FROM', 'TO', 'N'),
                           help='actual delays, s (default 0 0.05 101)')
    stability.add_argument('--plot', type=_plot_path, metavar='FILE.png|svg')
    stability.add_argument('--csv', metavar='FILE')
    stability.set_defaults(handler=_map)


def _episode_options(parser):
    parser.add_argument('--design-delay', type=_seconds, metavar='S',
                        help='delay the controller compensates, s (default 0)')
    parser.add_argument('--delay', type=_seconds, metavar='S',
                        help='actual actuator delay, s (default: the design delay)')
    parser.add_argument('--no-control', action='store_true', help='uncontrolled building')
    parser.add_argument('--force-limit', type=_newtons, metavar='N',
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
        changes['Q'] = np.diag(args.q_diag)
    if args.r is not None:
        changes['R'] = weight_matrix('--r', args.r, setup.building.n_actuators)
    if getattr(args, 'delay', None) is not None:
        changes['delay'] = args.delay
    elif 'design_delay' in changes:
        changes['delay'] = changes['design_delay']
    setup = setup.with_changes(**changes)
    check_delays([setup.design_delay], setup.sample_period, '--design-delay')
    check_delays([setup.delay], setup.sample_period, '--delay')
    check_setup(setup)
    _warn_past_the_record(args, setup)
    return setup


def _warn_past_the_record(args, setup):
    """Say on stderr if the episode runs past the end of its record (the ground then rests)."""
    motion = load_record(setup.record)
    beyond = setup.duration - motion.duration
    if beyond > 1e-9 * setup.duration:
        print(f'delay-lqr {args.command}: warning: the episode ({setup.duration:g} s) runs '
              f'{beyond:.6g} s past the end of the record {motion.name!r} '
              f'({motion.duration:g} s): the ground is at rest for those {beyond:.6g} s',
              file=sys.stderr)


def _grid(setup, values, what):
    """Return the delays FROM, TO, N of a ``map`` axis, within the CLI's limits."""
    if values[2] > MAX_GRID:
        raise CliError(f'{what}: expected at most {MAX_GRID} delays, got {values[2]:g}')
    delays = experiments.sweep_delays(*values, what=what)
    check_delays(delays, setup.sample_period, what)
    return delays


def _design(setup, method):
    return design_gain(setup.building, setup.sample_period, setup.Q, setup.R,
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
    """Format peaks as the per-story table printed by ``simulate`` and ``run``.

    ``peaks`` as :func:`peaks_json`, with ``applied_force_N`` if the force that
    reached the structure is known.
    """
    rows = ['story  drift [cm]  accel [cm/s^2]']
    for i, (x, a) in enumerate(zip(peaks['drift_cm'], peaks['accel_cm_s2']), start=1):
        rows.append(f'{i:5d}  {x:10.3f}  {a:14.1f}')
    applied = peaks.get('applied_force_N')
    rows.append(f'peak force: commanded {peaks["force_N"]:.0f} N'
                + ('' if applied is None else f', applied {applied:.0f} N')
                + f'; stable: {"yes" if peaks["stable"] else "no"}')
    return '\n'.join(rows)


def _with_applied(peaks, result, force_limit):
    """Add the peak force that reached the structure (after the force limit) to peaks."""
    applied = saturate(np.asarray(result.applied, dtype=float), force_limit)
    return {**peaks, 'applied_force_N': float(np.max(np.abs(applied))) if applied.size else 0.0}


def _ros_options(args):
    """Return the harness options of the ROS engine for the command line."""
    return {'log_level': 'info' if args.verbose else 'warn'}


@contextlib.contextmanager
def _episode_bar(args, setup):
    """Give the ROS engine's options with a progress bar of the episode's samples."""
    with _progress_bar(args, setup.n_samples, 'episode') as bar:
        def progress(sample):
            bar.update(sample - bar.n)

        yield {**_ros_options(args), 'progress': progress}


def _simulate(args, setup):
    if args.engine == 'ros':
        with _episode_bar(args, setup) as options:
            result = episode_run(setup, not args.no_control, args.method, 'ros', **options)
    else:
        result = episode_run(setup, not args.no_control, args.method, 'core')
    peaks = _with_applied(peaks_json(result.peaks()), result, setup.force_limit)
    return peaks if args.json else peak_table(peaks)


def _run(args, setup):
    output_dir = _output_dir(args.output_dir) if args.output_dir else ''
    with _episode_bar(args, setup) as options:
        result = episode_run(setup, not args.no_control, args.method, 'ros',
                             output_dir=output_dir, **options)
    output = {**_with_applied(peaks_json(result.peaks()), result, setup.force_limit),
              'samples': result.samples, 'reason': result.reason,
              'saturated_samples': result.saturated_samples,
              'dropped': getattr(result, 'dropped', {})}
    if output_dir:
        output['output_dir'] = output_dir
    if args.json:
        return output
    limit = (f'force limit {setup.force_limit:g} N reached in {result.saturated_samples} '
             'samples' if setup.force_limit else 'no force limit')
    dropped = '; '.join(
        f'{node} {topic} {reason} x{count}' for node, topics in output['dropped'].items()
        for topic, reasons in topics.items() for reason, count in reasons.items())
    lines = [peak_table(output), f'{result.samples} samples ({result.reason}), '
             f'{limit}; dropped messages: {dropped or "none"}']
    if output_dir:
        lines.append(f'recorded in {output_dir}: summary.json, histories.csv, bag')
    return '\n'.join(lines)


def _output_dir(path):
    """Return --output-dir as an absolute path, created if missing; CliError if it cannot be."""
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        raise CliError(f'--output-dir {path}: cannot create the directory '
                       f'({exc.strerror})') from exc
    if not os.access(path, os.W_OK):
        raise CliError(f'--output-dir {path}: the directory is not writable')
    return os.path.abspath(path)


def _deviation(ours, paper):
    """Return (ours - paper) / paper in percent, or None without a paper value."""
    return None if paper is None else 100.0 * (ours - paper) / paper


def _table_json(rows):
    result = []
    for row in rows:
        result.append({
            'case': row.case, 'design_delay_s': row.design_delay, 'delay_s': row.delay,
            'r': None if row.r is None else np.asarray(row.r).tolist(),
            'peaks': peaks_json(row.peaks), 'paper': row.paper})
    return result


def _table_csv_rows(table):
    header = ['case', 'design_delay_s', 'delay_s', 'story', 'drift_cm', 'paper_drift_cm',
              'drift_dev_pct', 'accel_cm_s2', 'paper_accel_cm_s2', 'accel_dev_pct', 'force_N',
              'paper_force_N', 'force_dev_pct', 'stable']
    rows = []
    for row in table:
        ours, paper = row['peaks'], row['paper']
        force_dev = _deviation(ours['force_N'], paper['force_N'])
        for i, (x, a) in enumerate(zip(ours['drift_cm'], ours['accel_cm_s2'])):
            px, pa = paper['drift_cm'][i], paper['accel_cm_s2'][i]
            rows.append([row['case'], row['design_delay_s'], row['delay_s'], i + 1,
                         x, px, _deviation(x, px), a, pa, _deviation(a, pa), ours['force_N'],
                         paper['force_N'], force_dev, ours['stable']])
    return header, rows


def _number(value, spec):
    """Format a number, or '-' in the same width for a missing one."""
    return format(value, spec) if value is not None else '-'.rjust(len(format(0.0, spec)))


def _table_text(table, record):
    lines = ["Table 1: peak responses, ours beside the paper's (dev = ours / paper - 1); "
             f'record {record}',
             f'{"case":15s} {"design":>6s} {"delay":>6s} {"story":>5s}  {"drift [cm]":^22s}  '
             f'{"accel [cm/s^2]":^22s}  {"force [N]":^22s}',
             f'{"":15s} {"[s]":>6s} {"[s]":>6s} {"":5s}  ' + '  '.join(
                 [f'{"ours":>7s} {"paper":>6s} {"dev":>7s}'] * 3)]
    for row in table:
        ours, paper = row['peaks'], row['paper']
        for i, (x, a) in enumerate(zip(ours['drift_cm'], ours['accel_cm_s2'])):
            px, pa = paper['drift_cm'][i], paper['accel_cm_s2'][i]
            head = (f'{row["case"]:15s} {_number(row["design_delay_s"], "6.3f")} '
                    f'{row["delay_s"]:6.3f}' if i == 0 else f'{"":29s}')
            cells = [f'{x:7.3f} {px:6.2f} {_number(_deviation(x, px), "+6.1f")}%',
                     f'{a:7.1f} {pa:6.0f} {_number(_deviation(a, pa), "+6.1f")}%']
            if i == 0 and ours['force_N']:
                cells.append(f'{ours["force_N"]:7.0f} {_number(paper["force_N"], "6.0f")} '
                             f'{_number(_deviation(ours["force_N"], paper["force_N"]), "+6.1f")}%')
            lines.append(f'{head:29s} {i + 1:5d}  ' + '  '.join(cells))
    star = table[-1]
    if star['r'] is not None:
        lines.append(f'{star["case"]}: R = {np.array2string(np.squeeze(star["r"]), precision=6)} '
                     f'(peak force equal to that of {experiments.DLQR_STAR_TARGET})')
    return '\n'.join(lines)


def _write_csv(path, header, rows):
    """Write a CSV file whole or not at all; an unwritable path is a CliError naming it."""
    partial = f'{path}.partial'
    try:
        with open(partial, 'w', newline='') as stream:
            writer = csv.writer(stream)
            writer.writerow(header)
            writer.writerows(['' if v is None else v for v in row] for row in rows)
        os.replace(partial, path)
    except OSError as exc:
        raise CliError(f'--csv {path}: cannot write the file ({exc.strerror})') from exc
    finally:
        if os.path.exists(partial):
            os.remove(partial)


def _written(args, text):
    """Append the names of the files written to a text output."""
    names = [str(getattr(args, option)) for option in ('csv', 'plot')
             if getattr(args, option, None)]
    return '\n'.join([text] + [f'wrote {name}' for name in names])


def _table(args, setup):
    options = _ros_options(args) if args.engine == 'ros' else {}
    with _progress_bar(args, experiments.TABLE1_STEPS, 'Table 1') as bar:
        rows = experiments.table1(setup, args.engine, args.method, bar.update, **options)
    table = _table_json(rows)
    if args.csv:
        _write_csv(args.csv, *_table_csv_rows(table))
    return table if args.json else _written(args, _table_text(table, setup.record))


def _progress_bar(args, total, what):
    """Return a tqdm bar on stderr, shown on a terminal once PROGRESS_AFTER has passed."""
    from tqdm import tqdm
    return tqdm(total=total, desc=what, unit='step', file=sys.stderr, leave=False,
                delay=PROGRESS_AFTER, disable=args.json or not sys.stderr.isatty())


def _sweep(args, setup):
    matched = args.design == 'matched'
    start, stop, count = experiments.MATCHED_SWEEP if matched else experiments.FIXED_SWEEP
    delays = experiments.sweep_delays(
        start if args.start is None else args.start, stop if args.stop is None else args.stop,
        count if args.count is None else args.count, args.fractional, setup.sample_period,
        what='--from/--to/--count/--fractional')
    check_delays(delays, setup.sample_period, '--to')
    with _progress_bar(args, setup.n_samples + len(delays), 'sweep') as bar:
        runs = experiments.delay_sweep(setup, delays, matched, args.method, bar.update)
    rows = [{'delay_s': float(x), 'peaks': peaks_json(p)} for x, p in zip(delays, runs)]
    if args.csv:
        _write_csv(args.csv, *_sweep_csv_rows(rows))
    if args.plot:
        from .plots import plot_sweep
        if matched:
            fractional = (f', m\u0304 = {args.fractional:g} s (λ = lT - {args.fractional:g} s)'
                          if args.fractional else ', m\u0304 = 0 (λ = lT)')
            extra = {'references': experiments.reference_peaks(setup, args.method),
                     'title': 'compensated, design delay = actual delay' + fractional}
        else:
            extra = {'margin': experiments.design_margin(setup, args.method),
                     'title': f'controller designed for {setup.design_delay:g} s delay'}
        _plot(plot_sweep, delays, runs, args.plot, matched, **extra)
    return rows if args.json else _written(args, _sweep_text(rows))


def _plot(draw, *arguments, **options):
    """Draw a picture; a file that cannot be written is a CliError."""
    from .plots import PlotError
    try:
        draw(*arguments, **options)
    except PlotError as exc:
        raise CliError(f'--plot {exc}') from exc


def _story_columns(prefix, unit, count):
    return [f'{prefix}_{i + 1}_{unit}' for i in range(count)]


def _sweep_csv_rows(rows):
    n = len(rows[0]['peaks']['drift_cm'])
    header = (['delay_s'] + _story_columns('drift', 'cm', n)
              + _story_columns('accel', 'cm_s2', n) + ['force_N', 'stable'])
    return header, [[row['delay_s'], *row['peaks']['drift_cm'], *row['peaks']['accel_cm_s2'],
                     row['peaks']['force_N'], row['peaks']['stable']] for row in rows]


def _sweep_text(rows):
    n = len(rows[0]['peaks']['drift_cm'])
    lines = [f'{"delay [s]":>9s}  ' + ' '.join(f'{f"drift {i + 1}":>8s}' for i in range(n))
             + '  ' + ' '.join(f'{f"accel {i + 1}":>9s}' for i in range(n))
             + f'  {"force [N]":>10s}  stable',
             f'{"":9s}  ' + ' '.join(f'{"[cm]":>8s}' for _ in range(n)) + '  '
             + ' '.join(f'{"[cm/s^2]":>9s}' for _ in range(n))]
    for row in rows:
        peaks = row['peaks']
        lines.append(f'{row["delay_s"]:9.4f}  ' + ' '.join(f'{v:8.3f}' for v in peaks['drift_cm'])
                     + '  ' + ' '.join(f'{v:9.1f}' for v in peaks['accel_cm_s2'])
                     + f'  {peaks["force_N"]:10.0f}  {"yes" if peaks["stable"] else "no"}')
    return '\n'.join(lines)


def _history(args, setup):
    with _progress_bar(args, experiments.HISTORY_STEPS, 'Figure 5') as bar:
        runs = experiments.time_histories(setup, args.delay, args.dlqr == 'tuned', args.method,
                                          bar.update)
    story = min(3, setup.building.n)
    if args.csv:
        header, columns = ['time_s'], [runs[0][2].time]
        for name, _, run in runs:
            header += [f'{name}_drift_{story}_cm', f'{name}_accel_{story}_cm_s2']
            header += [f'{name}_force_{j + 1}_N' for j in range(setup.building.n_actuators)]
            columns += [100 * run.drift[:, story - 1], 100 * run.accel[:, story - 1],
                        *run.command.T]
        _write_csv(args.csv, header, np.column_stack(columns).tolist())
    if args.plot:
        from .plots import plot_histories
        _plot(plot_histories, runs, args.plot, story=story)
    summary = [{'case': name, 'label': label, 'peaks': peaks_json(run.peaks())}
               for name, label, run in runs]
    if args.json:
        return summary
    lines = [f'{"case":52s} {f"drift {story} [cm]":>12s} {f"accel {story} [cm/s^2]":>16s} '
             f'{"force [N]":>10s}']
    for row in summary:
        peaks = row['peaks']
        lines.append(f'{row["label"]:52s} {peaks["drift_cm"][story - 1]:12.3f} '
                     f'{peaks["accel_cm_s2"][story - 1]:16.1f} {peaks["force_N"]:10.0f}')
    return _written(args, '\n'.join(lines))


def _map(args, setup):
    designs = _grid(setup, args.design_delays, '--design-delays')
    actuals = _grid(setup, args.actual_delays, '--actual-delays')
    with _progress_bar(args, 2 * len(designs), 'map') as bar:
        radius, margin = experiments.stability_map(setup, designs, actuals, args.method,
                                                   bar.update)
    if args.csv:
        _write_csv(args.csv, ['design_delay_s', 'actual_delay_s', 'spectral_radius',
                              'margin_s'],
                   [[d, x, radius[i, j], margin[i]] for i, d in enumerate(designs)
                    for j, x in enumerate(actuals)])
    if args.plot:
        from .plots import plot_stability_map
        _plot(plot_stability_map, designs, actuals, radius, margin, args.plot,
              title='closed-loop stability: design delay x actual delay')
    if args.json:
        return {'design_delays_s': designs.tolist(), 'actual_delays_s': actuals.tolist(),
                'spectral_radius': radius.tolist(),
                'margin_s': [m if math.isfinite(m) else None for m in margin]}
    lines = [f'{"design [s]":>10s}  {"margin [s]":>10s}  stable actual delays of the grid [s] '
             '(each run of neighbouring stable grid points)']
    for d, m, rho in zip(designs, margin, radius):
        lines.append(f'{d:10.4f}  {m:10.6f}  {_stable_intervals(actuals, rho < 1.0)}')
    return _written(args, '\n'.join(lines))


def _stable_intervals(delays, stable):
    """Return the runs of stable grid delays as 'a .. b, c .. d' ('none' if there are none)."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], stable.astype(int), [0]])))
    runs = [(delays[start], delays[stop - 1]) for start, stop in zip(edges[::2], edges[1::2])]
    return ', '.join(f'{a:.4f} .. {b:.4f}' for a, b in runs) or 'none'


def main(argv=None):
    """Run ``delay-lqr``; return the exit code.

    0 on success; 2, with one line on stderr, for arguments that cannot be
    carried out (argparse's usage errors included) and for an episode that
    failed (a ROS 2 peer that timed out).  Numerical warnings are not printed:
    a result that is not finite is an error of its own.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with warnings.catch_warnings(), np.errstate(all='ignore'):
            warnings.simplefilter('ignore', RuntimeWarning)
            setup = setup_from_args(args)
            output = args.handler(args, setup)
    except (CliError, ValueError, TimeoutError) as exc:
        print(f'delay-lqr {args.command}: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # Files are written whole once a command is done, so none is left half-written.
        print(f'delay-lqr {args.command}: interrupted; no results written', file=sys.stderr)
        return INTERRUPTED
    print(json.dumps(output) if args.json else output)
    return 0


if __name__ == '__main__':
    sys.exit(main())
