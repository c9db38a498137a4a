"""The calibration study's runs, summaries, report and command line.

``python -m hrnav_env.calibration --episodes N --out DIR [--json] [--fit]`` writes
``DIR/report.md`` (tables, targets, reliability diagram), ``DIR/report.json`` (``--json``)
and ``DIR/reliability.png``, ``DIR/coverage.png``. The study has three parts, all on the
held-out seeds :data:`~hrnav_env.calibration.study.TEST_SEED_START` + i:

* **primary** -- the default scenario (``crossing``) at the default pedestrian heading noise
  (0.1 rad), all non-reactive policies pooled, every method, the baselines (mean only,
  constant velocity) and the static ablation (``risk.grow_to_arrival=False``: the paper's
  crossing covariance from the present uncertainty). The issue's targets are checked here.
* **noise** -- heading noise 0.02-0.3 rad, ``go_to_goal``, every method;
* **scenarios** -- the other scenarios at 0.1 rad, ``go_to_goal``, two methods;
* **stopping** -- the default scenario at 0.1 rad with ``stand`` (the robot stands for the
  whole episode), two methods: the cost of a robot that stops, which the moving policies of
  the primary set never do.

Every target is reported with its 95 % episode-bootstrap interval (the Brier ratio's paired:
both forecasts on the same resampled episodes), and each full reliability bin with its
interval of observed − predicted, judged against the gap tolerance (:func:`bin_verdicts`).
``--seed-set K`` moves the held-out seeds to another disjoint set inside the held-out range,
to see the spread between equally valid sets directly.

``--fit`` first fits the model's three free parameters on the separate fit seeds
(:data:`~hrnav_env.calibration.study.FIT_SEED_START` + i) and reports their tables, each
at the defaults of the others: the tracker's ``estimator.tracker_speed_rate_std`` by the
Gaussian NLL of the tracked speed where the risk uses it (:func:`fit_tracker_speed_noise`),
``risk.robot_heading_rate`` by the crossing points' mean Gaussian NLL, then
``risk.gap_prior_std`` by the Brier score (:func:`fit_gap_prior_std`). The defaults of
:class:`hrnav_env.envs.config.EstimatorConfig` and
:class:`hrnav_env.safety.risk.RiskConfig` are the values it chose.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..cli import check_output_dir, int_at_least, jsonable
from ..envs.config import HRCrossingConfig
from ..safety.risk import RiskConfig
from .baselines import constant_velocity_risk, mean_only_risk, rescored_risk, sampled_risk
from .metrics import (
    brier_ratio_ci,
    brier_score,
    speed_scores,
    summarize_crossing,
    summarize_probabilities,
)
from .study import (
    FIT_SEED_START,
    POLICIES,
    PRIMARY_POLICIES,
    TEST_SEED_START,
    Condition,
    rollout,
)

#: Study methods: name -> (env ``uncertainty``, ``method_params``).
METHODS = {
    "linearization": ("linearization", {}),
    "sigma_point": ("sigma_point", {}),
    "julier": ("sigma_point", {"kind": "julier"}),
    "fuzzy_linearization": ("fuzzy_linearization", {}),
    "fuzzy_sigma_point": ("fuzzy_sigma_point", {}),
    "monte_carlo": ("monte_carlo", {"n_samples": 2000}),
    # the same draws' plain sample mean and covariance: the crossing's true first two
    # moments (the row above fits the bulk by median and MAD, as the paper's "measured")
    "monte_carlo_plain": ("monte_carlo", {"n_samples": 2000, "robust": False}),
}
#: The static ablation: the paper's covariance from the present uncertainty only.
STATIC = "sigma_point_static"
#: The flat-prior ablation (``risk.gap_prior = False``), re-scored from the sigma-point
#: records (exact: the policies do not react to the cost).
FLAT_PRIOR = "flat_prior"
#: The goal-direction variant (``risk.goal_direction``): the chord heading toward the
#: pedestrian's goal direction estimated from its track (off by default).
GOAL = "sigma_point_goal"
#: The quadrature variant (``risk.heading_nodes = 7``): the risk's expectation over the
#: chord heading instead of the Gaussian arrival-time gap's share of it (off by default).
NODES = "sigma_point_nodes"
#: Both options together.
GOAL_NODES = "sigma_point_goal_nodes"
#: The variants (sigma points, every policy of the primary set) and their risk settings.
VARIANTS = {
    STATIC: {"grow_to_arrival": False},
    GOAL: {"goal_direction": True},
    NODES: {"heading_nodes": 7},
    GOAL_NODES: {"goal_direction": True, "heading_nodes": 7},
}
#: The goal-direction variants' own mean-only baseline (the same formula and crossing
#: mean, zero crossing covariance): its name, and the variant it is computed from.
GOAL_MEAN_ONLY = "mean_only_goal"
#: How the report names each row of the primary table.
LABELS = {
    "mean_only": "mean only (zero crossing covariance)",
    FLAT_PRIOR: "sigma points, flat gap prior (`risk.gap_prior = False`)",
    "constant_velocity": "constant velocity (tracker draws)",
    "sampled": "sampled straight motions (grown covariance, no Gaussian gap)",
    STATIC: "sigma points, static (no growth to arrival)",
    GOAL: "sigma points + goal direction (`risk.goal_direction`)",
    NODES: "sigma points, 7-node heading quadrature (`risk.heading_nodes`)",
    GOAL_NODES: "sigma points + goal direction + 7-node quadrature",
    GOAL_MEAN_ONLY: "mean only, goal-direction mean",
}
#: Each variant's mean-only baseline for the Brier ratio.
RATIO_BASE = {"sigma_point": "mean_only", NODES: "mean_only", GOAL: GOAL_MEAN_ONLY,
              GOAL_NODES: GOAL_MEAN_ONLY}
PRIMARY = Condition("crossing", 0.1, "go_to_goal")
NOISE_LEVELS = (0.02, 0.05, 0.1, 0.2, 0.3)
OTHER_SCENARIOS = ("head_on", "random", "paper")
#: Policies of the "stopping" part (default scenario, 0.1 rad).
STOPPING_POLICIES = ("stand",)
FIT_RATES = (0.0, 1e-4, 3e-4, 1e-3, 3e-3)
#: ``risk.gap_prior_std`` values of its fit (s; inf: a flat prior, ``risk.gap_prior = False``).
FIT_PRIOR_STDS = (1.0, 1.5, 2.0, 2.5, 3.0, 4.0, math.inf)
#: ``estimator.tracker_speed_rate_std`` values of its fit (m/s/sqrt(s)).
TRACKER_SPEED_NOISES = (0.01, 0.02, 0.03, 0.04, 0.05, 0.1)
#: Std (m) added to both crossing variances in the NLL, so a zero covariance (the mean-only
#: baseline) scores a finite value; small against every method's own std (> 0.05 m).
NLL_FLOOR = 0.01

#: Seeds between the starts of two held-out sets (``--seed-set``), and the last set index
#: (all sets stay inside the held-out range TEST_SEED_START .. + 1,000,000).
SEED_SET_STRIDE = 10_000
MAX_SEED_SET = 99

#: The issue's targets on the primary set (sigma points, the env's default method).
TARGETS = {
    "ece": 0.03, "max_bin_gap": 0.08, "auroc": 0.92, "brier_ratio": 0.85,
    "coverage_2sigma": (0.825, 0.905),
}


@dataclass(frozen=True)
class StudyConfig:
    """What the study runs; see the module docstring. ``episodes`` per condition."""

    episodes: int = 300
    methods: tuple = tuple(METHODS)
    noise_levels: tuple = NOISE_LEVELS
    scenarios: tuple = OTHER_SCENARIOS
    stopping: tuple = STOPPING_POLICIES
    seed_start: int = TEST_SEED_START
    workers: int = 2

    def __post_init__(self):
        if not isinstance(self.episodes, int) or isinstance(self.episodes, bool) \
                or self.episodes < 1:
            raise ValueError(f"episodes must be an integer >= 1; got {self.episodes!r}")
        odd = [p for p in self.stopping if p not in POLICIES]
        if odd:
            raise ValueError(f"stopping must name policies of {sorted(POLICIES)}; got {odd!r}")
        unknown = [m for m in self.methods if m not in METHODS]
        if unknown or not self.methods:
            raise ValueError(f"methods must be a non-empty subset of {sorted(METHODS)}; "
                             f"got {list(self.methods)!r}")


def _job(args):
    cond, method, seeds, env_kwargs = args
    if method in VARIANTS:
        uncertainty, params = "sigma_point", {}
        env_kwargs = {**env_kwargs, "risk": {**env_kwargs.get("risk", {}),
                                             **VARIANTS[method]}}
    else:
        uncertainty, params = METHODS[method]
    r = rollout(cond, uncertainty, seeds, env_kwargs=env_kwargs, method_params=params)
    r.method = method
    return r


def _run(jobs, workers: int):
    if workers <= 1 or len(jobs) == 1:
        return [_job(j) for j in jobs]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(_job, jobs))


def _pool(rolls):
    """Concatenate the records of several rollouts (episodes renumbered apart)."""
    data, offset = {}, 0
    for r in rolls:
        for k, v in r.data.items():
            v = v + offset if k == "episode" else v
            data.setdefault(k, []).append(v)
        offset += r.episodes
    merged = type(rolls[0])(rolls[0].condition, rolls[0].method)
    merged.data = {k: np.concatenate(v) for k, v in data.items()}
    merged.episodes = offset
    merged.collisions = sum(r.collisions for r in rolls)
    return merged


def score(r, p=None, crossing: bool = True) -> dict:
    """Probability and crossing metrics of one pooled rollout (``p`` overrides the cost)."""
    known = r["known"]
    p = r["cost"] if p is None else p
    out = {"probability": summarize_probabilities(p[known], r["event"][known].astype(float),
                                                  groups=r["episode"][known])}
    if crossing:
        out["crossing"] = crossing_score(r)
    out["episodes"] = r.episodes
    out["collision_rate"] = r.collisions / max(r.episodes, 1)
    return out


def run_study(cfg: StudyConfig, log=print) -> dict:
    """Run every part of the study; returns the nested result dict of the report."""
    t0 = time.perf_counter()
    seeds = list(range(cfg.seed_start, cfg.seed_start + cfg.episodes))
    env_cfg = HRCrossingConfig()
    risk = env_cfg.risk
    d = env_cfg.step_scalars().radius_sum + risk.margin  # the event's centre distance
    accel = env_cfg.robot.max_wheel_accel
    walk = (PRIMARY.heading_std, env_cfg.pedestrian.heading_tau)  # the primary set's walk
    jobs, keys = [], []
    for method in (*cfg.methods, *VARIANTS):
        for pol in PRIMARY_POLICIES:
            jobs.append((Condition(PRIMARY.scenario, PRIMARY.heading_std, pol), method, seeds,
                         {}))
            keys.append(("primary", method, pol))
    for hs in cfg.noise_levels:
        if hs == PRIMARY.heading_std:
            continue
        for method in cfg.methods:
            jobs.append((Condition(PRIMARY.scenario, hs, "go_to_goal"), method, seeds, {}))
            keys.append(("noise", method, hs))
    for sc in cfg.scenarios:
        for method in [m for m in ("sigma_point", "linearization") if m in cfg.methods]:
            jobs.append((Condition(sc, PRIMARY.heading_std, "go_to_goal"), method, seeds, {}))
            keys.append(("scenario", method, sc))
    for pol in cfg.stopping:
        for method in [m for m in ("sigma_point", "linearization") if m in cfg.methods]:
            jobs.append((Condition(PRIMARY.scenario, PRIMARY.heading_std, pol), method, seeds,
                         {}))
            keys.append(("stopping", method, pol))
    log(f"calibration study: {len(jobs)} rollouts of {cfg.episodes} episodes "
        f"on {cfg.workers} worker(s)")
    rolls = dict(zip(keys, _run(jobs, cfg.workers), strict=True))
    res = {"config": asdict(cfg), "primary": {}, "noise": {}, "scenario": {}, "stopping": {}}
    forecasts = {}  # name -> (pooled rollouts, its per-step risk), for the paired ratios
    for method in (*cfg.methods, *VARIANTS):
        pooled = _pool([rolls[("primary", method, pol)] for pol in PRIMARY_POLICIES])
        forecasts[method] = (pooled, pooled["cost"])
        res["primary"][method] = score(pooled)
        res["primary"][method]["by_policy"] = {
            pol: score(rolls[("primary", method, pol)], crossing=False)["probability"]
            for pol in PRIMARY_POLICIES}
        if method == "sigma_point":
            forecasts["mean_only"] = (pooled, mean_only_risk(pooled, risk))
            if risk.heading_nodes == 0:  # re-scoring needs the one-Gaussian gap
                flat = rescored_risk(pooled, pooled["sigma"], math.inf)
                res["primary"][FLAT_PRIOR] = score(pooled, flat, crossing=False)
            res["primary"]["mean_only"] = score(pooled, forecasts["mean_only"][1])
            res["primary"]["mean_only"]["crossing"] = crossing_score(pooled, zero_cov=True)
            res["primary"]["constant_velocity"] = score(
                pooled, constant_velocity_risk(pooled, d, risk.horizon), crossing=False)
            res["primary"]["sampled"] = score(
                pooled, sampled_risk(pooled, d, risk.horizon, accel, *walk), crossing=False)
        if method == GOAL:
            forecasts[GOAL_MEAN_ONLY] = (pooled, mean_only_risk(pooled, risk))
            res["primary"][GOAL_MEAN_ONLY] = score(pooled, forecasts[GOAL_MEAN_ONLY][1])
            res["primary"][GOAL_MEAN_ONLY]["crossing"] = crossing_score(pooled, zero_cov=True)
    for (part, method, key), r in rolls.items():
        if part in ("noise", "scenario", "stopping"):
            res[part].setdefault(str(key), {})[method] = score(r)
    for method in cfg.methods:  # the 0.1 rad column of the noise table, from the primary set
        if ("primary", method, "go_to_goal") in rolls:
            res["noise"].setdefault(str(PRIMARY.heading_std), {})[method] = score(
                rolls[("primary", method, "go_to_goal")])
    res["brier_ratios"] = brier_ratios(forecasts)
    res["targets"] = check_targets(res["primary"], res["brier_ratios"])
    res["runtime_s"] = time.perf_counter() - t0
    return res


def brier_ratios(forecasts: dict) -> dict:
    """Each :data:`RATIO_BASE` pair's Brier ratio with its paired 95 % episode-bootstrap
    interval (:func:`~hrnav_env.calibration.metrics.brier_ratio_ci`).

    ``forecasts``: name -> (pooled rollouts, per-step risk). A pair is scored only where
    both come from the same steps (the policies are non-reactive, so every variant of one
    seed replays the same episode; checked, not assumed).
    """
    out = {}
    for name, base in RATIO_BASE.items():
        if name not in forecasts or base not in forecasts:
            continue
        (r, p), (rb, pb) = forecasts[name], forecasts[base]
        if not all(np.array_equal(r[k], rb[k]) for k in ("episode", "step", "known", "event")):
            raise RuntimeError(f"{name} and {base} were not scored on the same steps")
        known = r["known"]
        e = r["event"][known].astype(float)
        brier, brier_base = (float(np.mean((q[known] - e) ** 2)) for q in (p, pb))
        ci = brier_ratio_ci(p[known], pb[known], e, r["episode"][known])
        out[name] = dict(base=base, brier=brier, brier_base=brier_base,
                         ratio=brier / brier_base, ci=list(ci))
    return out


def crossing_score(r, zero_cov: bool = False) -> dict | None:
    """Crossing-point metrics of the steps with a valid crossing whose actual futures cross
    (None if there is none); ``zero_cov`` scores the mean alone (the mean-only baseline)."""
    h = r["known"] & r["valid"] & r["has_real"]
    if not h.any():
        return None
    x = np.stack([r["real_x"][h], r["real_y"][h]], axis=1)
    mean = np.stack([r["xc"][h], r["yc"][h]], axis=1)
    cov = np.stack([np.stack([r["pxx"][h], r["pxy"][h]], -1),
                    np.stack([r["pxy"][h], r["pyy"][h]], -1)], axis=-2)
    if zero_cov:
        cov = np.zeros_like(cov)
    return summarize_crossing(x, mean, cov, NLL_FLOOR, groups=r["episode"][h])


def bin_verdicts(prob: dict, tolerance: float) -> dict:
    """Which full bins (``count >= min_count``) of a probability summary miss a gap
    tolerance beyond sampling doubt: ``beyond`` (the bin's 95 % episode interval of
    ``obs - pred`` lies wholly outside ``[-tolerance, tolerance]``), ``within`` (wholly
    inside) and ``undecided``, as lists of bin indices, and ``biased`` (the interval
    excludes 0: a gap of either size that sampling does not explain); ``worst`` is the
    index of the largest ``|gap|``. Needs the summary's episode intervals (``groups`` given)."""
    t = prob["reliability"]
    count = np.asarray(t["count"])
    full = np.flatnonzero(count >= prob["min_count"])
    lo, hi = np.asarray(t["gap_lo"]), np.asarray(t["gap_hi"])
    gap = np.asarray(t["observed_rate"]) - np.asarray(t["mean_predicted"])
    beyond = [int(b) for b in full if lo[b] > tolerance or hi[b] < -tolerance]
    within = [int(b) for b in full if -tolerance <= lo[b] and hi[b] <= tolerance]
    undecided = [int(b) for b in full if b not in beyond and b not in within]
    biased = [int(b) for b in full if lo[b] > 0.0 or hi[b] < 0.0]
    worst = int(full[np.argmax(np.abs(gap[full]))]) if full.size else -1
    return dict(beyond=beyond, within=within, undecided=undecided, biased=biased, worst=worst,
                worst_ci=[float(lo[worst]), float(hi[worst])] if worst >= 0 else None)


