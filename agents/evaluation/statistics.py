"""Per-episode statistics of an evaluation: Wilson intervals, bootstrap means, McNemar's exact
test, summaries of a run and paired comparisons of two runs on the same seeds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .. import metrics as nav_metrics
from .episodes import EpisodeResult

#: Two-sided 95 % standard-normal quantile.
Z95 = 1.959963984540054

#: Bootstrap settings of the mean intervals (fixed seed: reproducible tables).
N_BOOTSTRAP = 2000
BOOTSTRAP_SEED = 0


# ======================================================================================
# statistics
# ======================================================================================


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion ``k / n`` (default 95 %).

    ``(c - h, c + h)`` with ``c = (p + z^2 / 2n) / (1 + z^2 / n)`` and ``h = z sqrt(p (1 -
    p) / n + z^2 / 4n^2) / (1 + z^2 / n)``; exact 0 and 1 at ``k = 0`` and ``k = n``.
    ``n = 0`` gives ``(0, 1)`` (no information).
    """
    if n < 0 or k < 0 or k > n:
        raise ValueError(f"need 0 <= k <= n; got k={k!r}, n={n!r}")
    if not (math.isfinite(z) and z > 0):
        raise ValueError(f"z must be a finite number > 0; got {z!r}")
    if n == 0:
        return 0.0, 1.0
    p = k / n
    z2 = z * z
    den = 1.0 + z2 / n
    centre = (p + z2 / (2.0 * n)) / den
    half = z * math.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n)) / den
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value for ``b`` and ``c`` discordant pairs.

    Under the null hypothesis each discordant pair goes either way with probability 1/2:
    ``p = min(1, 2 P(X <= min(b, c)))``, ``X ~ Binomial(b + c, 1/2)``; 1 with no
    discordant pairs.
    """
    if b < 0 or c < 0:
        raise ValueError(f"counts must be >= 0; got b={b!r}, c={c!r}")
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0 ** n
    return min(1.0, 2.0 * tail)


def bootstrap_mean_ci(values, level: float = 0.95, n_boot: int = N_BOOTSTRAP,
                      seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
    """Percentile-bootstrap interval of the mean (NaN for no values; a point for one)."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return math.nan, math.nan
    if x.size == 1 or np.all(x == x[0]):
        return float(x[0]), float(x[0])
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(n_boot, x.size))].mean(axis=1)
    a = 0.5 * (1.0 - level)
    lo, hi = np.quantile(means, [a, 1.0 - a])
    return float(lo), float(hi)


def _mean(values) -> float:
    return float(np.mean(values)) if len(values) else math.nan


def _rate(k: int, n: int) -> dict:
    lo, hi = wilson_interval(k, n)
    return {"count": k, "rate": k / n, "ci": (lo, hi)}


