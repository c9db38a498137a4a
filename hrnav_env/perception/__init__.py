"""Perception: what the robot knows of the pedestrian and itself, and how surely.

:mod:`~hrnav_env.perception.arrival` grows the present input uncertainty (tracker and
odometry) to the time of arrival at the crossing, before the paper's methods turn it into
crossing uncertainty; :mod:`~hrnav_env.perception.intent` estimates the pedestrian's goal
direction from its track (``risk.goal_direction``), around which that growth is then
conditioned. The tracker itself is :class:`hrnav_env.core.AgentTracker`.
"""

from .arrival import (
    goal_chord_heading,
    goal_chord_variance,
    grown_heading_variances,
    grown_heading_variances_batch,
    heading_quadrature,
    ou_chord_variance,
    ou_chord_variance_batch,
    time_to_crossing,
    time_to_crossing_batch,
)
from .intent import GoalDirection, GoalDirectionBatch, goal_estimate_variance

__all__ = ["GoalDirection", "GoalDirectionBatch", "goal_chord_heading", "goal_chord_variance",
           "goal_estimate_variance", "grown_heading_variances", "grown_heading_variances_batch",
           "heading_quadrature", "ou_chord_variance", "ou_chord_variance_batch",
           "time_to_crossing", "time_to_crossing_batch"]
