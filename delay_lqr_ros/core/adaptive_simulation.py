"""Reference simulation under an actual delay that changes, with the adaptive law in the loop.

The same sample integrator, force queue and control law as :func:`.simulation.simulate`: with
a constant delay profile and no adaptive law it gives the same numbers.  A command issued at
kT is released at kT + lambda(kT), never before the command issued before it (releases do not
reorder, as in the delay node).
"""

from dataclasses import dataclass, field

import numpy as np

from .adaptive import AdaptiveLaw
from .blas import blas_single_threaded
from .controller import DelayCompensatedLaw
from .delay_profile import DelayProfile
from .discretization import SampleIntegrator, seconds_to_ns
from .estimator import DelayAwareEstimator
from .force_schedule import ForceQueue
from .lqr import Design
from .output_stability import output_feedback_spectral_radius
from .model import ShearBuilding
from .sensors import SensorNoise
from .simulation import is_diverged, saturate, SimulationResult
from .stability import spectral_radius


@dataclass
class AdaptiveRun:
    """A run under a delay profile: the simulation and the delay histories at kT.

    Attributes
    ----------
    result : SimulationResult
        ``stable`` and ``spectral_radius`` are those of the last design under the last
        actual delay (what the loop settles to once the profile is constant).
    actual_delay : ndarray, shape (N,)
        Actual delay [s] of the command issued at kT.
    design_delay : ndarray, shape (N,)
        Delay [s] of the design that issued it.
    estimate, confidence : ndarray, shape (N,)
        The estimator's delay [s] and confidence after the sample (nan without adaptation).
    switches, refusals : list
        :class:`.adaptive.Switch` and :class:`.adaptive.Refusal` records.
    """

    result: SimulationResult
    actual_delay: np.ndarray
    design_delay: np.ndarray
    estimate: np.ndarray
    confidence: np.ndarray
    switches: list = field(default_factory=list)
    refusals: list = field(default_factory=list)


