"""Speed of the native vector env (:class:`hrnav_env.envs.HRCrossingVectorEnv`) against
Gymnasium's ``CartPoleVectorEnv`` and the single ``HRCrossing-v0`` env, in one run.

    python benchmarks/bench_vector_env.py           # N = 1, 16, 256, 1024
    python benchmarks/bench_vector_env.py --quick   # fewer and shorter blocks
    python benchmarks/bench_vector_env.py --actions random   # an untrained policy's actions

Each row is the median time per *env-step* (one control step of one env, with its
SAME_STEP autoresets) of ``HRCrossingVectorEnv.step`` under GoToGoal-like actions (full
speed, a mild turn), the same for ``CartPoleVectorEnv.step`` (random actions) at the
same N, and the ratio of the single env's time per step (``gym.make``, same actions,
reset when an episode ends) to the vector env's: the speed-up in env-steps per second.
The ``pymunk floor`` column is ``Space.step`` alone (the env's own space, ``substeps``
calls per control step) per env-step: what no change outside pymunk can go below.

``--actions random`` drives both envs with clipped standard normals instead (what PPO's
untrained Gaussian policy sends): robots then sit against walls, every physics step has
contacts, and a step costs more per env than under the GoToGoal-like default.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from _timing import cartpole_vector_step, median_per_call

import hrnav_env  # noqa: F401  (registers HRCrossing-v0)
from hrnav_env.envs import HRCrossingVectorEnv

SIZES = (1, 16, 256, 1024)
#: Env-steps timed per block (at least a few calls) and blocks per measurement.
FULL = (20_000, 5)
QUICK = (1_000, 3)


def _calls(n: int, env_steps: int) -> int:
    return max(3, env_steps // n)


def _action_rows(kind: str, rows: int, n: int) -> np.ndarray:
    """``rows`` action arrays of shape (n, 2): GoToGoal-like (full speed, a mild turn) or
    clipped standard normals (an untrained Gaussian policy's)."""
    if kind == "goal":
        return np.tile(np.float32([1.0, 0.2]), (rows, n, 1))
    rng = np.random.default_rng(0)
    return np.clip(rng.normal(0.0, 1.0, (rows, n, 2)), -1.0, 1.0).astype(np.float32)


def time_vector(n: int, env_steps: int, repeats: int, kind: str = "goal") -> float:
    env = HRCrossingVectorEnv(num_envs=n)
    env.reset(seed=0)
    actions = _action_rows(kind, 64, n)
    state = {"i": 0}

    def step():
        env.step(actions[state["i"] % 64])
        state["i"] += 1

    for _ in range(100 if kind == "random" else 0):  # into the walls, as training is
        step()
    return median_per_call(step, _calls(n, env_steps), repeats) / n


def time_pymunk_floor(n: int, env_steps: int, repeats: int) -> float:
    """``Space.step`` of the vector env's space, ``substeps`` times, per env-step."""
    env = HRCrossingVectorEnv(num_envs=n)
    env.reset(seed=0)
    env.step(np.tile(np.float32([1.0, 0.2]), (n, 1)))  # bodies moving, as in a step
    space, dt, sub = env.world.space, env.config.world.dt, env.config.world.substeps

    def physics():
        for _ in range(sub):
            space.step(dt)

    return median_per_call(physics, _calls(n, env_steps), repeats) / n


def time_cartpole(n: int, env_steps: int, repeats: int) -> float:
    return cartpole_vector_step(n, _calls(n, env_steps), repeats)


def time_single(env_steps: int, repeats: int, kind: str = "goal") -> float:
    env = gym.make("HRCrossing-v0")
    env.reset(seed=0)
    actions = _action_rows(kind, 64, 1)[:, 0]
    state = {"i": 0}

    def step():
        _, _, term, trunc, _ = env.step(actions[state["i"] % 64])
        state["i"] += 1
        if term or trunc:
            env.reset()

    return median_per_call(step, env_steps, repeats)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer calls, few repeats")
    parser.add_argument("--actions", choices=("goal", "random"), default="goal",
                        help="GoToGoal-like (default) or clipped-normal random actions")
    args = parser.parse_args(argv)
    env_steps, repeats = QUICK if args.quick else FULL
    t_single = time_single(max(200, env_steps // 10), repeats, args.actions)
    print(f"actions: {args.actions}")
    print(f"{'what':<28} {'N':>5} {'us / env-step':>14} {'steps/s':>10} "
          f"{'CartPoleVec us':>15} {'/ CartPoleVec':>14} {'vs single':>10} "
          f"{'pymunk floor us':>16} {'floor / CartPoleVec':>20}")
    print(f"{'HRCrossing-v0 (single env)':<28} {1:>5} {t_single * 1e6:>14.3f} "
          f"{1 / t_single:>10.0f} {'':>15} {'':>14} {'1.0x':>10}")
    for n in SIZES:
        t_cart = time_cartpole(n, env_steps, repeats)
        t = time_vector(n, env_steps, repeats, args.actions)
        t_floor = time_pymunk_floor(n, env_steps, repeats)
        print(f"{'HRCrossingVectorEnv':<28} {n:>5} {t * 1e6:>14.3f} {1 / t:>10.0f} "
              f"{t_cart * 1e6:>15.3f} {t / t_cart:>13.1f}x {t_single / t:>9.1f}x "
              f"{t_floor * 1e6:>16.3f} {t_floor / t_cart:>19.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
