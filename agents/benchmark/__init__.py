"""The benchmark protocol: variants x seeds x envs, trained, then evaluated on held-out episodes.

``python -m agents.benchmark`` (see ``--help``) trains every learned variant
(:mod:`agents.variants`) for each seed, evaluates every variant on fixed
held-out episodes (:mod:`agents.benchmark.runner`), and writes into ``--out``:

``results.json``
    ``{"runs": [{"env_id", "variant", "seed", "metrics": {...}}], "aggregate": {env:
    {variant: {metric: {"iqm", "ci": [lo, hi], "n_seeds"}}}}, "paired": {env: {"a - b":
    {"a", "b", "metrics": {metric: {"n_seeds", "seeds", "mean_diff", "iqm_diff",
    "p_value"}}}}}, "skipped": [...], "failed": [...], "settings": {...}}``. A run's
    ``metrics`` are :func:`agents.metrics.run_metrics` (``success_rate``,
    ``collision_rate``, ``timeout_rate``, ``time_to_goal``, ``cost_rate``, ``spl``,
    ``min_distance``, ...); non-finite values are ``null``.
``report.md``
    IQM [95 % CI] tables per env and variant, the paired comparisons (the mean-only
    ablation against ``risk_aware`` first) with CIs and p-values, seeds, budgets, wall time.
``learning_curves.png``, ``tradeoff.png``, ``reliability.png``
    Training success/collision rate with a band across seeds; collision rate vs time to
    goal with CIs; the reliability diagram of ``info["cost"]`` against its event over the
    evaluation steps (bins summed over seeds; ``results.json["reliability"]``).
``trials/``, ``models/``
    One JSON per finished trial and the training runs (resume state).

A killed sweep resumes when rerun with the same ``--out``: finished trials are read back,
finished models reused, an interrupted training continues from its last save.
"""

from __future__ import annotations

import platform
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from .variants import VARIANTS, Variant

#: Training steps of every learned variant under ``--quick`` (two PPO rollouts of 8 x 256:
#: the Lagrangian multiplier moves once, so lagrangian differs from risk_aware).
QUICK_TIMESTEPS = 4096


def budgets(cfg: dict, variants: Sequence[str], budget: float, quick: bool) -> dict:
    """Training target per model variant: its ``n_timesteps`` x ``budget`` (at least one
    rollout), or :data:`QUICK_TIMESTEPS` under ``quick``."""
    out = {}
    for name in variants:
        v = VARIANTS[name]
        if not v.learned:
            continue
        model = v.model_name
        section = cfg[VARIANTS[model].train]
        rollout = int(section["n_envs"]) * int(section.get("n_steps", 2048))
        steps = QUICK_TIMESTEPS if quick else max(rollout,
                                                  round(section["n_timesteps"] * budget))
        out[model] = int(steps)
    return out


def run_benchmark(
    out: Path | str,
    envs: Sequence[str] = ("HRCrossing-v0",),
    variants: Sequence[str] = tuple(VARIANTS),
    seeds: int = 5,
    episodes: int = 100,
    budget: float = 0.5,
    quick: bool = False,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    storage: str | None = None,
    n_boot: int = 2000,
    threads: int = 1,
    config: Path | str | None = None,
    plots: bool = True,
    log: Callable[[str], None] = print,
) -> dict:
    """Run (or resume) the benchmark into ``out``; returns the ``results.json`` payload."""
    import json

    from hrnav_env.cli import jsonable

    from ..ppo import load_config
    from . import report, runner

    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cfg = load_config(config)
    steps = budgets(cfg, variants, budget, quick)
    train_jobs, eval_jobs, skipped = runner.plan(out, envs, variants, seeds, episodes, steps,
                                                 cfg)
    for s in skipped:
        log(f"skipping {s['env_id']} {s['variant']} seed {s['seed']}: {s['reason']}")
    todo_train = [j for j in train_jobs if not runner.model_done(j)]
    todo_eval = [j for j in eval_jobs if runner.finished(j) is None]
    log(f"{len(eval_jobs)} trials ({len(eval_jobs) - len(todo_eval)} done already), "
        f"{len(train_jobs)} models to train ({len(train_jobs) - len(todo_train)} done)")

    def execute(fn, jobs, what):
        if backend == "ray":
            return runner.run_ray(fn, jobs, address, storage, threads,
                                  name=f"hrnav-benchmark-{what}", log=log)
        return runner.run_local(fn, jobs, workers, threads, log)

    trained = execute(runner.run_training_job, todo_train, "train")
    failed = [t for t in trained if "error" in t]
    bad_models = {(t.get("env_id"), t.get("model"), t.get("seed")) for t in failed}
    todo_eval = [j for j in todo_eval
                 if (j["env_id"], VARIANTS[j["variant"]].model_name, j["seed"]) not in bad_models]
    evaluated = execute(runner.run_eval_job, todo_eval, "eval")
    failed += [e for e in evaluated if "error" in e]

    runs, trials = [], []
    for job in eval_jobs:
        rec = runner.finished(job)
        if rec is not None:
            trials.append(rec)
            runs.append({k: rec[k] for k in ("env_id", "variant", "seed", "metrics")})
    agg = report.aggregate(runs, n_boot=n_boot)
    pairs = report.paired(runs, n_boot=n_boot)
    import gymnasium
    import numpy

    settings = {
        "envs": list(envs), "variants": list(variants), "seeds": int(seeds),
        "episodes": int(episodes), "budget": float(budget), "quick": bool(quick),
        "timesteps": steps, "train_seed_stride": runner.TRAIN_SEED_STRIDE,
        "eval_seed_start": runner.eval_seed_start(0, episodes), "workers": int(workers),
        "backend": backend, "n_boot": int(n_boot), "torch_threads": int(threads),
        "train_time_s": sum(t.get("wall_s", 0.0) for t in trained),
        "trial_time_s": sum(t.get("wall_s", 0.0) for t in trained)
        + sum(e.get("eval_wall_s", 0.0) for e in evaluated if not e.get("skipped")),
        "versions": {"python": platform.python_version(), "numpy": numpy.__version__,
                     "gymnasium": gymnasium.__version__},
    }
    results = {"runs": runs, "aggregate": agg, "paired": pairs, "skipped": skipped,
               "failed": [{k: v for k, v in f.items() if k != "traceback"} for f in failed],
               "settings": settings, "plots": {}}
    results["reliability"] = report.reliability(trials)
    if plots:
        curves: dict = {}
        for job in train_jobs:
            curve = report.learning_curve(Path(job["run_dir"]), job["train"])
            curves.setdefault(job["env_id"], {}).setdefault(job["model"], []).append(curve)
        for name, fn, arg in (("learning_curves.png", report.plot_learning_curves, curves),
                              ("tradeoff.png", report.plot_tradeoff, agg),
                              ("reliability.png", report.plot_reliability,
                               results["reliability"])):
            path = fn(arg, out / name)
            if path is not None:
                results["plots"][name] = str(path)
    settings["wall_time_s"] = time.perf_counter() - t0
    (out / "results.json").write_text(json.dumps(jsonable(results), indent=1))
    (out / "report.md").write_text(report.markdown(results))
    return results


__all__ = ["QUICK_TIMESTEPS", "VARIANTS", "Variant", "budgets", "run_benchmark"]
