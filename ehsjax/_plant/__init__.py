from ._base import AbstractPlant as AbstractPlant
from ._chain import ChainPlant as ChainPlant
from ._ehs import (
    EHS as EHS,
    EHS_EXTRA_PARAMETERS as EHS_EXTRA_PARAMETERS,
    EHS_PARAMETERS as EHS_PARAMETERS,
    PRESET_NOTES as PRESET_NOTES,
    PRESETS as PRESETS,
    ehs_preset as ehs_preset,
    leakage_time_constant as leakage_time_constant,
)
