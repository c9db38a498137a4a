"""PPO training throughput on ``dummy`` (one ``gym.make`` env per slot) against ``native``
(one :class:`hrnav_env.envs.HRCrossingVectorEnv` through the SB3 adapter), in one run.

    python benchmarks/bench_training.py [--timesteps 20000] [--repeats 3] [--variant ...]
    python benchmarks/bench_training.py --n-envs 64 --n-steps 32   # same 2048-step rollout
    python benchmarks/bench_training.py --quick
    python benchmarks/bench_training.py --n-envs 256 --n-steps 8 --workers 2

Each repeat trains the variant (default ``risk_aware``, the config of
``agents/configs/ppo.yaml``: its ``n_envs``, rollout and epochs) for the same budget
through :func:`agents.ppo.train_variant` -- what ``python train.py`` runs, callbacks and
checkpoints included, TensorBoard and the progress bar off -- once per ``vec_env`` kind,
the kinds interleaved so that a busy spell of the shared machine hits both. Reported:
median env steps per second of wall clock, the env's share of the wall time
(``TimedVecEnv``), and the speed-up of each kind over ``dummy``. ``--workers W`` adds the
kind ``native/W``: the native vector env split into ``W`` shards (``W - 1`` worker
processes beside the trainer's)
(``env_workers: W``), the shards stepping at the same time.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.ppo import VARIANTS, load_config, train_variant

KINDS = ("dummy", "native")


def train_once(cfg: dict, variant: str, kind: str, timesteps: int, seed: int,
               overrides: dict) -> dict:
    vec_env, _, workers = kind.partition("/")
    vcfg = {**cfg[variant], **overrides, "vec_env": vec_env,
            "env_workers": int(workers or 1)}
    with tempfile.TemporaryDirectory() as tmp:
        state = train_variant(variant, {variant: vcfg}, timesteps=timesteps, run_dir=tmp,
                              seed=seed, progress=False, tensorboard=False,
                              log=lambda _msg: None)
    return state["sessions"][-1]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--variant", choices=VARIANTS, default="risk_aware")
    parser.add_argument("--n-envs", type=int, default=None, help="override n_envs")
    parser.add_argument("--n-steps", type=int, default=None, help="override n_steps")
    parser.add_argument("--quick", action="store_true", help="4096 timesteps, one repeat")
    parser.add_argument("--workers", type=int, default=None,
                        help="also time native split into this many shards (env_workers)")
    args = parser.parse_args(argv)
    timesteps, repeats = (4096, 1) if args.quick else (args.timesteps, args.repeats)
    cfg = load_config()
    overrides = {k: v for k, v in (("n_envs", args.n_envs), ("n_steps", args.n_steps))
                 if v is not None}
    vcfg = {**cfg[args.variant], **overrides}
    kinds = KINDS + ((f"native/{args.workers}",) if args.workers else ())
    runs: dict[str, list[dict]] = {k: [] for k in kinds}
    for r in range(repeats):
        for kind in kinds:
            runs[kind].append(train_once(cfg, args.variant, kind, timesteps, r, overrides))
    med = {k: statistics.median(s["steps_per_s"] for s in v) for k, v in runs.items()}
    print(f"PPO {args.variant}: {timesteps} timesteps, n_envs {vcfg['n_envs']}, n_steps "
          f"{vcfg['n_steps']}, median of {repeats}")
    print(f"{'vec_env':<9} {'steps/s':>9} {'wall (s)':>9} {'env share':>10} "
          f"{'vs dummy':>9}")
    for kind, sessions in runs.items():
        wall = statistics.median(s["wall_clock_s"] for s in sessions)
        share = statistics.median(s["env_share"] for s in sessions)
        print(f"{kind:<9} {med[kind]:>9.0f} {wall:>9.2f} {100 * share:>9.1f}% "
              f"{med[kind] / med['dummy']:>8.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
