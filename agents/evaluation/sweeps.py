"""The comparison repeated over pedestrian heading noise and uncertainty methods."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from hrnav_env.cli import jsonable

from .episodes import EVAL_SEED_START, run_episodes
from .plots import plot_sweep
from .report import describe_policy, fmt_num, fmt_num_ci, fmt_pct, unpack_policy
from .statistics import summarize

# ======================================================================================
# sweep over pedestrian heading noise and uncertainty methods
# ======================================================================================


def sweep(
    policies: dict[str, tuple],
    heading_stds: Sequence[float] = (0.02, 0.05, 0.1, 0.2),
    uncertainties: Sequence[str] = ("linearization", "sigma_point"),
    n_episodes: int = 200,
    out_dir: Path | str | None = None,
    seed_start: int = EVAL_SEED_START,
    progress: bool = False,
) -> dict:
    """Evaluate each policy at each pedestrian heading-noise std and uncertainty method.

    For every policy ``(policy, env_kwargs, shield)``, every ``uncertainty`` (the crossing
    estimator: it changes the crossing covariance, hence the observation's uncertainty
    entries, the risk and the shield) and every ``heading_std`` (the pedestrian's
    Ornstein-Uhlenbeck heading std, rad: env override ``heading_std=...``), runs
    ``n_episodes`` on the seeds ``seed_start + i`` (the same for every cell).

    Returns ``rows`` (one dict per cell: policy, uncertainty, heading_std, the
    :func:`summarize` output under ``summary``), ``markdown`` (a table) and ``files``
    (``sweep.md``, ``sweep.json``, ``sweep.png`` when ``out_dir`` is given).
    """
    if not policies:
        raise ValueError("sweep needs at least one policy")
    specs = {name: unpack_policy(spec) for name, spec in policies.items()}
    rows = []
    for name, (policy, kwargs, shield) in specs.items():
        for method in uncertainties:
            for hs in heading_stds:
                env_kwargs = {**kwargs, "uncertainty": method, "heading_std": float(hs)}
                res = run_episodes(policy, env_kwargs, n_episodes=n_episodes,
                                   seed_start=seed_start, shield=shield, progress=progress,
                                   label=f"{name} {method} {hs:g}")
                rows.append({"policy": name, "uncertainty": method, "heading_std": float(hs),
                             "summary": summarize(res)})
    head = ["policy", "uncertainty", "heading std (rad)", "success % [95% CI]",
            "collision % [95% CI]", "timeout % [95% CI]", "time to goal (s)", "mean cost"]
    lines = ["| " + " | ".join(head) + " |",
             "|" + "|".join(["---", "---"] + ["--:"] * (len(head) - 2)) + "|"]
    for row in rows:
        s = row["summary"]
        lines.append("| " + " | ".join([
            row["policy"], row["uncertainty"], f"{row['heading_std']:g}", fmt_pct(s["success"]),
            fmt_pct(s["collision"]), fmt_pct(s["timeout"]), fmt_num_ci(s["time_to_goal"]),
            fmt_num(s["cost"])]) + " |")
    table = "\n".join(lines)
    out = {"rows": rows, "markdown": table, "n_episodes": int(n_episodes),
           "seed_start": int(seed_start), "heading_stds": [float(h) for h in heading_stds],
           "uncertainties": list(uncertainties),
           "setup": {name: {"env_kwargs": kw, "shield": sh, "policy": describe_policy(p)}
                     for name, (p, kw, sh) in specs.items()},
           "files": {}}
    if out_dir is not None:
        d = Path(out_dir)
        d.mkdir(parents=True, exist_ok=True)
        files = {}
        p = d / "sweep.md"
        p.write_text(
            "# HRCrossing-v0 sweep: pedestrian heading noise x uncertainty method\n\n"
            f"{n_episodes} episodes per cell on seeds {seed_start}-{seed_start + n_episodes - 1}"
            " (the same in every cell). Rates with Wilson 95 % CIs; time to goal on "
            "successes with bootstrap 95 % CIs.\n\n" + table + "\n\n![sweep](sweep.png)\n")
        files["sweep.md"] = p
        p = d / "sweep.json"
        p.write_text(json.dumps(jsonable({k: v for k, v in out.items() if k != "files"}),
                                indent=1))
        files["sweep.json"] = p
        files["sweep.png"] = plot_sweep(out, d / "sweep.png")
        out["files"] = files
    return out
