"""``delay-lqr simulate`` and ``run``: one episode, on the core or through the ROS 2 nodes.

``run`` writes the recorder's files with ``--output-dir`` (refusing another episode's without
``--overwrite``) and raises :class:`Unwritten` when a file cannot be written whole; in real
time it prints the timing.  Both draw the episode with ``--plot``.
"""

import contextlib
import dataclasses
import os
import sys

import numpy as np

from ..core.config import load_mode, load_node_parameters
from ..core.errors import DelayLqrError
from ..core.simulation import saturate
from ..experiments import episode_run
from ..nodes.plant.rate_check import STEAL_NOTED
from ..peaks_text import peak_table
from . import adaptive
from .common import CliError, peaks_json, plot, progress_bar, ros_options, sensing_of, written


REALTIME_PLANT_PARAMETERS = ('watchdog_timeout', 'watchdog_action', 'max_late_fraction')
"""The plant parameters of a ``--config`` file that ``run`` honours in real time."""

RUN_TIMEOUT = 60.0
"""Wall-clock limit [s] of a lockstep ``run``; a real-time one adds twice its duration."""


def _applied_force(result, force_limit):
    """Return the peak force that reached the structure (after max_force and the limit) [N]."""
    cap = getattr(result, 'max_force', np.inf)   # the nodes' capacity (none in the core)
    applied = saturate(np.clip(np.asarray(result.applied, dtype=float), -cap, cap), force_limit)
    return float(np.max(np.abs(applied))) if applied.size else 0.0


@contextlib.contextmanager
def _episode_bar(args, setup):
    """Give the ROS engine's options with a progress bar of the episode's samples."""
    with progress_bar(args, setup.n_samples, 'episode') as bar:
        def progress(sample):
            bar.update(sample - bar.n)

        yield {**ros_options(args), 'progress': progress}


def simulate(args, setup):
    """Run ``delay-lqr simulate``: one episode on the core or the ROS engine."""
    sensing = sensing_of(args)
    changing, delays = adaptive.wanted(args), None
    if args.csv and (args.engine == 'ros' or not changing):
        raise CliError('--csv: the delay history of the core engine, with --delay-profile or '
                       '--adaptive')
    if args.engine == 'ros':
        overrides = adaptive.node_overrides(args, setup, sensing) if changing else None
        with _episode_bar(args, setup) as options:
            result = episode_run(setup, not args.no_control, args.method, 'ros', sensing,
                                 overrides=overrides, remap=adaptive.node_remap(args, sensing),
                                 **options)
    elif changing:
        delays = adaptive.simulate_changing(args, setup, sensing)
        result = delays.result
        if args.csv:
            adaptive.write_history(args.csv, delays)
    else:
        result = episode_run(setup, not args.no_control, args.method, 'core', sensing)
    applied = _applied_force(result, setup.force_limit)
    # The ROS engine: the recorder's delay history (None: a fixed design).
    _plot_episode(args, setup, result,
                  delays if delays is not None else getattr(result, 'delays', None))
    if args.json:
        extra = {} if delays is None else {
            'switches': [dataclasses.asdict(s) for s in delays.switches],
            'refusals': [dataclasses.asdict(r) for r in delays.refusals]}
        return {**peaks_json(result.peaks()), 'applied_force_N': applied, **extra}
    lines = [peak_table(result.peaks(), applied)]
    if delays is not None:
        lines.append(adaptive.switches_text(delays))
    return written(args, '\n'.join(lines))


def _plot_episode(args, setup, result, delays=None):
    """Draw the episode to ``--plot``, if given, titled with what was run (and ``delays``)."""
    if not args.plot:
        return
    from ..plots import plot_episode
    control = ('no control' if args.no_control else
               f'design delay {1000 * setup.design_delay:g} ms, actual {1000 * setup.delay:g} ms')
    if delays is not None:
        control = adaptive.title(args, setup)
    limit = f', force limit {setup.force_limit:g} N' if setup.force_limit else ''
    # The force that acted: the nodes' record has it before the plant's force limit.
    applied = saturate(np.asarray(result.applied, dtype=float), setup.force_limit)
    plot(plot_episode, dataclasses.replace(result, applied=applied), args.plot,
         title=f'one episode: {control}{limit}\nrecord {setup.record} at {setup.pga_g:g} g',
         **({} if delays is None else {'delays': delays}))


class Unwritten(DelayLqrError):
    """A command that ran but could not write all its files: its output, and what is missing.

    Attributes
    ----------
    output : str or dict
        What the command prints (text, or the JSON object).
    """

    def __init__(self, message, output):
        super().__init__(message)
        self.output = output


