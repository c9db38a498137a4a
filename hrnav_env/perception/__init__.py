"""Perception: what the robot knows of the pedestrian and itself, and how surely.

:mod:`~hrnav_env.perception.arrival` grows the present input uncertainty (tracker and
odometry) to the time of arrival at the crossing, before the paper's methods turn it into
crossing uncertainty. The tracker itself is :class:`hrnav_env.core.AgentTracker`.
"""

from .arrival import grown_heading_variances, ou_chord_variance, time_to_crossing

__all__ = ["grown_heading_variances", "ou_chord_variance", "time_to_crossing"]
