"""The share of a real-time node's time its parameter changes may take: the loop comes first.

A node handles a set-parameters request on the executor that runs its loop: the pre-set,
validating and post-set callbacks of :class:`.parameters.ParameterSet` convert and check every
value, and the controller's check designs a gain.  A storm of 200 requests a second, valid or
not, took the loop's thread for long stretches (issue 23: 30 watchdog trips, commands 2 s late).
:class:`CheckBudget` is a token bucket of that time: the wall time from the pre-set callback to
the end of the validation (and of the post-set callback, where a change is applied) is taken
from the bucket, which refills at :data:`SHARE` of the wall time up to :data:`BURST`; while it
is empty a request is refused in the pre-set callback, with the time to wait, before anything
costly: it costs the loop only rclpy's own handling of the request.  It refuses only while the
node takes part in an episode (lockstep or real time), from its start-up handshake on: with no
loop running, a change waits for nothing.
"""

import time

SHARE = 0.05
"""Share of the wall time a real-time node's parameter changes may take in the long run."""
BURST = 0.025
"""Time [s] a real-time node may spend on changes at once (a ``ros2 param load``)."""


class CheckBudget:
    """A token bucket of check time (see the module's docstring).

    Parameters
    ----------
    share : float
        Refill rate: seconds of check time per second of wall time.
    burst : float
        Capacity [s]; the bucket starts full.
    applies : callable, optional
        ``applies()`` is False while no loop runs (no episode): then nothing is refused.
        Default: always.
    clock : callable, optional
        Monotonic time [s] (default ``time.monotonic``).
    """

    def __init__(self, share=SHARE, burst=BURST, applies=lambda: True, clock=time.monotonic):
        self.share, self.burst, self._clock = share, burst, clock
        self._applies = applies
        self._level = burst
        self._at = clock()
        self.refused = 0
        """Changes refused so far because the bucket was empty."""

    def _refill(self):
        now = self._clock()
        self._level = min(self.burst, self._level + self.share * (now - self._at))
        self._at = now

    def refusal(self):
        """Return why a request may not be handled now ('' if it may), counting a refusal."""
        self._refill()
        if self._level > 0 or not self._applies():
            return ''
        self.refused += 1
        wait = -self._level / self.share
        return (f'not handled: parameter changes have taken their {self.share:.0%} share of '
                f'the time (the real-time loop comes first); try again in {1e3 * wait:.0f} ms')

    def charge(self, seconds):
        """Take the time [s] a request's handling took from the bucket (it may go below empty).

        Nothing is taken while no loop runs: that time was free, and the loop starts with a
        full bucket (charged, a storm at start-up left the bucket 2 s below empty when the
        episode began, and every change was refused for the next 40 s).
        """
        if not self._applies():
            return
        self._refill()
        self._level -= seconds
