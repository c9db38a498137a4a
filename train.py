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
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import yaml

from hrnav_env.cli import check_output_dir, int_at_least
from hrnav_env.core import METHODS

EXIT_BAD_INPUT = 2
#: Crossing-uncertainty methods of ``--uncertainty``: every method of hrnav_env.core but
#: the Monte Carlo reference (tens of times slower per env step).
UNCERTAINTIES = tuple(m for m in METHODS if m != "monte_carlo")
#: Upper end of --torch-threads: far above any core count here, and torch itself fails
#: (deep in training, after the run folder is written) from 2**31 on.
MAX_TORCH_THREADS = 1024
DEFAULT_VARIANTS = ("naive", "risk_aware")
ALL_VARIANTS = ("naive", "risk_aware", "lagrangian")
REPO = Path(__file__).resolve().parent


def log(msg: str) -> None:
    print(msg, flush=True)


def error(msg: str) -> int:
    print(f"error: {msg}", file=sys.stderr, flush=True)
    return EXIT_BAD_INPUT


# ======================================================================================
# command line
# ======================================================================================


_nonneg_int = int_at_least(0)
_pos_int = int_at_least(1)


class _EnvValueLoader(yaml.SafeLoader):
    """YAML for ``--env`` values: only ``true``/``false`` (any case) are booleans.

    PyYAML follows YAML 1.1, where ``yes``, ``no``, ``on`` and ``off`` are booleans too,
    so ``observe_crossing=no`` would silently mean False; they stay strings here, and the
    env config rejects a string where it wants a bool (naming the field).
    """


_EnvValueLoader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers if tag != "tag:yaml.org,2002:bool"]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_EnvValueLoader.add_implicit_resolver(
    "tag:yaml.org,2002:bool", re.compile(r"^(?:[Tt][Rr][Uu][Ee]|[Ff][Aa][Ll][Ss][Ee])$"),
    list("tTfF"))


def _env_override(text: str) -> tuple[str, object]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE; got {text!r}")
    key, value = text.split("=", 1)
    key = key.strip()
    if not key:
        raise argparse.ArgumentTypeError(f"empty key in {text!r}")
    try:
        parsed = yaml.load(value, Loader=_EnvValueLoader) if value.strip() else ""
    except yaml.YAMLError as exc:
        raise argparse.ArgumentTypeError(f"cannot parse the value of {text!r}: {exc}") from None
    if isinstance(parsed, list):  # YAML flow sequences -> tuples (e.g. speed_range=[1, 1.5])
        parsed = tuple(parsed)
    return key, parsed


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
                   help="naive, risk_aware, lagrangian or all; repeatable or comma list "
                        f"(default: {','.join(DEFAULT_VARIANTS)}; on --resume: the run's)")
    p.add_argument("--timesteps", type=_pos_int, default=None,
                   help="target total timesteps per variant (default: n_timesteps of the "
                        "config; on --resume: the run's target)")
    p.add_argument("--n-envs", type=_pos_int, default=None, help="parallel training envs")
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


# ======================================================================================
# run folder, config, versions
# ======================================================================================


def default_run_dir(suffix: str = "") -> Path:
    return _fresh(REPO / "runs" / (time.strftime("%Y%m%d-%H%M%S") + suffix))


def versions() -> dict:
    from importlib import metadata

    out = {"python": platform.python_version(), "platform": platform.platform(),
           "cpu_count": os.cpu_count()}
    for name, dist in (("numpy", "numpy"), ("torch", "torch"), ("stable_baselines3",
                       "stable-baselines3"), ("gymnasium", "gymnasium"), ("pymunk", "pymunk"),
                       ("hrnav", "hrnav"), ("tensorboard", "tensorboard")):
        try:
            out[name] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[name] = None
    try:
        commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"],
                                capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain"],
                               capture_output=True, text=True, timeout=10)
        if commit.returncode == 0:
            out["git_commit"] = commit.stdout.strip()
            out["git_dirty"] = bool(dirty.stdout.strip()) if dirty.returncode == 0 else None
        else:
            out["git_commit"] = None
    except (OSError, subprocess.SubprocessError):
        out["git_commit"] = None
    return out


def _plain(x):
    """JSON/YAML-safe copy (tuples to lists)."""
    return json.loads(json.dumps(x, default=str))


def write_config(run_dir: Path, config: dict) -> None:
    (run_dir / "config.json").write_text(json.dumps(_plain(config), indent=1))
    (run_dir / "config.yaml").write_text(yaml.safe_dump(_plain(config), sort_keys=False))


