"""``python -m agents.evaluate``: the command line of the evaluation."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from ..baselines import BASELINES
from ..variants import (
    VARIANTS,
    baseline_variants,
    default_evaluation_policies,
    learned_variants,
    shield_threshold,
)
from .episodes import EVAL_SEED_START
from .report import evaluate_policies
from .sweeps import sweep

# ======================================================================================
# command line
# ======================================================================================

#: PPO policies of the command line, one per learned variant of the registry:
#: name -> (model file stem, shield threshold).
PPO_POLICIES = {name: (VARIANTS[name].model_name, shield_threshold(VARIANTS[name], {}))
                for name in learned_variants()}
#: Baseline policies of the command line, one per rule-based variant of the registry:
#: name -> (key of :data:`agents.baselines.BASELINES`, shield threshold).
BASELINE_POLICIES = {name: (VARIANTS[name].baseline, shield_threshold(VARIANTS[name], {}))
                     for name in baseline_variants()}
DEFAULT_POLICIES = ",".join(default_evaluation_policies())


def build_policies(names: Sequence[str], models_dir: Path | str = "agents/pretrained",
                   log=None) -> dict[str, tuple]:
    """``name -> (policy, env_kwargs, shield)`` for command-line policy names.

    Baselines get the smallest observation they need; a PPO model's environment is chosen
    from its observation size (9: ``observe_crossing=False``, 16:
    ``crossing_covariance=False``, 20: default). Missing model files are skipped, with a
    note passed to ``log`` (a callable taking a string; default: print to stderr).
    """
    from .. import baselines

    if log is None:
        def log(msg):
            print(msg, file=sys.stderr)
    models_dir = Path(models_dir)
    out = {}
    for name in names:
        if name in BASELINE_POLICIES:
            key, shield = BASELINE_POLICIES[name]
            pol = BASELINES[key]()
            out[name] = (pol, pol.env_kwargs(), shield)
        elif name in PPO_POLICIES:
            stem, shield = PPO_POLICIES[name]
            path = models_dir / f"{stem}.zip"
            if not path.exists():
                log(f"note: skipping {name!r}: no model at {path}")
                continue
            from ..ppo import TrainingError, load_model

            try:
                model = load_model(path)
            except TrainingError as exc:  # corrupt / incompatible file: say so, go on
                log(f"note: skipping {name!r}: {exc}")
                continue
            n_obs = int(model.observation_space.shape[0])
            mode = baselines.observation_mode(n_obs)
            out[name] = (model, dict(baselines.OBSERVATION_ENV_KWARGS[mode]), shield)
        else:
            raise ValueError(f"unknown policy {name!r}; known: "
                             f"{sorted(BASELINE_POLICIES) + sorted(PPO_POLICIES)}")
    return out


def _check_heading_std(value: float) -> None:
    """The env config's rule for the pedestrian heading std (one rule, in one place)."""
    from hrnav_env import HRCrossingConfig

    HRCrossingConfig.from_kwargs(None, heading_std=value)


def heading_std_list(text: str) -> list[float]:
    """argparse type of ``--heading-stds``: comma-separated values the env accepts."""
    from hrnav_env.cli import float_list

    return float_list(_check_heading_std, "heading std")(text)


def main(argv: Sequence[str] | None = None) -> int:
    from hrnav_env.cli import check_output_dir, choice_list, int_at_least
    from hrnav_env.core import METHODS

    parser = argparse.ArgumentParser(
        prog="python -m agents.evaluate",
        description="Evaluate HRCrossing-v0 policies on fixed seeds (EVAL_SEED_START + i) "
                    "and write a report (Markdown table, JSON, plots).",
        epilog="Exit status: 0 ok, 1 no policy could be loaded, 2 bad input.")
    parser.add_argument("--policies", default=DEFAULT_POLICIES,
                        type=choice_list([*BASELINE_POLICIES, *PPO_POLICIES], "policy"),
                        help=f"comma-separated names (default: {DEFAULT_POLICIES})")
    parser.add_argument("--episodes", type=int_at_least(1), default=500,
                        help="episodes per policy")
    parser.add_argument("--out", type=Path, default=Path("runs/eval"), help="output folder")
    parser.add_argument("--models", type=Path, default=Path("agents/pretrained"),
                        help="folder of PPO models <name>.zip")
    parser.add_argument("--reference", default=None,
                        help="policy for the paired tests (default: the first)")
    parser.add_argument("--seed-start", type=int_at_least(0), default=EVAL_SEED_START)
    parser.add_argument("--trajectories", type=int_at_least(0), default=None,
                        help="example episodes plotted per policy (default 3)")
    parser.add_argument("--stochastic", action="store_true",
                        help="sample actions instead of deterministic ones")
    parser.add_argument("--sweep", action="store_true",
                        help="sweep pedestrian heading std x uncertainty method instead")
    parser.add_argument("--heading-stds", type=heading_std_list, default="0.02,0.05,0.1,0.2",
                        help="sweep: pedestrian heading stds (rad, comma-separated, >= 0)")
    parser.add_argument("--uncertainties", default="linearization,sigma_point",
                        type=choice_list(METHODS, "uncertainty method"),
                        help=f"sweep: uncertainty methods (comma-separated: {', '.join(METHODS)})")
    parser.add_argument("--progress", action="store_true", help="show progress bars")
    args = parser.parse_args(argv)
    if args.sweep:
        ignored = [opt for opt, given in (("--stochastic", args.stochastic),
                                          ("--reference", args.reference is not None),
                                          ("--trajectories", args.trajectories is not None))
                   if given]
        if ignored:
            parser.error(f"--sweep does not use {', '.join(ignored)}")
    try:  # the report is written at the end: an unusable folder must fail now
        check_output_dir(args.out, "--out")
    except ValueError as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")

    try:
        policies = build_policies(args.policies, args.models)
    except ValueError as exc:
        parser.error(str(exc))
    if not policies:
        print("no policies to evaluate", file=sys.stderr)
        return 1
    if args.sweep:
        res = sweep(policies, args.heading_stds, args.uncertainties, n_episodes=args.episodes,
                    out_dir=args.out, seed_start=args.seed_start, progress=args.progress)
    else:
        reference = args.reference
        if reference is not None and reference not in policies:
            parser.error(f"--reference {reference!r} is not among the evaluated policies "
                         f"{list(policies)}")
        n_traj = 3 if args.trajectories is None else args.trajectories
        res = evaluate_policies(policies, n_episodes=args.episodes, out_dir=args.out,
                                reference=reference, n_trajectories=n_traj,
                                progress=args.progress, seed_start=args.seed_start,
                                deterministic=not args.stochastic)
    print(res["markdown"])
    for path in res["files"].values():
        print(f"wrote {path}", file=sys.stderr)
    return 0
