"""The control laws a study compares, each designed on the nominal model.

``augmented``
    The paper's delay-compensated law (eq. 30) over [Z; U(k-l); ...; U(k-1)],
    designed for the design delay.
``augmented-lqg``
    The same law fed, instead of the exact state, the estimate of the delay-aware
    Kalman filter (:class:`delay_lqr_ros.core.estimator.DelayAwareEstimator`) from
    every floor's absolute accelerometer and the ground's, with the noise of the
    factors ``floor_noise_rms`` and ``ground_noise_rms`` (see
    :func:`case_feedback`): an LQG design, separation principle and all.
``none``
    The no-delay DLQR gain, used whatever the actual delay.
``latency``
    WPILib's ``LinearQuadraticRegulator.latencyCompensate``: the no-delay
    gain K of the discrete model (F, G) replaced by K (F - G K)^(lambda / T),
    i.e. K applied to the closed-loop state predicted lambda ahead, with a
    fractional matrix power for a fractional delay (Tyler Veness, *Controls
    Engineering in FRC*, appendix C.4).  It uses no command history.

``adaptive``
    The augmented law that tracks the actual delay: it starts from the ``augmented`` design
    for the design delay, estimates the delay online and re-designs for it
    (:func:`delay_lqr_ros.core.adaptive.adaptive_law`, docs/adaptive.md).  Its estimator reads
    every floor's accelerometer and the ground's, with the noise of the factors
    ``floor_noise_rms`` and ``ground_noise_rms``; the law feeds back the exact state.  Its
    cases run one by one through the reference simulation (see :mod:`.varying`), not the
    batch.
``adaptive-lqg``
    What a rig with accelerometers and a drifting delay runs: ``adaptive`` fed, instead of the
    exact state, ``augmented-lqg``'s Kalman estimate from the same noisy readings its delay
    estimator reads; at each switch the filter is retuned to the new design delay.  One by
    one, as ``adaptive``, under any delay profile.

A Smith-predictor form of the LQR (the no-delay gain applied to the state
predicted with the model and the buffered commands) is the same law as
``augmented``: for a pure input delay the augmented DARE's gain is that
predictor (see :mod:`delay_lqr_ros.core.lqr`), so it is not a method of its own.
"""

import numpy as np
from scipy.linalg import fractional_matrix_power

from ..core.batch_estimator import SensorFeedback
from ..core.discretization import discretize
from ..core.errors import DelayLqrError
from ..core.lqr import Design, design_gain
from ..core.sensors import Sensors
from .varying import ADAPTIVE, ADAPTIVE_LQG, ADAPTIVE_METHODS

STUDY_METHODS = ('augmented', 'none', 'latency', 'adaptive', 'augmented-lqg', 'adaptive-lqg')
DEFAULT_METHODS = ('augmented', 'none', 'latency')
"""The methods of a spec that names none (the adaptive ones, case by case, and
``augmented-lqg`` are asked for by name)."""
FILTERED_METHODS = ('augmented-lqg',)
"""The batched methods fed a Kalman estimate from the accelerometers rather than the state
(at constant delays: :mod:`.spec`); ``adaptive-lqg`` is fed one too, case by case."""


class MethodError(DelayLqrError, ValueError):
    """A method name that is not known."""


def latency_compensated(gain, f, g, delay, sample_period):
    """Return WPILib's latency-compensated gain K (F - G K)^(delay / T).

    Parameters
    ----------
    gain : ndarray, shape (r, N)
        No-delay discrete LQR gain K (u = -K z).
    f : ndarray, shape (N, N)
    g : ndarray, shape (N, r)
        Discrete model over one period T.
    delay : float
        Delay [s] to compensate.
    sample_period : float
        T [s].

    Returns
    -------
    ndarray, shape (r, N)
    """
    power = fractional_matrix_power(f - g @ gain, delay / sample_period)
    if np.iscomplexobj(power):
        # The principal power of a real matrix with no eigenvalue on the negative real
        # axis is real; what is left is round-off.
        power = power.real
    return gain @ power


def method_design(name, building, sample_period, Q, R, design_delay, synthesis='predictor'):
    """Return the controller of one method for one design delay.

    Parameters
    ----------
    name : {'augmented', 'none', 'latency', 'adaptive', 'augmented-lqg', 'adaptive-lqg'}
    building : ShearBuilding
        The nominal model the controller is designed with.
    sample_period : float
        T [s].
    Q : ndarray, shape (2n, 2n)
    R : ndarray, shape (r, r)
    design_delay : float
        Delay [s] the controller is designed for (unused by ``none``).
    synthesis : {'predictor', 'dare'}
        How the augmented gain is computed.

    Returns
    -------
    lqr.Design
        A design with l = 0 for ``none`` and ``latency`` (state feedback only); for
        the adaptive ones, the augmented design they start from.
    """
    if name in ('augmented', 'augmented-lqg', *ADAPTIVE_METHODS):
        return design_gain(building, sample_period, Q, R, design_delay, synthesis)
    if name not in STUDY_METHODS:
        raise MethodError(f'method: expected one of {STUDY_METHODS}, got {name!r}')
    plain = design_gain(building, sample_period, Q, R, 0.0)
    if name == 'none' or design_delay == 0.0:
        return plain
    a, b, _ = building.state_space()
    f, g, _ = discretize(a, b, sample_period)
    gain = latency_compensated(plain.gain, f, g, design_delay, sample_period)
    return Design(delay=float(design_delay), delay_periods=0, delay_lead=0.0, gain=gain)


def sensor_seed(seed: int, scenario: int) -> int:
    """Return the sensor noise seed of a scenario of a study seeded with ``seed``.

    From ``numpy.random.SeedSequence([seed, scenario])``, so that scenarios draw independent
    noise and a case can be run again with ``simulate(..., sensor_seed=...)``.
    """
    return int(np.random.SeedSequence([seed, scenario]).generate_state(1, np.uint64)[0])


def case_feedback(name, building, floor_noise_rms, ground_noise_rms, seed):
    """Return a case's sensors: None (the exact state and accelerations) or its sensors.

    A ``FILTERED_METHODS`` case is fed back the estimate from them (in the batched core), an
    ``adaptive-lqg`` one too (case by case); an ``adaptive`` one with noise feeds back the
    state, and its delay estimator reads them.

    Parameters
    ----------
    name : str
        The method.
    building : ShearBuilding
        The nominal model (the filter's).
    floor_noise_rms, ground_noise_rms : float
        Noise RMS [m/s^2] of every floor accelerometer and of the ground's.
    seed : int
        Sensor noise seed (:func:`sensor_seed`).

    Returns
    -------
    core.batch_estimator.SensorFeedback or None
    """
    noisy = floor_noise_rms > 0 or ground_noise_rms > 0
    if name not in (*FILTERED_METHODS, ADAPTIVE_LQG) and not (name == ADAPTIVE and noisy):
        return None
    sensors = Sensors(building, floor_rms=floor_noise_rms, ground_rms=ground_noise_rms)
    return SensorFeedback(sensors, seed)
