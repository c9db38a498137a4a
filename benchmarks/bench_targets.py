"""Issue 10's speed targets in one run: each figure beside the reference it is a ratio of,
timed in the same process, and whether the target is met.

    python benchmarks/bench_targets.py                  # the figures the README quotes
    python benchmarks/bench_targets.py --quick          # shorter blocks, a small PPO budget
    python benchmarks/bench_targets.py --json docs/speed/targets.json --readme README.md

``--json`` keeps the figures (and the machine they came from); ``--readme`` writes the
table between the README's ``<!-- speed:start -->`` and ``<!-- speed:end -->`` lines;
``--from-json F`` regenerates that table from a kept run without timing anything.

The measurements are those of the single-purpose scripts beside this one, called here so
that one run gives the whole table: ``bench_vector_env.py`` (the vector env, the single
env, CartPoleVectorEnv and pymunk's own step), ``bench_crowd.py`` (K = 5 against K = 1),
``bench_env.py`` (the single env against CartPole-v1) and ``bench_training.py`` (PPO
through :func:`agents.ppo.train_variant`, what ``python train.py`` runs). Every figure is
a median; the machines here are shared, so a ratio is only read against its own row's
reference. The issue's sixth target, GoToGoal's statistics over 500 episodes of each env,
is a test: ``pytest -s -k go_to_goal_statistics tests/test_vector_env.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym
import numpy as np
from bench_crowd import time_env as time_vector_env
from bench_env import time_env as time_raw_env
from bench_training import train_once
from bench_vector_env import time_cartpole, time_pymunk_floor, time_single, time_vector

from agents.benchmark.readme import replace_block
from agents.ppo import load_config
from hrnav_env.envs import HRCrossingVectorEnv, HRCrowdVectorEnv

START, END = "<!-- speed:start -->", "<!-- speed:end -->"
#: (env-steps per block, blocks, single-env steps, PPO timesteps, PPO repeats)
FULL = (20_000, 5, 20_000, 40_960, 3)
QUICK = (1_000, 3, 500, 4_096, 1)
#: The training configuration the throughput target is met with (same 2048-step rollout
#: as ppo.yaml's default 8 envs x 256 steps, but not the default: it changes PPO's
#: hyperparameters, see README).
FAST_TRAINING = {"n_envs": 256, "n_steps": 8}


def measure(quick: bool) -> dict:
    """Time every target's figure and reference; seconds, steps/s and shares."""
    env_steps, repeats, single_steps, ppo_steps, ppo_repeats = QUICK if quick else FULL
    out: dict = {}
    # vector env at N = 1024 against CartPoleVectorEnv, and pymunk's own step there
    out["cartpole_vec_1024_s"] = time_cartpole(1024, max(3, env_steps // 1024), repeats)
    out["vector_1024_s"] = time_vector(1024, env_steps, repeats)
    out["pymunk_1024_s"] = time_pymunk_floor(1024, env_steps, repeats)
    # vector env at N = 256 against the single env (GoToGoal-like actions, both)
    out["single_s"] = time_single(max(200, env_steps // 10), repeats)
    out["vector_256_s"] = time_vector(256, env_steps, repeats)
    # HRCrowd-v0, K = 5, against the K = 1 vector env, N = 256
    out["crowd_k1_256_s"] = time_vector_env(HRCrossingVectorEnv(256), env_steps, repeats)
    out["crowd_k5_256_s"] = time_vector_env(HRCrowdVectorEnv(256, n_peds=5), env_steps,
                                            repeats)
    # the single env (raw, linearization) against CartPole-v1
    out["cartpole_s"] = time_raw_env(gym.make("CartPole-v1").unwrapped, single_steps, 10)[0]
    env = gym.make("HRCrossing-v0", uncertainty="linearization")
    out["single_raw_s"] = time_raw_env(env.unwrapped, single_steps, 10)[0]
    env.close()
    # PPO: python train.py's default (dummy, ppo.yaml's n_envs x n_steps) against native
    cfg = load_config()
    kinds = {"default": ("dummy", {}), "native": ("native", FAST_TRAINING)}
    runs: dict[str, list[dict]] = {k: [] for k in kinds}
    for r in range(ppo_repeats):  # interleaved, so a busy spell hits both
        for name, (kind, overrides) in kinds.items():
            runs[name].append(train_once(cfg, "risk_aware", kind, ppo_steps, r, overrides))
    for name, sessions in runs.items():
        out[f"ppo_{name}_steps_per_s"] = statistics.median(s["steps_per_s"] for s in sessions)
        out[f"ppo_{name}_env_share"] = statistics.median(s["env_share"] for s in sessions)
    base = cfg["risk_aware"]
    out["ppo_default_config"] = f"{base['n_envs']} × {base['n_steps']}"
    out["ppo_native_config"] = f"{FAST_TRAINING['n_envs']} × {FAST_TRAINING['n_steps']}"
    out["ppo_timesteps"], out["ppo_repeats"] = ppo_steps, ppo_repeats
    return out


def machine() -> dict:
    """What the figures came from: the ratios travel between machines, the times do not."""
    cpu = platform.processor()
    info = Path("/proc/cpuinfo")
    if info.exists():  # Linux: the model name (platform gives only the architecture)
        names = [ln.split(":", 1)[1].strip() for ln in info.read_text().splitlines()
                 if ln.startswith("model name")]
        cpu = names[0] if names else cpu
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__, "load_1min": round(os.getloadavg()[0], 2)}


def targets(m: dict) -> list[dict]:
    """One row per target: the figure (a ratio), the target's bound and its side, the
    references in the same run, and whether it is met."""
    us = 1e6

    def row(name, figure, bound, upper, detail):
        met = figure <= bound if upper else figure >= bound
        return {"target": name, "figure": figure, "bound": bound, "upper": upper,
                "met": bool(met), "detail": detail}

    share = m["ppo_native_env_share"]
    return [
        row("vector env, N = 1024, per env-step, / CartPoleVectorEnv (N = 1024)",
            m["vector_1024_s"] / m["cartpole_vec_1024_s"], 6.0, True,
            f"{m['vector_1024_s'] * us:.2f} µs against {m['cartpole_vec_1024_s'] * us:.3f} "
            f"µs; pymunk's `Space.step` alone {m['pymunk_1024_s'] * us:.2f} µs = "
            f"{m['pymunk_1024_s'] / m['cartpole_vec_1024_s']:.1f}×"),
        row("vector env, N = 256: steps/s / the single env's",
            m["single_s"] / m["vector_256_s"], 20.0, False,
            f"{m['vector_256_s'] * us:.2f} µs per env-step against {m['single_s'] * us:.1f}"
            " µs"),
        row("HRCrowd-v0 (K = 5) per env-step / K = 1, N = 256",
            m["crowd_k5_256_s"] / m["crowd_k1_256_s"], 2.5, True,
            f"{m['crowd_k5_256_s'] * us:.2f} against {m['crowd_k1_256_s'] * us:.2f} µs"),
        row("single env step (linearization, raw) / CartPole-v1",
            m["single_raw_s"] / m["cartpole_s"], 9.0, True,
            f"{m['single_raw_s'] * us:.1f} against {m['cartpole_s'] * us:.2f} µs"),
        row(f"PPO steps/s, native {m['ppo_native_config']} / `python train.py`'s default "
            f"(dummy, {m['ppo_default_config']})",
            m["ppo_native_steps_per_s"] / m["ppo_default_steps_per_s"], 1.8, False,
            f"{m['ppo_native_steps_per_s']:,.0f} against {m['ppo_default_steps_per_s']:,.0f}"
            f" steps/s; native is not the default (it changes PPO's rollout shape)"),
        row(f"PPO env share of wall time, native {m['ppo_native_config']} (%)",
            100 * share, 15.0, True,
            f"default dummy: {100 * m['ppo_default_env_share']:.1f} %"),
    ]


def table(result: dict) -> str:
    """Markdown: the settings line and one row per target."""
    mc, m = result["machine"], result["measured"]
    flag = " --quick" if result["quick"] else ""
    lines = [
        f"*Generated by `python benchmarks/bench_targets.py{flag}`*"
        f" on {mc['cores']} cores ({mc['cpu']}), Python {mc['python']}, numpy {mc['numpy']}, "
        f"1-minute load {mc['load_1min']} at the end; PPO risk_aware, {m['ppo_timesteps']:,} "
        f"steps, median of {m['ppo_repeats']}.",
        "",
        "| target | figure | bound | met | in this run |",
        "|---|--:|--:|:-:|---|",
    ]
    for t in result["targets"]:
        side = "≤" if t["upper"] else "≥"
        unit = "" if t["target"].endswith("(%)") else "×"
        lines.append(f"| {t['target']} | {t['figure']:.2f}{unit} | {side} {t['bound']:g}{unit}"
                     f" | {'yes' if t['met'] else '**no**'} | {t['detail']} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter blocks, small PPO run")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    parser.add_argument("--readme", type=Path, help="write the table into this README")
    parser.add_argument("--from-json", type=Path, help="read the figures, time nothing")
    args = parser.parse_args(argv)
    if args.readme is not None and not args.readme.is_file():
        parser.error(f"--readme: no file {args.readme}")
    if args.from_json is not None:
        try:
            result = json.loads(args.from_json.read_text(encoding="utf-8"))
            result["targets"] = targets(result["measured"])
        except (OSError, ValueError, KeyError) as exc:
            parser.error(f"--from-json: {exc}")
    else:
        measured = measure(args.quick)
        result = {"quick": args.quick, "machine": machine(), "measured": measured,
                  "targets": targets(measured)}
    text = table(result)
    print(text)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    if args.readme is not None:
        try:
            new = replace_block(args.readme.read_text(encoding="utf-8"), text, START, END)
        except ValueError as exc:
            parser.error(f"--readme: {exc}")
        args.readme.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
