"""Perception: what the robot knows of the pedestrian and itself, and how surely.

:mod:`~hrnav_env.perception.arrival` grows the present input uncertainty (tracker and
odometry) to the time of arrival at the crossing, before the paper's methods turn it into
crossing uncertainty. The tracker itself is :class:`hrnav_env.core.AgentTracker`.
"""

from .arrival import (
    grown_heading_variances,
    grown_heading_variances_batch,
    ou_chord_variance,
    ou_chord_variance_batch,
    time_to_crossing,
    time_to_crossing_batch,
)

__all__ = ["grown_heading_variances", "grown_heading_variances_batch", "ou_chord_variance",
           "ou_chord_variance_batch", "time_to_crossing", "time_to_crossing_batch"]