def read_run_config(run_dir: Path) -> dict:
    path = run_dir / "config.json"
    if not path.exists():
        raise ValueError(f"{run_dir} holds no run (no config.json); nothing to resume")
    from agents.ppo import read_json_record

    return read_json_record(path, "run config", "ppo")


def _leaves(tree: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_leaves(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def variant_env_kwargs(variant: str, own: dict, overrides: dict) -> dict:
    """The env options a variant trains on: its own (``env_kwargs`` of its config section)
    with the ``--env``/``--uncertainty`` overrides on top.

    The overrides may add options but not change one the variant sets to a non-default
    value (the naive ``observe_crossing=False``): a "naive" model trained on the full
    observation would be mislabelled, in the run and in its report. Fields are compared on
    the resolved config, so every spelling of a field counts (``observe_crossing``,
    ``observation.observe_crossing``, ``observation={...}``). Raises ValueError naming the
    field, or TrainingError for an option the env rejects.
    """
    from agents.ppo import check_env_kwargs

    merged = {**own, **overrides}
    if own and overrides:
        default = _leaves(check_env_kwargs({}))
        mine = _leaves(check_env_kwargs(own))
        result = _leaves(check_env_kwargs(merged))
        for field, value in mine.items():
            if value != default[field] and result[field] != value:
                raise ValueError(
                    f"the {variant!r} variant trains with {field}={value!r}; the --env / "
                    f"--uncertainty overrides would change it to {result[field]!r}. Drop that "
                    "override, or choose a variant that does not set the field")
    return merged


def env_overrides(args) -> dict:
    out = {}
    if args.uncertainty is not None:
        out["uncertainty"] = args.uncertainty
    for key, value in args.env:
        out[key] = value
    return out


# ======================================================================================
# evaluation
# ======================================================================================


def evaluation_policies(models: dict, env_kwargs: dict, common_env: dict,
                        shield: float | None) -> dict:
    """``name -> (policy, env_kwargs, shield)``: the PPO models, the shielded naive model
    and the baselines (each on the smallest observation it needs plus ``common_env``)."""
    from agents.baselines import BASELINES

    policies: dict[str, tuple] = {}
    for v in ALL_VARIANTS:
        if v in models:
            policies[v] = (models[v], dict(env_kwargs[v]), None)
    if "naive" in models and shield is not None:
        policies["naive_shield"] = (models["naive"], dict(env_kwargs["naive"]), float(shield))
    for cls in BASELINES.values():
        b = cls()
        policies[b.name] = (b, {**common_env, **b.env_kwargs()}, None)
    return policies


def training_markdown(training: dict, env_speed: dict) -> str:
    lines = ["## Training", "",
             "| variant | timesteps | target | completed | wall clock (s) | steps/s | "
             "env time (s) | env share | final λ |",
             "|---|--:|--:|---|--:|--:|--:|--:|--:|"]
    for v, st in training.items():
        sess = st.get("sessions", [])
        wall = sum(s["wall_clock_s"] for s in sess)
        steps = sum(s["timesteps"] for s in sess)
        env_t = sum(s["env_time_s"] for s in sess)
        lam = st.get("lambda")
        lines.append(
            f"| {v} | {st['num_timesteps']} | {st['target_timesteps']} | "
            f"{'yes' if st.get('completed') else 'NO'} | {wall:.1f} | "
            f"{steps / wall if wall > 0 else float('nan'):.0f} | {env_t:.1f} | "
            f"{100 * env_t / wall if wall > 0 else float('nan'):.0f} % | "
            f"{'–' if lam is None else f'{lam:.3f}'} |")
    lines.append("")
    lines.append("Wall clock and steps/s over all training sessions of the variant (PPO "
                 "rollouts + updates, torch on "
                 f"{training and next(iter(training.values())).get('torch_threads', 1)} "
                 "thread(s)). Env time: time inside the training VecEnv's step/reset, "
                 "measured around the VecEnv; the rest is policy inference, GAE and the "
                 "gradient updates.")
    if env_speed:
        lines.append("")
        lines.append("Raw env speed (one env, random actions, resets included): " + "; ".join(
            f"{v}: {s['steps_per_s']:.0f} steps/s ({s['us_per_step']:.0f} µs/step)"
            for v, s in env_speed.items()) + ".")
    return "\n".join(lines)


# ======================================================================================
# main
# ======================================================================================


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

    from agents.ppo import STOP_SIGNALS, TrainingError, TrainingInterrupted

    received: list[int] = []

    def stop(signum, frame):
        # the Ctrl-C path for every stop signal: KeyboardInterrupt makes train_variant save
        received.append(signum)
        raise KeyboardInterrupt

    # installed explicitly, so that training saves even when a shell started us in the
    # background with SIGINT ignored, and on SIGTERM, whose default kills without a save
    previous = {signum: signal.signal(signum, stop) for signum in STOP_SIGNALS}
    try:
        if args.eval_only:
            return eval_only(args, variants)
        return train_and_evaluate(args, variants, argv)
    except TrainingInterrupted as exc:
        _ignore_stop_signals()
        print(f"\n{exc}", file=sys.stderr, flush=True)
        run_dir = args.run_dir_resolved
        print(f"interrupted: continue with  python train.py --resume --run-dir {run_dir}",
              file=sys.stderr, flush=True)
        return _stopped_status(received)
    except (TrainingError, ValueError) as exc:
        return error(str(exc))
    except KeyboardInterrupt:
        _ignore_stop_signals()
        print("\ninterrupted (the models trained so far are saved; evaluate them with "
              f"python train.py --eval-only --run-dir {getattr(args, 'run_dir_resolved', '?')})",
              file=sys.stderr, flush=True)
        return _stopped_status(received)
    finally:  # main() may run inside a longer-lived process (a notebook, a test)
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def _ignore_stop_signals() -> None:
    """Stopping already: a second Ctrl-C or SIGTERM must not break the final messages."""
    from agents.ppo import STOP_SIGNALS

    for signum in STOP_SIGNALS:
        signal.signal(signum, signal.SIG_IGN)


def _stopped_status(received: list[int]) -> int:
    """``128 + signal`` (130 Ctrl-C, 143 SIGTERM), the status a shell shows for a process
    that signal stopped; the first signal counts."""
    return 128 + int(received[0] if received else signal.SIGINT)


def train_and_evaluate(args, variants: list[str] | None, argv) -> int:
    from agents.ppo import (
        check_env_kwargs,
        check_resumable,
        check_seed,
        has_save,
        load_config,
        measure_env_speed,
        train_variant,
    )

    t_run = time.perf_counter()
    overrides = env_overrides(args)
    run_dir = args.run_dir.resolve() if args.run_dir is not None else default_run_dir()
    args.run_dir_resolved = run_dir
    if args.resume:
        if not run_dir.is_dir():
            return error(f"--resume: no run folder {run_dir}")
        check_output_dir(run_dir, "--run-dir")
        config = read_run_config(run_dir)
        if overrides and overrides != config.get("env_overrides", {}):
            return error(f"--resume cannot change the env options (the run used "
                         f"{config.get('env_overrides', {})}; got {overrides}); start a new "
                         "run instead")
        if args.config is not None:
            return error("--resume uses the run's saved hyperparameters; drop --config")
        variants = variants or list(config["variants"])
        seed = config["seed"] if args.seed is None else args.seed
        ppo_cfg = config["ppo"]
        if any(v not in ppo_cfg for v in variants):
            base = load_config()
            for v in variants:
                if v not in ppo_cfg:
                    ppo_cfg[v] = base[v]
                    ppo_cfg[v]["env_kwargs"] = variant_env_kwargs(
                        v, base[v]["env_kwargs"] or {}, config.get("env_overrides", {}))
        targets = dict(config.get("timesteps", {}))
        evaluation = config.get("evaluation", {})
    else:
        check_output_dir(run_dir, "--run-dir" if args.run_dir is not None else "run folder")
        if run_dir.exists() and any(run_dir.iterdir()):
            return error(f"run folder {run_dir} already holds files (another run?); use "
                         "--resume to continue it, or choose another --run-dir")
        variants = variants or list(DEFAULT_VARIANTS)
        seed = 0 if args.seed is None else args.seed
        base = load_config(args.config)
        ppo_cfg = {v: base[v] for v in variants}
        for v in variants:
            ppo_cfg[v]["env_kwargs"] = variant_env_kwargs(v, ppo_cfg[v]["env_kwargs"] or {},
                                                          overrides)
        targets = {}
        evaluation = base.get("evaluation", {})
        config = {"env_overrides": overrides, "history": []}
    for v in variants:
        if args.n_envs is not None:
            ppo_cfg[v]["n_envs"] = args.n_envs
        if args.timesteps is not None:
            targets[v] = args.timesteps
        else:
            targets.setdefault(v, int(ppo_cfg[v]["n_timesteps"]))
        check_seed(seed, int(ppo_cfg[v]["n_envs"]))
    env_config = {v: check_env_kwargs(ppo_cfg[v]["env_kwargs"]) for v in variants}
    if args.resume:
        for v in variants:  # a corrupt or incompatible save fails here, before any write
            check_resumable(v, ppo_cfg[v], run_dir)
        # a run stopped before its first save (killed, or SIGTERM before this was caught)
        # would otherwise silently start again from zero under the old run's name
        run_variants = list(config.get("variants", []))
        if not any(has_save(run_dir / v) for v in {*run_variants, *variants}):
            return error(f"--resume: nothing to resume in {run_dir}: no variant of the run "
                         f"({', '.join(run_variants or variants)}) saved a model or checkpoint; "
                         "start a new run with another --run-dir")
    n_eval = args.eval_episodes if args.eval_episodes is not None else int(
        evaluation.get("n_episodes", 500))

    # everything checked: now the run folder may be written
    run_dir.mkdir(parents=True, exist_ok=True)
    config.update({
        "variants": sorted(set(config.get("variants", [])) | set(variants),
                           key=ALL_VARIANTS.index),
        "seed": seed, "timesteps": targets, "ppo": ppo_cfg, "evaluation": evaluation,
        "env_config": {**config.get("env_config", {}), **env_config},
        "torch_threads": args.torch_threads,
    })
    config["history"] = [*config.get("history", []),
                         {"time": time.strftime("%Y-%m-%dT%H:%M:%S"),
                          "argv": list(sys.argv[1:] if argv is None else argv),
                          "resume": bool(args.resume), "variants": variants}]
    write_config(run_dir, config)
    (run_dir / "versions.json").write_text(json.dumps(versions(), indent=1))
    log(f"run folder: {run_dir}")

    training = {}
    for v in variants:
        st = train_variant(v, ppo_cfg[v], timesteps=targets[v], run_dir=run_dir, seed=seed,
                           resume=args.resume, progress=not args.no_progress,
                           tensorboard=not args.no_tensorboard,
                           torch_threads=args.torch_threads, log=log)
        st["torch_threads"] = args.torch_threads
        training[v] = st
    env_speed = {v: measure_env_speed(ppo_cfg[v]["env_kwargs"]) for v in variants}
    train_info = {"variants": training, "env_speed": env_speed}
    (run_dir / "training.json").write_text(json.dumps(_plain(train_info), indent=1))
    tmd = training_markdown(training, env_speed)
    (run_dir / "training.md").write_text("# Training\n\n" + tmd.split("\n", 2)[2] + "\n")

    if n_eval == 0:
        log(tmd)
        log("evaluation skipped (--eval-episodes 0)")
        return 0
    models = load_models({v: run_dir / v / "model.zip" for v in config["variants"]})
    env_kwargs = {v: ppo_cfg[v]["env_kwargs"] for v in models}
    out_dir = _report_dir(run_dir)
    res = run_evaluation(models, env_kwargs, overrides, evaluation, n_eval, out_dir,
                         not args.no_progress)
    _append_training(out_dir, tmd, train_info, time.perf_counter() - t_run)
    log("")
    log(tmd)
    log("")
    log(f"## Evaluation ({n_eval} episodes per policy)\n")
    log(res["markdown"])
    log(f"\nreport: {out_dir / 'report.md'}  (total wall clock "
        f"{time.perf_counter() - t_run:.0f} s)")
    return 0


def load_models(paths: dict) -> dict:
    from agents.ppo import load_model

    models = {}
    for v, path in paths.items():
        if Path(path).exists():
            models[v] = load_model(path)
        else:
            log(f"note: no {v} model at {path}; not evaluated")
    return models


def _report_dir(run_dir: Path) -> Path:
    """Where the evaluation report goes: the run folder, or a fresh ``eval-<time>``
    subfolder if the run folder already has a report (never overwritten)."""
    if not (run_dir / "report.md").exists():
        return run_dir
    return _fresh(run_dir / ("eval-" + time.strftime("%Y%m%d-%H%M%S")))


def _fresh(path: Path) -> Path:
    out, k = path, 1
    while out.exists():
        k += 1
        out = path.with_name(f"{path.name}-{k}")
    return out


def run_evaluation(models: dict, env_kwargs: dict, overrides: dict, evaluation: dict,
                   n_eval: int, out_dir: Path, progress: bool) -> dict:
    from agents.evaluate import evaluate_policies

    shield = evaluation.get("shield_threshold", 0.2)
    policies = evaluation_policies(models, env_kwargs, overrides, shield)
    reference = evaluation.get("reference", "naive")
    if reference not in policies:
        reference = next(iter(policies))
    log(f"evaluating {', '.join(policies)} on {n_eval} episodes each -> {out_dir}")
    t = time.perf_counter()
    res = evaluate_policies(policies, n_episodes=n_eval, out_dir=out_dir, reference=reference,
                            n_trajectories=int(evaluation.get("n_trajectories", 3)),
                            progress=progress)
    res["eval_wall_clock_s"] = time.perf_counter() - t
    return res


def _append_training(out_dir: Path, tmd: str, train_info: dict, total_wall: float) -> None:
    md = out_dir / "report.md"
    text = md.read_text() if md.exists() else ""
    md.write_text(text.rstrip("\n") + f"\n\n{tmd}\n\nTotal wall clock of the run (training + "
                  f"evaluation): {total_wall:.0f} s.\n")
    js = out_dir / "report.json"
    if js.exists():
        try:
            data = json.loads(js.read_text())
        except ValueError:
            data = None
        if isinstance(data, dict):
            data["training"] = _plain(train_info)
            data["run_wall_clock_s"] = total_wall
            js.write_text(json.dumps(data, indent=1))


def eval_only(args, variants: list[str] | None) -> int:
    import torch

    from agents.ppo import check_env_kwargs, load_config, read_state

    torch.set_num_threads(args.torch_threads)
    t_run = time.perf_counter()
    overrides = env_overrides(args)
    variants = variants or list(ALL_VARIANTS)
    if args.models is not None:
        models_dir = args.models.resolve()
        if not models_dir.is_dir():
            return error(f"--models: no folder {models_dir}")
        paths = {v: models_dir / f"{v}.zip" for v in variants}
        base = load_config(args.config)
        env_kwargs = {v: variant_env_kwargs(v, base[v]["env_kwargs"] or {}, overrides)
                      for v in variants}
        evaluation = base.get("evaluation", {})
        if args.run_dir is not None:
            run_dir = args.run_dir.resolve()
        else:
            run_dir = default_run_dir("-eval")
        source = str(models_dir)
    else:
        if args.run_dir is None:
            return error("--eval-only needs --run-dir (a training run) or --models DIR")
        run_dir = args.run_dir.resolve()
        config = read_run_config(run_dir)
        paths = {v: run_dir / v / "model.zip" for v in variants}
        env_kwargs = {v: {**((config["ppo"].get(v) or {}).get("env_kwargs")
                             or load_config()[v]["env_kwargs"] or {}), **overrides}
                      for v in variants}
        evaluation = config.get("evaluation", {})
        source = str(run_dir)
        for v in variants:
            st = read_state(run_dir / v) if (run_dir / v).exists() else None
            if st is not None and not st.get("completed"):
                log(f"note: the {v} model stopped at {st['num_timesteps']} of "
                    f"{st['target_timesteps']} timesteps (interrupted run)")
    args.run_dir_resolved = run_dir
    check_output_dir(run_dir, "--run-dir" if args.run_dir is not None else "run folder")
    for v in variants:
        check_env_kwargs(env_kwargs[v])
    n_eval = args.eval_episodes if args.eval_episodes is not None else int(
        evaluation.get("n_episodes", 500))
    if n_eval < 1:
        return error("--eval-only needs --eval-episodes >= 1")
    models = load_models(paths)
    if not models:
        return error(f"no models found in {source} for {', '.join(variants)}")
    run_dir.mkdir(parents=True, exist_ok=True)
    out_dir = _report_dir(run_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    meta = {"eval_only": True, "models": {v: str(paths[v]) for v in models},
            "env_overrides": overrides, "env_kwargs": env_kwargs, "evaluation": evaluation,
            "n_episodes": n_eval, "argv": sys.argv[1:]}
    write_config(out_dir, meta)
    (out_dir / "versions.json").write_text(json.dumps(versions(), indent=1))
    env_kwargs = {v: env_kwargs[v] for v in models}
    res = run_evaluation(models, env_kwargs, overrides, evaluation, n_eval, out_dir,
                         not args.no_progress)
    log(f"\n## Evaluation ({n_eval} episodes per policy, models from {source})\n")
    log(res["markdown"])
    log(f"\nreport: {out_dir / 'report.md'}  (wall clock {time.perf_counter() - t_run:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
