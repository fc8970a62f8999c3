"""Which force acts on the structure when: the force segments of a sample.

Every force carries a release instant, the instant it reaches the structure.
It acts from then on until a newer force is released; an older force released
after a newer one never acts.  A sample [kT, (k+1)T) is thus a sequence of
segments of constant force, which :class:`.discretization.SampleIntegrator`
integrates exactly.

:class:`ForceQueue` is the streaming form, for forces that come in release
order: the plant node (lockstep and real time) and the reference simulation.
:func:`acting_durations` is the vectorised form, for any release instants of
many cases at once (the batch); :func:`delay_window` gives the two commands a
sample sees under a constant delay.
"""

from collections import deque

import numpy as np

from .discretization import decompose_delay, seconds_to_ns


class ForceQueue:
    """Forces waiting for their release instant, in release order, and the one acting.

    Parameters
    ----------
    acting : array_like, shape (r,)
        Force [N] acting before the first release.
    resolution_ns : int
        Switch instants within a sample are rounded up to a multiple of it
        from the sample start (and to the sample end at most); 1 keeps them
        exact.

    Attributes
    ----------
    acting : array_like, shape (r,)
        The force acting after the last instant taken (it may be replaced,
        e.g. by a safe force).
    last_release : int or None
        Release instant [ns] of the last force taken.
    """

    def __init__(self, acting, resolution_ns: int = 1):
        self.acting = acting
        self.last_release = None
        self._pending = deque()
        self._resolution = int(resolution_ns)
        self._newest = None

    def __len__(self):
        return len(self._pending)

    def push(self, release_ns: int, force) -> None:
        """Queue ``force`` [N], released at ``release_ns`` [ns] (not before the last one)."""
        if self._newest is not None and release_ns < self._newest:
            raise ValueError(f'release_ns: {release_ns} ns is before the last force queued '
                             f'({self._newest} ns)')
        self._newest = release_ns
        self._pending.append((release_ns, force))

    def insert(self, release_ns: int, force) -> None:
        """Queue ``force`` [N] at its place in release order, wherever ``release_ns`` falls.

        For forces that may come out of order (a stray message between the forces of a
        loop): it acts from its release until the next force released after it.  A
        force released at the instant of one queued goes after it.  It must not be
        released before the forces already taken (the caller's stale check).
        """
        pending = self._pending
        if self._newest is None or release_ns >= self._newest:
            self.push(release_ns, force)
            return
        at = len(pending)
        while at and pending[at - 1][0] > release_ns:
            at -= 1
        pending.insert(at, (release_ns, force))

    def begin(self, start_ns: int):
        """Take the forces released by ``start_ns`` [ns]; return the force acting from it."""
        pending = self._pending
        while pending and pending[0][0] <= start_ns:
            self.last_release, self.acting = pending.popleft()
        return self.acting

    def segments(self, start_ns: int, end_ns: int) -> list[tuple[int, object]]:
        """Take the forces released before ``end_ns``; return the segments of the sample.

        Parameters
        ----------
        start_ns, end_ns : int
            The sample [start, end) [ns].

        Returns
        -------
        list of (int, array_like of shape (r,))
            (duration [ns], force [N]) in time order; the durations add up to
            end - start.  The last force goes on acting after the sample.
        """
        pending = self._pending
        force = self.begin(start_ns)
        segments = []
        offset, span, resolution = 0, end_ns - start_ns, self._resolution
        while pending and pending[0][0] < end_ns:
            self.last_release, following = pending.popleft()
            at = min(-(-(self.last_release - start_ns) // resolution) * resolution, span)
            segments.append((at - offset, force))
            offset, force = at, following
        segments.append((span - offset, force))
        self.acting = force
        return segments


def acting_durations(release_ns, period_ns: int, resolution_ns: int = 1) -> np.ndarray:
    """Return how long each of m forces acts within a sample.

    Parameters
    ----------
    release_ns : array_like of int, shape (..., m)
        Release instants [ns] of m forces, relative to the sample start, in
        the order the forces were issued (a later one is newer; instants
        need not be ordered: a force released after a newer one never acts).
    period_ns : int
        Sampling period T [ns].
    resolution_ns : int
        Release instants within the sample are rounded up to a multiple of
        it from the sample start, as :class:`ForceQueue` does; 1 keeps them
        exact.

    Returns
    -------
    ndarray of int, shape (..., m)
        Time [ns] each force acts within [0, T); the forces that act do so in
        index order.  They add up to T when the first force is released by
        the sample start (release_ns[..., 0] <= 0).
    """
    release = np.asarray(release_ns, dtype=np.int64)
    if resolution_ns != 1:
        release = -(-release // resolution_ns) * resolution_ns
    # Force i acts from its release until the first release of a newer force.
    newer = np.minimum.accumulate(release[..., ::-1], axis=-1)[..., ::-1]
    until = np.concatenate([newer[..., 1:], np.full(release.shape[:-1] + (1,), period_ns)],
                           axis=-1)
    start = np.clip(release, 0, period_ns)
    return np.maximum(np.clip(until, 0, period_ns) - start, 0)


def delay_window(delay_ns: int | np.ndarray,
                 period_ns: int) -> tuple[int | np.ndarray, np.ndarray]:
    """Return the commands that act within a sample under a constant delay.

    Command U(k) issued at kT is released at kT + lambda, so sample k sees
    U(k-l) acting from its start and U(k-l+1) released within it (or at its
    end, when lambda is a whole number of periods).

    Parameters
    ----------
    delay_ns : int or array_like of int, shape (C,)
        Delay lambda [ns], >= 0.
    period_ns : int
        T [ns].

    Returns
    -------
    l : int or ndarray of int, shape (C,)
        Whole periods, ceil(lambda / T).
    release_ns : ndarray of int, shape (2,) or (C, 2)
        Release instants of U(k-l) (in (-T, 0]) and U(k-l+1) (in (0, T])
        relative to the sample start.
    """
    delay = np.asarray(delay_ns, dtype=np.int64)
    l = -(-delay // period_ns)
    first = delay - l * period_ns
    release = np.stack([first, first + period_ns], axis=-1)
    return (int(l) if l.ndim == 0 else l), release


def delay_ns(actual_delay: float, sample_period: float) -> int:
    """Return a delay [s] in whole nanoseconds, after checking it (see ``decompose_delay``)."""
    decompose_delay(actual_delay, sample_period)
    return seconds_to_ns(actual_delay)