def summarize(results: Sequence[EpisodeResult]) -> dict:
    """Aggregate metrics of a list of episodes.

    Returns a dict with ``n``; ``success``, ``collision``, ``timeout``, ``discomfort``
    (episodes with any discomfort), ``shield_episodes`` (episodes where the shield acted),
    each ``{"count", "rate", "ci"}`` (fractions, Wilson 95 %); ``time_to_goal`` on
    successes, and ``min_separation``, ``cost`` (episode sum), ``mean_cost`` (per step),
    ``path_length``, ``steps``, ``discomfort_steps`` on all episodes, each ``{"mean",
    "ci", "n"}`` (bootstrap 95 %) (``time_to_goal`` also ``median``); ``shield_share``:
    shield-active steps / all steps; ``conflict_collision``: collisions among episodes
    whose scenario was a conflict (``{"count", "rate", "ci"}`` or None); ``seeds``: (first,
    last) seed; ``social``: :func:`agents.metrics.run_metrics` of the episodes' social-
    navigation metrics (when every episode has them).
    """
    res = list(results)
    n = len(res)
    if n == 0:
        raise ValueError("summarize() needs at least one episode")
    out: dict[str, Any] = {"n": n}
    for key in ("success", "collision", "timeout", "discomfort"):
        out[key] = _rate(sum(bool(getattr(r, key)) for r in res), n)
    out["shield_episodes"] = _rate(sum(r.shield_steps > 0 for r in res), n)

    def stat(vals):
        return {"mean": _mean(vals), "ci": bootstrap_mean_ci(vals), "n": len(vals)}

    ttg = [r.time_to_goal for r in res if r.success and r.time_to_goal is not None]
    out["time_to_goal"] = stat(ttg)
    out["time_to_goal"]["median"] = float(np.median(ttg)) if ttg else math.nan
    for key in ("min_separation", "cost", "mean_cost", "path_length", "steps",
                "discomfort_steps"):
        out[key] = stat([float(getattr(r, key)) for r in res])
    total_steps = sum(r.steps for r in res)
    out["shield_share"] = sum(r.shield_steps for r in res) / total_steps if total_steps else 0.0
    conflict = [r for r in res if r.conflict]
    out["conflict_collision"] = (_rate(sum(r.collision for r in conflict), len(conflict))
                                 if conflict else None)
    seeds = [r.seed for r in res]
    out["seeds"] = (min(seeds), max(seeds))
    if all(r.metrics for r in res):
        out["social"] = nav_metrics.run_metrics([r.metrics for r in res])
    return out


def paired_comparison(a: Sequence[EpisodeResult], b: Sequence[EpisodeResult]) -> dict:
    """Paired comparison of two policies on the same seeds (``a`` relative to ``b``).

    Episodes are matched by seed (both lists must hold the same seeds). Returns
    ``collision`` and ``success``, each ``{"a_only", "b_only", "both", "neither",
    "p_value", "diff"}`` (``diff`` = rate(a) - rate(b); ``p_value`` from McNemar's exact
    test on the discordant pairs ``a_only``/``b_only``); ``time_to_goal``: ``{"n",
    "mean_diff", "ci"}`` of ``a - b`` (s) on the episodes both succeeded (paired bootstrap
    95 %); ``min_separation``: the same for the min separation on all episodes (m); ``n``.
    """
    da = {r.seed: r for r in a}
    db = {r.seed: r for r in b}
    if len(da) != len(a) or len(db) != len(b):
        raise ValueError("paired_comparison: duplicate seeds in a result list")
    if set(da) != set(db):
        raise ValueError("paired_comparison needs results on the same seeds; "
                         f"{len(set(da) ^ set(db))} seed(s) differ")
    if not da:
        raise ValueError("paired_comparison needs at least one episode")
    seeds = sorted(da)
    out: dict[str, Any] = {"n": len(seeds)}
    for key in ("collision", "success"):
        xa = [bool(getattr(da[s], key)) for s in seeds]
        xb = [bool(getattr(db[s], key)) for s in seeds]
        a_only = sum(p and not q for p, q in zip(xa, xb, strict=True))
        b_only = sum(q and not p for p, q in zip(xa, xb, strict=True))
        both = sum(p and q for p, q in zip(xa, xb, strict=True))
        out[key] = {"a_only": a_only, "b_only": b_only, "both": both,
                    "neither": len(seeds) - a_only - b_only - both,
                    "p_value": mcnemar_exact(a_only, b_only),
                    "diff": (sum(xa) - sum(xb)) / len(seeds)}
    d = [da[s].time_to_goal - db[s].time_to_goal for s in seeds
         if da[s].success and db[s].success]
    out["time_to_goal"] = {"n": len(d), "mean_diff": _mean(d), "ci": bootstrap_mean_ci(d)}
    d = [da[s].min_separation - db[s].min_separation for s in seeds]
    out["min_separation"] = {"n": len(d), "mean_diff": _mean(d), "ci": bootstrap_mean_ci(d)}
    return out
