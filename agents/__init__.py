"""Agents for ``HRCrossing-v0``: rule-based baselines, evaluation (and PPO training).

``import agents`` is cheap (numpy only): the baselines are imported eagerly, the
evaluation API (:mod:`agents.evaluation`, which needs gymnasium and, for plots, matplotlib)
on first use of one of its names.
"""

from .baselines import (
    BASELINES,
    OBSERVATION_ENV_KWARGS,
    OBSERVATION_SIZES,
    GoToGoal,
    RiskYield,
    TTCYield,
    observation_mode,
)

_EVALUATE_NAMES = (
    "EVAL_SEED_START",
    "EpisodeResult",
    "evaluate_policies",
    "paired_comparison",
    "run_episodes",
    "summarize",
    "sweep",
    "wilson_interval",
)


def __getattr__(name):
    if name in _EVALUATE_NAMES:
        from . import evaluation

        return getattr(evaluation, name)
    raise AttributeError(f"module 'agents' has no attribute {name!r}")


__all__ = [
    "BASELINES",
    "EVAL_SEED_START",
    "OBSERVATION_ENV_KWARGS",
    "OBSERVATION_SIZES",
    "EpisodeResult",
    "GoToGoal",
    "RiskYield",
    "TTCYield",
    "evaluate_policies",
    "observation_mode",
    "paired_comparison",
    "run_episodes",
    "summarize",
    "sweep",
    "wilson_interval",
]
