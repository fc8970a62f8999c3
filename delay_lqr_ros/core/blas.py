"""BLAS and LAPACK on one thread, for the package's small matrices.

The matrices here are small (at most 2n + l r, a few hundred), so OpenBLAS's
threads only cost: on a busy two-core machine they make an eigenvalue
problem or a gain synthesis 7 to 90 times slower, and after a threaded call
(even an ``expm`` of 9 x 9) a worker spins for about 0.1 s on the core that
a running episode needs.

threadpoolctl's ``threadpool_limits`` reads the process's loaded libraries
each time (1.3-3 ms, more than the ``expm`` it guards, and 60 % of a core in
a storm of 200 parameter requests a second, each checked in such a block), so
the libraries are found once, by a ``ThreadpoolController`` made at the first
block (numpy's and scipy's OpenBLAS, both imported here first; a BLAS loaded
later is not limited), and each block sets and restores their limits through
it (about 30 us).  A block inside another one does nothing: the outermost
block sets the limit, and restores the previous one when the last block open
ends.
"""

import contextlib
import threading

import numpy  # noqa: F401  (its BLAS, loaded before the controller looks)
import scipy.linalg  # noqa: F401  (scipy's BLAS and LAPACK, likewise)
from threadpoolctl import ThreadpoolController

_lock = threading.Lock()
_open = 0
_limits = None
_controller = None


@contextlib.contextmanager
def blas_single_threaded():
    """Return a context in which BLAS and LAPACK run on one thread.

    Returns
    -------
    context manager
        Use it as ``with blas_single_threaded(): ...``; the previous limits
        come back when the outermost such block open ends.
    """
    global _open, _limits, _controller
    with _lock:
        if not _open:
            if _controller is None:
                _controller = ThreadpoolController()
            _limits = _controller.limit(limits=1, user_api='blas')
        _open += 1
    try:
        yield
    finally:
        with _lock:
            _open -= 1
            if not _open:
                _limits.restore_original_limits()
                _limits = None
