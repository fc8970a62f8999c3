"""Run a command while CPU-bound processes keep every core busy, then stop them by PID.

The test suite must hold on a loaded machine; this is how to check it::

    python bench/under_load.py --hogs 2 --repeat 3 -- python -m pytest test -q

Each hog is a separate Python process spinning in a loop. They are started before the first
run and killed (by PID, then waited for) after the last one, also on Ctrl-C or failure. Prints
one line per run (exit status, duration) and exits with the number of failed runs (0 = all
passed).
"""

import argparse
import multiprocessing
import os
import subprocess
import sys
import time


def _spin():
    while True:
        pass


def main(argv=None):
    """Parse the arguments, start the hogs, run the command, stop the hogs."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--hogs', type=int, default=os.cpu_count() or 2,
                        help='CPU-bound processes to start (default: one per core)')
    parser.add_argument('--repeat', type=int, default=1, help='runs of the command')
    parser.add_argument('command', nargs=argparse.REMAINDER,
                        help='the command to run, after --')
    args = parser.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ['--'] else args.command
    if not command:
        parser.error('give the command to run after --')
    if args.hogs < 0 or args.repeat < 1:
        parser.error('--hogs must be >= 0 and --repeat >= 1')

    hogs = [multiprocessing.Process(target=_spin, daemon=True) for _ in range(args.hogs)]
    for hog in hogs:
        hog.start()
    print('under_load: {} hogs, PIDs {}'.format(len(hogs), [hog.pid for hog in hogs]),
          flush=True)
    failed = 0
    try:
        for run in range(1, args.repeat + 1):
            started = time.monotonic()
            status = subprocess.call(command)
            failed += status != 0
            print('under_load: run {}/{}: exit status {} in {:.0f} s (load average {:.1f})'.format(
                run, args.repeat, status, time.monotonic() - started, os.getloadavg()[0]),
                flush=True)
    finally:
        for hog in hogs:
            hog.kill()
        for hog in hogs:
            hog.join()
    print('under_load: {} of {} runs failed'.format(failed, args.repeat))
    return failed


if __name__ == '__main__':
    sys.exit(main())
