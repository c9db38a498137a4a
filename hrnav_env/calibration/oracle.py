"""An oracle lower bound on the Brier score of any collision-risk predictor (issue 9).

The calibration study scores ``info["cost"]`` against the realised
:func:`~hrnav_env.safety.risk.conflict_event`. How low can *any* predictor's Brier score go
there? The Bayes-optimal predictor given the *true full state of the world* (true poses,
the pedestrian's preferred speed and its heading-noise state, the tracker, the wheels) is
the probability of the event under the simulator's own future, and every predictor that
sees less (the robot sees noisy sensors only) scores at least its Brier score.

This module estimates that probability by Monte Carlo. Each held-out episode is rolled out
by :func:`hrnav_env.calibration.study.rollout` itself (same seeds, same records, same
event and ``known`` rule); a hook around the study's per-step recorder takes, at every
``stride``-th step, ``M`` deep copies of the environment, re-seeds every random stream of
each copy independently (:func:`reseed`: the world's process and measurement noise and any
other ``numpy`` generator the copy holds, discarding their pre-drawn buffers) and drives it
on with the same non-reactive policy until the event window (``ceil(horizon / control_dt)``
steps) closes or the episode ends. ``p_oracle`` is the fraction of continuations with the
event. Without re-seeding a copy replays the realised future exactly, which ties the
continuations to the rollout (tests/test_calibration_oracle.py).

A Monte-Carlo fraction of ``M`` draws is noisy, and the noise *adds* ``p (1 - p) / M`` to
the expected squared error; the reported oracle Brier subtracts its unbiased estimate
``p_hat (1 - p_hat) / (M - 1)``. The same draws also give ``E[p (1 - p)]`` (the Brier score
the oracle would have on average over the realised outcome; ``p_hat (1 - p_hat) M / (M - 1)``
is unbiased for it), a second, lower-variance estimate of the same bound.

``python -m hrnav_env.calibration.oracle --episodes N --continuations M --stride S --out DIR
[--json] [--workers W]`` runs the study's primary condition (crossing scenario, 0.1 rad,
the three policies pooled, sigma points) and writes ``DIR/oracle.md`` (and ``oracle.json``
with ``--json``): the Brier scores of the cost, the mean-only baseline and the oracle on the
same steps, their ratios to mean-only with episode-bootstrap 95 % intervals, the oracle's
ECE and AUROC, and the Brier scores by look-ahead bucket.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import itertools
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from ..cli import check_output_dir, int_at_least, jsonable
from ..core._checks import check_int
from ..safety.risk import RiskConfig, conflict_event, event_known
from . import study as _study
from .baselines import mean_only_risk
from .metrics import bootstrap_ci, summarize_probabilities
from .report import PRIMARY, TARGETS
from .study import (
    POLICIES,
    PRIMARY_POLICIES,
    TEST_SEED_START,
    Condition,
    rollout,
    scheduled_action,
)

#: Entropy of the continuations' seeds; each continuation's seed also holds the policy,
#: the episode seed, the step and its index, so no two continuations share a stream and
#: the result does not depend on how the episodes are split between workers.
ORACLE_ENTROPY = 9_000_000
#: The study method the oracle is compared with (the env's default).
METHOD = "sigma_point"
#: Look-ahead buckets (s, the model's ``lookahead``: the pedestrian's time to the mean
#: crossing, capped at the horizon) of the split table; the last bucket is the cap itself.
LOOKAHEAD_EDGES = (0.0, 1.0, 2.0, 4.0, 6.0, 10.0)
#: Fields kept per sampled step (arrays of this length in the result).
SAMPLE_FIELDS = ("group", "step", "event", "known", "cost", "mean_only", "p_oracle",
                 "m_known", "lookahead", "t_robot")


# ------------------------------------------------------------------ random streams

def generators(obj, max_depth: int = 4) -> list[np.random.Generator]:
    """Every distinct ``numpy.random.Generator`` reachable from ``obj``'s attributes (and
    the lists, tuples and dicts they hold) within ``max_depth`` levels, in a fixed order.

    An environment holds its Gymnasium generator (the same object as the world's
    measurement-noise stream) and the world's private process-noise generator; the scan
    also catches any stream added later (a tracker's or an estimator's), so that
    :func:`reseed` leaves none of them replaying the realised future.
    """
    found: dict[int, np.random.Generator] = {}
    seen: set[int] = set()

    def visit(x, depth: int) -> None:
        if isinstance(x, np.random.Generator):
            found.setdefault(id(x), x)
            return
        if depth > max_depth or id(x) in seen or isinstance(
                x, (str, bytes, int, float, bool, np.ndarray, type(None))):
            return
        seen.add(id(x))
        if isinstance(x, dict):
            items = list(x.values())
        elif isinstance(x, (list, tuple, set)):
            items = list(x)
        elif hasattr(x, "__dict__"):
            items = list(vars(x).values())
        else:
            return
        for v in items:
            visit(v, depth + 1)

    visit(obj, 0)
    return list(found.values())


def reseed(env, seed) -> int:
    """Give every random stream of ``env`` (an ``HRCrossing-v0``, wrapped or not: the
    streams are the env's own) a fresh state from ``seed`` (an int, a sequence of ints or
    a ``numpy.random.SeedSequence``).

    The generators are re-seeded *in place*, so objects that share one (the env's
    ``np_random`` is the world's measurement stream) keep sharing it; the world's blocks of
    pre-drawn normals are discarded, since they hold the old streams' next draws. Returns
    the number of generators re-seeded.
    """
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    gens = generators(env.unwrapped)
    for g, child in zip(gens, ss.spawn(len(gens)), strict=True):
        g.bit_generator.state = type(g.bit_generator)(child).state
    env.unwrapped.world.discard_drawn_noise()  # the blocks hold the old streams' next draws
    return len(gens)


# ------------------------------------------------------------------ continuations

def continue_gaps(env, policy: str, steps: int, k: int = 0) -> tuple[list[float], bool]:
    """Drive ``env`` (``k`` steps into its episode; as the study's rollout steps it, through
    gym.make's wrappers, or unwrapped) on with the non-reactive ``policy`` for at most
    ``steps`` steps; returns the gaps after each step and whether a time limit (the copied
    TimeLimit wrapper's) cut it.

    The first action comes from the observation of the env's present state, as the
    rollout's next action would (at time ``k dt``, for a policy that waits).
    """
    pol = POLICIES[policy]
    base = env.unwrapped
    max_omega = base.config.robot.max_omega
    obs = base._observe()  # pure: what the last step returned
    gaps = []
    for j in range(steps):
        obs, _, terminated, truncated, info = env.step(
            scheduled_action(pol, obs, (k + j) * base.control_dt, max_omega))
        gaps.append(info["separation"])
        if terminated or truncated:
            return gaps, bool(truncated and not terminated)
    return gaps, False


def continuation_event(env, policy: str, k: int, gap_now: float, window: int,
                       margin: float, horizon: float) -> tuple[bool, bool]:
    """The event of step ``k`` (the env's present step, gap ``gap_now``) in one continuation
    of ``env``: ``(event, known)`` by the study's rules
    (:func:`~hrnav_env.safety.risk.conflict_event` over this step and the next ``window``;
    a time-limit cut within the window leaves it unknown, :func:`~hrnav_env.safety.risk.
    event_known`)."""
    gaps, cut = continue_gaps(env, policy, window, k)
    event = conflict_event([gap_now, *gaps], margin, window)[0]
    dt = env.unwrapped.control_dt
    known = bool(event_known(k + len(gaps), dt, horizon)[k - 1]) if cut else True
    return bool(event), known


class _Sampler:
    """The hook around :func:`hrnav_env.calibration.study._record`: after the study records
    a sampled step, estimate the oracle's probability there from ``continuations`` copies."""

    def __init__(self, record, policy: str, seeds, continuations: int, stride: int,
                 reseed_copies: bool, entropy: int):
        self.record, self.policy, self.seeds = record, policy, list(seeds)
        self.m, self.stride = continuations, stride
        self.reseed, self.entropy = reseed_copies, entropy
        self.pol_id = list(POLICIES).index(policy)
        self.rows: dict[str, list] = {"row": [], "p_oracle": [], "m_known": []}

    def __call__(self, rows, env, info, ep, k) -> None:
        self.record(rows, env, info, ep, k)
        if (k - 1) % self.stride:
            return
        cfg = env.unwrapped.config
        margin, horizon = cfg.risk.margin, cfg.risk.horizon
        window = math.ceil(horizon / env.unwrapped.control_dt)
        gap = info["separation"]
        if info["collision"] or info["is_success"]:
            # the episode ends here: nothing follows, the event is this step's gap alone
            known = self.m
            hits = known if gap < margin else 0
        else:
            hits = known = 0
            for i in range(self.m):
                clone = copy.deepcopy(env)
                if self.reseed:
                    reseed(clone, [self.entropy, self.pol_id, int(self.seeds[ep]), k, i])
                event, ok = continuation_event(clone, self.policy, k, gap, window, margin,
                                               horizon)
                hits += event and ok
                known += ok
        self.rows["row"].append(len(rows["cost"]) - 1)
        self.rows["p_oracle"].append(hits / known if known else math.nan)
        self.rows["m_known"].append(known)


@contextlib.contextmanager
def _hooked(sampler: _Sampler):
    # rollout looks _record up in its module at every step: swap it for the duration
    original = _study._record
    _study._record = sampler
    try:
        yield
    finally:
        _study._record = original


def oracle_rollout(condition: Condition, seeds, *, continuations: int, stride: int,
                   method: str = METHOD, env_kwargs: dict | None = None,
                   method_params: dict | None = None, reseed_copies: bool = True,
                   entropy: int = ORACLE_ENTROPY):
    """:func:`~hrnav_env.calibration.study.rollout` of ``condition`` on ``seeds`` with the
    oracle's probability at every ``stride``-th step (steps 1, 1 + stride, ...).

    Returns ``(rollouts, sampled)``: the study's :class:`~hrnav_env.calibration.study.
    Rollouts` (every step) and a dict with ``row`` (the sampled steps' indices into it),
    ``p_oracle`` (event fraction among the continuations whose event is known; NaN if none
    is) and ``m_known`` (how many are). ``reseed_copies=False`` lets every copy replay the
    realised future (a check of the machinery, not an estimate).
    """
    continuations = check_int(continuations, "continuations", 1)
    stride = check_int(stride, "stride", 1)
    if condition.policy not in POLICIES:
        raise ValueError(f"policy must be one of {sorted(POLICIES)}; got {condition.policy!r}")
    sampler = _Sampler(_study._record, condition.policy, seeds, continuations, stride,
                       reseed_copies, check_int(entropy, "entropy", 0))
    with _hooked(sampler):
        r = rollout(condition, method, seeds, env_kwargs=env_kwargs,
                    method_params=method_params)
    sampled = {"row": np.asarray(sampler.rows["row"], dtype=int),
               "p_oracle": np.asarray(sampler.rows["p_oracle"], dtype=float),
               "m_known": np.asarray(sampler.rows["m_known"], dtype=int)}
    return r, sampled


# ------------------------------------------------------------------ the study

def _job(args) -> dict:
    policy, seeds, continuations, stride = args
    cond = Condition(PRIMARY.scenario, PRIMARY.heading_std, policy)
    r, s = oracle_rollout(cond, seeds, continuations=continuations, stride=stride)
    rows = s["row"]
    mo = mean_only_risk(r, RiskConfig())
    return {
        # one bootstrap group per (policy, seed): the episode
        "group": np.asarray([list(POLICIES).index(policy) * 10**8 + int(seeds[e])
                             for e in r["episode"][rows]], dtype=np.int64),
        "step": r["step"][rows], "event": r["event"][rows].astype(bool),
        "known": r["known"][rows].astype(bool), "cost": r["cost"][rows],
        "mean_only": mo[rows], "p_oracle": s["p_oracle"], "m_known": s["m_known"],
        "lookahead": r["lookahead"][rows], "t_robot": r["t_robot"][rows],
        "episodes": r.episodes, "policy": policy,
    }


def _chunks(seq, n: int) -> list:
    size = max(1, math.ceil(len(seq) / n))
    return [seq[i:i + size] for i in range(0, len(seq), size)]


def run_oracle(episodes: int, continuations: int, stride: int, workers: int = 1,
               seed_start: int = TEST_SEED_START, log=print) -> dict:
    """The oracle on the primary condition, all policies pooled (module docstring)."""
    episodes = check_int(episodes, "episodes", 1)
    continuations = check_int(continuations, "continuations", 2)
    stride = check_int(stride, "stride", 1)
    workers = check_int(workers, "workers", 1)
    t0 = time.perf_counter()
    seeds = list(range(seed_start, seed_start + episodes))
    # several chunks per worker, so that the slow policy does not leave a worker idle
    jobs = [(pol, chunk, continuations, stride) for pol in PRIMARY_POLICIES
            for chunk in _chunks(seeds, 4 * workers if workers > 1 else 1)]
    log(f"oracle: {len(PRIMARY_POLICIES)} policies x {episodes} episodes, M={continuations}, "
        f"stride={stride}, {len(jobs)} job(s) on {workers} worker(s)")
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            parts = list(pool.map(_job, jobs))
    else:
        parts = [_job(j) for j in jobs]
    data = {k: np.concatenate([p[k] for p in parts]) for k in SAMPLE_FIELDS}
    res = summarize(data, continuations)
    res["config"] = {"episodes": episodes, "continuations": continuations, "stride": stride,
                     "workers": workers, "seed_start": seed_start, "method": METHOD,
                     "condition": f"{PRIMARY.scenario}/{PRIMARY.heading_std:g}/pooled",
                     "policies": list(POLICIES)}
    res["runtime_s"] = time.perf_counter() - t0
    return res


def debiased_brier(p_hat, y, m) -> np.ndarray:
    """Per-step terms whose mean is unbiased for the Brier score of the probability that
    ``p_hat`` (a fraction of ``m`` independent draws) estimates: ``(p_hat - y)^2`` less the
    draws' own variance ``p_hat (1 - p_hat) / (m - 1)``."""
    p_hat, y, m = (np.asarray(a, dtype=float) for a in (p_hat, y, m))
    return (p_hat - y) ** 2 - p_hat * (1.0 - p_hat) / (m - 1.0)


def _brier_terms(d: dict) -> dict:
    y = d["event"].astype(float)
    return {
        "cost": (d["cost"] - y) ** 2,
        "mean_only": (d["mean_only"] - y) ** 2,
        "oracle": debiased_brier(d["p_oracle"], y, d["m_known"]),
        # E[p (1 - p)]: the oracle's expected Brier score, from its own draws
        "oracle_expected": d["p_oracle"] * (1.0 - d["p_oracle"]) * d["m_known"]
        / (d["m_known"] - 1.0),
        "oracle_raw": (d["p_oracle"] - y) ** 2,
    }


def _index_bootstrap(fn, groups, seed: int = 0) -> tuple[float, float]:
    """Episode-bootstrap 95 % interval of ``fn(rows)`` for any statistic of the steps.

    :func:`~hrnav_env.calibration.metrics.bootstrap_ci` resamples whole episodes but hands
    its metric one prediction array; passing the steps' row numbers (scaled into [0, 1])
    as that array lets one statistic combine several predictions (a ratio of two Brier
    scores) on the same resample. The same ``seed`` gives every statistic the same
    resamples (paired intervals).
    """
    n = len(groups)
    scale = max(n - 1, 1)
    u = np.arange(n) / scale

    def metric(uu, _y):
        return fn(np.rint(uu * scale).astype(int))

    return bootstrap_ci(metric, u, np.zeros(n), seed=seed, groups=groups)


def summarize(data: dict, continuations: int) -> dict:
    """Brier scores, ratios and intervals of the sampled steps (known events, finite oracle)."""
    use = data["known"] & np.isfinite(data["p_oracle"])
    d = {k: np.asarray(v)[use] for k, v in data.items()}
    terms = _brier_terms(d)
    groups = d["group"]
    out = {"n_steps": int(use.sum()), "n_sampled": len(use),
           "n_dropped_unknown": int((~use).sum()), "episodes": len(np.unique(groups)),
           "continuations": continuations, "base_rate": float(d["event"].mean())}
    brier = {}
    for name, t in terms.items():
        brier[name] = {"value": float(t.mean()),
                       "ci": _index_bootstrap(lambda rows, t=t: float(t[rows].mean()),
                                              groups)}
    out["brier"] = brier
    ref = terms["mean_only"]
    ratios = {}
    for name in ("cost", "oracle", "oracle_expected"):
        t = terms[name]
        ratios[name] = {"value": float(t.mean() / ref.mean()),
                        "ci": _index_bootstrap(
                            lambda rows, t=t: float(t[rows].mean() / ref[rows].mean()),
                            groups)}
    out["ratio_to_mean_only"] = ratios
    out["target_ratio"] = TARGETS["brier_ratio"]
    y = d["event"].astype(float)
    prob = summarize_probabilities(d["p_oracle"], y, groups=groups)
    out["oracle_probability"] = {k: prob[k] for k in ("n", "ece", "ece_ci", "auroc", "auroc_ci",
                                                      "max_bin_gap", "log_loss")}
    cost = summarize_probabilities(d["cost"], y)
    out["cost_probability"] = {k: cost[k] for k in ("ece", "auroc")}
    out["by_lookahead"] = _by_lookahead(d, terms)
    return out


def _by_lookahead(d: dict, terms: dict) -> list[dict]:
    la = d["lookahead"]
    edges = LOOKAHEAD_EDGES
    buckets = [(f"[{lo:g}, {hi:g})", (la >= lo) & (la < hi))
               for lo, hi in itertools.pairwise(edges)]
    buckets.append((f"= {edges[-1]:g} (cap)", la >= edges[-1]))
    rows = []
    for label, sel in buckets:
        if not sel.any():
            continue
        rows.append({"lookahead": label, "n": int(sel.sum()),
                     "base_rate": float(d["event"][sel].mean()),
                     **{name: float(terms[name][sel].mean())
                        for name in ("cost", "mean_only", "oracle", "oracle_expected")}})
    return rows


# ------------------------------------------------------------------ report and CLI

def _ci(c) -> str:
    return f"[{c[0]:.4f}, {c[1]:.4f}]"


def to_markdown(res: dict, command: str) -> str:
    cfg = res["config"]
    b, r = res["brier"], res["ratio_to_mean_only"]
    op = res["oracle_probability"]
    verdict = ("infeasible: even the oracle's ratio is above it"
               if r["oracle"]["ci"][0] > res["target_ratio"] else
               "not ruled out by the oracle" if r["oracle"]["value"] <= res["target_ratio"]
               else "doubtful: the oracle's ratio is above it, its interval reaches below")
    lines = [
        "# Oracle bound on the risk's Brier score (issue 9)",
        "",
        f"Generated by `{command}` ({res['runtime_s']:.0f} s). Condition {cfg['condition']} "
        f"(policies {', '.join(cfg['policies'])}), held-out seeds {cfg['seed_start']}.."
        f"{cfg['seed_start'] + cfg['episodes'] - 1} per policy, every {cfg['stride']}th step "
        f"(steps 1, 1 + stride, ...), M = {cfg['continuations']} continuations per step.",
        "",
        f"Steps scored: {res['n_steps']} of {res['n_sampled']} sampled "
        f"({res['n_dropped_unknown']} dropped: event unknown), {res['episodes']} episodes, "
        f"base rate {res['base_rate']:.3f}. Intervals: 95 % episode bootstrap (paired).",
        "",
        "| predictor | Brier [95 % CI] | ratio to mean-only [95 % CI] |",
        "|---|---|---|",
        f"| cost (`info[\"cost\"]`, {cfg['method']}) | {b['cost']['value']:.4f} "
        f"{_ci(b['cost']['ci'])} | {r['cost']['value']:.3f} {_ci(r['cost']['ci'])} |",
        f"| mean only | {b['mean_only']['value']:.4f} {_ci(b['mean_only']['ci'])} | 1 |",
        f"| oracle (debiased) | {b['oracle']['value']:.4f} {_ci(b['oracle']['ci'])} | "
        f"{r['oracle']['value']:.3f} {_ci(r['oracle']['ci'])} |",
        f"| oracle, expected E[p(1-p)] | {b['oracle_expected']['value']:.4f} "
        f"{_ci(b['oracle_expected']['ci'])} | {r['oracle_expected']['value']:.3f} "
        f"{_ci(r['oracle_expected']['ci'])} |",
        f"| oracle, raw (M-draw fraction) | {b['oracle_raw']['value']:.4f} "
        f"{_ci(b['oracle_raw']['ci'])} | — |",
        "",
        f"Target ratio <= {res['target_ratio']}: {verdict}.",
        "",
        f"Oracle: ECE {op['ece']:.4f} {_ci(op['ece_ci'])}, AUROC {op['auroc']:.4f} "
        f"{_ci(op['auroc_ci'])}, log-loss {op['log_loss']:.3f} (raw M-draw fractions). "
        f"Cost on the same steps: ECE {res['cost_probability']['ece']:.4f}, AUROC "
        f"{res['cost_probability']['auroc']:.4f}.",
        "",
        "## By look-ahead (the model's `lookahead`: pedestrian's time to the mean crossing)",
        "",
        "| look-ahead (s) | steps | base rate | Brier cost | Brier mean-only | Brier oracle "
        "| oracle E[p(1-p)] |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in res["by_lookahead"]:
        lines.append(f"| {row['lookahead']} | {row['n']} | {row['base_rate']:.3f} | "
                     f"{row['cost']:.4f} | {row['mean_only']:.4f} | {row['oracle']:.4f} | "
                     f"{row['oracle_expected']:.4f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m hrnav_env.calibration.oracle",
        description="Oracle lower bound on the Brier score of the collision risk: Monte-Carlo "
                    "continuations of the simulator from the true state (writes oracle.md "
                    "and, with --json, oracle.json).")
    parser.add_argument("--episodes", type=int_at_least(1), default=300,
                        help="held-out episodes per policy (default 300)")
    parser.add_argument("--continuations", type=int_at_least(2), default=32,
                        help="continuations per sampled step, M >= 2 (default 32)")
    parser.add_argument("--stride", type=int_at_least(1), default=5,
                        help="sample every stride-th step (default 5)")
    parser.add_argument("--out", type=Path, default=Path("runs/oracle"),
                        help="output directory (default runs/oracle)")
    parser.add_argument("--workers", type=int_at_least(1), default=1,
                        help="worker processes (default 1)")
    parser.add_argument("--json", action="store_true", help="also write oracle.json")
    args = parser.parse_args(argv)
    try:
        out = check_output_dir(args.out, "--out")
    except ValueError as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    res = run_oracle(args.episodes, args.continuations, args.stride, args.workers)
    out.mkdir(parents=True, exist_ok=True)  # again: the run takes minutes
    command = (f"python -m hrnav_env.calibration.oracle --episodes {args.episodes} "
               f"--continuations {args.continuations} --stride {args.stride} "
               f"--workers {args.workers}")
    if args.json:
        (out / "oracle.json").write_text(json.dumps(jsonable(res), indent=1),
                                         encoding="utf-8")
    (out / "oracle.md").write_text(to_markdown(res, command), encoding="utf-8")
    r = res["ratio_to_mean_only"]
    print(f"Brier ratio to mean-only: cost {r['cost']['value']:.3f}, oracle "
          f"{r['oracle']['value']:.3f} {_ci(r['oracle']['ci'])} (target "
          f"{res['target_ratio']}); {res['n_steps']} steps")
    print(f"wrote {out / 'oracle.md'} ({res['runtime_s']:.0f} s)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
