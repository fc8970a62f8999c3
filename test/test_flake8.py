"""The code follows the ROS 2 Python style (flake8 configuration in setup.cfg)."""

from pathlib import Path
import re
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]
CHECKED = ('delay_lqr_ros', 'test', 'bench', 'setup.py')
# The style checks beyond pycodestyle/pyflakes come from these plugins (the 'test' extra).
PLUGINS = ('flake8-quotes', 'flake8-docstrings')
PROBLEM = re.compile(r'^\S+\.py:\d+:\d+: [A-Z]+\d+ ', re.MULTILINE)


def run_flake8(*args):
    return subprocess.run(
        [sys.executable, '-m', 'flake8', '--config', str(ROOT / 'setup.cfg'), *args],
        cwd=ROOT, capture_output=True, text=True, timeout=300)


def test_flake8_plugins_are_active():
    version = run_flake8('--version')
    assert version.returncode == 0, version.stderr
    missing = [plugin for plugin in PLUGINS if plugin not in version.stdout]
    assert not missing, (
        "flake8 runs without {} (install the test extra: pip install '.[kilted,test]'); "
        'flake8 --version says: {}'.format(', '.join(missing), version.stdout.strip()))


def test_flake8_finds_no_errors():
    paths = [name for name in CHECKED if (ROOT / name).exists()]
    result = run_flake8(*paths)
    report = result.stdout + result.stderr
    print(report)
    returncode = result.returncode
    assert returncode == 0, 'flake8 found {} problem(s) in {}:\n{}'.format(
        len(PROBLEM.findall(result.stdout)), ' '.join(paths), report)
