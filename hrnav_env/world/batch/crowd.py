"""Episodes with K pedestrians against one robot, drawn with the existing scenario sampler.

The CrowdNav layouts (``"circle_crossing"``, ``"square_crossing"``) place a whole crowd
themselves: :func:`sample_crowd` hands them to
:func:`~hrnav_env.world.scenarios.sample_crowd_layout`. For the other scenarios,
:func:`sample_crowd` draws one episode with :func:`~hrnav_env.world.scenarios.sample_scenario`
(robot and pedestrian 0, so K = 1 is exactly that draw), then for each further pedestrian
draws another episode of the same scenario and moves it rigidly (rotation + translation)
so that its robot start pose lands on the first robot's. The moved pedestrian keeps its
encounter with the robot (crossing angle, distances, arrival-time gap, conflict flag), now
against the real robot. A moved pedestrian whose path leaves the free floor, or whose
start is too close to the robot or to an earlier pedestrian, is redrawn (up to
``ScenarioConfig.max_attempts`` draws per pedestrian).
"""

from __future__ import annotations

import math

import numpy as np

from ..._validate import check_integer
from ..config import CROWD_SCENARIOS, PedestrianConfig, RobotConfig, ScenarioConfig
from ..maps import FloorMap
from ..scenarios import (
    MIN_START_GAP,
    ScenarioSpec,
    _Ctx,
    sample_crowd_layout,
    sample_scenario,
)


def _moved(spec: ScenarioSpec, onto: ScenarioSpec) -> ScenarioSpec:
    """``spec`` moved rigidly so that its robot start pose becomes ``onto``'s."""
    x0, y0, t0 = spec.robot_start
    x1, y1, t1 = onto.robot_start
    rot = t1 - t0
    c, s = math.cos(rot), math.sin(rot)

    def move(p):
        dx, dy = p[0] - x0, p[1] - y0
        return (x1 + c * dx - s * dy, y1 + s * dx + c * dy)

    return ScenarioSpec(
        name=spec.name,
        robot_start=onto.robot_start,
        robot_goal=onto.robot_goal,
        ped_start=move(spec.ped_start),
        ped_goal=move(spec.ped_goal),
        ped_speed=spec.ped_speed,
        arrival_gap=spec.arrival_gap,
        conflict=spec.conflict,
        crossing=None if spec.crossing is None else move(spec.crossing),
    )


def sample_crowd(rng: np.random.Generator, name: str, k: int, scenario: ScenarioConfig,
                 robot: RobotConfig, pedestrian: PedestrianConfig,
                 floor: FloorMap) -> tuple[ScenarioSpec, ...]:
    """``k`` specs sharing one robot (see the module docstring), drawn from ``rng`` only.

    Raises ``ValueError`` for ``k < 1`` and the ``"paper"`` scenario with ``k > 1`` (its
    one pedestrian is fixed) and ``RuntimeError`` when no valid pedestrian is found.
    """
    k = check_integer(k, "k", 1)
    if name in CROWD_SCENARIOS:
        return sample_crowd_layout(rng, name, k, scenario, robot, pedestrian, floor)
    first = sample_scenario(rng, name, scenario, robot, pedestrian, floor)
    specs = [first]
    if k == 1:
        return (first,)
    if name == "paper":
        raise ValueError("scenario 'paper' has a single fixed pedestrian: it needs n_peds = 1; "
                         f"got n_peds = {k}")
    ctx = _Ctx(scenario, robot, pedestrian, floor)
    rx, ry = first.robot_start[0], first.robot_start[1]
    ped_gap = 2.0 * pedestrian.radius + MIN_START_GAP
    while len(specs) < k:
        for _ in range(scenario.max_attempts):
            cand = _moved(sample_scenario(rng, name, scenario, robot, pedestrian, floor), first)
            (hx, hy), (gx, gy) = cand.ped_start, cand.ped_goal
            if not floor.segment_free(hx, hy, gx, gy, ctx.m_h):
                continue
            if math.hypot(hx - rx, hy - ry) < ctx.min_start:
                continue
            if any(math.hypot(hx - o.ped_start[0], hy - o.ped_start[1]) < ped_gap
                   for o in specs):
                continue
            specs.append(cand)
            break
        else:
            raise RuntimeError(
                f"scenario {name!r}: no place for pedestrian {len(specs)} of {k} in "
                f"{scenario.max_attempts} attempts on this floor; use fewer pedestrians "
                "or a larger floor")
    return tuple(specs)

