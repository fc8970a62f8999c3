"""The delay estimator's bank of predictors in use: what it takes, when it restarts, its answer.

:class:`.delay_estimation.DelayEstimator` runs a sliding window and, with a ``memory``, this
:class:`BankSearch` over a :class:`.delay_bank.PredictorBank` of the candidates of the whole
periods within :data:`BANK_SPAN` of its centre's (docs/adaptive.md, item 7).
"""

import math

import numpy as np

from .delay_bank import PredictorBank
from .delay_cost_minimum import CostMinimum
from .discretization import decompose_delay


BANK_SPAN = 10
"""Whole periods the bank's candidates reach on either side of its centre."""
RESTART_DISTANCE = 4.0
"""Standard errors between two minima that say the delay changed (the bank restarts; a
measurement held is replaced)."""


class BankSearch:
    """The bank of an estimator on the grid T / M up to ``top`` steps, and its cost's minimum.

    Parameters
    ----------
    building : ShearBuilding
    sample_period : float
        T [s].
    resolution : int
        M.
    top : int
        The largest candidate, in grid steps.
    initial_delay : float
        The bank's first centre [s].
    accel_noise, ground_noise : float
        Rms noise [m/s^2] of a floor accelerometer and of the ground's.
    memory : float
        Forgetting time [s] of the costs, > 0.
    """

    def __init__(self, building, sample_period: float, resolution: int, top: int,
                 initial_delay: float, accel_noise: float, ground_noise: float, memory: float):
        self._T, self._M, self._top = sample_period, resolution, top
        self.bank = PredictorBank(building, sample_period, resolution, top, accel_noise,
                                  ground_noise)
        self.bank.place(self._band(round(initial_delay / sample_period * resolution)))
        self._minimum = CostMinimum(sample_period, resolution, top, 1.0)
        self._forgetting = math.exp(-sample_period / memory)
        self._ground = 0.0   # the ground the bank last used (held while missing)
        self._ground_missing = 0
        self._restart_at = None   # the sample at which an unknown command has acted

    def take(self, sample, commands, known, accel, ground, grounds, l_max, centre):
        """Take sample ``sample`` into the bank: predict to kT, then correct with ``accel``.

        ``commands`` ends with U(k); ``grounds`` are the window's ground readings (nan where
        missing): a lost reading (``ground`` nan) is held, its variance that of a jump over the
        samples held.  An unknown command restarts the bank around ``centre`` [s] once every
        candidate (l <= ``l_max``) has seen it act.
        """
        bank = self.bank
        if math.isnan(ground):
            self._ground_missing += 1
            steps = grounds[np.isfinite(grounds)]
            jump = float(np.mean(np.diff(steps) ** 2)) if len(steps) > 1 else 0.0
            variance, ground = self._ground_missing ** 2 * jump, self._ground
        else:
            self._ground_missing, variance = 0, 0.0
        if sample:
            bank.predict(commands[:-1], self._ground, ground, variance)
        self._ground = ground
        if not known:
            self._restart_at = sample + l_max + 1
        if self._restart_at == sample:
            bank.place(bank.steps, bank.state_of(round(centre / self._T * self._M)))
            self._restart_at = None
        bank.correct(commands, accel, self._forgetting)

    def combined(self, window, min_confidence):
        """Return the more informative of the window's answer and the bank's.

        ``window`` is a :meth:`.CostMinimum.answer` tuple.  The bank restarts (costs from
        zero, state unknown) around the window's estimate where the two disagree (a change of
        the delay since it started): where its minimum is more than twice its noise energy,
        or where the window, confident on its own (``min_confidence``), lies more than
        ``RESTART_DISTANCE`` standard errors of the difference from the bank's minimum (a
        window without confidence has no minimum to compare: its cost is flat, or has
        several); and around its own minimum where that is confident (``min_confidence``) and
        in the first or last whole period of its band: the cost may fall further beyond.
        Without that confidence the bank stays where it is, as the estimate does.
        """
        bank = self.bank
        if bank.dof == 0:
            return window
        answer = self._minimum.answer(bank.steps, bank.delays, bank.ls, bank.costs, bank.dof)
        distance = abs(window[0] - answer[0]) / math.hypot(window[4], answer[4])
        if answer[2] < 0.5 or (window[1] >= min_confidence and distance > RESTART_DISTANCE):
            self._place(window[0])
            return window
        if answer[1] >= min_confidence and self._at_edge(answer[0]):
            self._place(answer[0])
        return answer if answer[4] <= window[4] else window

    def _band(self, centre):
        """Return the grid steps of the whole periods within :data:`BANK_SPAN` of ``centre``'s.

        Whole periods (branches), so that a minimum in an end period is seen (:meth:`_at_edge`).
        """
        period = -(-centre // self._M)   # l of grid step centre: lT - T < centre h <= lT
        low = max((period - BANK_SPAN - 1) * self._M + 1, 0)
        return np.arange(low, min((period + BANK_SPAN) * self._M, self._top) + 1)

    def _at_edge(self, delay):
        """Return True if ``delay`` [s] is in the band's first or last whole period.

        Unless the range ends there: the cost may fall further in the periods not searched.
        """
        steps, ls = self.bank.steps, self.bank.ls
        period = decompose_delay(delay, self._T)[0]
        return ((period <= ls[0] and steps[0] > 0)
                or (period >= ls[-1] and steps[-1] < self._top))

    def _place(self, delay):
        """Restart the bank on the band around ``delay`` [s], from its state nearest it."""
        centre = round(delay / self._T * self._M)
        self.bank.place(self._band(centre), self.bank.state_of(centre))
