"""What ``python train.py`` does: train PPO variants into a run folder, then evaluate them.

``train.py`` parses the command line into :class:`TrainOptions` and calls :func:`run`,
which returns the exit status: 0 ok, 2 bad input or an unusable checkpoint (one-line
``error:`` message on stderr, before any training and without touching an existing run),
``128 + signal`` after Ctrl-C (130) or SIGTERM (143), once the models are saved.

The run folder, its config and the resume checks are :mod:`agents.runs`; the variants
come from :mod:`agents.variants`; training is :func:`agents.ppo.train_variant`; the
report is :func:`agents.evaluation.evaluate_policies`. The heavy imports (torch,
Stable-Baselines3) happen inside the functions, so that importing this module is cheap.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from .runs import (
    RunConfig,
    RunFolder,
    default_run_dir,
    new_run_config,
    plain,
    resolve_section,
    resumed_run_config,
    set_budgets,
    write_config,
)
from .variants import (
    DEFAULT_SHIELD_THRESHOLD,
    VARIANTS,
    section_variants,
    train_defaults,
    train_report_variants,
)

EXIT_BAD_INPUT = 2


@dataclass
class TrainOptions:
    """The options of one ``train.py`` call (the command line's flags; ``None``: the
    default of the config, or on ``--resume`` the run's)."""

    variants: list[str] | None = None
    timesteps: int | None = None
    n_envs: int | None = None
    #: PPO's rollout steps per env (a new run only: a resumed model keeps its own)
    n_steps: int | None = None
    vec_env: str | None = None
    env_workers: int | None = None
    seed: int | None = None
    uncertainty: str | None = None
    env: list[tuple[str, object]] = field(default_factory=list)
    config: Path | None = None
    run_dir: Path | None = None
    resume: bool = False
    eval_only: bool = False
    models: Path | None = None
    eval_episodes: int | None = None
    progress: bool = True
    tensorboard: bool = True
    torch_threads: int = 1
    argv: list[str] = field(default_factory=list)
    #: The run folder in use, once known (for the messages after an interrupt).
    resolved_run_dir: Path | None = None

    @property
    def env_overrides(self) -> dict:
        """``--uncertainty`` and the ``--env`` pairs as env options (later pairs win)."""
        out = {}
        if self.uncertainty is not None:
            out["uncertainty"] = self.uncertainty
        for key, value in self.env:
            out[key] = value
        return out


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


def env_override(text: str) -> tuple[str, object]:
    """argparse ``type=`` of ``--env``: ``KEY=VALUE`` -> ``(key, value)``, the value read as
    YAML (:class:`_EnvValueLoader`; flow sequences become tuples)."""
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


def log(msg: str) -> None:
    print(msg, flush=True)


def error(msg: str) -> int:
    print(f"error: {msg}", file=sys.stderr, flush=True)
    return EXIT_BAD_INPUT


# ======================================================================================
# entry point: signals and exit status
# ======================================================================================


def run(options: TrainOptions) -> int:
    """Train and evaluate (or only evaluate) as ``options`` say; returns the exit status."""
    from .ppo import TrainingError, TrainingInterrupted, stop_signals_interrupt, stopped_status

    # Ctrl-C and SIGTERM make train_variant save (ppo.stop_signals_interrupt)
    with stop_signals_interrupt() as received:
        try:
            if options.eval_only:
                return eval_only(options)
            return train_and_evaluate(options)
        except TrainingInterrupted as exc:
            print(f"\n{exc}", file=sys.stderr, flush=True)
            print("interrupted: continue with  python train.py --resume --run-dir "
                  f"{options.resolved_run_dir}", file=sys.stderr, flush=True)
            return stopped_status(received)
        except (TrainingError, ValueError) as exc:
            return error(str(exc))
        except KeyboardInterrupt:
            where = options.resolved_run_dir if options.resolved_run_dir is not None else "?"
            print("\ninterrupted (the models trained so far are saved; evaluate them with "
                  f"python train.py --eval-only --run-dir {where})", file=sys.stderr,
                  flush=True)
            return stopped_status(received)


# ======================================================================================
# training
# ======================================================================================


def _plan_session(options: TrainOptions, folder: RunFolder) -> tuple[RunConfig, list[str]]:
    """The resolved config and the variants of this session; every check that can fail
    before training, nothing written."""
    from .ppo import check_env_kwargs, load_config

    overrides = options.env_overrides
    if options.resume:
        if not folder.path.is_dir():
            raise ValueError(f"--resume: no run folder {folder.path}")
        folder.check("--run-dir")
        config = folder.read_config()
        config = resumed_run_config(config, options.variants or config.variants, overrides,
                                    options.config, options.seed, options.n_steps)
        variants = list(options.variants or config.variants)
    else:
        folder.check("--run-dir" if options.run_dir is not None else "run folder")
        if folder.holds_files():
            raise ValueError(f"run folder {folder.path} already holds files (another run?); "
                             "use --resume to continue it, or choose another --run-dir")
        variants = list(options.variants or train_defaults())
        seed = 0 if options.seed is None else options.seed
        config = new_run_config(variants, seed, overrides, load_config(options.config))
    set_budgets(config, variants, options.n_envs, options.timesteps,
                {key: value for key, value in (("n_steps", options.n_steps),
                                               ("vec_env", options.vec_env),
                                               ("env_workers", options.env_workers))
                 if value is not None})
    env_config = {v: check_env_kwargs(config.ppo[v]["env_kwargs"]) for v in variants}
    if options.resume:  # a corrupt or incompatible save fails here, before any write
        folder.check_resume(config, variants)
    config.env_config = {**config.env_config, **env_config}
    return config, variants


def train_and_evaluate(options: TrainOptions) -> int:
    """Train the variants of ``options`` into the run folder, then evaluate (exit status)."""
    from .ppo import measure_env_speed, train_variant

    t_run = time.perf_counter()
    folder = RunFolder(options.run_dir.resolve() if options.run_dir is not None
                       else default_run_dir())
    options.resolved_run_dir = folder.path
    config, variants = _plan_session(options, folder)
    evaluation = config.evaluation
    n_eval = options.eval_episodes if options.eval_episodes is not None else int(
        evaluation.get("n_episodes", 500))

    # everything checked: now the run folder may be written
    config.torch_threads = options.torch_threads
    config.add_session(variants, options.argv, options.resume)
    folder.write_config(config)
    folder.write_versions()
    run_dir = folder.path
    log(f"run folder: {run_dir}")

    training = {}
    for v in variants:
        st = train_variant(v, config.ppo[v], timesteps=config.timesteps[v], run_dir=run_dir,
                           seed=config.seed, resume=options.resume, progress=options.progress,
                           tensorboard=options.tensorboard,
                           torch_threads=options.torch_threads, log=log)
        st["torch_threads"] = options.torch_threads
        training[v] = st
    env_speed = {v: measure_env_speed(config.ppo[v]["env_kwargs"]) for v in variants}
    train_info = {"variants": training, "env_speed": env_speed}
    (run_dir / "training.json").write_text(json.dumps(plain(train_info), indent=1))
    tmd = training_markdown(training, env_speed)
    (run_dir / "training.md").write_text("# Training\n\n" + tmd.split("\n", 2)[2] + "\n")

    if n_eval == 0:
        log(tmd)
        log("evaluation skipped (--eval-episodes 0)")
        return 0
    models = load_models({v: run_dir / v / "model.zip" for v in config.variants})
    env_kwargs = {v: config.ppo[v]["env_kwargs"] for v in models}
    out_dir = folder.report_dir()
    res = run_evaluation(models, env_kwargs, config.env_overrides, evaluation, n_eval,
                         out_dir, options.progress)
    _append_training(out_dir, tmd, train_info, time.perf_counter() - t_run)
    log("")
    log(tmd)
    log("")
    log(f"## Evaluation ({n_eval} episodes per policy)\n")
    log(res["markdown"])
    log(f"\nreport: {out_dir / 'report.md'}  (total wall clock "
        f"{time.perf_counter() - t_run:.0f} s)")
    return 0


def training_markdown(training: dict, env_speed: dict) -> str:
    """The ``## Training`` section of the report: steps, wall clock, env share, final λ."""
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
            data["training"] = plain(train_info)
            data["run_wall_clock_s"] = total_wall
            js.write_text(json.dumps(data, indent=1))


# ======================================================================================
# evaluation
# ======================================================================================


def evaluation_policies(models: dict, env_kwargs: dict, common_env: dict,
                        shield: float | None) -> dict:
    """``name -> (policy, env_kwargs, shield)``: the PPO models, their shielded forms
    (with a ``shield`` threshold) and the unshielded baselines, each baseline on the
    smallest observation it needs plus ``common_env`` (:func:`agents.variants.
    train_report_variants`). PPO entries carry the variant name, baselines their label."""
    from .baselines import BASELINES

    policies: dict[str, tuple] = {}
    for name in train_report_variants(models):
        v = VARIANTS[name]
        if v.learned:
            if v.shield and shield is None:
                continue
            policies[name] = (models[v.model_name], dict(env_kwargs[v.model_name]),
                              float(shield) if v.shield else None)
        else:
            b = BASELINES[v.baseline]()
            policies[b.name] = (b, {**common_env, **b.env_kwargs()}, None)
    return policies


def load_models(paths: dict) -> dict:
    """``variant -> PPO model`` for the ``paths`` that exist (a note for the others)."""
    from .ppo import load_model

    models = {}
    for v, path in paths.items():
        if Path(path).exists():
            models[v] = load_model(path)
        else:
            log(f"note: no {v} model at {path}; not evaluated")
    return models


def run_evaluation(models: dict, env_kwargs: dict, overrides: dict, evaluation: dict,
                   n_eval: int, out_dir: Path, progress: bool) -> dict:
    """Evaluate the models next to the baselines into ``out_dir`` (the report files)."""
    from .evaluation import evaluate_policies

    shield = evaluation.get("shield_threshold", DEFAULT_SHIELD_THRESHOLD)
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


def eval_only(options: TrainOptions) -> int:
    """Evaluate the models of a run folder or of ``--models`` (exit status)."""
    import torch

    from .ppo import check_env_kwargs, load_config, read_state

    torch.set_num_threads(options.torch_threads)
    t_run = time.perf_counter()
    overrides = options.env_overrides
    variants = list(options.variants or section_variants())
    if options.models is not None:
        models_dir = options.models.resolve()
        if not models_dir.is_dir():
            return error(f"--models: no folder {models_dir}")
        paths = {v: models_dir / f"{v}.zip" for v in variants}
        base = load_config(options.config)
        env_kwargs = {v: resolve_section(v, base, overrides)["env_kwargs"] for v in variants}
        evaluation = base.get("evaluation", {})
        folder = RunFolder(options.run_dir.resolve() if options.run_dir is not None
                           else default_run_dir("-eval"))
        source = str(models_dir)
    else:
        if options.run_dir is None:
            return error("--eval-only needs --run-dir (a training run) or --models DIR")
        folder = RunFolder(options.run_dir.resolve())
        config = folder.read_config()
        paths = {v: folder.variant_dir(v) / "model.zip" for v in variants}
        # the run's own env options; no contradiction check here (as before the split)
        env_kwargs = {v: {**((config.ppo.get(v) or {}).get("env_kwargs")
                             or load_config()[v]["env_kwargs"] or {}), **overrides}
                      for v in variants}
        evaluation = config.evaluation
        source = str(folder.path)
        for v in variants:
            st = read_state(folder.variant_dir(v)) if folder.variant_dir(v).exists() else None
            if st is not None and not st.get("completed"):
                log(f"note: the {v} model stopped at {st['num_timesteps']} of "
                    f"{st['target_timesteps']} timesteps (interrupted run)")
    options.resolved_run_dir = folder.path
    folder.check("--run-dir" if options.run_dir is not None else "run folder")
    for v in variants:
        check_env_kwargs(env_kwargs[v])
    n_eval = options.eval_episodes if options.eval_episodes is not None else int(
        evaluation.get("n_episodes", 500))
    if n_eval < 1:
        return error("--eval-only needs --eval-episodes >= 1")
    models = load_models(paths)
    if not models:
        return error(f"no models found in {source} for {', '.join(variants)}")
    folder.path.mkdir(parents=True, exist_ok=True)
    out_dir = folder.report_dir()
    out_dir.mkdir(parents=True, exist_ok=True)
    meta = {"eval_only": True, "models": {v: str(paths[v]) for v in models},
            "env_overrides": overrides, "env_kwargs": env_kwargs, "evaluation": evaluation,
            "n_episodes": n_eval, "argv": list(options.argv)}
    write_config(out_dir, meta)
    folder.write_versions(out_dir)
    env_kwargs = {v: env_kwargs[v] for v in models}
    res = run_evaluation(models, env_kwargs, overrides, evaluation, n_eval, out_dir,
                         options.progress)
    log(f"\n## Evaluation ({n_eval} episodes per policy, models from {source})\n")
    log(res["markdown"])
    log(f"\nreport: {out_dir / 'report.md'}  (wall clock {time.perf_counter() - t_run:.0f} s)")
    return 0


__all__ = [
    "EXIT_BAD_INPUT",
    "TrainOptions",
    "env_override",
    "eval_only",
    "evaluation_policies",
    "load_models",
    "run",
    "run_evaluation",
    "train_and_evaluate",
    "training_markdown",
]
