"""Synthetic ground motions: Kanai-Tajimi filtered white noise under an envelope.

A stationary Gaussian ground acceleration with the Kanai-Tajimi spectrum
(Kanai 1957; Tajimi 1960), high-passed by the Clough-Penzien filter (Clough
and Penzien, *Dynamics of Structures*, 1975) so that the ground velocity and
displacement have finite variance, is multiplied by a deterministic envelope:
Saragoni and Hart's (1974), in Boore's (2003) parametrisation, or Jennings,
Housner and Tsai's (1968) trapezoid.

The two-sided power spectral density of the stationary part is, in
(m/s^2)^2 / (rad/s) over -inf < omega < inf::

    S(w) = S0 (wg^4 + 4 zg^2 wg^2 w^2) / ((wg^2 - w^2)^2 + 4 zg^2 wg^2 w^2)
              * w^4 / ((wf^2 - w^2)^2 + 4 zf^2 wf^2 w^2)

The noise is filtered in the frequency domain: a white Gaussian sequence of
two-sided density S0 (variance 2 pi S0 / dt) is transformed, multiplied by
the filters' frequency responses and transformed back, so the spectrum of the
result is S at every discrete frequency (the filtering is circular, over a
record padded to twice its length to keep the wrap-around out of it).
"""

import math

import numpy as np

from .record import GroundMotion, GroundMotionError

ENVELOPES = ('saragoni_hart', 'jennings', 'none')

KANAI_TAJIMI_DEFAULTS = {'omega_g': 15.6, 'zeta_g': 0.6, 'omega_f': 1.5, 'zeta_f': 0.6}
"""Firm soil (Tajimi 1960's wg = 15.6 rad/s, zg = 0.6) and a Clough-Penzien
high-pass at wf = 1.5 rad/s, zf = 0.6 (a common choice, e.g. Der Kiureghian
and Neuenhofer 1992)."""

SARAGONI_HART_DEFAULTS = {'epsilon': 0.2, 'eta': 0.05}
"""Peak at 20 % of the duration, 5 % left at its end (Boore 2003)."""

JENNINGS_DEFAULTS = {'rise': 0.1, 'plateau': 0.4, 'decay': 3.0}
"""Rise to 10 % and strong phase to 40 % of the duration, then exp(-3 (t - t2) / tn)."""


def kanai_tajimi_psd(omega, s0, omega_g, zeta_g, omega_f=None, zeta_f=None):
    """Return the (Clough-Penzien filtered) Kanai-Tajimi spectral density.

    Parameters
    ----------
    omega : array_like
        Circular frequency [rad/s].
    s0 : float
        Two-sided density of the bedrock white noise [(m/s^2)^2 / (rad/s)].
    omega_g, zeta_g : float
        Soil filter frequency [rad/s] and damping ratio.
    omega_f, zeta_f : float, optional
        Clough-Penzien high-pass frequency [rad/s] and damping ratio; None
        leaves the plain Kanai-Tajimi spectrum.

    Returns
    -------
    ndarray, shape of omega
        Two-sided density S(omega) [(m/s^2)^2 / (rad/s)].
    """
    return s0 * np.abs(_response(np.asarray(omega, dtype=float), omega_g, zeta_g, omega_f,
                                 zeta_f)) ** 2


def _response(omega, omega_g, zeta_g, omega_f, zeta_f):
    """Frequency response of the soil filter (and the high-pass) from bedrock noise."""
    soil = (omega_g ** 2 + 2j * zeta_g * omega_g * omega) / (
        omega_g ** 2 - omega ** 2 + 2j * zeta_g * omega_g * omega)
    if omega_f is None:
        return soil
    return soil * -omega ** 2 / (omega_f ** 2 - omega ** 2 + 2j * zeta_f * omega_f * omega)