def run(args, setup):
    """Run ``delay-lqr run``: the four nodes through the episode, their files written."""
    sensing = sensing_of(args)
    output_dir = _output_dir(args.output_dir, args.overwrite) if args.output_dir else ''
    mode = args.mode or load_mode(args.config)
    # Real time takes the episode's duration of wall time, besides the start-up.
    timeout = RUN_TIMEOUT + (2 * setup.duration if mode == 'realtime' else 0.0)
    # The file's real-time plant parameters apply in real time (the set-up has no room for them).
    plant = load_node_parameters(args.config, 'plant') if mode == 'realtime' else {}
    overrides = {'plant': {name: plant[name] for name in REALTIME_PLANT_PARAMETERS
                           if name in plant}, 'recorder': {'overwrite': args.overwrite}}
    if adaptive.wanted(args):
        overrides.update(adaptive.node_overrides(args, setup, sensing))
    with _episode_bar(args, setup) as options:
        result = episode_run(setup, not args.no_control, args.method, 'ros', sensing,
                             output_dir=output_dir, mode=mode, timeout=timeout,
                             overrides=overrides, remap=adaptive.node_remap(args, sensing),
                             **options)
    applied = _applied_force(result, setup.force_limit)
    output = {**peaks_json(result.peaks()), 'applied_force_N': applied,
              'samples': result.samples, 'reason': result.reason,
              'saturated_samples': result.saturated_samples,
              'dropped': getattr(result, 'dropped', {}), 'mode': mode}
    if result.realtime is not None:
        output['realtime'] = result.realtime
    if result.reason == 'overrun':
        # The peaks are those of the samples run; say so even under --json.
        print(f'delay-lqr run: warning: the episode ended with overrun after {result.samples} '
              f'of {setup.n_samples} samples: this machine did not keep T = '
              f"{setup.sample_period:g} s (see the plant's log, docs/realtime.md)",
              file=sys.stderr)
    if output_dir:
        output.update(output_dir=output_dir, files=result.files, unwritten=result.unwritten)
    _plot_episode(args, setup, result, result.delays)
    unwritten = output_dir and result.unwritten and (
        f'{output_dir}: not written: ' + '; '.join(
            f'{name} ({reason})' for name, reason in result.unwritten.items())
        + f"; written whole: {', '.join(result.files) or 'nothing'}")
    if args.json:
        if unwritten:
            raise Unwritten(unwritten, output)
        return output
    limit = (f'force limit {setup.force_limit:g} N reached in {result.saturated_samples} '
             'samples' if setup.force_limit else 'no force limit')
    dropped = '; '.join(
        f'{node} {topic} {reason} x{count}' for node, topics in output['dropped'].items()
        for topic, reasons in topics.items() for reason, count in reasons.items())
    lines = [peak_table(result.peaks(), applied), f'{result.samples} samples ({result.reason}), '
             f'{limit}; dropped messages: {dropped or "none"}']
    if result.realtime is not None:
        lines.append(_timing_line(result.realtime, result.samples))
    if output_dir:
        lines.append(f"recorded in {output_dir}: {', '.join(result.files) or 'nothing'}")
    if unwritten:
        raise Unwritten(unwritten, written(args, '\n'.join(lines)))
    return written(args, '\n'.join(lines))


def _timing_line(report, samples):
    """Return the timing of a real-time episode in one line (late samples, ticks, jitter)."""
    jitter = report.get('period_jitter_s', {}).get('p99_s')
    shown = 'n/a' if jitter is None else f'{1000 * jitter:.3f} ms'
    line = (f"real time: {report.get('late_samples', 0)} of {samples} samples late, "
            f"{report.get('missed_ticks', 0)} missed ticks, p99 period jitter {shown}")
    check = report.get('rate_check')
    if check:
        line += (f"; the rate check before it found T >= {1000 * check['safe_period_s']:g} ms "
                 'safe for the plant alone')
        steal = check.get('steal_fraction')
        if steal is not None and steal >= STEAL_NOTED:
            line += (f', with {100 * steal:.0f} % of the CPU time taken by this virtual '
                     "machine's host (steal)")
    return line


def _output_dir(path, overwrite):
    """Return --output-dir as an absolute path, created if missing.

    CliError if it cannot be, or if it holds an episode's result and not ``overwrite``
    (with it, the result is removed here, before any node starts).
    """
    from ..nodes.recorder.files import prepare_output_dir, ResultExists
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        raise CliError(f'--output-dir {path}: cannot create the directory '
                       f'({exc.strerror})') from exc
    if not os.access(path, os.W_OK):
        raise CliError(f'--output-dir {path}: the directory is not writable')
    try:
        prepare_output_dir(path, overwrite)
    except ResultExists as exc:
        raise CliError(f'--output-dir {path} holds the result of an episode '
                       f"({', '.join(exc.found)}): choose another directory, or add "
                       '--overwrite to replace it') from None
    except OSError as exc:
        raise CliError(f'--output-dir {path}: cannot remove the result there '
                       f'({exc.strerror or exc})') from None
    return os.path.abspath(path)