def check_targets(primary: dict, ratios: dict | None = None) -> list[dict]:
    """The issue's targets on the primary set, each with the measured value, a verdict and,
    where the study has one, the 95 % episode-bootstrap interval (``ci``; for the bin gap
    the interval of the worst bin and the :func:`bin_verdicts`)."""
    sp = primary.get("sigma_point")
    if sp is None:
        return []
    pr = sp["probability"]
    if ratios and "sigma_point" in ratios:
        ratio, ratio_ci = ratios["sigma_point"]["ratio"], ratios["sigma_point"]["ci"]
    else:
        ratio, ratio_ci = pr["brier"] / primary["mean_only"]["probability"]["brier"], None
    cov2 = sp["crossing"]["coverage_2sigma"] if sp["crossing"] else math.nan
    lo, hi = TARGETS["coverage_2sigma"]
    gap = dict(name="|observed - predicted| <= 0.08 in every bin with >= 200 steps",
               value=pr["max_bin_gap"], met=pr["max_bin_gap"] <= TARGETS["max_bin_gap"])
    if "gap_lo" in pr["reliability"]:
        gap["bins"] = bin_verdicts(pr, TARGETS["max_bin_gap"])
        gap["ci"] = gap["bins"]["worst_ci"]
    return [
        dict(name="ECE <= 0.03", value=pr["ece"], met=pr["ece"] <= TARGETS["ece"],
             ci=pr.get("ece_ci")),
        gap,
        dict(name="AUROC >= 0.92", value=pr["auroc"], met=pr["auroc"] >= TARGETS["auroc"],
             ci=pr.get("auroc_ci")),
        dict(name="Brier <= 0.85 x mean-only Brier", value=ratio,
             met=ratio <= TARGETS["brier_ratio"], ci=ratio_ci),
        dict(name="2-sigma coverage 86.5 % +- 4 %", value=cov2, met=lo <= cov2 <= hi,
             ci=sp["crossing"].get("coverage_2sigma_ci") if sp["crossing"] else None),
    ]


