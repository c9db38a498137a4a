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

* :class:`ORCAWalker` (``"orca"``): the walker's velocity as the preferred one of ORCA
  (:mod:`hrnav_env.world.orca`), which avoids the env's other pedestrians, its robot and
  the walls; World calls the same :class:`~hrnav_env.world.orca.OrcaCrowd` for its one
  pedestrian.

With ``PedestrianConfig.crowd_strength > 0`` and more than one pedestrian per env, either
of the first two models is wrapped in a :class:`CrowdWalker`, which adds a repulsion from the other
pedestrians of the same env (:func:`crowd_push`). It follows the social force model of
Helbing & Molnar ("Social force model for pedestrian dynamics", Phys. Rev. E 51, 1995):
each neighbour ``j`` pushes pedestrian ``i`` away along the unit vector ``n_ij`` from
``j`` to ``i``, with a strength that falls off exponentially with the gap between the
bodies and counts more when ``j`` is in front of ``i`` than when it is behind (Helbing &
Molnar scale down what lies outside the field of view by a constant; here the weight
changes smoothly with the angle). As for the robot term here, it is applied at the level
of velocities (a quasi-static social force)::

    v_i = v_H u(psi_i) [+ robot term] + sum_j A exp(-gap_ij / B) w_ij n_ij,
    w_ij = lambda + (1 - lambda) (1 + cos phi_ij) / 2,     then |v_i| capped at v_H

with ``A = crowd_strength``, ``B = crowd_range``, ``lambda = crowd_anisotropy``, ``phi_ij``
the angle between ``i``'s intended walking direction ``u(psi_i)`` and the direction to
``j`` (``w = 1`` dead ahead, ``lambda`` right behind) and ``gap`` clipped at 0 while the
bodies overlap (the contact response then separates them). The pair terms are arrays
over (neighbour, env, pedestrian), ``(K, N, K)``, with no loop over envs, so a pedestrian
only ever feels those of its own env. A pedestrian at its goal
stays where it is but still repels the others. With strength 0 :func:`make_model`
returns the plain model, and with one pedestrian per env :class:`CrowdWalker` hands over
to it: trajectories are then bit for bit those without the crowd term.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ..config import PedestrianConfig, WorldConfig
from ..maps import FloorMap
from ..orca import OrcaCrowd, import_pyrvo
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

    def begin_control_step(self) -> None:
        """Called by the world before the physics steps of each control step (a model
        that decides at the control rate resets its decision here); nothing by default."""
        return None


class OUWalker(PedestrianModel):
    """Preferred speed along the goal direction plus the OU offset ``peds.offset``."""

    def velocity(self, peds, robot):
        moving, ex, ey = self._aim(peds)
        return self._walk(peds, moving, ex, ey)

    def _aim(self, peds: PedestrianState):
        """Which pedestrians still walk, and the unit vector of their intended heading
        (goal direction + OU offset, written to ``peds.heading``)."""
        dx = peds.goal_x - peds.x
        dy = peds.goal_y - peds.y
        moving = ~peds.at_goal
        reach = moving & (dx * dx + dy * dy <= self.config.goal_tolerance ** 2)
        if reach.any():
            peds.at_goal |= reach
            moving &= ~reach
        np.copyto(peds.heading, np.arctan2(dy, dx) + peds.offset, where=moving)
        return moving, np.cos(peds.heading), np.sin(peds.heading)

    @staticmethod
    def _walk(peds, moving, ex, ey):
        vp = peds.preferred_speed
        return np.where(moving, vp * ex, 0.0), np.where(moving, vp * ey, 0.0)

    def _push(self, peds, robot, moving, ex, ey, pvx, pvy):
        """Velocities with this model's repulsion added, and where it acted (None: nowhere;
        the speed is capped and the heading follows the velocity there)."""
        return pvx, pvy, None


def _cap(peds: PedestrianState, pvx, pvy, act):
    """Speeds above the preferred one scaled down to it where ``act``; the heading turned
    to the velocity there (World's rule)."""
    vp = peds.preferred_speed
    sp2 = pvx * pvx + pvy * pvy
    cap = act & (sp2 > vp * vp)
    if cap.any():
        c = np.where(cap, vp / np.sqrt(np.where(cap, sp2, 1.0)), 1.0)
        pvx = np.where(cap, pvx * c, pvx)
        pvy = np.where(cap, pvy * c, pvy)
    np.copyto(peds.heading, np.arctan2(pvy, pvx), where=act & (sp2 > 1e-18))
    return pvx, pvy


