"""Evaluation runs of several policies on the same seeds, their markdown table and the
report folder (report.md, report.json, episodes.csv, plots).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

from hrnav_env.cli import jsonable

from .episodes import (
    EVAL_SEED_START,
    EpisodeResult,
    check_policy_obs,
    make_env,
    run_episodes,
)
from .plots import plot_rates, plot_tradeoff, plot_trajectories
from .statistics import paired_comparison, summarize

# ======================================================================================
# reports
# ======================================================================================


def fmt_pct(rate: dict) -> str:
    lo, hi = rate["ci"]
    return f"{100 * rate['rate']:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"


def fmt_num(stat: dict, digits: int = 2) -> str:
    m = stat["mean"]
    return "–" if not math.isfinite(m) else f"{m:.{digits}f}"


def fmt_num_ci(stat: dict, digits: int = 2) -> str:
    m = stat["mean"]
    if not math.isfinite(m):
        return "–"
    lo, hi = stat["ci"]
    return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def format_p(p: float) -> str:
    """A p-value for a table: 3 significant digits, ``<0.001`` below that."""
    if p < 1e-3:
        return "<0.001"
    return f"{p:.3f}"


def markdown_table(summaries: dict[str, dict], paired: dict[str, dict] | None = None,
                   reference: str | None = None) -> str:
    """The Markdown results table (one row per policy, columns as in the module docs)."""
    ref_col = f"p collision vs {reference}" if reference is not None else None
    head = ["policy", "success % [95% CI]", "collision % [95% CI]", "timeout % [95% CI]",
            "time to goal (s) [95% CI]", "min sep (m)", "discomfort %", "mean cost",
            "path (m)"]
    if ref_col:
        head.append(ref_col)
    lines = ["| " + " | ".join(head) + " |",
             "|" + "|".join(["---"] + ["--:"] * (len(head) - 1)) + "|"]
    for name, s in summaries.items():
        row = [name, fmt_pct(s["success"]), fmt_pct(s["collision"]), fmt_pct(s["timeout"]),
               fmt_num_ci(s["time_to_goal"]), fmt_num(s["min_separation"]),
               f"{100 * s['discomfort']['rate']:.1f}", fmt_num(s["cost"]),
               fmt_num(s["path_length"])]
        if ref_col:
            if name == reference:
                row.append("(reference)")
            elif paired and name in paired:
                row.append(format_p(paired[name]["collision"]["p_value"]))
            else:
                row.append("–")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def unpack_policy(spec) -> tuple[Any, dict, float | None]:
    if hasattr(spec, "predict"):
        return spec, {}, None
    if not isinstance(spec, (tuple, list)) or len(spec) not in (2, 3):
        raise ValueError("each policy must be given as (policy, env_kwargs, shield) "
                         f"or (policy, env_kwargs); got {spec!r}")
    policy, kwargs = spec[0], dict(spec[1] or {})
    shield = spec[2] if len(spec) == 3 else None
    return policy, kwargs, shield


def evaluate_policies(
    policies: dict[str, tuple],
    n_episodes: int = 500,
    out_dir: Path | str | None = None,
    reference: str | None = None,
    n_trajectories: int = 3,
    progress: bool = True,
    seed_start: int = EVAL_SEED_START,
    deterministic: bool = True,
) -> dict:
    """Evaluate several policies on the same seeds; optionally write a report.

    Parameters
    ----------
    policies : dict
        ``name -> (policy, env_kwargs, shield)`` (``shield`` a threshold or None; a
        2-tuple ``(policy, env_kwargs)`` or a bare policy also work).
    n_episodes : int
        Episodes per policy, seeds ``seed_start + i``.
    out_dir : path, optional
        If given, writes ``report.md`` (setup and table), ``report.json`` (summaries,
        paired tests, setup, per-episode metrics), ``episodes.csv``, ``rates.png``,
        ``tradeoff.png`` and ``trajectories.png`` there.
    reference : str, optional
        Policy the others are paired-tested against; default: the first one.
    n_trajectories : int
        Example episodes plotted per policy, the same seeds for all: among the first
        ``TRAJECTORY_POOL * n_trajectories`` conflict episodes (:func:`run_episodes`),
        those where the policies' outcomes differ most; only their trajectories are kept
        in ``results``.
    progress : bool
        tqdm progress bars (stderr). Nothing is printed otherwise.

    Returns
    -------
    dict
        ``summary`` (name -> :func:`summarize`), ``paired`` (name -> :func:`paired_comparison`
        of that policy against the reference, for every other policy), ``reference``,
        ``markdown`` (the table), ``n_episodes``, ``seed_start``, ``setup`` (name ->
        env_kwargs, shield, repr), ``results`` (name -> list of :class:`EpisodeResult`),
        ``files`` (name -> path written; empty without ``out_dir``).
    """
    if not policies:
        raise ValueError("evaluate_policies needs at least one policy")
    specs = {name: unpack_policy(spec) for name, spec in policies.items()}
    names = list(specs)
    if reference is None:
        reference = names[0]
    if reference not in specs:
        raise ValueError(f"reference {reference!r} is not one of the policies {names}")
    # every policy's observation must fit its env: fail before any episode is run
    for name, (policy, kwargs, shield) in specs.items():
        env = make_env(kwargs, shield)
        try:
            check_policy_obs(policy, env)
        except ValueError as exc:
            raise ValueError(f"policy {name!r}: {exc}") from None
        finally:
            env.close()
    results = {}
    # record a pool of candidate examples, keep the most telling n_trajectories of them
    pool = min(int(n_episodes), TRAJECTORY_POOL * int(n_trajectories))
    for name, (policy, kwargs, shield) in specs.items():
        results[name] = run_episodes(policy, kwargs, n_episodes=n_episodes,
                                     seed_start=seed_start, deterministic=deterministic,
                                     shield=shield, n_trajectories=pool,
                                     progress=progress, label=name)
    _keep_examples(results, int(n_trajectories))
    summary = {name: summarize(r) for name, r in results.items()}
    paired = {name: paired_comparison(results[name], results[reference])
              for name in names if name != reference}
    table = markdown_table(summary, paired, reference)
    setup = {name: {"env_kwargs": kwargs, "shield": shield, "policy": describe_policy(policy)}
             for name, (policy, kwargs, shield) in specs.items()}
    out = {"summary": summary, "paired": paired, "reference": reference, "markdown": table,
           "n_episodes": int(n_episodes), "seed_start": int(seed_start),
           "deterministic": bool(deterministic), "setup": setup, "results": results,
           "files": {}}
    if out_dir is not None:
        out["files"] = write_report(out, Path(out_dir))
    return out


#: :func:`evaluate_policies` records this many times ``n_trajectories`` candidate examples.
TRAJECTORY_POOL = 6


def _keep_examples(results: dict[str, list[EpisodeResult]], n: int) -> list[int]:
    """Keep the trajectories of the ``n`` most telling recorded seeds, drop the others.

    Among the seeds recorded for every policy, those where the policies' outcomes differ
    most (distinct outcomes, then any collision) come first, ties in seed order. Returns
    the kept seeds.
    """
    recorded = [{r.seed for r in res if r.trajectory is not None} for res in results.values()]
    common = set.intersection(*recorded) if recorded else set()
    by_seed = {name: {r.seed: r for r in res} for name, res in results.items()}

    def score(seed):
        outs = [("collision" if d[seed].collision else "success" if d[seed].success
                 else "timeout") for d in by_seed.values()]
        return (-len(set(outs)), -int("collision" in outs), seed)

    keep = sorted(common, key=score)[:n]
    kept = set(keep)
    for res in results.values():
        for r in res:
            if r.trajectory is not None and r.seed not in kept:
                r.trajectory = None
    return sorted(keep)


def describe_policy(policy) -> str:
    text = repr(policy)
    if text.startswith("<"):  # default object repr (e.g. an SB3 model): the class is enough
        text = type(policy).__module__ + "." + type(policy).__name__
    return text


def write_report(evaluation: dict, out_dir: Path) -> dict:
    """Write the files of :func:`evaluate_policies` for its return value; returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    files = {}
    ref = evaluation["reference"]
    n = evaluation["n_episodes"]
    s0 = evaluation["seed_start"]
    md = [
        "# HRCrossing-v0 evaluation",
        "",
        f"{n} episodes per policy on seeds {s0}-{s0 + n - 1} (episode i: `reset(seed="
        f"{s0} + i)`), {'deterministic' if evaluation['deterministic'] else 'stochastic'} "
        "actions; all policies on the same seeds.",
        "",
        evaluation["markdown"],
        "",
        "Rates: Wilson 95 % intervals. Time to goal: mean over successful episodes, "
        "bootstrap 95 % interval. Min sep: mean over episodes of the smallest body gap. "
        "Discomfort: episodes with any step inside the personal-space distance. Mean "
        "cost: mean over episodes of the summed collision-risk cost. Path: mean robot path "
        f"length. p: McNemar exact test on collisions, paired by seed, vs `{ref}`.",
        "",
        "## Paired comparisons vs " + f"`{ref}`",
        "",
        "| policy | collisions only policy / only ref | p | successes only policy / only "
        "ref | p | Δ time to goal (s) [95% CI], n both |",
        "|---|--:|--:|--:|--:|--:|",
    ]
    for name, p in evaluation["paired"].items():
        t = p["time_to_goal"]
        dt = ("–" if not math.isfinite(t["mean_diff"]) else
              f"{t['mean_diff']:+.2f} [{t['ci'][0]:+.2f}, {t['ci'][1]:+.2f}], {t['n']}")
        md.append(f"| {name} | {p['collision']['a_only']} / {p['collision']['b_only']} | "
                  f"{format_p(p['collision']['p_value'])} | {p['success']['a_only']} / "
                  f"{p['success']['b_only']} | {format_p(p['success']['p_value'])} | {dt} |")
    md += ["", "## Setup", ""]
    for name, st in evaluation["setup"].items():
        md.append(f"- **{name}**: `{st['policy']}`, env kwargs `{st['env_kwargs']}`, "
                  f"shield {st['shield']}")
    md += ["", "![rates](rates.png)", "", "![trade-off](tradeoff.png)", "",
           "![trajectories](trajectories.png)", ""]
    path = out_dir / "report.md"
    path.write_text("\n".join(md))
    files["report.md"] = path

    payload = {k: evaluation[k] for k in ("n_episodes", "seed_start", "deterministic",
                                          "reference", "summary", "paired", "setup",
                                          "markdown")}
    payload["episodes"] = {name: [r.to_dict() for r in res]
                           for name, res in evaluation["results"].items()}
    path = out_dir / "report.json"
    path.write_text(json.dumps(jsonable(payload), indent=1))
    files["report.json"] = path

    path = out_dir / "episodes.csv"
    cols = [f for f in EpisodeResult.__dataclass_fields__ if f not in ("trajectory", "metrics")]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["policy", *cols])
        for name, res in evaluation["results"].items():
            for r in res:
                d = r.to_dict()
                w.writerow([name, *("" if d[c] is None else d[c] for c in cols)])
    files["episodes.csv"] = path

    files["rates.png"] = plot_rates(evaluation["summary"], out_dir / "rates.png")
    files["tradeoff.png"] = plot_tradeoff(evaluation["summary"], out_dir / "tradeoff.png")
    if any(r.trajectory is not None for res in evaluation["results"].values() for r in res):
        files["trajectories.png"] = plot_trajectories(evaluation["results"],
                                                      out_dir / "trajectories.png")
    return files
