"""Timing of the world layer.

    python benchmarks/bench_world.py            # full run (seconds)
    python benchmarks/bench_world.py --quick    # fewer calls (used by a smoke test)

Prints the median time (us) of :meth:`World.step` (default substeps, both behaviours),
:meth:`World.reset`, the sensor calls, and a bare ``space.step(0.04)`` of two free discs
in a walled square (the pymunk floor the step loop is built on).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pymunk

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _timing import median_per_call

from hrnav_env.world.config import PedestrianConfig, WorldConfig
from hrnav_env.world.world import World

#: Calls per timed block and blocks per measurement (full run, ``--quick``).
FULL = (2000, 7)
QUICK = (200, 3)


def _median_us(fn, n: int = FULL[0], repeats: int = FULL[1]) -> float:
    return 1e6 * median_per_call(fn, n, repeats)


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


def run(quick: bool = False) -> dict[str, float]:
    """Measure and return the medians (us); ``quick``: fewer calls per measurement."""
    n, repeats = QUICK if quick else FULL
    n_reset = n // 4

    def median_us(fn, n=n):
        return _median_us(fn, n, repeats)

    out: dict[str, float] = {}
    rng = np.random.default_rng(0)
    for behaviour in ("ou_walker", "social_force"):
        world = World(pedestrian=PedestrianConfig(behaviour=behaviour))
        world.reset(rng)
        label = f"World.step ({behaviour}, {world.world_config.substeps} substeps)"
        out[label] = median_us(_stepper(world, rng))
    one = World(WorldConfig(substeps=1))
    out["World.step (ou_walker, 1 substep)"] = median_us(_stepper(one, rng))
    world = World()
    for name in ("crossing", "paper", "head_on", "random"):
        out[f"World.reset ({name!r})"] = median_us(lambda s=name: world.reset(rng, s),
                                                   n=n_reset)
    world.reset(rng)
    out["World.measure_pedestrian()"] = median_us(world.measure_pedestrian)
    out["World.robot_estimate()"] = median_us(world.robot_estimate)
    space = _bare_space()
    out["bare space.step(0.04), 2 discs + 4 walls"] = median_us(lambda: space.step(0.04))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer calls, few repeats")
    args = parser.parse_args(argv)
    for k, v in run(quick=args.quick).items():
        print(f"{k:48s} {v:7.2f} us")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