def simulate_delay_profile(building: ShearBuilding, sample_period: float, ground,
                           design: Design, profile: DelayProfile,
                           adaptive: AdaptiveLaw | None = None,
                           force_limit: float = 0.0, load_cell: bool = False,
                           noise: SensorNoise | None = None,
                           estimator: DelayAwareEstimator | None = None) -> AdaptiveRun:
    """Simulate the closed loop while the actual delay follows ``profile``.

    Parameters
    ----------
    building : ShearBuilding
    sample_period : float
        T [s].
    ground : array_like, shape (N + 1,)
        Ground acceleration [m/s^2] at kT, k = 0..N; linear in between.
    design : lqr.Design
        The fixed design (without ``adaptive``), or the one ``adaptive`` was built with.
    profile : DelayProfile
        Actual delay against time.
    adaptive : AdaptiveLaw, optional
        The adaptive law (built for ``design``); None runs the fixed design.
    force_limit : float
        Actuator force limit [N] on the force that reaches the structure; 0 means none.
    load_cell : bool
        Give the adaptive law's estimator the force acting at kT, as a load cell would.
    noise : sensors.SensorNoise, optional
        Noise on what the adaptive law's estimator reads, one draw a sample: every floor's
        accelerometer, then the ground's (a ``Sensors`` of every floor and the ground).  The
        run's own accelerations stay noise-free.
    estimator : estimator.DelayAwareEstimator, optional
        Acceleration feedback, as ``simulate(feedback='acceleration')``: the law is fed this
        Kalman filter's estimate from its sensors (every floor and the ground) reading Z(k)
        with the force acting just after kT, plus ``noise``'s draw of the sample (the same
        readings the adaptive law's estimator gets).  A switch of the adaptive law retunes it
        to the new design delay at the same sample, from the command of that sample on.

    Returns
    -------
    AdaptiveRun
    """
    ground = np.asarray(ground, dtype=float)
    n_samples = ground.size - 1
    if noise is not None and noise.n_channels != building.n_stories + 1:
        raise ValueError(f'noise: expected the channels of every floor and the ground '
                         f'({building.n_stories + 1}), got {noise.n_channels}')
    if estimator is not None and (estimator.sensors.n_channels != building.n_stories + 1
                                  or not estimator.sensors.ground):
        raise ValueError('estimator: expected a filter of every floor and the ground, got '
                         + estimator.sensors.describe())
    a, b, e = building.state_space()
    ca, da = building.absolute_acceleration_output()
    integrator = SampleIntegrator(a, b, e, sample_period, ca, da)
    n_stories, n_actuators = building.n_stories, building.n_actuators
    period_ns = integrator.period_ns
    law = adaptive if adaptive is not None else DelayCompensatedLaw(design, 2 * n_stories,
                                                                    n_actuators)
    forces = ForceQueue(np.zeros(n_actuators))

    z = np.zeros(2 * n_stories)
    states = np.zeros((n_samples, 2 * n_stories))
    commands = np.zeros((n_samples, n_actuators))
    applied = np.zeros((n_samples, n_actuators))
    accel = np.zeros((n_samples, n_stories))
    delays, designed = np.zeros(n_samples), np.zeros(n_samples)
    estimates, confidences = np.full(n_samples, np.nan), np.full(n_samples, np.nan)
    release, diverged_at = None, None
    if estimator is not None:
        c_s, d_s = estimator.sensors.output()
    drawn = np.zeros(n_stories + 1)
    # One BLAS thread, as the controller's estimator process runs: the estimator's products
    # (a window's candidates x readings) are too small for OpenBLAS's threads, which took
    # a second core and gave no time back (bench/bench_adaptive.py's cost table).
    with blas_single_threaded():
        for k in range(n_samples):
            if is_diverged(z):
                diverged_at = k
                break
            states[k] = z
            start = k * period_ns
            if noise is not None:
                drawn = noise.draw()
            if estimator is None:
                commands[k] = law.command(z)
            else:
                # The force acting just after kT, U(k) not queued yet (as the plant's sensors).
                acting = forces.begin(start)
                x_hat = estimator.estimate(c_s @ z + d_s @ acting + drawn[:n_stories],
                                           ground[k] + drawn[n_stories])
                design_before = law.design
                commands[k] = law.command(x_hat)
                if law.design is not design_before:
                    estimator.retune(law.design.delay)
            force = saturate(commands[k], force_limit)
            if estimator is not None:
                estimator.record(force)
            designed[k] = law.design.delay
            delays[k] = profile.at(k * sample_period)
            release = max(start + seconds_to_ns(delays[k]), release or 0)
            forces.push(release, force)
            segments = forces.segments(start, start + period_ns)
            applied[k] = segments[0][1]
            out = integrator.advance(z, ground[k], ground[k + 1], segments)
            z, accel[k] = out[:2 * n_stories], out[2 * n_stories:]
            if adaptive is not None:
                read_accel, read_ground = accel[k], ground[k]
                if noise is not None:
                    read_accel = read_accel + drawn[:n_stories]
                    read_ground = read_ground + drawn[-1]
                estimate = adaptive.observe(read_accel, read_ground,
                                            applied[k] if load_cell else None)
                estimates[k], confidences[k] = estimate.delay, estimate.confidence

    end = n_samples if diverged_at is None else diverged_at
    last = profile.at(n_samples * sample_period)
    rho = (spectral_radius(building, sample_period, law.design, last) if estimator is None
           else output_feedback_spectral_radius(sample_period, law.design, estimator, last))
    result = SimulationResult(
        time=np.arange(end) * sample_period, drift=states[:end, :n_stories],
        drift_velocity=states[:end, n_stories:], accel=accel[:end], command=commands[:end],
        applied=applied[:end], ground=ground[:end], stable=diverged_at is None and rho < 1.0,
        diverged_at=diverged_at, spectral_radius=rho)
    return AdaptiveRun(
        result=result, actual_delay=delays[:end], design_delay=designed[:end],
        estimate=estimates[:end], confidence=confidences[:end],
        switches=list(getattr(adaptive, 'switches', [])),
        refusals=list(getattr(adaptive, 'refusals', [])))