def _fit_sweep(episodes: int, workers: int, settings: list[dict]):
    """Sigma-point rollouts of the primary condition on the fit seeds, once per entry of
    ``settings`` (env keyword arguments): ``(seeds, [pooled rollouts of every primary
    policy, one per setting])``."""
    seeds = list(range(FIT_SEED_START, FIT_SEED_START + episodes))
    jobs = [(Condition(PRIMARY.scenario, PRIMARY.heading_std, pol), "sigma_point", seeds, kw)
            for kw in settings for pol in PRIMARY_POLICIES]
    rolls, n = _run(jobs, workers), len(PRIMARY_POLICIES)
    return seeds, [_pool(rolls[i * n:(i + 1) * n]) for i in range(len(settings))]


def fit_risk_parameters(episodes: int, workers: int, log=print) -> dict:
    """Grid-fit the risk model's free parameters on the fit seeds: ``risk.robot_heading_rate``
    by the crossing NLL (``rows``, ``best``), then ``risk.gap_prior_std`` by the Brier score
    on the default rate's rollouts (``gap_prior``, :func:`fit_gap_prior_std`)."""
    seeds, pooled_rolls = _fit_sweep(
        episodes, workers, [{"risk": {"robot_heading_rate": rate}} for rate in FIT_RATES])
    rows = []
    for rate, pooled in zip(FIT_RATES, pooled_rolls, strict=True):
        s = score(pooled)
        rows.append(dict(rate=rate, nll=s["crossing"]["mean_nll"],
                         coverage_1sigma=s["crossing"]["coverage_1sigma"],
                         coverage_2sigma=s["crossing"]["coverage_2sigma"],
                         brier=s["probability"]["brier"], ece=s["probability"]["ece"]))
        log(f"  robot_heading_rate={rate:g}: NLL {rows[-1]['nll']:.4f}")
    best = min(rows, key=lambda r: r["nll"])
    default = pooled_rolls[FIT_RATES.index(RiskConfig().robot_heading_rate)]
    return {"seeds": [seeds[0], seeds[-1]], "rows": rows, "best": best["rate"],
            "gap_prior": fit_gap_prior_std(default, log)}


