"""The batched world's state: named arrays, one row per env (and column per pedestrian).

Robots are arrays of shape ``(N,)``, pedestrians of shape ``(N, K)``; positions are *local*
(each env's own ``World`` frame, tile origin subtracted), so env ``i``'s numbers read like
a lone :class:`~hrnav_env.world.World`'s. The arrays are owned by
:class:`~hrnav_env.world.batch.BatchWorld` and updated in place; treat them as read-only.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np


def _zeros(shape, dtype=np.float64):
    return np.zeros(shape, dtype=dtype)


class _Arrays:
    """``copy()`` for the state dataclasses: the same fields, each array copied."""

    def copy(self):
        return type(self)(**{f.name: getattr(self, f.name).copy() for f in fields(self)})


@dataclass
class RobotState(_Arrays):
    """Per-env robot arrays, shape ``(N,)`` (m, rad, m/s, rad/s)."""

    x: np.ndarray
    y: np.ndarray
    #: pymunk's body angle, not wrapped (``BatchWorld.robot_theta`` wraps it to [-pi, pi])
    angle: np.ndarray
    wheel_left: np.ndarray
    wheel_right: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    goal_x: np.ndarray
    goal_y: np.ndarray
    #: robot-pedestrian contact in some physics step of the last control step
    collided: np.ndarray
    #: robot-wall contact in some physics step of the last control step
    hit_wall: np.ndarray
    #: physics steps since the env's reset
    steps: np.ndarray

    @classmethod
    def zeros(cls, n: int) -> RobotState:
        kw = {f.name: _zeros(n) for f in fields(cls)}
        kw["collided"] = _zeros(n, bool)
        kw["hit_wall"] = _zeros(n, bool)
        kw["steps"] = _zeros(n, np.int64)
        return cls(**kw)


@dataclass
class PedestrianState(_Arrays):
    """Per-pedestrian arrays, shape ``(N, K)`` (m, rad, m/s)."""

    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    #: walking direction (direction of the velocity; the last one while standing), unwrapped
    heading: np.ndarray
    #: the OU heading offset ``e`` from the goal direction
    offset: np.ndarray
    preferred_speed: np.ndarray
    goal_x: np.ndarray
    goal_y: np.ndarray
    #: reached its goal and stopped for the rest of the episode
    at_goal: np.ndarray

    @classmethod
    def zeros(cls, n: int, k: int) -> PedestrianState:
        kw = {f.name: _zeros((n, k)) for f in fields(cls)}
        kw["at_goal"] = _zeros((n, k), bool)
        return cls(**kw)
