"""Parameters of the controller's adaptive mode: specs, configuration and check.

``adaptive: true`` estimates the actual delay online and re-designs the gain for it (see
:mod:`.adaptive_mode`); the largest allowed design delay is the controller's
``max_design_delay``, which also sizes the command history.
"""

from dataclasses import dataclass

from ..common.specs import BOOL, DOUBLE, INTEGER, ParameterError, READ_ONLY, Spec
from ...core.adaptive import AdaptiveError, RedesignSettings, SEARCH_BEYOND
from ...core.delay_estimation import DelayEstimator, EstimatorError

ADAPTIVE = 'adaptive'

ADAPTIVE_SPECS = (
    Spec(ADAPTIVE, BOOL, False, 'true: estimate the actual delay online and re-design the '
         'gain for it, off the loop (false: the fixed design of design_delay, as in the paper)',
         READ_ONLY),
    Spec('adaptive_threshold', DOUBLE, 0.0005, 'Adaptive: deviation [s] of the estimate from '
         'the design delay that calls for a re-design', READ_ONLY, low=0.0, low_open=True,
         high=1.0),
    Spec('adaptive_hysteresis', DOUBLE, 0.00025, 'Adaptive: the deviation must fall below '
         'adaptive_threshold less this [s] to end a dwell', READ_ONLY, low=0.0, high=1.0,
         constraints='< adaptive_threshold'),
    Spec('adaptive_dwell', DOUBLE, 0.02, 'Adaptive: time [s] the deviation must last before a '
         're-design; also the least time between two switches', READ_ONLY, low=0.0, high=60.0),
    Spec('adaptive_blend', DOUBLE, 0.02, 'Adaptive: time [s] over which a switch whose command '
         'jump exceeds adaptive_max_jump is blended from the old gain to the new', READ_ONLY,
         low=0.0, high=60.0),
    Spec('adaptive_max_jump', DOUBLE, 0.0, 'Adaptive: largest command jump [N] a switch takes '
         'at once (0: every switch with a jump is blended)', READ_ONLY, low=0.0, high=1e12),
    Spec('adaptive_window', DOUBLE, 0.1, 'Adaptive: sliding window [s] of the delay estimator',
         READ_ONLY, low=0.0, low_open=True, high=10.0, constraints='at least 8 sample periods'),
    Spec('adaptive_update_every', INTEGER, 5, 'Adaptive: samples between two evaluations of '
         'the window', READ_ONLY, low=1, high=1000),
    Spec('adaptive_min_confidence', DOUBLE, 0.5, 'Adaptive: confidence an evaluation needs to '
         'move the estimate', READ_ONLY, low=0.0, low_open=True, high=1.0),
    Spec('adaptive_accel_noise', DOUBLE, 1e-3, 'Adaptive: rms noise [m/s^2] of a floor '
         'accelerometer reading', READ_ONLY, low=0.0, low_open=True, high=1e3),
    Spec('adaptive_ground_noise', DOUBLE, 0.0, 'Adaptive: rms noise [m/s^2] of a ground '
         'accelerometer reading (0: that of adaptive_accel_noise)', READ_ONLY, low=0.0,
         high=1e3),
    Spec('adaptive_memory', DOUBLE, 1.0, 'Adaptive: time constant [s] of the exponential '
         'forgetting of the prediction errors of the bank of Kalman predictors (0: no bank, '
         'each window alone; longer: more information under accelerometer noise, slower to '
         'follow a change the windows do not flag)', READ_ONLY, low=0.0, high=60.0),
    Spec('adaptive_load_cell', BOOL, True, 'Adaptive: give the estimator the force acting at '
         'each sample (the last applied_force stamped at or before it), as a load cell would',
         READ_ONLY),
)


@dataclass(frozen=True)
class AdaptiveConfig:
    """What the adaptive mode runs with.

    Attributes
    ----------
    settings : core.adaptive.RedesignSettings
    estimator : dict
        Keyword arguments of core.delay_estimation.DelayEstimator, delays included.
    load_cell : bool
    """

    settings: RedesignSettings
    estimator: dict
    load_cell: bool


def check_adaptive(values, building, design_delay):
    """Validate the adaptive parameters; return an AdaptiveConfig, or None when not adaptive.

    Parameters
    ----------
    values : dict
        Converted values of the controller's specs (``max_design_delay`` and
        :data:`ADAPTIVE_SPECS` among them).
    building : core.model.ShearBuilding
    design_delay : float
        The configured design delay [s]: where the estimate starts.

    Returns
    -------
    AdaptiveConfig or None
    """
    if not values[ADAPTIVE]:
        return None
    if not values['enabled']:
        raise ParameterError('adaptive: true needs enabled: true (deactivate the controller '
                             'for zero force)')
    try:
        settings = RedesignSettings(
            values['max_design_delay'], **{name: values[f'adaptive_{name}'] for name in (
                'threshold', 'hysteresis', 'dwell', 'blend', 'max_jump')})
    except AdaptiveError as error:
        raise ParameterError(f'adaptive_{error}') from None
    estimator = {'initial_delay': design_delay,
                 'max_delay': SEARCH_BEYOND * values['max_design_delay'],
                 'ground_noise': values['adaptive_ground_noise'] or None,
                 **{name: values[f'adaptive_{name}'] for name in (
                     'window', 'update_every', 'min_confidence', 'accel_noise', 'memory')}}
    try:
        DelayEstimator(building, values['sample_period'], **estimator)
    except EstimatorError as error:
        raise ParameterError(f'adaptive_{error}') from None
    return AdaptiveConfig(settings, estimator, values['adaptive_load_cell'])
