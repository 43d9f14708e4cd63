from ._base import AbstractPlant as AbstractPlant
from ._chain import ChainPlant as ChainPlant
from ._ehs import EHS as EHS
from ._ehs import EHS_EXTRA_PARAMETERS as EHS_EXTRA_PARAMETERS
from ._ehs import EHS_PARAMETERS as EHS_PARAMETERS
from ._ehs import PRESET_NOTES as PRESET_NOTES
from ._ehs import PRESETS as PRESETS
from ._ehs import ehs_preset as ehs_preset
from ._ehs import leakage_time_constant as leakage_time_constant
from ._ehs_valve import (
    EHSValve as EHSValve,
    ehs_valve_preset as ehs_valve_preset,
    valve_bases as valve_bases,
    valve_proposed as valve_proposed,
)
