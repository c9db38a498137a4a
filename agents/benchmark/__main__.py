"""Command line of the benchmark: ``python -m agents.benchmark --help``.

Bad input (an unknown variant or env, ``--seeds`` below 1, an unusable ``--out``,
``--backend ray`` without Ray installed) exits with status 2 and a one-line message before
any work starts; a run where some trial failed exits with status 1; Ctrl-C saves the
running trainings (rerun the same command to resume) and exits with status 130.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from hrnav_env.cli import check_output_dir, choice_list, int_at_least

from ..variants import VARIANTS

EXIT_BAD_INPUT = 2
#: Defaults of --seeds and --episodes, and their --quick values.
DEFAULT_SEEDS, QUICK_SEEDS = 5, 2
DEFAULT_EPISODES, QUICK_EPISODES = 100, 10
#: Default --budget: half of ppo.yaml's 1 M steps per model, so that the default run (2 envs,
#: 5 seeds, 40 PPO models) takes about 1.5 h on 2 cores (measured: 90 min with other jobs on
#: the machine); --budget 2 trains with ppo.yaml's own budgets.
DEFAULT_BUDGET = 0.5


def hr_envs() -> list[str]:
    """Env ids registered with gymnasium whose name starts with ``HR``."""
    import gymnasium as gym

    import hrnav_env  # noqa: F401  (registers HRCrossing-v0)

    return sorted(k for k in gym.registry if k.startswith("HR"))


def default_envs() -> list[str]:
    """HRCrossing-v0, plus HRCrowd-v0 when it is registered."""
    known = hr_envs()
    return ["HRCrossing-v0"] + (["HRCrowd-v0"] if "HRCrowd-v0" in known else [])


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage block) and exit status 2."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def _budget(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number; got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0; got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    envs = hr_envs()
    p = _Parser(
        prog="python -m agents.benchmark",
        description="Train and evaluate HRCrossing variants over seeds and envs; write "
                    "results.json, report.md and plots (IQM with bootstrap CIs, paired "
                    "comparisons). Rerun with the same --out to resume.",
        epilog="Exit status: 0 ok, 1 some trial failed, 2 bad input, 130 interrupted "
               "(Ctrl-C), 143 stopped by SIGTERM; rerun the command to resume.")
    p.add_argument("--envs", type=choice_list(envs, "env"), default=None,
                   help=f"comma-separated env ids (registered HR envs: {', '.join(envs)}; "
                        f"default: {','.join(default_envs())})")
    p.add_argument("--variants", type=choice_list(list(VARIANTS), "variant"),
                   default=list(VARIANTS),
                   help=f"comma-separated (default: all: {','.join(VARIANTS)})")
    p.add_argument("--seeds", type=int_at_least(1, 999), default=None,
                   help=f"seeds per variant (default {DEFAULT_SEEDS}; --quick {QUICK_SEEDS})")
    p.add_argument("--episodes", type=int_at_least(1), default=None,
                   help="held-out evaluation episodes per trial (default "
                        f"{DEFAULT_EPISODES}; --quick {QUICK_EPISODES})")
    p.add_argument("--budget", type=_budget, default=DEFAULT_BUDGET,
                   help="scale of the training steps of agents/configs/ppo.yaml (default "
                        f"{DEFAULT_BUDGET:g}: 500k steps per model)")
    p.add_argument("--quick", action="store_true",
                   help="tiny budgets (4096 steps per model, 2 seeds, 10 episodes): a smoke "
                        "run of a few minutes")
    p.add_argument("--workers", type=int_at_least(1), default=1,
                   help="local processes running trials at once (default 1)")
    p.add_argument("--threads", type=int_at_least(1, 64), default=1,
                   help="torch threads per trial (default 1)")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--address", default=None,
                   help="ray: join the running cluster at this address (host:port, "
                        "ray://host:port or auto; default: start a local Ray instance)")
    p.add_argument("--storage", default=None,
                   help="ray: Tune's storage path, a folder or a URI (default ~/ray_results);"
                        " the trials' results go to --out either way")
    p.add_argument("--n-boot", type=int_at_least(100), default=2000,
                   help="bootstrap resamples of the CIs (default 2000)")
    p.add_argument("--config", type=Path, default=None,
                   help="PPO config (default agents/configs/ppo.yaml)")
    p.add_argument("--no-plots", action="store_true", help="skip the plots")
    p.add_argument("--out", type=Path, default=Path("runs/benchmark"), help="output folder")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.backend != "ray" and (args.address or args.storage):
        parser.error("--address and --storage need --backend ray")
    if args.backend == "ray":
        from .runner import ray_available

        if not ray_available():
            parser.error("--backend ray needs Ray Tune: pip install 'ray[tune]' (or the "
                         "project's ray extra)")
    try:
        check_output_dir(args.out, "--out")
        if args.backend == "ray":
            from .runner import connect_ray, ray_storage

            ray_storage(args.storage, "--storage")
            # last: it starts (or joins) Ray, which run_benchmark then uses
            connect_ray(args.address, args.threads, "--address", "--threads")
    except ValueError as exc:
        parser.error(str(exc))
    from ..ppo import (
        TrainingError,
        TrainingInterrupted,
        load_config,
        stop_signals_interrupt,
        stopped_status,
    )

    try:
        load_config(args.config)
    except TrainingError as exc:
        parser.error(f"--config: {exc}")
    from . import run_benchmark

    seeds = args.seeds or (QUICK_SEEDS if args.quick else DEFAULT_SEEDS)
    episodes = args.episodes or (QUICK_EPISODES if args.quick else DEFAULT_EPISODES)
    # SIGTERM takes Ctrl-C's path: models in training save, trials already written stay
    with stop_signals_interrupt() as received:
        try:
            res = run_benchmark(
                args.out, envs=args.envs or default_envs(), variants=args.variants, seeds=seeds,
                episodes=episodes, budget=args.budget, quick=args.quick, workers=args.workers,
                backend=args.backend, address=args.address, storage=args.storage,
                n_boot=args.n_boot, threads=args.threads, config=args.config,
                plots=not args.no_plots)
        except (KeyboardInterrupt, TrainingInterrupted):
            print(f"interrupted: rerun the same command to resume from {args.out}",
                  file=sys.stderr)
            return stopped_status(received)  # 130 / 143
    print(f"wrote {args.out / 'report.md'} and {args.out / 'results.json'} "
          f"({len(res['runs'])} trials, {res['settings']['wall_time_s']:.0f} s)")
    if res["failed"]:
        print(f"{len(res['failed'])} trial(s) failed; see report.md", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