def fit_gap_prior_std(pooled, log=print) -> dict:
    """Grid-fit ``risk.gap_prior_std`` (:data:`FIT_PRIOR_STDS`) by the Brier score on the
    fit seeds' default rollouts ``pooled``, re-scoring their crossing rows
    (:func:`.baselines.rescored_risk`; the crossing ellipse does not depend on it)."""
    known = pooled["known"]
    e = pooled["event"][known].astype(float)
    rows = []
    for sp in FIT_PRIOR_STDS:
        p = rescored_risk(pooled, pooled["sigma"], sp)
        s = summarize_probabilities(p[known], e)
        rows.append(dict(prior_std=sp, brier=s["brier"], log_loss=s["log_loss"],
                         ece=s["ece"], max_bin_gap=s["max_bin_gap"]))
        log(f"  gap_prior_std={sp:g}: Brier {s['brier']:.5f}")
    best = min(rows, key=lambda r: r["brier"])
    return {"rows": rows, "best": best["prior_std"]}


# ------------------------------------------------------------------------------- report

def _f(x, nd=3):
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{nd}f}"


def _prob_row(label, s):
    p, c = s["probability"], s.get("crossing")
    lo, hi = p.get("brier_ci", (math.nan, math.nan))
    cov = (f"{100 * c['coverage_1sigma']:.1f} | {100 * c['coverage_2sigma']:.1f} | "
           f"{_f(c['mean_nll'], 2)}") if c else "— | — | —"
    return (f"| {label} | {p['n']} | {_f(p['ece'])} | {_f(p['max_bin_gap'])} | "
            f"{_f(p['brier'], 4)} [{_f(lo, 4)}, {_f(hi, 4)}] | {_f(p['log_loss'])} | "
            f"{_f(p['auroc'])} | {cov} |")


