"""Pedestrian models of the batched world: what each pedestrian wants to do in one
physics step, for all N x K pedestrians at once.

A model implements :class:`PedestrianModel`: given the pedestrians' state (positions read
back from pymunk, the OU offsets already advanced by the world) and the robots' state of
this step, it returns the walking velocities and updates ``heading`` and ``at_goal`` in
place. Contacts are applied afterwards by the world, the same for every model. The two
models here are the behaviours of :class:`hrnav_env.world.World`, vectorised with the same
floating-point operations in the same order:

* :class:`OUWalker` (``"ou_walker"``): preferred speed along goal direction + ``e``; stops
  for good within ``goal_tolerance`` of the goal;
* :class:`RobotAvoidingWalker` (``"social_force"``): the walker plus World's velocity-level
  repulsion from the robot of its own env.

A social-force model with pedestrian-pedestrian terms (issue 10) fits the same interface:
it gets every pedestrian of an env in one row of ``(N, K)`` arrays.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ..config import PedestrianConfig
from ..world import SOCIAL_CLOSING_REF
from .state import PedestrianState


@dataclass
class RobotView:
    """What a pedestrian sees of its env's robot this step: position before the step and
    the velocity handed to pymunk for it (m, m/s), arrays of shape ``(N, 1)``."""

    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray


class PedestrianModel(ABC):
    """Walking velocities of all pedestrians for one physics step."""

    def __init__(self, pedestrian: PedestrianConfig, robot_radius: float):
        self.config = pedestrian
        self.robot_radius = float(robot_radius)

    @abstractmethod
    def velocity(self, peds: PedestrianState, robot: RobotView) -> tuple[np.ndarray, np.ndarray]:
        """``(vx, vy)`` of shape ``(N, K)`` (m/s); updates ``peds.heading`` (direction walked)
        and ``peds.at_goal`` in place."""


class OUWalker(PedestrianModel):
    """Preferred speed along the goal direction plus the OU offset ``peds.offset``."""

    def velocity(self, peds, robot):
        self._moving, ex, ey = self._aim(peds)
        return self._walk(peds, ex, ey)

    def _aim(self, peds: PedestrianState):
        dx = peds.goal_x - peds.x
        dy = peds.goal_y - peds.y
        moving = ~peds.at_goal
        reach = moving & (dx * dx + dy * dy <= self.config.goal_tolerance ** 2)
        if reach.any():
            peds.at_goal |= reach
            moving &= ~reach
        np.copyto(peds.heading, np.arctan2(dy, dx) + peds.offset, where=moving)
        return moving, np.cos(peds.heading), np.sin(peds.heading)

    def _walk(self, peds, ex, ey):
        moving = self._moving
        vp = peds.preferred_speed
        return np.where(moving, vp * ex, 0.0), np.where(moving, vp * ey, 0.0)


class RobotAvoidingWalker(OUWalker):
    """The walker plus World's repulsive velocity from the robot (``"social_force"``):
    slows down and sidesteps when the robot is close, ahead and approaching."""

    def velocity(self, peds, robot):
        pc = self.config
        moving, ex, ey = self._aim(peds)
        self._moving = moving
        pvx, pvy = self._walk(peds, ex, ey)
        nx = peds.x - robot.x
        ny = peds.y - robot.y
        dist = np.hypot(nx, ny)
        near = moving & (dist > 1e-9)
        if not near.any():
            return pvx, pvy
        safe = np.where(near, dist, 1.0)
        nx = nx / safe
        ny = ny / safe
        vp = peds.preferred_speed
        ne = nx * ex + ny * ey
        closing = (nx * robot.vx + ny * robot.vy - vp * ne) / SOCIAL_CLOSING_REF
        act = near & (closing > 0.0) & (ne < 1.0)
        if not act.any():
            return pvx, pvy
        gap = dist - (self.robot_radius + pc.radius)
        amp = (pc.social_strength * np.exp(-np.maximum(gap, 0.0) * (1.0 / pc.social_range))
               * 0.5 * (1.0 - ne) * np.minimum(closing, 1.0))
        side = float(pc.social_sidestep)
        s = np.where(ex * ny - ey * nx > 0.0, side, -side)
        pvx = np.where(act, pvx + amp * (nx - s * ey), pvx)
        pvy = np.where(act, pvy + amp * (ny + s * ex), pvy)
        sp2 = pvx * pvx + pvy * pvy
        cap = act & (sp2 > vp * vp)
        if cap.any():
            c = np.where(cap, vp / np.sqrt(np.where(cap, sp2, 1.0)), 1.0)
            pvx = np.where(cap, pvx * c, pvx)
            pvy = np.where(cap, pvy * c, pvy)
        np.copyto(peds.heading, np.arctan2(pvy, pvx), where=act & (sp2 > 1e-18))
        return pvx, pvy


def make_model(pedestrian: PedestrianConfig, robot_radius: float) -> PedestrianModel:
    """The model of ``pedestrian.behaviour`` (World's rule: ``"social_force"`` with strength
    0 is the plain walker)."""
    if pedestrian.behaviour == "social_force" and pedestrian.social_strength > 0.0:
        return RobotAvoidingWalker(pedestrian, robot_radius)
    return OUWalker(pedestrian, robot_radius)
