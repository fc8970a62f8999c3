"""Parameters of the recorder: specs, configuration and check."""

from dataclasses import dataclass

from ..common_params import check_common, Common, COMMON_SPECS, MODE_SPEC
from ..parameters import Spec, STRING

RECORDER_SPECS = COMMON_SPECS + (MODE_SPEC,) + (
    Spec('output_dir', STRING, '', 'Directory for summary.json, histories.csv and (if set when '
         "the node starts) the MCAP bag, written as messages arrive; '' = write nothing"),
)


@dataclass(frozen=True)
class RecorderConfig:
    """What the recorder runs with."""

    common: Common
    output_dir: str
    mode: str


def check_recorder(values):
    """Validate the recorder parameters.

    Parameters
    ----------
    values : dict
        Converted values of :data:`RECORDER_SPECS`.

    Returns
    -------
    RecorderConfig
    """
    return RecorderConfig(check_common(values)[0], values['output_dir'], values['mode'])
