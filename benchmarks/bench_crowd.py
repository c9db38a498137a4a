"""Cost of HRCrowd-v0 (K pedestrians per env) against HRCrossing-v0's vector env (K = 1),
per env-step, in one run; with CartPoleVectorEnv at the same N as the machine's reference.

    python benchmarks/bench_crowd.py            # N = 256, K = 1, 5, 10 (and K = 5 with
                                                # ORCA pedestrians when pyrvo is installed)
    python benchmarks/bench_crowd.py --quick

Both envs get the same GoToGoal-like actions (full speed, a mild turn) and autoreset as
they run. Issue 10's target: K = 5 costs <= 2.5x the K = 1 vector env per env-step.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from _timing import cartpole_vector_step, median_per_call

from hrnav_env.envs import HRCrossingVectorEnv, HRCrowdVectorEnv

FULL = (20_000, 5)
QUICK = (1_000, 3)


def time_env(env, env_steps: int, repeats: int) -> float:
    n = env.num_envs
    env.reset(seed=0)
    actions = np.tile(np.float32([1.0, 0.2]), (n, 1))
    return median_per_call(lambda: env.step(actions), max(3, env_steps // n), repeats) / n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer and shorter blocks")
    ap.add_argument("--num-envs", type=int, default=256)
    args = ap.parse_args(argv)
    env_steps, repeats = QUICK if args.quick else FULL
    n = args.num_envs
    ref = cartpole_vector_step(n, max(3, env_steps // n), repeats)
    base = time_env(HRCrossingVectorEnv(n), env_steps, repeats)
    print(f"N = {n}; CartPoleVectorEnv {ref * 1e6:.3f} us/env-step (reference)")
    print(f"{'env':<26}{'us/env-step':>12}{'x K=1':>8}{'x CartPole':>12}")
    print(f"{'HRCrossing-v0 (K = 1)':<26}{base * 1e6:>12.2f}{1.0:>7.2f}x{base / ref:>11.1f}x")
    rows = [(f"HRCrowd-v0 (K = {k})", {"n_peds": k}) for k in (1, 5, 10)]
    if importlib.util.find_spec("pyrvo") is not None:  # the optional ORCA pedestrians
        rows.append(("HRCrowd-v0 (K = 5, orca)", {"n_peds": 5, "behaviour": "orca"}))
    for name, kw in rows:
        t = time_env(HRCrowdVectorEnv(n, **kw), env_steps, repeats)
        print(f"{name:<26}{t * 1e6:>12.2f}{t / base:>7.2f}x{t / ref:>11.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