def saragoni_hart(t, duration, epsilon=0.2, eta=0.05):
    """Return Saragoni and Hart's envelope a (t/tn)^b exp(-c t/tn), peak 1.

    Boore's (2003) parametrisation: the envelope peaks at t = epsilon tn and
    has fallen to eta there at t = tn.

    Parameters
    ----------
    t : array_like
        Time [s].
    duration : float
        tn [s].
    epsilon : float
        Time of the peak as a fraction of tn, 0 < epsilon < 1.
    eta : float
        Value at tn, 0 < eta < 1.

    Returns
    -------
    ndarray, shape of t
    """
    b = -epsilon * math.log(eta) / (1 + epsilon * (math.log(epsilon) - 1))
    c = b / epsilon
    a = (math.e / epsilon) ** b
    x = np.asarray(t, dtype=float) / duration
    return a * x ** b * np.exp(-c * x)


def jennings(t, duration, rise=0.1, plateau=0.4, decay=3.0):
    """Return Jennings, Housner and Tsai's envelope: (t/t1)^2, 1, exp(-c (t - t2)/tn).

    Parameters
    ----------
    t : array_like
        Time [s].
    duration : float
        tn [s].
    rise, plateau : float
        t1 / tn and t2 / tn, 0 < rise <= plateau < 1.
    decay : float
        c of the exponential decay after t2 (per tn).

    Returns
    -------
    ndarray, shape of t
    """
    x = np.asarray(t, dtype=float) / duration
    return np.where(x < rise, (x / rise) ** 2,
                    np.where(x <= plateau, 1.0, np.exp(-decay * (x - plateau))))


def synthetic_record(duration, dt, seed, pga_g=None, s0=1.0, envelope='saragoni_hart',
                     envelope_options=None, name=None, **filters):
    """Generate one synthetic ground-acceleration record.

    Parameters
    ----------
    duration : float
        Record length [s].
    dt : float
        Time step [s].
    seed : int
        Seed of the white noise: the same seed gives the same record.
    pga_g : float, optional
        Scale the record to this peak |a| [g]; None keeps the intensity s0.
    s0 : float
        Two-sided density of the white noise [(m/s^2)^2 / (rad/s)].
    envelope : {'saragoni_hart', 'jennings', 'none'}
    envelope_options : dict, optional
        Parameters of the envelope (see :func:`saragoni_hart`, :func:`jennings`).
    name : str, optional
        Record name (default ``kt-<seed>``).
    **filters
        omega_g, zeta_g, omega_f, zeta_f (defaults KANAI_TAJIMI_DEFAULTS);
        omega_f=None turns the high-pass off.

    Returns
    -------
    GroundMotion
        Samples at j dt, j = 0 .. round(duration / dt), in m/s^2.
    """
    unknown = set(filters) - set(KANAI_TAJIMI_DEFAULTS)
    if unknown:
        raise GroundMotionError(f'synthetic record: unknown filter parameters {sorted(unknown)}'
                                f'; expected {sorted(KANAI_TAJIMI_DEFAULTS)}')
    params = {**KANAI_TAJIMI_DEFAULTS, **filters}
    if not (duration > 0 and dt > 0 and s0 > 0):
        raise GroundMotionError(f'synthetic record: duration, dt and s0 must be > 0, got '
                                f'{duration!r}, {dt!r}, {s0!r}')
    n = int(round(duration / dt)) + 1
    size = 2 * n
    noise = np.random.default_rng(seed).standard_normal(size) * math.sqrt(2 * math.pi * s0 / dt)
    omega = 2 * math.pi * np.fft.rfftfreq(size, dt)
    spectrum = np.fft.rfft(noise) * _response(omega, params['omega_g'], params['zeta_g'],
                                              params['omega_f'], params['zeta_f'])
    stationary = np.fft.irfft(spectrum, size)[:n]
    t = np.arange(n) * dt
    options = envelope_options or {}
    if envelope == 'saragoni_hart':
        shape = saragoni_hart(t, duration, **{**SARAGONI_HART_DEFAULTS, **options})
    elif envelope == 'jennings':
        shape = jennings(t, duration, **{**JENNINGS_DEFAULTS, **options})
    elif envelope == 'none':
        shape = 1.0
    else:
        raise GroundMotionError(f'synthetic record envelope: expected one of {ENVELOPES}, '
                                f'got {envelope!r}')
    motion = GroundMotion(dt, stationary * shape, name or f'kt-{seed}',
                          f'synthetic Kanai-Tajimi, seed {seed}, {params}, envelope {envelope}')
    return motion if pga_g is None else motion.scaled_to_pga(pga_g)
