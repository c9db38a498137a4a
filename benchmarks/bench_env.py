"""Speed of ``HRCrossing-v0`` next to CartPole-v1 and a bare pymunk step, in one run.

    python benchmarks/bench_env.py [--steps 20000] [--quick]

Times the raw ``env.unwrapped.step`` and ``reset`` for every ``uncertainty`` method, the
same through ``gym.make`` (TimeLimit, OrderEnforcing, PassiveEnvChecker wrappers), the
world alone (``World.step``: pymunk plus robot and pedestrian models), the tracker and the
crossing estimate alone, Gymnasium's ``CartPole-v1`` and a bare ``pymunk.Space.step`` with
two circle bodies, and the risk options ``risk.goal_direction`` and ``risk.heading_nodes``
(off by default) driven to the goal. Medians of per-call timings; ratios against CartPole
in the same run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym
from _timing import per_call

import hrnav_env  # noqa: F401  (registers HRCrossing-v0)
from hrnav_env.core import METHODS


def time_env(env, steps: int, resets: int):
    rng = np.random.default_rng(0)
    if isinstance(env.action_space, gym.spaces.Discrete):
        actions = rng.integers(0, env.action_space.n, 4096)
    else:
        actions = rng.uniform(-1, 1, (4096, 2)).astype(np.float32)
    env.reset(seed=0)
    state = {"i": 0}

    def step():
        i = state["i"] = (state["i"] + 1) & 4095
        _, _, term, trunc, _ = env.step(actions[i])
        if term or trunc:
            env.reset()

    t_step = per_call(step, steps)
    t_reset = per_call(lambda: env.reset(), resets)
    return t_step, t_reset


def time_goal_seeking(env, steps: int) -> float:
    """Per-step time of ``env`` (through ``gym.make``) driven to its goal at full speed by
    the calibration study's non-reactive policy, resetting at each episode's end: the
    states training sees, where random actions mostly leave the robot pinned to a wall and
    the pedestrian standing at its goal."""
    from hrnav_env.calibration.study import policy_action

    max_omega = env.unwrapped.config.robot.max_omega
    state = {"obs": env.reset(seed=0)[0]}

    def step():
        obs, _, term, trunc, _ = env.step(policy_action(state["obs"], 1.0, True, max_omega))
        state["obs"] = env.reset()[0] if term or trunc else obs

    return per_call(step, steps)


def bare_pymunk(steps: int) -> float:
    import pymunk

    space = pymunk.Space()
    space.gravity = (0.0, 0.0)
    bodies = []
    for x in (0.0, 3.0):
        body = pymunk.Body(50.0, pymunk.moment_for_circle(50.0, 0.0, 0.3))
        body.position = (x, 0.0)
        space.add(body, pymunk.Circle(body, 0.3))
        bodies.append(body)
    bodies[0].velocity = (1.0, 0.0)
    return per_call(lambda: space.step(0.04), steps)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    steps = 500 if args.quick else args.steps
    resets = 100 if args.quick else 2000
    rows = []
    cart = gym.make("CartPole-v1").unwrapped
    t_cart, t_cart_reset = time_env(cart, steps, resets)
    rows.append(("CartPole-v1 (raw)", t_cart, t_cart_reset))
    t_pm = bare_pymunk(steps)
    rows.append(("pymunk Space.step, 2 bodies", t_pm, float("nan")))
    for method in METHODS:
        if method == "monte_carlo":
            params = {"method_params": {"n_samples": 2000}}
            n = max(100, steps // 100)
        else:
            params = {}
            n = steps if "fuzzy" not in method else max(500, steps // 10)
        env = gym.make("HRCrossing-v0", uncertainty=method, **params)
        t_s, t_r = time_env(env.unwrapped, n, max(50, resets // 10))
        rows.append((f"HRCrossing-v0 {method} (raw)", t_s, t_r))
        if method in ("linearization", "sigma_point"):
            t_s, t_r = time_env(env, n, max(50, resets // 10))
            rows.append((f"HRCrossing-v0 {method} (gym.make wrappers)", t_s, t_r))
            rows.append((f"HRCrossing-v0 {method} (gym.make, to the goal)",
                         time_goal_seeking(env, n), float("nan")))
            base = env.unwrapped
            base.reset(seed=0)
            w = base.world
            rows.append((f"  world.step ({method} env)",
                         per_call(lambda w=w: w.step(0.5, 0.0), n), float("nan")))
            rows.append((f"  crossing estimate + risk ({method})",
                         per_call(base._sense, n), float("nan")))
        env.close()
    # the risk options (off by default): what they cost on the states training sees
    for label, risk in (("goal direction", {"goal_direction": True}),
                        ("7-node quadrature", {"heading_nodes": 7})):
        env = gym.make("HRCrossing-v0", risk=risk)
        rows.append((f"HRCrossing-v0 sigma_point + {label} (to the goal)",
                     time_goal_seeking(env, max(200, steps // 4)), float("nan")))
        env.close()
    print(f"{'what':<60} {'step (us)':>10} {'reset (us)':>11} {'step / CartPole':>16}")
    for name, t_s, t_r in rows:
        print(f"{name:<60} {t_s * 1e6:>10.2f} {t_r * 1e6:>11.1f} {t_s / t_cart:>15.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
