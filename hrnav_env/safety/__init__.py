"""Risk and safety: the collision-risk cost, the action shield, cost wrappers."""

from .risk import (
    ConflictRisk,
    RiskConfig,
    arrival_risk,
    arrival_risk_batch,
    conflict_event,
    conflict_probability,
    conflict_probability_batch,
    conflict_risk,
    conflict_risk_batch,
    event_known,
    gap_posterior,
    gap_posterior_batch,
    goal_window_factor,
    goal_window_factor_batch,
    halted_robot,
    halted_robot_batch,
    passing_risk,
    passing_risk_batch,
    robot_arrival,
    robot_arrival_batch,
    robot_path_end,
    robot_path_end_batch,
)


def __getattr__(name):
    # the wrappers import gymnasium; the risk model stays importable without it
    if name in ("SafetyShield", "VectorSafetyShield"):
        from . import shield

        return getattr(shield, name)
    if name in ("SafetyGymnasiumWrapper", "CostPenaltyReward", "VectorCostPenaltyReward"):
        from . import wrappers

        return getattr(wrappers, name)
    raise AttributeError(f"module 'hrnav_env.safety' has no attribute {name!r}")


__all__ = ["ConflictRisk", "CostPenaltyReward", "RiskConfig", "SafetyGymnasiumWrapper",
           "SafetyShield", "VectorCostPenaltyReward", "VectorSafetyShield", "arrival_risk",
           "arrival_risk_batch", "conflict_event", "conflict_probability",
           "conflict_probability_batch", "conflict_risk", "conflict_risk_batch", "event_known",
           "gap_posterior", "gap_posterior_batch", "goal_window_factor",
           "goal_window_factor_batch", "halted_robot", "halted_robot_batch", "passing_risk",
           "passing_risk_batch", "robot_arrival", "robot_arrival_batch", "robot_path_end",
           "robot_path_end_batch"]