_HEAD = ("| method | steps | ECE | max bin gap | Brier [95 % CI] | log-loss | AUROC | "
         "1σ cov. % | 2σ cov. % | crossing NLL |\n|---|---|---|---|---|---|---|---|---|---|")


def _policy_text(p) -> str:
    text = f"{p.speed:g} x max speed{', steering to the goal' if p.steer else ''}"
    if p.wait == math.inf:
        return "stands the whole episode"
    return f"stands {p.wait:g} s, then {text}" if p.wait else text


def fit_tracker_speed_noise(episodes: int, workers: int, log=print) -> dict:
    """Grid-fit ``estimator.tracker_speed_rate_std`` (:data:`TRACKER_SPEED_NOISES`) on the
    fit seeds by :func:`speed_scores`' NLL of the tracked speed on the rows where the risk
    uses it (the crossing model applies and the pedestrian walks).

    Each row also reports the z-score std there, where the pedestrian walks and where it
    stands at its goal, and the risk's Brier score, its mean-only baseline's and their
    ratio (sigma points, primary condition, all policies pooled). Returns ``rows`` and
    ``best``.
    """
    _, pooled_rolls = _fit_sweep(
        episodes, workers,
        [{"estimator": {"tracker_speed_rate_std": q}} for q in TRACKER_SPEED_NOISES])
    rows = []
    for q, r in zip(TRACKER_SPEED_NOISES, pooled_rolls, strict=True):
        walking = r["ped_true_v"] > 0.0
        used = walking & r["applies"] & ~r["passing"]

        def scores(m, r=r):
            return speed_scores(r["ped_v"][m], r["ped_var_v"][m], r["ped_true_v"][m])

        known = r["known"]
        e = r["event"][known]
        brier = brier_score(r["cost"][known], e)
        base = brier_score(mean_only_risk(r, RiskConfig())[known], e)
        u, w, st = scores(used), scores(walking), scores(~walking)
        rows.append(dict(speed_noise=q, nll_used=u["nll"], z_std_used=u["z_std"],
                         z_std_walking=w["z_std"], z_std_standing=st["z_std"],
                         standing_share=float(np.mean(~walking)), brier=brier,
                         brier_mean_only=base, ratio=brier / base))
        log(f"  tracker_speed_rate_std={q:g}: speed NLL {u['nll']:.4f} (z std "
            f"{u['z_std']:.2f}) where the risk uses it, Brier ratio {brier / base:.3f}")
    best = min(rows, key=lambda r: r["nll_used"])
    return {"rows": rows, "best": best["speed_noise"]}


