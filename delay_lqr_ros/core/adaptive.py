"""Re-design of the delay-compensated gain for an estimated delay, and the switch to it.

:class:`RedesignPolicy` decides, once per sample, whether the delay estimate has left the
design delay for long enough (threshold, hysteresis, dwell); :class:`AdaptiveLaw` runs the
control law, feeds the estimator, asks for a design when the policy says so and switches to it
at the next sample boundary, blended over a few samples where the command would jump.  The
design itself may run on another thread: without a ``designer`` the law only publishes its
request (:attr:`AdaptiveLaw.requested`) and takes the result through :meth:`AdaptiveLaw.offer`.
"""

from dataclasses import dataclass, field
import functools
import math

import numpy as np

from .controller import DelayCompensatedLaw
from .delay_estimation import DelayEstimate, DelayEstimator
from .discretization import decompose_delay
from .errors import DelayLqrError
from .lqr import Design, design_gain
from .model import ShearBuilding


class AdaptiveError(DelayLqrError, ValueError):
    """Adaptive settings that cannot be used."""


@dataclass(frozen=True)
class RedesignSettings:
    """When to re-design and how to switch.

    Attributes
    ----------
    max_design_delay : float
        Largest delay [s] a design may compensate: the law keeps this many past commands, and
        an estimate beyond it is refused (the last design stays).
    threshold : float
        Deviation [s] of the estimate from the design delay that calls for a re-design, > 0.
    hysteresis : float
        The deviation must fall below ``threshold - hysteresis`` [s] to end a dwell,
        0 <= hysteresis < threshold.
    dwell : float
        Time [s] the deviation must last before a re-design (round(dwell / T) samples, at
        least one); also the least time between two switches, >= 0.
    blend : float
        Time [s] over which a switch whose command jump exceeds ``max_jump`` is blended
        from the old gain to the new, >= 0 (0: switch at once).
    max_jump : float
        Largest command jump [N] taken at once, >= 0.
    """

    max_design_delay: float
    threshold: float = 0.0005
    hysteresis: float = 0.00025
    dwell: float = 0.02
    blend: float = 0.02
    max_jump: float = 0.0

    def __post_init__(self):
        for name in ('max_design_delay', 'threshold', 'hysteresis', 'dwell', 'blend',
                     'max_jump'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value < 0:
                raise AdaptiveError(f'{name}: expected a finite number >= 0, got {value!r}')
        if self.threshold <= 0:
            raise AdaptiveError(f'threshold: expected a number > 0 s, got {self.threshold!r}')
        if self.hysteresis >= self.threshold:
            raise AdaptiveError(f'hysteresis: expected less than the threshold '
                                f'({self.threshold} s), got {self.hysteresis!r}')


@dataclass(frozen=True)
class Switch:
    """One switch of design: at sample ``sample``, from ``old_delay`` to ``new_delay`` [s].

    ``jump`` [N] is the largest change of a command the switch would cause at once (new gain
    against old on the same state and history); ``blend_samples`` how many samples it was
    blended over (0: at once).
    """

    sample: int
    old_delay: float
    new_delay: float
    jump: float
    blend_samples: int


@dataclass(frozen=True)
class Refusal:
    """A re-design refused at sample ``sample``, with the reason; the last design stays."""

    sample: int
    delay: float
    reason: str


@dataclass
class RedesignPolicy:
    """Threshold, hysteresis and dwell on the delay estimate (see :class:`RedesignSettings`).

    Parameters
    ----------
    settings : RedesignSettings
    sample_period : float
        T [s].
    """

    settings: RedesignSettings
    sample_period: float
    _since: int = field(default=None, init=False)
    _estimates: list = field(default_factory=list, init=False)

    def update(self, sample: int, estimate: float, design_delay: float) -> float | None:
        """Take the estimate of one sample; return the delay to re-design for, or None.

        The delay asked for is the mean estimate over the dwell, and only if it too is
        beyond the threshold (an estimate that alternates around the design delay asks for
        nothing).
        """
        s = self.settings
        deviation = abs(estimate - design_delay)
        if self._since is None:
            if deviation > s.threshold:
                self._since, self._estimates = sample, [estimate]
            return None
        if deviation < s.threshold - s.hysteresis:
            self._since = None
            return None
        self._estimates.append(estimate)
        # The dwell is time: samples without an estimate (lost, left out) count as well.
        if sample - self._since + 1 < max(round(s.dwell / self.sample_period), 1):
            return None
        target = float(np.mean(self._estimates))
        self._since = None
        return target if abs(target - design_delay) > s.threshold else None


class AdaptiveLaw:
    """The delay-compensated law that tracks the actual delay.

    Call :meth:`command` at each sample with the state, then :meth:`observe` with the
    sample's accelerations (the order a controller receives them in does not matter, as long
    as both come once per sample).

    Parameters
    ----------
    design : lqr.Design
        The configured design: the law starts from it.
    n_state, n_actuators : int
        Sizes of Z (2n) and of U (r).
    estimator : DelayEstimator or None
        None when the estimates are made elsewhere and handed in through :meth:`review`.
    settings : RedesignSettings
    sample_period : float
        T [s].
    designer : callable, optional
        ``designer(delay) -> Design``, e.g. ``functools.partial(lqr.design_gain, building, T,
        Q, R)``, called when the policy asks (in the caller's thread); without it the request
        waits in :attr:`requested` for :meth:`offer`.
    max_force : float
        Actuator capacity [N] (see :class:`.controller.DelayCompensatedLaw`).
    """

    def __init__(self, design: Design, n_states: int, n_actuators: int,
                 estimator: DelayEstimator, settings: RedesignSettings, sample_period: float,
                 designer=None, max_force: float = 0.0):
        if design.delay > settings.max_design_delay:
            raise AdaptiveError(f'design delay {design.delay} s exceeds max_design_delay '
                                f'{settings.max_design_delay} s')
        max_l = decompose_delay(settings.max_design_delay, sample_period)[0]
        self.law = DelayCompensatedLaw(design, n_states, n_actuators, max_l, max_force)
        self.estimator = estimator
        self.settings = settings
        self.policy = RedesignPolicy(settings, sample_period)
        self._T = sample_period
        self._n_states = n_states
        self._designer = designer
        self._design = design
        self._estimate = estimator.estimate if estimator is not None else DelayEstimate(
            design.delay, 0.0, False, float('nan'), measured=design.delay)
        self._pending = None
        self._blend = None
        self._last_command = np.zeros(n_actuators)
        self.sample = 0
        self.requested = None
        self.switches: list[Switch] = []
        self.refusals: list[Refusal] = []

    @property
    def design(self) -> Design:
        """The design switched to last (during a blend, the one blended towards)."""
        return self._design

    @property
    def estimate(self) -> DelayEstimate:
        """The latest estimate reviewed (before the first, the estimator's initial one)."""
        return self._estimate

    def status(self) -> dict:
        """Return what a diagnostics message shows: level, estimate, confidence, design, counts."""
        refused = self.refusals[-1] if self.refusals else None
        switched = self.switches[-1].sample if self.switches else -1
        return {'level': 'WARN' if refused and refused.sample >= switched else 'OK',
                'estimate': self.estimate.delay, 'confidence': self.estimate.confidence,
                'design_delay': self._design.delay, 'switches': len(self.switches),
                'refusals': len(self.refusals), 'last_refusal': refused.reason if refused else ''}

    def offer(self, design: Design) -> None:
        """Hand in the design asked for in :attr:`requested`; it is used from the next sample.

        A worker thread may call it (and :meth:`refuse`): each is one assignment or append,
        taken by :meth:`command` at the next sample boundary.
        """
        self.requested = None
        try:
            self._check(design)
        except AdaptiveError as exc:
            self.refusals.append(Refusal(self.sample, design.delay, str(exc)))
            return
        self._pending = design

    def refuse(self, delay: float, reason: str) -> None:
        """Report a design that failed (e.g. on a worker thread): the last design stays."""
        self.requested = None
        self.refusals.append(Refusal(self.sample, delay, reason))

    def _check(self, design):
        n_actuators = self._design.gain.shape[0]
        expected = (n_actuators, self._n_states + design.delay_periods * n_actuators)
        if design.delay_periods > self.law.max_l or design.gain.shape != expected \
                or not np.all(np.isfinite(design.gain)):
            raise AdaptiveError(f'design for {design.delay} s: expected a finite gain of shape '
                                f'{expected} with l <= {self.law.max_l}, got '
                                f'l = {design.delay_periods}, '
                                f'shape {design.gain.shape}')

    def command(self, z) -> np.ndarray:
        """Return U(k) [N] for the state Z(k), switching first if a design is waiting."""
        self.boundary(z)
        self._last_command = self.law.command(z)
        return self._last_command

    def boundary(self, z, sample: int | None = None) -> None:
        """Take a waiting design, or the blend's next step, at the sample boundary of Z(k).

        :meth:`command` calls it; a caller that computes the command with :attr:`law` itself
        (e.g. with a lower force cap) calls it first, with ``sample`` k where samples can go
        missing (see :meth:`review`).
        """
        if sample is not None:
            self.sample = max(self.sample, int(sample))
        if self._pending is not None:
            self._switch(z, self._pending)
            self._pending = None
        elif self._blend is not None:
            self._blend_step()

    def observe(self, accel, ground: float, force=None) -> DelayEstimate:
        """Take the sample's measurements (as :meth:`.DelayEstimator.update`); return the estimate.

        Asks for a re-design when the policy says so; an estimate outside
        [0, max_design_delay] or a failed design is refused and the last design stays.
        """
        return self.review(self.estimator.update(self._last_command, accel, ground, force))

    def review(self, estimate: DelayEstimate, sample: int | None = None) -> DelayEstimate:
        """Take one sample's estimate, made here or elsewhere (a worker); return it.

        The policy part of :meth:`observe`: a law whose estimator runs in another process
        (``estimator=None``) is handed each sample's estimate here, in sample order, with
        ``sample`` k (samples from the law's first, the default the one after the last)
        where samples can go missing (a real-time node's lost samples, or those its worker
        left out): then the dwell is time, and the switches and refusals carry the sample
        they came at, not a count of the estimates.
        """
        self._estimate = estimate
        sample = self.sample if sample is None else int(sample)
        self.sample = max(self.sample, sample + 1)
        if self._pending is not None or self.requested is not None or self._blend is not None:
            return estimate
        target = self.policy.update(sample, estimate.delay, self._design.delay)
        if target is None:
            return estimate
        if not 0 <= target <= self.settings.max_design_delay:
            self.refusals.append(Refusal(sample, target, (
                f'estimate {target:.6g} s is outside [0, {self.settings.max_design_delay:g}] s '
                f'(max_design_delay); keeping the design for {self._design.delay:.6g} s')))
            return estimate
        self.requested = target
        if self._designer is not None:
            try:
                design = self._designer(target)
            except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
                self.refuse(target, f'design for {target:.6g} s failed: {exc}')
            else:
                self.offer(design)
        return estimate

    def _padded(self, design, delay_periods):
        """Return the gain of ``design`` over [Z; U(k-l); ...; U(k-1)], l >= its delay_periods."""
        n_states, n_actuators = self._n_states, design.gain.shape[0]
        gain = np.zeros((n_actuators, n_states + delay_periods * n_actuators))
        gain[:, :n_states] = design.gain[:, :n_states]
        first = n_states + (delay_periods - design.delay_periods) * n_actuators
        gain[:, first:] = design.gain[:, n_states:]
        return gain

    def _switch(self, z, design):
        old = self._design
        l = max(old.delay_periods, design.delay_periods)
        state = np.concatenate([np.asarray(z, dtype=float), self.law.history(l).ravel()])
        jump = float(np.max(np.abs((self._padded(design, l) - self._padded(old, l)) @ state)))
        samples = round(self.settings.blend / self._T) if jump > self.settings.max_jump else 0
        samples = samples if samples > 1 else 0
        self.switches.append(Switch(self.sample, old.delay, design.delay, jump, samples))
        self._design = design
        if samples:
            self._blend = {'old': self._padded(old, l), 'new': self._padded(design, l), 'l': l,
                           'step': 0, 'samples': samples}
            self._blend_step()
        else:
            self._blend = None
            self.law.retune(design)

    def _blend_step(self):
        blend = self._blend
        blend['step'] += 1
        weight = blend['step'] / blend['samples']
        if weight >= 1.0:
            self._blend = None
            self.law.retune(self._design)
            return
        gain = (1.0 - weight) * blend['old'] + weight * blend['new']
        self.law.retune(Design(delay=self._design.delay, delay_periods=blend['l'],
                               delay_lead=self._design.delay_lead,
                               gain=gain))


SEARCH_BEYOND = 1.25
"""The estimator searches up to this times the largest allowed design delay, so that an
estimate beyond it is seen (and refused) rather than clipped."""


def adaptive_law(building: ShearBuilding, sample_period: float, Q, R, design_delay: float,
                 max_design_delay: float, settings: dict | None = None,
                 estimator: dict | None = None, max_force: float = 0.0) -> AdaptiveLaw:
    """Return the adaptive law of a set-up, re-designing by the predictor form.

    Parameters
    ----------
    building : ShearBuilding
    sample_period : float
        T [s].
    Q, R : array_like
        LQR weights (see :func:`.lqr.design_gain`).
    design_delay : float
        The configured design delay [s]: the law starts from its design.
    max_design_delay : float
        Largest delay [s] a design may compensate.
    settings : dict, optional
        Further fields of :class:`RedesignSettings`.
    estimator : dict, optional
        Keyword arguments of :class:`.delay_estimation.DelayEstimator` (besides the delays).
    max_force : float
        Actuator capacity [N].

    Returns
    -------
    AdaptiveLaw
    """
    designer = functools.partial(design_gain, building, sample_period, Q, R)
    settings = RedesignSettings(max_design_delay, **(settings or {}))
    search = DelayEstimator(building, sample_period, design_delay,
                            SEARCH_BEYOND * max_design_delay, **(estimator or {}))
    return AdaptiveLaw(designer(design_delay), 2 * building.n_stories, building.n_actuators,
                       search,
                       settings, sample_period, designer, max_force)
