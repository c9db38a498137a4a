"""Speed of the batched world (:class:`hrnav_env.world.batch.BatchWorld`) against
Gymnasium's native ``CartPoleVectorEnv`` at the same N, in one run.

    python benchmarks/bench_batch_world.py           # N = 1, 16, 256, 1024; K = 1 and 5
    python benchmarks/bench_batch_world.py --quick   # fewer and shorter blocks

Each row is the median time per *env-step* (one control step of one env: ``substeps``
physics steps) of ``BatchWorld.step`` with a mild turn, plus the resets of an autoreset
pattern (env ``i`` is reset when its step count reaches 100, staggered over the envs), and
its ratio to ``CartPoleVectorEnv.step`` (random actions, its own autoreset) at the same N.
A lone ``World.step`` is given for scale.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _timing import cartpole_vector_step, median_per_call

from hrnav_env.world import World
from hrnav_env.world.batch import BatchWorld

SIZES = (1, 16, 256, 1024)
PEDS = (1, 5)
#: Env-steps timed per block (at least a few calls) and blocks per measurement.
FULL = (20_000, 5)
QUICK = (1_000, 3)
EPISODE = 100


def _calls(n: int, env_steps: int) -> int:
    return max(3, env_steps // n)


def time_batch(n: int, k: int, env_steps: int, repeats: int) -> float:
    world = BatchWorld(n, k)
    world.reset(seeds=list(range(n)))
    # staggered autoreset: env i starts i steps into its episode counter
    age = np.arange(n) % EPISODE
    v = np.full(n, 0.8)
    w = np.full(n, 0.3)

    def step():
        world.step(v, w)
        age[:] += 1
        done = np.flatnonzero(age >= EPISODE)
        if len(done):
            world.reset(done)
            age[done] = 0

    return median_per_call(step, _calls(n, env_steps), repeats) / n


def time_cartpole(n: int, env_steps: int, repeats: int) -> float:
    return cartpole_vector_step(n, _calls(n, env_steps), repeats)


def time_world(env_steps: int, repeats: int) -> float:
    world = World()
    rng = np.random.default_rng(0)
    world.reset(rng)
    count = [0]

    def step():
        count[0] += 1
        if count[0] % EPISODE == 0:
            world.reset(rng)
        world.step(0.8, 0.3)

    return median_per_call(step, env_steps, repeats)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer calls, few repeats")
    args = parser.parse_args(argv)
    env_steps, repeats = QUICK if args.quick else FULL
    t_world = time_world(max(200, env_steps // 10), repeats)
    print(f"{'what':<34} {'N':>5} {'us / env-step':>14} {'CartPoleVec us':>15} "
          f"{'/ CartPoleVec':>14}")
    print(f"{'World.step (one env, K=1)':<34} {1:>5} {t_world * 1e6:>14.3f} {'':>15} {'':>14}")
    for n in SIZES:
        t_cart = time_cartpole(n, env_steps, repeats)
        for k in PEDS:
            t = time_batch(n, k, env_steps, repeats)
            print(f"{f'BatchWorld.step (K={k})':<34} {n:>5} {t * 1e6:>14.3f} "
                  f"{t_cart * 1e6:>15.3f} {t / t_cart:>13.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
