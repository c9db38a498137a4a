"""The Gymnasium environment ``HRCrossing-v0`` and its configuration."""

from .config import (
    EstimatorConfig,
    HRCrossingConfig,
    ObservationConfig,
    RewardConfig,
)
from .hr_crossing import HRCrossingEnv

__all__ = [
    "EstimatorConfig",
    "HRCrossingConfig",
    "HRCrossingEnv",
    "ObservationConfig",
    "RewardConfig",
]
