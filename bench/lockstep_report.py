"""The tables of ``bench_lockstep.py``: rates, ratios, targets, instructions per sample."""

import itertools

import numpy as np

from lockstep_loops import INSTRUCTION_SAMPLES


def stack_name(wire_format, wires):
    """Return the stack's name in the tables: 'stack', or 'stack <wire>' with two formats."""
    return 'stack' if len(wires) == 1 else f'stack {wire_format}'


def percent(rate, ref):
    """Return ``rate`` as a percentage of ``ref`` for the table ('-' where undefined)."""
    return '-' if not ref or np.isnan(rate) else f'{100 * rate / ref:.0f} %'


def print_table(runs, best, rounds, wires=('fast',)):
    """Print the table of the best rates and the targets of the issue.

    ``rounds[run]`` holds the rate of each round of a run (NaN where it failed): the targets
    also give the median and the range of the stack's ratio to loop (a) round by round.  The
    targets are those of the stack with the first of ``wires``; with a second, the last lines
    compare the stack's rate with each.
    """
    def reference(loop, processes, sim_time, wire_format=wires[0]):
        """Return the fastest correct run of a loop (of the stack: with a wire format)."""
        candidates = [r for r in runs if r[1:3] == (loop, processes) and best[r].ok
                      and (loop == 'b' or r[4] == sim_time)
                      and (loop != 'stack' or r[5] == wire_format)]
        return max(candidates, key=lambda r: best[r].rate, default=None)

    def rate_of(run):
        return best[run].rate if run else None

    ref_b = rate_of(reference('b', 1, False))
    width = max(22, *(len(run[0]) for run in runs))
    print(f'{"configuration":{width}s} {"procs":>5s} {"executor":>8s} {"samples/s":>9s} '
          f'{"us/sample":>9s} {"% of (a)":>8s} {"% of (b)":>8s}  check')
    for run in runs:
        name, loop, processes, kind, sim_time, _ = run
        outcome = best[run]
        ok_rate = outcome.rate if outcome.ok else float('nan')
        if outcome.ok:
            rate, per = f'{outcome.rate:,.0f}', f'{1e6 / outcome.rate:.0f}'
        else:
            rate = '-' if np.isnan(outcome.rate) else f'({outcome.rate:,.0f})'
            per = '-'
        ref_a = rate_of(reference('a', processes, sim_time)) if loop != 'b' else None
        print(f'{name:{width}s} {processes:5d} {kind:>8s} {rate:>9s} {per:>9s} '
              f'{percent(ok_rate, ref_a):>8s} {percent(ok_rate, ref_b):>8s}  {outcome.check}')
    refs = [(f'(a) {processes} process(es), {"sim time" if sim_time else "wall clock"}',
             reference('a', processes, sim_time))
            for processes in (1, 4) for sim_time in (False, True)] + [
                ('(b)', reference('b', 1, False))]
    print('% of (a): of the fastest correct loop (a) with the same processes and clock; '
          '% of (b): of the fastest correct loop (b), one process; (rate): until the run '
          'stopped.  Fastest correct executor: '
          + ', '.join(f'{label} {run[3]}' for label, run in refs if run) + '.')
    for sim_time in (False, True):
        best_stack, best_a = reference('stack', 1, sim_time), reference('a', 1, sim_time)
        stack, ref_a = rate_of(best_stack), rate_of(best_a)
        if not stack or not ref_a or not ref_b:
            continue
        by_round = by_rounds(rounds[best_stack], rounds[best_a])
        print(f"targets, one process, {'sim time' if sim_time else 'wall clock'}: stack "
              f'{100 * stack / ref_a:.0f} % of (a) (target >= 75 %: '
              f"{'met' if stack >= 0.75 * ref_a else 'MISSED'}{by_round}), "
              f'{100 * stack / ref_b:.0f} % of (b) (target >= 45 %: '
              f"{'met' if stack >= 0.45 * ref_b else 'MISSED'})")
    for processes, sim_time in itertools.product((1, 4), (False, True)):
        first = reference('stack', processes, sim_time)
        for wire_format in wires[1:]:
            other = reference('stack', processes, sim_time, wire_format)
            if first and other:
                print(f"wire, {processes} process(es), {'sim time' if sim_time else 'wall clock'}"
                      f': stack {wires[0]} {100 * rate_of(first) / rate_of(other):.0f} % of '
                      f'stack {wire_format}{by_rounds(rounds[first], rounds[other])}')


def by_rounds(rates, references):
    """Return '; round by round <median> % median, <min>-<max> %' of rates / references."""
    paired = np.array(rates) / np.array(references)
    paired = 100 * paired[np.isfinite(paired)]
    return (f'; round by round {np.median(paired):.0f} % median, '
            f'{paired.min():.0f}-{paired.max():.0f} %' if paired.size else '')


def print_instructions(counts, kind, loops, wires):
    """Print callgrind's instructions per sample of the one-process stack and loop (a).

    ``counts`` and ``loops`` as ``lockstep_processes.count_all``'s; ``wires`` the stack's
    wire formats (see ``--wire``).
    """
    short, long = INSTRUCTION_SAMPLES
    print(f'instructions per sample counted by callgrind, one process, {kind} executor: '
          f'(count of {long} samples - count of {short}) / {long - short}, the spin only')
    print(f'{"configuration":22s} {"instructions/sample":>19s} {"(a) / stack":>11s}  check')
    for sim_time in (False, True):
        clock = 'sim time' if sim_time else 'wall clock'
        rows = {}
        for loop in loops:
            (first, check), (second, check_second) = (
                counts[(loop, sim_time, samples)] for samples in INSTRUCTION_SAMPLES)
            if first is None or second is None:
                rows[loop] = None, check if first is None else check_second
            else:
                rows[loop] = (second - first) / (long - short), 'ok'
        a = rows[('a', 'fast')][0]
        for loop in loops:
            value, check = rows[loop]
            shown = '' if loop[0] == 'a' else (
                f'{100 * a / value:.0f} %' if value and a else '-')
            name = 'loop (a)' if loop[0] == 'a' else stack_name(loop[1], wires)
            value = '-' if value is None else f'{value:,.0f}'
            print(f'{name + ", " + clock:22s} {value:>19s} {shown:>11s}  {check}')
