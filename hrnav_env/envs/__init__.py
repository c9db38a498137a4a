"""The Gymnasium environments ``HRCrossing-v0`` and ``HRCrowd-v0``, their vector versions and
their configuration."""

from .._gym import info_row
from .config import (
    EstimatorConfig,
    HRCrossingConfig,
    HRCrowdConfig,
    ObservationConfig,
    RewardConfig,
)
from .crowd import HRCrowdEnv, HRCrowdVectorEnv
from .hr_crossing import HRCrossingEnv
from .vector import HRCrossingVectorEnv

__all__ = [
    "EstimatorConfig",
    "HRCrossingConfig",
    "HRCrossingEnv",
    "HRCrossingVectorEnv",
    "HRCrowdConfig",
    "HRCrowdEnv",
    "HRCrowdVectorEnv",
    "ObservationConfig",
    "RewardConfig",
    "info_row",
]