class RobotAvoidingWalker(OUWalker):
    """The walker plus World's repulsive velocity from the robot (``"social_force"``):
    slows down and sidesteps when the robot is close, ahead and approaching."""

    def velocity(self, peds, robot):
        moving, ex, ey = self._aim(peds)
        pvx, pvy = self._walk(peds, moving, ex, ey)
        pvx, pvy, act = self._push(peds, robot, moving, ex, ey, pvx, pvy)
        if act is None:
            return pvx, pvy
        return _cap(peds, pvx, pvy, act)

    def _push(self, peds, robot, moving, ex, ey, pvx, pvy):
        pc = self.config
        nx = peds.x - robot.x
        ny = peds.y - robot.y
        dist = np.hypot(nx, ny)
        near = moving & (dist > 1e-9)
        if not near.any():
            return pvx, pvy, None
        safe = np.where(near, dist, 1.0)
        nx = nx / safe
        ny = ny / safe
        vp = peds.preferred_speed
        ne = nx * ex + ny * ey
        closing = (nx * robot.vx + ny * robot.vy - vp * ne) / SOCIAL_CLOSING_REF
        act = near & (closing > 0.0) & (ne < 1.0)
        if not act.any():
            return pvx, pvy, None
        gap = dist - (self.robot_radius + pc.radius)
        amp = (pc.social_strength * np.exp(-np.maximum(gap, 0.0) * (1.0 / pc.social_range))
               * 0.5 * (1.0 - ne) * np.minimum(closing, 1.0))
        side = float(pc.social_sidestep)
        s = np.where(ex * ny - ey * nx > 0.0, side, -side)
        pvx = np.where(act, pvx + amp * (nx - s * ey), pvx)
        pvy = np.where(act, pvy + amp * (ny + s * ex), pvy)
        return pvx, pvy, act


def crowd_push(x: np.ndarray, y: np.ndarray, ex: np.ndarray, ey: np.ndarray,
               moving: np.ndarray, pedestrian: PedestrianConfig
               ) -> tuple[np.ndarray, np.ndarray]:
    """Repulsive velocity on each pedestrian from the others of its env (module docstring).

    ``x``, ``y``: positions (m), ``ex``, ``ey``: unit intended headings, ``moving``: which
    pedestrians walk (only they are pushed); all of shape ``(N, K)``. Returns ``(dvx,
    dvy)`` of shape ``(N, K)``: the summed push (m/s), 0 where not moving. A neighbour at
    exactly the same spot has no direction and pushes nothing (the contact response
    separates the bodies); one nearer than 1e-9 m pushes by at most its full amplitude.
    """
    pc = pedestrian
    # pair terms as [j, e, i]: neighbour j of pedestrian i in env e, ``(dx, dy)`` from j
    # to i. j leads so the sum over neighbours adds contiguous blocks (numpy is slow at
    # reducing a short last axis); in-place steps keep the temporaries few.
    # (x.T repeated along i, then subtracted from x broadcast over j: numpy's broadcast of
    # a length-1 last axis is slow, a repeat is not)
    n, k = x.shape
    dx = np.subtract(x, x.T.repeat(k).reshape(k, n, k))
    dy = np.subtract(y, y.T.repeat(k).reshape(k, n, k))
    d = dx * dx
    d += dy * dy
    np.sqrt(d, out=d)
    # 1 / distance, bounded: j == i (dx = dy = 0) then adds exactly 0, without a mask
    inv = np.maximum(d, 1e-9)
    np.divide(1.0, inv, out=inv)
    # anisotropy lambda + (1 - lambda) (1 + cos phi) / 2, cos phi = -n_ij . u(psi_i)
    lam = float(pc.crowd_anisotropy)
    c1 = -0.5 * (1.0 - lam)
    w = dx * (c1 * ex)
    w += dy * (c1 * ey)
    w *= inv
    w += 0.5 * (1.0 + lam)
    # strength exp(-max(gap, 0) / range) w / distance, in d's buffer
    np.subtract(2.0 * pc.radius, d, out=d)
    d *= 1.0 / pc.crowd_range
    np.minimum(d, 0.0, out=d)
    np.exp(d, out=d)
    d *= w
    d *= inv
    d *= pc.crowd_strength
    dx *= d
    dy *= d
    return (np.where(moving, _sum_leading(dx), 0.0),
            np.where(moving, _sum_leading(dy), 0.0))


def _sum_leading(a: np.ndarray) -> np.ndarray:
    """``a.sum(axis=0)`` bit for bit (numpy adds the blocks of a leading axis one after the
    other), in fewer passes for the short leading axis of the pair terms."""
    out = a[0] + a[1] if len(a) > 1 else a[0].copy()
    for j in range(2, len(a)):
        out += a[j]
    return out


