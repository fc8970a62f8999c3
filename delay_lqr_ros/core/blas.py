"""BLAS and LAPACK on one thread, for the package's small matrices.

The matrices here are small (at most 2n + l r, a few hundred), so OpenBLAS's
threads only cost: on a busy two-core machine they make an eigenvalue
problem or a gain synthesis 7 to 90 times slower, and after a threaded call
(even an ``expm`` of 9 x 9) a worker spins for about 0.1 s on the core that
a running episode needs.
"""

from threadpoolctl import threadpool_limits


def blas_single_threaded() -> threadpool_limits:
    """Return a context in which BLAS and LAPACK run on one thread.

    Returns
    -------
    threadpoolctl.threadpool_limits
        Use it as ``with blas_single_threaded(): ...``; the previous limits
        come back at the end of the block.
    """
    return threadpool_limits(limits=1, user_api='blas')
