"""hrnav_env: human-robot crossing-point uncertainty, as math and as a Gymnasium environment.

``import hrnav_env`` is cheap: it loads the numpy core and registers ``HRCrossing-v0`` and
``HRCrowd-v0`` with Gymnasium; pymunk, pygame and torch are imported only by the parts that
need them (the environment class is imported when ``gym.make`` builds it).
"""

from ._gym import MAX_EPISODE_STEPS
from .core import (
    CrossingEstimate,
    crossing_point,
    estimate_crossing,
)
from .core.inverse import (
    linearization_inverse,
    max_equal_heading_std,
    sigma_point_inverse,
)

__version__ = "0.1.0"

try:
    from gymnasium.envs.registration import register, registry
except ImportError:  # the numpy core stays usable without gymnasium
    registry = None
if registry is not None and "HRCrossing-v0" not in registry:
    register(
        id="HRCrossing-v0",
        entry_point="hrnav_env.envs.hr_crossing:HRCrossingEnv",
        # gym.make_vec(..., vectorization_mode="vector_entry_point"): the batched env
        vector_entry_point="hrnav_env.envs.vector:HRCrossingVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )
if registry is not None and "HRCrowd-v0" not in registry:
    register(
        id="HRCrowd-v0",
        entry_point="hrnav_env.envs.crowd:HRCrowdEnv",
        vector_entry_point="hrnav_env.envs.crowd:HRCrowdVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )


def __getattr__(name):
    # the environment classes pull in pymunk: import them on first use only
    if name in ("HRCrossingEnv", "HRCrossingConfig", "HRCrowdEnv", "HRCrowdConfig"):
        from . import envs

        return getattr(envs, name)
    if name in ("SafetyShield", "SafetyGymnasiumWrapper", "CostPenaltyReward"):
        from . import safety

        return getattr(safety, name)
    raise AttributeError(f"module 'hrnav_env' has no attribute {name!r}")


__all__ = [
    "MAX_EPISODE_STEPS",
    "CostPenaltyReward",
    "CrossingEstimate",
    "HRCrossingConfig",
    "HRCrossingEnv",
    "HRCrowdConfig",
    "HRCrowdEnv",
    "SafetyGymnasiumWrapper",
    "SafetyShield",
    "__version__",
    "crossing_point",
    "estimate_crossing",
    "linearization_inverse",
    "max_equal_heading_std",
    "sigma_point_inverse",
]
