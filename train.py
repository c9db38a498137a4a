"""Train PPO on ``HRCrossing-v0`` and evaluate it next to the rule-based baselines.

``python train.py`` (no arguments) trains the ``naive`` and ``risk_aware`` PPO variants
with the default budgets of ``agents/configs/ppo.yaml`` (about 10 minutes in total with
the evaluation on a 2-core CPU), then evaluates them on 500 fixed episodes next to
GoToGoal, TTCYield, RiskYield and the shielded naive PPO, and writes the report
(``report.md``, ``report.json``, plots), the resolved config and the versions used into
the run folder (default ``runs/<timestamp>``); the table is printed at the end.

Examples::

    python train.py                                   # naive + risk_aware, then evaluation
    python train.py --variant all --timesteps 300000  # all three variants
    python train.py --variant lagrangian --env pedestrian.heading_std=0.2
    python train.py --vec-env native --n-envs 256 --n-steps 8   # ~3x the steps/s
    python train.py --resume --run-dir runs/20250101-120000   # continue after Ctrl-C
    python train.py --resume --run-dir runs/X --timesteps 2000000   # train further
    python train.py --eval-only --models agents/pretrained            # the shipped models
    python train.py --eval-only --run-dir runs/X                      # a run's models

Ctrl-C (SIGINT) and SIGTERM (what ``timeout`` and job schedulers send) during training
both save ``<run>/<variant>/model.zip`` and ``state.json``; the exit status is then 128 plus
the signal number, as a shell reports a process killed by that signal: 130 after Ctrl-C,
143 after SIGTERM. ``--resume`` continues from the most advanced save (model or
checkpoint); a run with nothing saved to continue is refused.
Bad input (including an unusable ``--run-dir`` or an ``--env`` value that contradicts the
chosen variant, e.g. ``--variant naive --env observe_crossing=true``) exits with status 2
and a one-line message, before any training and without touching an existing run.

The work is done by :func:`agents.train_run.run` (the run folder and its config:
:mod:`agents.runs`; the variants: :mod:`agents.variants`); this file is the command line.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

# evaluation_policies, variant_env_kwargs, _env_override: importable from train, as before
from agents.runs import variant_env_kwargs  # noqa: F401
from agents.train_run import TrainOptions, evaluation_policies, run  # noqa: F401
from agents.train_run import env_override as _env_override
from agents.variants import VEC_ENV_KINDS, section_variants, train_defaults
from hrnav_env.cli import int_at_least
from hrnav_env.core import METHODS

#: Crossing-uncertainty methods of ``--uncertainty``: every method of hrnav_env.core but
#: the Monte Carlo reference (tens of times slower per env step).
UNCERTAINTIES = tuple(m for m in METHODS if m != "monte_carlo")
#: Upper end of --torch-threads: far above any core count here, and torch itself fails
#: (deep in training, after the run folder is written) from 2**31 on.
MAX_TORCH_THREADS = 1024
DEFAULT_VARIANTS = train_defaults()
ALL_VARIANTS = section_variants()

_nonneg_int = int_at_least(0)
_pos_int = int_at_least(1)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python train.py",
        description="Train PPO variants on HRCrossing-v0 and evaluate them next to the "
                    "rule-based baselines (report in the run folder).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Exit status: 0 ok, 2 bad input or unusable checkpoint, 130 interrupted by "
               "Ctrl-C, 143 stopped by SIGTERM (in both cases the models are saved; continue "
               "with --resume).")
    p.add_argument("--variant", action="append", metavar="NAME",
                   help=f"{', '.join(ALL_VARIANTS)} or all; repeatable or comma list "
                        f"(default: {','.join(DEFAULT_VARIANTS)}; on --resume: the run's)")
    p.add_argument("--timesteps", type=_pos_int, default=None,
                   help="target total timesteps per variant (default: n_timesteps of the "
                        "config; on --resume: the run's target)")
    p.add_argument("--n-envs", type=_pos_int, default=None, help="parallel training envs")
    p.add_argument("--n-steps", type=_pos_int, default=None,
                   help="PPO rollout steps per env (a rollout is n_envs x n_steps; default: "
                        "the config's; a new run only, --resume keeps the run's)")
    p.add_argument("--vec-env", choices=VEC_ENV_KINDS, default=None,
                   help="how the training envs run: dummy (one process, the default), "
                        "subproc (a process per env) or native (all in one batched vector "
                        "env; faster from a few dozen envs, see README Speed)")
    p.add_argument("--env-workers", type=_pos_int, default=None,
                   help="with --vec-env native: split the envs into this many shards, the "
                        "first in this process and the others in worker processes")
    p.add_argument("--seed", type=_nonneg_int, default=None,
                   help="training seed (default 0; < 1,000,000: evaluation seeds are above)")
    p.add_argument("--uncertainty", choices=UNCERTAINTIES, default=None,
                   help="crossing-uncertainty method of the env (default: the env's, "
                        "sigma_point)")
    p.add_argument("--env", action="append", type=_env_override, default=[],
                   metavar="KEY=VALUE",
                   help="env config override, value parsed as YAML (repeatable; dotted "
                        "keys like pedestrian.heading_std=0.2)")
    p.add_argument("--config", type=Path, default=None,
                   help="hyperparameter YAML (default agents/configs/ppo.yaml)")
    p.add_argument("--run-dir", type=Path, default=None,
                   help="run folder (default runs/<timestamp>)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --run-dir from its last save")
    p.add_argument("--eval-only", action="store_true",
                   help="only evaluate: the models of --run-dir, or those in --models")
    p.add_argument("--models", type=Path, default=None,
                   help="with --eval-only: folder of <variant>.zip models "
                        "(e.g. agents/pretrained)")
    p.add_argument("--eval-episodes", type=_nonneg_int, default=None,
                   help="evaluation episodes per policy (default 500; 0 skips evaluation)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--no-tensorboard", action="store_true", help="no TensorBoard logs")
    p.add_argument("--torch-threads", type=int_at_least(1, MAX_TORCH_THREADS), default=1,
                   help=f"torch.set_num_threads, 1-{MAX_TORCH_THREADS} (default 1)")
    return p


def parse_variants(values: list[str] | None, parser: argparse.ArgumentParser) -> list[str] | None:
    if not values:
        return None
    out: list[str] = []
    for item in values:
        for name in (s.strip() for s in item.split(",")):
            if not name:
                continue
            if name == "all":
                names = list(ALL_VARIANTS)
            elif name in ALL_VARIANTS:
                names = [name]
            else:
                parser.error(f"unknown variant {name!r}; choose from "
                             f"{', '.join(ALL_VARIANTS)} or all")
            out += [n for n in names if n not in out]
    if not out:
        parser.error("--variant needs at least one name")
    return [v for v in ALL_VARIANTS if v in out]


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    variants = parse_variants(args.variant, parser)
    if args.models is not None and not args.eval_only:
        parser.error("--models only goes with --eval-only")
    if args.resume and args.eval_only:
        parser.error("--resume and --eval-only exclude each other")
    if args.resume and args.run_dir is None:
        parser.error("--resume needs --run-dir (the run to continue)")
    return run(TrainOptions(
        variants=variants, timesteps=args.timesteps, n_envs=args.n_envs,
        n_steps=args.n_steps, vec_env=args.vec_env, env_workers=args.env_workers, seed=args.seed,
        uncertainty=args.uncertainty, env=args.env, config=args.config, run_dir=args.run_dir,
        resume=args.resume, eval_only=args.eval_only, models=args.models,
        eval_episodes=args.eval_episodes, progress=not args.no_progress,
        tensorboard=not args.no_tensorboard, torch_threads=args.torch_threads,
        argv=list(sys.argv[1:] if argv is None else argv)))


if __name__ == "__main__":
    sys.exit(main())
