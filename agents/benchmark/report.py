"""Aggregates, paired comparisons, ``results.json``, ``report.md`` and the plots of a benchmark.

Aggregates: per env, variant and metric, the IQM over the seeds' run-level values with a
stratified (here: within the env) percentile bootstrap 95 % interval
(:func:`agents.stats.stratified_bootstrap_ci`); runs whose value is undefined (e.g. no
success, so no time to goal) are left out of that metric and ``n_seeds`` says how many
remained. Paired comparisons (:data:`PAIRS`): ``a - b`` over the seeds both finished,
:func:`agents.stats.paired_comparison` (difference of means and of IQMs with bootstrap
intervals, exact sign-flip p-value).

Cost reliability (:func:`reliability`, :func:`plot_reliability`): each trial stores the
binned pairs of its evaluation steps' ``info["cost"]`` with the realised conflict event
(:func:`agents.metrics.cost_event_pairs`: :func:`hrnav_env.safety.risk.conflict_event` on
the nearest pedestrian's gap; steps within the risk's horizon of a time-limit cut dropped, as
in the calibration study); the report sums the bins over the seeds per env and variant and
gives ECE and the largest bin gap over bins of at least
:data:`agents.metrics.RELIABILITY_MIN_COUNT` steps. Trials written before the bins existed
have none; a cell without any says "no reliability data".
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .. import stats
from ..metrics import (
    RELIABILITY_MIN_COUNT,
    RUN_METRICS,
    merge_reliability_bins,
    reliability_scores,
)
from .variants import VARIANTS

#: (metric, column title, scale) of the report's main tables.
TABLE_METRICS = (
    ("success_rate", "success %", 100.0),
    ("collision_rate", "collision %", 100.0),
    ("timeout_rate", "timeout %", 100.0),
    ("time_to_goal", "time to goal (s)", 1.0),
    ("cost_rate", "cost rate", 1.0),
    ("spl", "SPL", 1.0),
    ("min_distance", "min distance (m)", 1.0),
)
#: Further metrics in the second table.
EXTRA_METRICS = (
    ("mean_speed", "speed (m/s)", 1.0),
    ("mean_abs_acceleration", "|acc| (m/s²)", 1.0),
    ("mean_abs_jerk", "|jerk| (m/s³)", 1.0),
    ("personal_space_compliance", "personal space %", 100.0),
    ("low_ttc_rate", "min TTC < 1 s %", 100.0),
    ("path_length", "path (m)", 1.0),
)
#: Paired comparisons ``(a, b)``: a - b on common seeds. The first is the question of the
#: mean-only ablation.
PAIRS = (("mean_only", "risk_aware"), ("risk_aware", "naive"), ("lagrangian", "naive"),
         ("naive_shield", "naive"), ("risk_aware", "risk_yield"))
PAIRED_METRICS = ("success_rate", "collision_rate", "timeout_rate", "time_to_goal",
                  "mean_speed", "cost_rate", "min_distance", "spl")
AGG_METRICS = tuple(m for m in RUN_METRICS if m != "episodes")


def _cells(runs: Sequence[dict]) -> dict:
    out: dict = {}
    for r in runs:
        out.setdefault(r["env_id"], {}).setdefault(r["variant"], {})[r["seed"]] = r["metrics"]
    return out


def aggregate(runs: Sequence[dict], n_boot: int = stats.N_BOOT, seed: int = stats.SEED) -> dict:
    """``{env: {variant: {metric: {"iqm", "ci": [lo, hi], "n_seeds"}}}}`` (module docstring)."""
    out: dict = {}
    for env_id, by_variant in _cells(runs).items():
        for variant, by_seed in by_variant.items():
            cell = {}
            for metric in AGG_METRICS:
                vals = stats.finite(m.get(metric) for m in by_seed.values())
                if vals:
                    r = stats.stratified_bootstrap_ci(vals, stats.iqm, n_boot=n_boot, seed=seed)
                    cell[metric] = {"iqm": r["estimate"], "ci": r["ci"], "n_seeds": len(vals)}
                else:
                    cell[metric] = {"iqm": None, "ci": [None, None], "n_seeds": 0}
            out.setdefault(env_id, {})[variant] = cell
    return out


def paired(runs: Sequence[dict], n_boot: int = stats.N_BOOT, seed: int = stats.SEED) -> dict:
    """``{env: {"a - b": {"a", "b", "metrics": {metric: paired_comparison}}}}``."""
    out: dict = {}
    for env_id, by_variant in _cells(runs).items():
        for a, b in PAIRS:
            if a not in by_variant or b not in by_variant:
                continue
            res = {}
            for metric in PAIRED_METRICS:
                xa = {s: m[metric] for s, m in by_variant[a].items()
                      if m.get(metric) is not None and math.isfinite(m[metric])}
                xb = {s: m[metric] for s, m in by_variant[b].items()
                      if m.get(metric) is not None and math.isfinite(m[metric])}
                res[metric] = stats.paired_comparison(xa, xb, n_boot=n_boot, seed=seed)
            out.setdefault(env_id, {})[f"{a} - {b}"] = {"a": a, "b": b, "metrics": res}
    return out


def reliability(records: Sequence[dict]) -> dict:
    """``{env: {variant: {"bins", "n_seeds", "seeds_without", "steps", "base_rate", "ece",
    "max_bin_gap"}}}`` from trial records (``env_id``, ``variant``, ``seed`` and, if the
    trial has it, ``reliability``: :func:`agents.metrics.reliability_bins`). ``bins`` is
    the sum over the seeds that have one (None, with null scores, when none has)."""
    cells: dict = {}
    for r in records:
        cell = cells.setdefault(r["env_id"], {}).setdefault(r["variant"], {})
        cell[r["seed"]] = r.get("reliability")
    out: dict = {}
    for env_id, by_variant in cells.items():
        for variant, by_seed in by_variant.items():
            have = [b for b in by_seed.values() if b is not None]
            bins = merge_reliability_bins(have)
            cell = {"bins": bins, "n_seeds": len(have),
                    "seeds_without": len(by_seed) - len(have)}
            if bins is None or sum(bins["count"]) == 0:
                cell.update(steps=0, base_rate=None, ece=None, max_bin_gap=None)
            else:
                sc = reliability_scores(bins)
                cell.update(steps=sc["steps"], base_rate=sc["base_rate"], ece=sc["ece"],
                            max_bin_gap=(None if math.isnan(sc["max_bin_gap"])
                                         else sc["max_bin_gap"]))
            out.setdefault(env_id, {})[variant] = cell
    return out


def _reliability_lines(rel_env: dict | None) -> list[str]:
    if not rel_env or all(c["bins"] is None for c in rel_env.values()):
        return ["No reliability data (trials evaluated before the cost's bins were stored)."]
    lines = ["| variant | scored steps | event rate | ECE | max bin gap | seeds |",
             "|---|--:|--:|--:|--:|--:|"]
    for variant in [v for v in VARIANTS if v in rel_env] + \
            [v for v in rel_env if v not in VARIANTS]:
        c = rel_env[variant]
        if c["bins"] is None:
            lines.append(f"| {variant} | no reliability data | | | | 0 |")
            continue
        seeds = f"{c['n_seeds']}" + (f" ({c['seeds_without']} without data)"
                                     if c["seeds_without"] else "")
        lines.append(f"| {variant} | {c['steps']} | {_fmt(c['base_rate'], 1.0, 3)} | "
                     f"{_fmt(c['ece'], 1.0, 3)} | {_fmt(c['max_bin_gap'], 1.0, 3)} | "
                     f"{seeds} |")
    return lines


def _reliability_note() -> str:
    return ("Each evaluation step's `info[\"cost\"]` against its realised event "
            "(`hrnav_env.safety.risk.conflict_event`: the gap to the nearest pedestrian "
            "below the risk's margin at that step or within its horizon; on a crowd that is "
            "\"any pedestrian\"), pooled over the seeds in 10 equal bins. Steps within the "
            "horizon of a time-limit cut are dropped (their event is unknown), as in the "
            "calibration study. ECE: sum over bins of |events - predicted| / steps; max bin "
            f"gap: over bins holding at least {RELIABILITY_MIN_COUNT} steps (– if none). "
            "The policies are the variants' own (reactive), unlike the calibration study's.")


# ======================================================================================
# report.md
# ======================================================================================


def _fmt(x, scale=1.0, digits=2) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{scale * x:.{digits}f}"


def _cell(c: dict, scale: float) -> str:
    if c["iqm"] is None:
        return "–"
    digits = 1 if scale == 100.0 else 2
    lo, hi = c["ci"]
    return f"{_fmt(c['iqm'], scale, digits)} [{_fmt(lo, scale, digits)}, {_fmt(hi, scale, digits)}]"


def _table(agg_env: dict, columns) -> list[str]:
    head = ["variant", *(title for _, title, _ in columns)]
    lines = ["| " + " | ".join(head) + " |", "|---" + "|--:" * len(columns) + "|"]
    for variant in (v for v in VARIANTS if v in agg_env):
        cells = [_cell(agg_env[variant][m], scale) for m, _, scale in columns]
        lines.append(f"| {variant} | " + " | ".join(cells) + " |")
    return lines


def _p(p) -> str:
    if p is None:
        return "–"
    return "<0.001" if p < 1e-3 else f"{p:.3f}"


def _diff(d: dict | None, scale: float) -> str:
    if d is None:
        return "–"
    digits = 1 if scale == 100.0 else 2
    lo, hi = d["ci"]
    return (f"{scale * d['estimate']:+.{digits}f} [{scale * lo:+.{digits}f}, "
            f"{scale * hi:+.{digits}f}]")


def markdown(results: dict) -> str:
    """The text of ``report.md`` for a ``results.json`` payload."""
    st = results["settings"]
    scales = {m: s for m, _, s in TABLE_METRICS + EXTRA_METRICS}
    titles = {m: t for m, t, _ in TABLE_METRICS + EXTRA_METRICS}
    md = [
        "# HRCrossing benchmark: variants x seeds x envs",
        "",
        f"Seeds: {st['seeds']} per variant (indices 0-{st['seeds'] - 1}; PPO training seed "
        f"{st['train_seed_stride']} x index). Evaluation: {st['episodes']} deterministic "
        f"episodes per trial; seed index k uses episodes `reset(seed={st['eval_seed_start']} + "
        f"k * {st['episodes']} + i)`, the same for every variant of that k. Rule-based "
        "variants are evaluated per seed on that seed's episodes. Training budget: "
        + ", ".join(f"{m} {n:,} steps" for m, n in st["timesteps"].items())
        + f" (budget x{st['budget']:g}{', quick' if st['quick'] else ''}).",
        "",
        f"Wall time of this invocation: {st['wall_time_s']:.0f} s on {st['workers']} "
        f"worker(s), backend {st['backend']}; summed trial time {st['trial_time_s']:.0f} s "
        f"(training {st['train_time_s']:.0f} s; a resumed run counts only what it redid).",
        "",
        "Cells: IQM over seeds [stratified percentile bootstrap 95 % CI, "
        f"{st['n_boot']} resamples]. Rates per run are fractions of its episodes; time to "
        "goal is over successes; cost rate is the run's total `info[\"cost\"]` over its "
        "steps; min distance is the mean over episodes of the smallest body gap. "
        "Definitions: `agents/metrics.py`.",
    ]
    for env_id, agg_env in results["aggregate"].items():
        md += ["", f"## {env_id}", "", *_table(agg_env, TABLE_METRICS), "",
               *_table(agg_env, EXTRA_METRICS)]
        pairs = results["paired"].get(env_id, {})
        if pairs:
            n = next(iter(next(iter(pairs.values()))["metrics"].values()))["n_seeds"]
            md += ["", f"### Paired comparisons (a - b over common seeds; p: exact sign-flip "
                   f"test, smallest possible {_p(stats.min_sign_flip_pvalue(max(n, 1)))} with "
                   f"{n} seeds)", "",
                   "| a - b | metric | mean diff [95% CI] | IQM diff [95% CI] | p |",
                   "|---|---|--:|--:|--:|"]
            for label, pr in pairs.items():
                for metric, c in pr["metrics"].items():
                    sc = scales.get(metric, 1.0)
                    md.append(f"| {label} | {titles.get(metric, metric)} | "
                              f"{_diff(c['mean_diff'], sc)} | {_diff(c['iqm_diff'], sc)} | "
                              f"{_p(c['p_value'])} |")
        if "reliability" in results:
            md += ["", "### Cost reliability", "", _reliability_note(), "",
                   *_reliability_lines(results["reliability"].get(env_id))]
        else:
            md += ["", "### Cost reliability", "", "No reliability data."]
        if "mean_only - risk_aware" in pairs:
            c = pairs["mean_only - risk_aware"]["metrics"]
            md += ["", "**Mean-only vs covariance-aware** (`mean_only` = `risk_aware` without "
                   "the crossing-uncertainty observation entries: crossing stds, correlation "
                   "and risk). "
                   f"Collision rate difference {_diff(c['collision_rate']['mean_diff'], 100)} "
                   f"points (p {_p(c['collision_rate']['p_value'])}), time to goal "
                   f"{_diff(c['time_to_goal']['mean_diff'], 1)} s (p "
                   f"{_p(c['time_to_goal']['p_value'])}), mean speed "
                   f"{_diff(c['mean_speed']['mean_diff'], 1)} m/s. Positive collision "
                   "differences mean the mean-only policy collides more."]
    if results.get("skipped"):
        md += ["", "## Skipped trials", ""]
        for s in results["skipped"]:
            md.append(f"- {s['env_id']} {s['variant']} seed {s['seed']}: {s['reason']}")
    if results.get("failed"):
        md += ["", "## Failed trials", ""]
        for s in results["failed"]:
            md.append(f"- {s.get('env_id')} {s.get('variant', s.get('model'))} seed "
                      f"{s.get('seed')}: {s['error']}")
    md += ["", "## Variants", ""]
    for name in st["variants"]:
        md.append(f"- **{name}**: {VARIANTS[name].description}")
    for name in results.get("plots", {}):
        md += ["", f"![{name}]({name})"]
    return "\n".join(md) + "\n"


# ======================================================================================
# plots
# ======================================================================================


def learning_curve(run_dir: Path, train: str, window: int = 50) -> tuple | None:
    """(env steps, success rate, collision rate) of a model's training episodes, rolling
    means over ``window`` episodes, from the VecMonitor CSVs ``session<k>.monitor.csv``
    that :func:`agents.ppo.train_variant` writes (each session placed at the timestep it
    started from, read from ``state.json``)."""
    vdir = Path(run_dir) / train
    try:
        state = json.loads((vdir / "state.json").read_text())
    except (OSError, ValueError):
        return None
    starts = [int(s.get("start_timesteps", 0)) for s in state.get("sessions", [])]
    xs, succ, coll = [], [], []
    for i, start in enumerate(starts):
        path = vdir / f"session{i}.monitor.csv"
        if not path.exists():
            continue
        with path.open() as fh:
            rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
        if not rows:
            continue
        lengths = np.array([float(r["l"]) for r in rows])
        xs.append(start + np.cumsum(lengths))
        succ.append(np.array([float(r["is_success"] in ("True", "1", "1.0")) for r in rows]))
        coll.append(np.array([float(r["collision"] in ("True", "1", "1.0")) for r in rows]))
    if not xs:
        return None
    x, s, c = (np.concatenate(v) for v in (xs, succ, coll))
    order = np.argsort(x, kind="stable")
    x, s, c = x[order], s[order], c[order]
    w = max(1, min(window, len(x) // 4))  # short (quick) runs: a window that still moves
    kernel = np.ones(w) / w
    return (x[w - 1:], np.convolve(s, kernel, "valid"), np.convolve(c, kernel, "valid"))


def plot_learning_curves(curves: dict, path: Path) -> Path | None:
    """Success and collision rate during training: mean over seeds, band min-max over seeds.

    ``curves``: ``{env: {model: [curve per seed]}}`` of :func:`learning_curve` tuples."""
    import matplotlib as mpl

    from ..evaluation import PALETTE, PLOT_STYLE, new_figure, save_figure

    envs = [e for e in curves if any(curves[e].values())]
    if not envs:
        return None
    with mpl.rc_context(PLOT_STYLE):
        fig = new_figure(4.2 * len(envs) + 1.5, 5.2)
        axes = np.asarray(fig.subplots(2, len(envs), squeeze=False))
        for j, env_id in enumerate(envs):
            for i, (model, per_seed) in enumerate(curves[env_id].items()):
                per_seed = [c for c in per_seed if c is not None]
                if not per_seed:
                    continue
                top = min(c[0][-1] for c in per_seed)
                bottom = max(c[0][0] for c in per_seed)
                if top <= bottom:
                    continue
                grid = np.linspace(bottom, top, 60)
                for row, idx, label in ((0, 1, "success rate"), (1, 2, "collision rate")):
                    ys = np.array([np.interp(grid, c[0], c[idx]) for c in per_seed])
                    ax = axes[row, j]
                    color = PALETTE[i % len(PALETTE)]
                    ax.plot(grid, ys.mean(axis=0), color=color, lw=1.5,
                            label=f"{model} ({len(per_seed)} seeds)")
                    ax.fill_between(grid, ys.min(axis=0), ys.max(axis=0), color=color,
                                    alpha=0.2, lw=0)
                    ax.set_ylabel(f"training {label}")
                    ax.set_ylim(-0.02, 1.02)
                    ax.grid(True, color="0.9", lw=0.6)
            axes[0, j].set_title(f"{env_id}: mean over seeds, band min-max")
            axes[1, j].set_xlabel("env steps")
            if axes[0, j].get_legend_handles_labels()[0]:
                axes[0, j].legend(loc="lower right", frameon=False, fontsize=8)
        return save_figure(fig, path)


def plot_tradeoff(aggregate_: dict, path: Path) -> Path | None:
    """Collision rate vs time to goal per variant (IQM over seeds with 95 % CIs), per env.

    A variant without any successful run (no time to goal) is not drawn."""
    import matplotlib as mpl

    from ..evaluation import MARKERS, PALETTE, PLOT_STYLE, new_figure, save_figure

    envs = list(aggregate_)
    if not envs:
        return None
    names = [v for v in VARIANTS if any(v in aggregate_[e] for e in envs)]
    with mpl.rc_context(PLOT_STYLE):
        fig = new_figure(4.6 * len(envs) + 1.8, 3.8)
        axes = np.asarray(fig.subplots(1, len(envs), squeeze=False))[0]
        for ax, env_id in zip(axes, envs, strict=True):
            for i, name in enumerate(names):
                cell = aggregate_[env_id].get(name)
                if cell is None:
                    continue
                c, t = cell["collision_rate"], cell["time_to_goal"]
                if c["iqm"] is None or t["iqm"] is None:
                    continue
                x = 100 * c["iqm"]
                xerr = [[x - 100 * c["ci"][0]], [100 * c["ci"][1] - x]]
                yerr = [[t["iqm"] - t["ci"][0]], [t["ci"][1] - t["iqm"]]]
                # 9 variants, 8 colours: the marker shifts on the second lap of the palette
                marker = MARKERS[(i + i // len(PALETTE)) % len(MARKERS)]
                ax.errorbar(x, t["iqm"], xerr=xerr, yerr=yerr, fmt=marker,
                            color=PALETTE[i % len(PALETTE)], ms=7, capsize=3,
                            markeredgecolor="black", markeredgewidth=0.5, label=name)
            ax.set_xlabel("collision rate (% of episodes, IQM over seeds)")
            ax.set_ylabel("time to goal (s, IQM over seeds)")
            ax.set_title(f"{env_id} (95 % CIs; lower left is better)")
            ax.grid(True, color="0.9", lw=0.6)
        handles, labels = axes[0].get_legend_handles_labels()
        if handles:
            fig.legend(handles, labels, loc="outside right center", frameon=False)
        return save_figure(fig, path)


def plot_reliability(rel: dict, path: Path) -> Path | None:
    """The cost's reliability diagram: one panel per env, a line per variant (observed event
    rate against mean predicted cost per non-empty bin, pooled over seeds), the diagonal
    of perfect calibration, and below each panel the steps per bin (log scale). None when no
    env has reliability data."""
    import matplotlib as mpl

    from ..evaluation import MARKERS, PALETTE, PLOT_STYLE, new_figure, save_figure

    envs = [e for e in rel if any(c["bins"] is not None and sum(c["bins"]["count"])
                                  for c in rel[e].values())]
    if not envs:
        return None
    names = [v for v in VARIANTS if any(v in rel[e] for e in envs)]
    names += [v for e in envs for v in rel[e] if v not in names]
    with mpl.rc_context(PLOT_STYLE):
        fig = new_figure(4.4 * len(envs) + 1.8, 5.4)
        axes = np.asarray(fig.subplots(2, len(envs), squeeze=False, sharex="col",
                                       gridspec_kw={"height_ratios": (3, 1)}))
        for j, env_id in enumerate(envs):
            top, bottom = axes[0, j], axes[1, j]
            top.plot([0.0, 1.0], [0.0, 1.0], color="0.5", ls="--", lw=1.0,
                     label="perfect calibration")
            drawn = [v for v in names if v in rel[env_id] and rel[env_id][v]["bins"]]
            for i, name in enumerate(names):
                cell = rel[env_id].get(name)
                if cell is None or cell["bins"] is None or not sum(cell["bins"]["count"]):
                    continue
                t = reliability_scores(cell["bins"])["table"]
                has = t["count"] > 0
                color = PALETTE[i % len(PALETTE)]
                marker = MARKERS[(i + i // len(PALETTE)) % len(MARKERS)]
                top.plot(t["mean_predicted"][has], t["observed_rate"][has], marker=marker,
                         ms=4, lw=1.2, color=color, label=name)
                # side-by-side bars inside each bin, one slot per drawn variant
                k = drawn.index(name)
                width = np.diff(t["edges"]) / len(drawn)
                left = t["edges"][:-1] + k * width
                bottom.bar(left[has], t["count"][has], width=width[has], align="edge",
                           color=color, alpha=0.8)
            top.set_xlim(0.0, 1.0)
            top.set_ylim(0.0, 1.0)
            top.set_ylabel("observed conflict rate")
            top.set_title(f"{env_id}: cost reliability (pooled over seeds)")
            top.grid(True, color="0.9", lw=0.6)
            bottom.set_yscale("log")
            bottom.set_xlabel("mean predicted cost")
            bottom.set_ylabel("steps per bin")
            bottom.grid(True, axis="y", color="0.9", lw=0.6)
        legend: dict = {}  # every variant once, whichever panel draws it
        for ax in axes[0]:
            for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
                legend.setdefault(label, handle)
        handles, labels = list(legend.values()), list(legend)
        if handles:
            fig.legend(handles, labels, loc="outside right center", frameon=False)
        return save_figure(fig, path)


__all__ = ["PAIRS", "aggregate", "learning_curve", "markdown", "paired",
           "plot_learning_curves", "plot_reliability", "plot_tradeoff", "reliability"]
