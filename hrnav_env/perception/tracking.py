"""The pedestrian tracker both environments build from their configuration.

One place for the settings: the sigma-point Kalman tracker of the core
(:class:`hrnav_env.core.AgentTracker`) fed by the noisy sensor, with the estimator's random
walks and a speed prior from the pedestrians' walking speeds.
"""

from __future__ import annotations

import math

from ..core.kalman import AgentTracker


def tracker_from_config(cfg) -> AgentTracker | None:
    """The tracker of an :class:`~hrnav_env.envs.HRCrossingConfig`, or None for
    ``estimator.tracker="none"``.

    Measurement stds are the sensor's (floored at 1e-6: the filter needs a positive noise);
    the speed prior std is the spread of a uniform draw over ``pedestrian.speed_range``
    (floored at 0.05 m/s), its mean set by the caller at ``initialize``.
    """
    est = cfg.estimator
    if est.tracker != "ukf":
        return None
    lo, hi = cfg.pedestrian.speed_range
    return AgentTracker(
        heading_std_meas=max(cfg.sensor.heading_std, 1e-6),
        position_std_meas=max(cfg.sensor.position_std, 1e-6),
        heading_walk_std=est.tracker_heading_rate_std,
        speed_walk_std=est.tracker_speed_rate_std,
        speed_std0=max((hi - lo) / math.sqrt(12.0), 0.05),
    )
