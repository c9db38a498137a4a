"""The Gymnasium environment ``HRCrossing-v0``, its vector version and its configuration."""

from .config import (
    EstimatorConfig,
    HRCrossingConfig,
    ObservationConfig,
    RewardConfig,
)
from .hr_crossing import HRCrossingEnv
from .vector import HRCrossingVectorEnv

__all__ = [
    "EstimatorConfig",
    "HRCrossingConfig",
    "HRCrossingEnv",
    "HRCrossingVectorEnv",
    "ObservationConfig",
    "RewardConfig",
]
