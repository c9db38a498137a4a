"""Timing of the world layer: ``python benchmarks/bench_world.py``.

Prints the median time (us) of :meth:`World.step` (default substeps, both behaviours),
:meth:`World.reset`, the sensor calls, and a bare ``space.step(0.04)`` of two free discs
in a walled square (the pymunk floor the step loop is built on).
"""

from __future__ import annotations

import statistics
import time

import numpy as np
import pymunk

from hrnav_env.world.config import PedestrianConfig, WorldConfig
from hrnav_env.world.world import World


def _median_us(fn, n: int = 2000, repeats: int = 7) -> float:
    per_call = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        per_call.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(per_call)


def _bare_space() -> pymunk.Space:
    space = pymunk.Space()
    for pos, vel in (((0.0, 0.0), (0.5, 0.1)), ((4.0, 3.0), (-0.3, 0.4))):
        b = pymunk.Body(50.0, pymunk.moment_for_circle(50.0, 0.0, 0.3))
        b.position, b.velocity = pos, vel
        space.add(b, pymunk.Circle(b, 0.3))
    h = 7.0
    for a, c in (((-h, -h), (h, -h)), ((h, -h), (h, h)), ((h, h), (-h, h)), ((-h, h), (-h, -h))):
        space.add(pymunk.Segment(space.static_body, a, c, 0.05))
    return space


def _stepper(world: World, rng: np.random.Generator):
    count = [0]

    def step():
        # a mild turn keeps the robot moving; a new episode every 100 steps keeps the
        # pedestrian walking instead of parked at its goal
        count[0] += 1
        if count[0] % 100 == 0:
            world.reset(rng)
        world.step(0.8, 0.3)

    return step


def run() -> dict[str, float]:
    """Measure and return the medians (us)."""
    out: dict[str, float] = {}
    rng = np.random.default_rng(0)
    for behaviour in ("ou_walker", "social_force"):
        world = World(pedestrian=PedestrianConfig(behaviour=behaviour))
        world.reset(rng)
        label = f"World.step ({behaviour}, {world.world_config.substeps} substeps)"
        out[label] = _median_us(_stepper(world, rng))
    one = World(WorldConfig(substeps=1))
    out["World.step (ou_walker, 1 substep)"] = _median_us(_stepper(one, rng))
    world = World()
    for name in ("crossing", "paper", "head_on", "random"):
        out[f"World.reset ({name!r})"] = _median_us(lambda n=name: world.reset(rng, n), n=500)
    world.reset(rng)
    out["World.measure_pedestrian()"] = _median_us(world.measure_pedestrian)
    out["World.robot_estimate()"] = _median_us(world.robot_estimate)
    space = _bare_space()
    out["bare space.step(0.04), 2 discs + 4 walls"] = _median_us(lambda: space.step(0.04))
    return out


if __name__ == "__main__":
    for k, v in run().items():
        print(f"{k:48s} {v:7.2f} us")