def to_markdown(res: dict, fit: dict | None = None) -> str:
    cfg = res["config"]
    lines = [
        "# Calibration of the collision-risk cost and of the crossing covariance",
        "",
        f"Generated by `python -m hrnav_env.calibration --episodes {cfg['episodes']}` "
        f"({res['runtime_s']:.0f} s on {cfg['workers']} worker(s)). Held-out seeds "
        f"{cfg['seed_start']}..{cfg['seed_start'] + cfg['episodes'] - 1} per condition "
        f"(training < 1,000,000, evaluation 1,000,000 + i, fit {FIT_SEED_START} + i).",
        "",
        "**Event** (`hrnav_env.safety.risk.conflict_event`): the bodies' gap falls below "
        "`risk.margin` (0.2 m) at this step or within the next `risk.horizon` (10 s); steps "
        "within the horizon of a time-limit cut are dropped. **Policies** are non-reactive: "
        + ", ".join(f"`{k}` ({_policy_text(POLICIES[k])})" for k in PRIMARY_POLICIES)
        + ". Crossing coverage: steps with a valid "
        "crossing whose two actual futures cross; the realised crossing is where they do. "
        "Gaussian targets: 39.3 % (1σ), 86.5 % (2σ).",
        "",
        "## Targets (default scenario, heading noise 0.1 rad, all policies pooled, "
        "sigma points)",
        "",
        "| target | measured | 95 % interval (episode bootstrap) | met |",
        "|---|---|---|---|",
    ]
    for t in res["targets"]:
        ci = t.get("ci")
        ci_text = f"[{_f(ci[0])}, {_f(ci[1])}]" if ci else "—"
        if t.get("bins"):
            ci_text += " (worst bin, signed)"
        name = t["name"].replace("|", "\\|")  # the gap's |...| would split the cell
        lines.append(f"| {name} | {_f(t['value'])} | {ci_text} | "
                     f"{'yes' if t['met'] else 'NO'} |")
    bins = next((t["bins"] for t in res["targets"] if t.get("bins")), None)
    if bins:
        edges = res["primary"]["sigma_point"]["probability"]["reliability"]["edges"]

        def names(idx):
            return ", ".join(f"[{edges[b]:.1f}, {edges[b + 1]:.1f})" for b in idx) or "none"
        lines += ["", f"Bin gaps against the {TARGETS['max_bin_gap']:g} tolerance, each full "
                  "bin's 95 % episode "
                  f"interval of observed − predicted: beyond it in {len(bins['beyond'])} "
                  f"bin(s) ({names(bins['beyond'])}), within it in {len(bins['within'])} "
                  f"({names(bins['within'])}), undecided in {len(bins['undecided'])} "
                  f"({names(bins['undecided'])}). The interval excludes 0 (a bias "
                  f"beyond sampling error) in {len(bins['biased'])} bin(s) "
                  f"({names(bins['biased'])}). A bin's steps come from a few hundred "
                  "episodes, so its gap carries a sampling error of several hundredths; "
                  "Wilson intervals, which treat steps as independent, understate it."]
    lines += ["", "## Primary set, by method and baseline", "", _HEAD]
    order = [m for m in res["primary"] if m in METHODS] + [
        m for m in (STATIC, FLAT_PRIOR, "mean_only", "constant_velocity", "sampled", GOAL,
                    NODES, GOAL_NODES, GOAL_MEAN_ONLY) if m in res["primary"]]
    for name in order:
        lines.append(_prob_row(LABELS.get(name, name), res["primary"][name]))
    ratios = [f"{LABELS.get(k, k)} {_f(v['brier'], 4)}, {_f(v['ratio'], 3)} "
              f"[{_f(v['ci'][0], 3)}, {_f(v['ci'][1], 3)}]"
              for k, v in res.get("brier_ratios", {}).items()]
    if len(ratios) > 1:
        lines += ["", "Brier score and ratio to its own mean-only baseline (the goal-direction "
                  "mean for the goal variants; the options are off by default), with the "
                  "ratio's paired 95 % episode-bootstrap interval: " + "; ".join(ratios) + "."]
    lines += ["", "By policy (sigma points): " + "; ".join(
        f"`{pol}` ECE {_f(p['ece'])}, max gap {_f(p['max_bin_gap'])}, AUROC {_f(p['auroc'])}"
        for pol, p in res["primary"]["sigma_point"]["by_policy"].items()) + ".", ""]
    lines += ["![reliability](reliability.png)", "", "![coverage](coverage.png)", "",
              "## Pedestrian heading noise (crossing scenario, go_to_goal)", ""]
    for hs in sorted(res["noise"], key=float):
        lines += [f"### {hs} rad", "", _HEAD]
        for method, s in res["noise"][hs].items():
            lines.append(_prob_row(method, s))
        lines.append("")
    sp_lin = res["noise"].get("0.2", {})
    if "sigma_point" in sp_lin and "linearization" in sp_lin:
        a, b = sp_lin["sigma_point"]["crossing"], sp_lin["linearization"]["crossing"]
        better = a["mean_nll"] < b["mean_nll"]
        lines += [f"At 0.2 rad, sigma points {'beat' if better else 'do not beat'} "
                  f"linearization on NLL ({_f(a['mean_nll'], 3)} vs {_f(b['mean_nll'], 3)}); "
                  f"2σ coverage {100 * a['coverage_2sigma']:.1f} % vs "
                  f"{100 * b['coverage_2sigma']:.1f} %, 1σ {100 * a['coverage_1sigma']:.1f} % "
                  f"vs {100 * b['coverage_1sigma']:.1f} %.", ""]
    lines += ["## Other scenarios (0.1 rad, go_to_goal)", ""]
    for sc, methods in res["scenario"].items():
        lines += [f"### {sc}", "", _HEAD]
        for method, s in methods.items():
            lines.append(_prob_row(method, s))
        lines.append("")
    for pol, methods in res.get("stopping", {}).items():
        lines += [f"## A robot that stops (default scenario, 0.1 rad, `{pol}`: "
                  f"{_policy_text(POLICIES[pol])})", "", _HEAD]
        for method, s in methods.items():
            lines.append(_prob_row(method, s))
        lines.append("")
    if fit:
        lines += ["## Fit of `risk.robot_heading_rate` (fit seeds "
                  f"{fit['seeds'][0]}..{fit['seeds'][1]}, primary condition, all policies)",
                  "", "| rate (rad²/s) | crossing NLL | 1σ cov. | 2σ cov. | Brier | ECE |",
                  "|---|---|---|---|---|---|"]
        for r in fit["rows"]:
            lines.append(f"| {r['rate']:g} | {r['nll']:.4f} | {100 * r['coverage_1sigma']:.1f}"
                         f" | {100 * r['coverage_2sigma']:.1f} | {r['brier']:.4f} | "
                         f"{r['ece']:.3f} |")
        lines += ["", f"Chosen: {fit['best']:g} (smallest NLL).", ""]
    if fit and fit.get("gap_prior"):
        lines += ["## Fit of `risk.gap_prior_std` (the same fit seeds and rollouts, "
                  "default settings)", "",
                  "The crossing rows re-scored with each prior std (inf: a flat prior; "
                  "the crossing ellipse does not depend on it):", "",
                  "| prior std (s) | Brier | log-loss | ECE | max bin gap |",
                  "|---|---|---|---|---|"]
        for r in fit["gap_prior"]["rows"]:
            lines.append(f"| {r['prior_std']:g} | {r['brier']:.5f} | {r['log_loss']:.4f} | "
                         f"{r['ece']:.3f} | {r['max_bin_gap']:.3f} |")
        lines += ["", f"Chosen: {fit['gap_prior']['best']:g} (smallest Brier).", ""]
    if fit and fit.get("tracker"):
        tr = fit["tracker"]
        lines += ["## Fit of `estimator.tracker_speed_rate_std` (the same fit seeds, "
                  "default settings otherwise)", "",
                  "The tracked speed's Gaussian NLL and z-score std (1 = an honest "
                  "variance) on the rows where the risk uses it (crossing model, pedestrian "
                  "walking), its z std over all walking steps and where the pedestrian "
                  "stands at its goal, and what the risk scores:", "",
                  "| speed noise (m/s/√s) | speed NLL, risk rows | z std, risk rows | "
                  "z std, walking | z std, standing | Brier | mean-only Brier | ratio |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in tr["rows"]:
            lines.append(f"| {r['speed_noise']:g} | {r['nll_used']:.4f} | "
                         f"{r['z_std_used']:.2f} | {r['z_std_walking']:.2f} | "
                         f"{r['z_std_standing']:.2f} | {r['brier']:.4f} | "
                         f"{r['brier_mean_only']:.4f} | {r['ratio']:.3f} |")
        share = tr["rows"][0]["standing_share"]
        lines += ["", f"Chosen: {tr['best']:g} (smallest speed NLL). The pedestrian stands "
                  f"at its goal on {100 * share:.0f} % of the steps, where a random-walk "
                  "speed model this tight is over-confident; the risk is near zero there "
                  "(the crossing is behind it).", ""]
    return "\n".join(lines) + "\n"


def write_figures(res: dict, out: Path) -> list[Path]:
    from .plots import coverage_plot, reliability_diagram

    prim = res["primary"]
    names = [n for n in ("sigma_point", "linearization", "mean_only", "constant_velocity",
                         STATIC) if n in prim]
    curves = {n: prim[n]["probability"]["reliability"] for n in names}
    paths = [reliability_diagram(curves, out / "reliability.png",
                                 "Risk reliability, crossing scenario, 0.1 rad, pooled")]
    rows = {n: prim[n]["crossing"] for n in prim if prim[n].get("crossing")}
    paths.append(coverage_plot(rows, out / "coverage.png"))
    return paths


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m hrnav_env.calibration",
        description="Calibration study of HRCrossing-v0's collision-risk cost and crossing "
                    "covariance (writes report.md, PNGs and, with --json, report.json).")
    parser.add_argument("--episodes", type=int_at_least(1), default=300,
                        help="held-out episodes per condition (default 300)")
    parser.add_argument("--out", type=Path, default=Path("runs/calibration"),
                        help="output directory (default runs/calibration)")
    parser.add_argument("--methods", default=",".join(METHODS),
                        help=f"comma-separated subset of {','.join(METHODS)}")
    parser.add_argument("--workers", type=int_at_least(1), default=min(2, os.cpu_count() or 1),
                        help="worker processes (default: 2 or the CPU count)")
    parser.add_argument("--quick", action="store_true",
                        help="primary set only (no noise sweep, no other scenarios, no stopping "
                             "part)")
    parser.add_argument("--fit", action="store_true",
                        help="also fit the free parameters on the fit seeds first (tracker speed "
                             "noise, robot heading rate, gap prior std)")
    parser.add_argument("--seed-set", type=int_at_least(0), default=0,
                        help=f"held-out seed set K: seeds {TEST_SEED_START:,} + "
                             f"K x {SEED_SET_STRIDE:,} + i (default 0; K <= "
                             f"{MAX_SEED_SET}; needs --episodes <= {SEED_SET_STRIDE:,} so "
                             "that the sets stay disjoint), to see how the figures vary "
                             "between equally valid held-out sets")
    parser.add_argument("--json", action="store_true", help="also write report.json")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNGs")
    args = parser.parse_args(argv)
    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    try:
        if args.seed_set > MAX_SEED_SET:
            raise ValueError(f"--seed-set must be in [0, {MAX_SEED_SET}]; got {args.seed_set}")
        if args.seed_set and args.episodes > SEED_SET_STRIDE:
            raise ValueError(f"--seed-set needs --episodes <= {SEED_SET_STRIDE} (the sets "
                             f"are {SEED_SET_STRIDE} seeds apart); got {args.episodes}")
        cfg = StudyConfig(episodes=args.episodes, methods=methods, workers=args.workers,
                          seed_start=TEST_SEED_START + args.seed_set * SEED_SET_STRIDE,
                          noise_levels=() if args.quick else NOISE_LEVELS,
                          scenarios=() if args.quick else OTHER_SCENARIOS,
                          stopping=() if args.quick else STOPPING_POLICIES)
        out = check_output_dir(args.out, "--out")
    except ValueError as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    fit = None
    if args.fit:
        tracker = fit_tracker_speed_noise(args.episodes, args.workers)
        fit = {**fit_risk_parameters(args.episodes, args.workers), "tracker": tracker}
    res = run_study(cfg)
    out.mkdir(parents=True, exist_ok=True)  # again: the run takes minutes
    # the numbers first, so that a failing figure never loses the run
    if args.json:
        payload = {**res, "fit": fit}
        (out / "report.json").write_text(json.dumps(jsonable(payload), indent=1),
                                         encoding="utf-8")
    (out / "report.md").write_text(to_markdown(res, fit), encoding="utf-8")
    if not args.no_figures:
        write_figures(res, out)
    for t in res["targets"]:
        print(f"{'met ' if t['met'] else 'MISS'}  {t['name']}: {_f(t['value'])}")
    print(f"wrote {out / 'report.md'} ({res['runtime_s']:.0f} s)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
