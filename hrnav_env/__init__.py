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
#: id -> (single-env entry point, vector entry point) of the registered environments
ENVS = {
    "HRCrossing-v0": ("hrnav_env.envs.hr_crossing:HRCrossingEnv",
                      "hrnav_env.envs.vector:HRCrossingVectorEnv"),
    "HRCrowd-v0": ("hrnav_env.envs.crowd:HRCrowdEnv", "hrnav_env.envs.crowd:HRCrowdVectorEnv"),
}
for _id, (_single, _vector) in ENVS.items():
    if registry is not None and _id not in registry:
        # gym.make_vec(..., vectorization_mode="vector_entry_point") builds the batched env
        register(id=_id, entry_point=_single, vector_entry_point=_vector,
                 max_episode_steps=MAX_EPISODE_STEPS)
del _id, _single, _vector

def env_classes(env_id: str) -> tuple[type, type]:
    """``(single env class, vector env class)`` of a registered hrnav env id (``ENVS``; with
    or without the ``hrnav_env:`` prefix). ``ValueError`` for any other id."""
    import importlib

    bare = env_id.split(":", 1)[-1] if isinstance(env_id, str) else None
    if bare not in ENVS:
        raise ValueError(f"env_id must be one of {sorted(ENVS)}; got {env_id!r}")
    classes = []
    for entry in ENVS[bare]:
        module, name = entry.split(":")
        classes.append(getattr(importlib.import_module(module), name))
    return classes[0], classes[1]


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
    "ENVS",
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
    "env_classes",
    "estimate_crossing",
    "linearization_inverse",
    "max_equal_heading_std",
    "sigma_point_inverse",
]