class CrowdWalker(PedestrianModel):
    """A model plus the pedestrian-pedestrian repulsion of :func:`crowd_push`, the sum
    capped at the preferred speed (module docstring). With one pedestrian per env it is
    exactly the wrapped model."""

    def __init__(self, base: OUWalker):
        super().__init__(base.config, base.robot_radius)
        self.base = base

    def velocity(self, peds, robot):
        base = self.base
        if peds.x.shape[1] < 2:
            return base.velocity(peds, robot)
        moving, ex, ey = base._aim(peds)
        pvx, pvy = base._walk(peds, moving, ex, ey)
        pvx, pvy, _ = base._push(peds, robot, moving, ex, ey, pvx, pvy)
        dvx, dvy = crowd_push(peds.x, peds.y, ex, ey, moving, self.config)
        pvx = pvx + dvx
        pvy = pvy + dvy
        # the push never vanishes (exponential), so every walking pedestrian feels it
        # (the robot term only acts on walking ones too): cap them all
        return _cap(peds, pvx, pvy, moving)


class ORCAWalker(OUWalker):
    """ORCA over the walker (``"orca"``): each walking pedestrian's preferred velocity is
    :class:`OUWalker`'s (preferred speed along goal direction + OU offset), ORCA's
    velocity is the one it walks (:class:`~hrnav_env.world.orca.OrcaCrowd`: the other
    pedestrians of its env, its robot at the commanded velocity, the floor's walls). A
    pedestrian at its goal stands (velocity 0) and is avoided as a standing agent; the
    heading follows the velocity walked.

    ORCA decides once per control step, in its first physics step, and the velocity is
    held over the others (a pedestrian that reaches its goal meanwhile still stops), as
    CrowdNav's pedestrians decide once per env step: the RVO2 calls cost several times the
    rest of the crowd's step, so solving every physics step would triple them."""

    def __init__(self, pedestrian: PedestrianConfig, robot_radius: float, world: WorldConfig):
        super().__init__(pedestrian, robot_radius)
        import_pyrvo()  # a missing dependency fails when the env is built, not in its step
        self._dt = float(world.control_dt)  # ORCA's time step: how long a decision holds
        self._outline = FloorMap(world).outline()
        self._crowd: OrcaCrowd | None = None
        self._held: tuple[np.ndarray, np.ndarray] | None = None

    def begin_control_step(self) -> None:
        self._held = None

    def velocity(self, peds, robot):
        moving, ex, ey = self._aim(peds)
        if self._held is None:  # the control step's first physics step: ORCA decides
            self._held = self._solve(peds, robot, moving, ex, ey)
        vx, vy = self._held
        pvx = np.where(moving, vx, 0.0)
        pvy = np.where(moving, vy, 0.0)
        np.copyto(peds.heading, np.arctan2(pvy, pvx), where=moving & (pvx * pvx + pvy * pvy
                                                                      > 1e-18))
        return pvx, pvy

    def _solve(self, peds, robot, moving, ex, ey) -> tuple[np.ndarray, np.ndarray]:
        """ORCA's velocities of all pedestrians, (N, K) each (m/s)."""
        pref_x, pref_y = self._walk(peds, moving, ex, ey)
        crowd = self._crowd
        if crowd is None:  # the world's (N, K), known from its first step
            crowd = self._crowd = OrcaCrowd(*peds.x.shape, self.config, self.robot_radius,
                                            self._dt, self._outline)
        # peds.vx, vy: the velocities walked in the last control step (the world's state,
        # set at each reset), so an env's episode never depends on the ones before it
        vx, vy = crowd.velocities(
            peds.x.tolist(), peds.y.tolist(), peds.vx.tolist(), peds.vy.tolist(),
            pref_x.tolist(), pref_y.tolist(), peds.preferred_speed.tolist(),
            robot.x[:, 0].tolist(), robot.y[:, 0].tolist(), robot.vx[:, 0].tolist(),
            robot.vy[:, 0].tolist())
        return np.array(vx), np.array(vy)


def make_model(pedestrian: PedestrianConfig, robot_radius: float,
               world: WorldConfig | None = None) -> PedestrianModel:
    """The model of ``pedestrian.behaviour`` (World's rule: ``"social_force"`` with strength
    0 is the plain walker), wrapped in :class:`CrowdWalker` when ``crowd_strength > 0``;
    ``"orca"`` (which needs ``world``: its time step and walls) is never wrapped."""
    if pedestrian.behaviour == "orca":
        if world is None:
            raise ValueError("make_model: behaviour 'orca' needs world (a WorldConfig: the "
                             "physics step and the floor's walls)")
        return ORCAWalker(pedestrian, robot_radius, world)
    if pedestrian.behaviour == "social_force" and pedestrian.social_strength > 0.0:
        model = RobotAvoidingWalker(pedestrian, robot_radius)
    else:
        model = OUWalker(pedestrian, robot_radius)
    if pedestrian.crowd_strength > 0.0:
        return CrowdWalker(model)
    return model
