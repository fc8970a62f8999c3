"""BLAS on one thread: nested blocks, and the limits restored by the outermost."""

import json
import os
import subprocess
import sys

SCRIPT = """
import json
import numpy  # noqa: F401 (loads OpenBLAS)
from threadpoolctl import threadpool_info, threadpool_limits
from delay_lqr_ros.core.blas import blas_single_threaded

def threads():
    return [i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas']

threadpool_limits(2, user_api='blas')
seen = [threads()]
with blas_single_threaded():
    with blas_single_threaded():
        seen.append(threads())
    seen.append(threads())
seen.append(threads())
print(json.dumps(seen))
"""


def test_nested_blocks_keep_one_thread_until_the_outermost_ends():
    # In a process of its own: the suite runs inside one block (conftest).
    run = subprocess.run([sys.executable, '-c', SCRIPT], capture_output=True, text=True,
                         env=dict(os.environ), timeout=120, check=True)
    before, inner, outer, after = json.loads(run.stdout)
    assert before and all(t == 2 for t in before)
    assert all(t == 1 for t in inner + outer)
    assert after == before


ADAPTIVE_SCRIPT = """
import json
from threadpoolctl import threadpool_info, threadpool_limits
from delay_lqr_ros.core.adaptive import adaptive_law
from delay_lqr_ros.core.adaptive_simulation import simulate_delay_profile
from delay_lqr_ros.core.config import load_setup
from delay_lqr_ros.core.delay_profile import DelayProfile
from delay_lqr_ros.core.ground_motion import episode_ground

def threads():
    return [i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas']

threadpool_limits(2, user_api='blas')
setup = load_setup()
T = setup.sample_period
law = adaptive_law(setup.building, T, setup.Q, setup.R, 0.02, 0.05)
seen, observe = [], law.observe

def observing(*args, **kwargs):
    seen.append(threads())
    return observe(*args, **kwargs)

law.observe = observing
ground = episode_ground(setup.record, setup.pga_g, 0.05, T)
simulate_delay_profile(setup.building, T, ground, law.design, DelayProfile.constant(0.02), law)
print(json.dumps([seen, threads()]))
"""


def test_the_adaptive_reference_simulation_runs_its_estimator_on_one_thread():
    # As the controller's estimator process does (estimator_worker): OpenBLAS's threads took
    # the second core for the window's small products, for no time back (docs/adaptive.md).
    run = subprocess.run([sys.executable, '-c', ADAPTIVE_SCRIPT], capture_output=True,
                         text=True, env=dict(os.environ), timeout=300, check=True)
    seen, after = json.loads(run.stdout)
    assert len(seen) == 25 and all(t == [1] * len(t) and t for t in seen)
    assert after and all(t == 2 for t in after)
