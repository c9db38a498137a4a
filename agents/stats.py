"""Statistics over training runs: IQM, stratified bootstrap CIs and paired seed comparisons.

A benchmark yields one score per run (a training seed) and task (an environment). With a
handful of seeds the usual mean +- std says little, so, after Agarwal et al. (2021, the
``rliable`` library):

* :func:`iqm` -- the interquartile mean, the 25 % trimmed mean: sort the ``n`` scores, drop
  ``floor(n / 4)`` from each end, average the rest (``scipy.stats.trim_mean(x, 0.25)``, what
  ``rliable.metrics.aggregate_iqm`` computes over all runs and tasks together);
* :func:`stratified_bootstrap_ci` -- percentile bootstrap intervals where every resample
  draws runs with replacement *within each task* (the task mix stays fixed), for any
  statistic of the pooled scores;
* :func:`paired_comparison` -- two variants on common seeds: the difference of their means
  and of their IQMs, each with a bootstrap interval that resamples the seeds jointly (pairs
  stay together), and a two-sided p-value of the mean difference from the exact sign-flip
  (permutation) test over the seeds: under "no difference" each per-seed difference is as
  likely to have either sign, so the p-value is the share of the ``2^n`` sign patterns whose
  mean difference is at least as large in magnitude as the observed one. Its smallest
  possible value is ``2 / 2^n`` (0.0625 with 5 seeds): a paired test over five seeds cannot
  reach 0.05, whatever the data.

Every function is seeded (``seed``) so reports are reproducible.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping

import numpy as np

from hrnav_env.core._checks import check_int, check_open_unit

#: Default number of bootstrap resamples and RNG seed.
N_BOOT = 2000
SEED = 0
#: Above this many seeds the sign-flip test samples sign patterns instead of listing all.
EXACT_MAX_SEEDS = 16
#: Sign patterns drawn when the test is not exact.
N_SIGN_FLIPS = 100_000


def _scores(values, name: str = "scores") -> np.ndarray:
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        raise ValueError(f"{name} must hold at least one value")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite numbers (drop NaN/inf runs first)")
    return a


def iqm(values, axis: int | None = None) -> np.ndarray | float:
    """Interquartile mean: the mean of the sorted values with ``floor(n / 4)`` dropped at each
    end (``n`` values along ``axis``; all values if ``axis`` is None)."""
    a = _scores(values, "values")
    if axis is None:
        a = a.reshape(-1)
        axis = 0
    a = np.sort(np.moveaxis(a, axis, -1), axis=-1)
    n = a.shape[-1]
    cut = int(0.25 * n)
    out = a[..., cut:n - cut].mean(axis=-1)
    return float(out) if out.ndim == 0 else out


def _strata(scores) -> list[np.ndarray]:
    """Scores per task: a mapping task -> runs, a list of per-task arrays of runs, a 2-D
    ``(runs, tasks)`` array or a 1-D array or list of numbers (one task)."""
    if isinstance(scores, Mapping):
        parts = list(scores.values())
    elif isinstance(scores, np.ndarray) or all(np.ndim(x) == 0 for x in scores):
        a = _scores(scores)
        if a.ndim == 1:
            return [a]
        if a.ndim != 2:
            raise ValueError(f"scores must be 1-D (runs) or 2-D (runs, tasks); got {a.shape}")
        return [a[:, j] for j in range(a.shape[1])]
    else:
        parts = list(scores)
    if not parts:
        raise ValueError("scores must hold at least one task")
    return [_scores(p, "scores of a task").reshape(-1) for p in parts]


def bootstrap_replicates(scores, statistic: Callable = iqm, n_boot: int = N_BOOT,
                         seed: int = SEED) -> np.ndarray:
    """``n_boot`` values of ``statistic`` on stratified resamples of ``scores``.

    Each resample draws, independently for every task, as many runs as the task has, with
    replacement, and pools them; ``statistic`` gets the pooled ``(n_boot, total_runs)``
    array and must reduce its last axis (:func:`iqm` and ``np.mean`` with ``axis=-1`` do).
    """
    n_boot = check_int(n_boot, "n_boot", 1)
    parts = _strata(scores)
    rng = np.random.default_rng(seed)
    draws = [p[rng.integers(0, p.size, size=(n_boot, p.size))] for p in parts]
    pooled = np.concatenate(draws, axis=1)
    return np.asarray(statistic(pooled, axis=-1), dtype=float)


def stratified_bootstrap_ci(scores, statistic: Callable = iqm, level: float = 0.95,
                            n_boot: int = N_BOOT, seed: int = SEED) -> dict:
    """Point estimate and percentile bootstrap interval of ``statistic`` over runs.

    ``scores``: see :func:`bootstrap_replicates`. Returns ``{"estimate", "ci": [lo, hi],
    "n_runs"}``; the interval is the ``(1 - level) / 2`` and ``(1 + level) / 2`` quantiles of
    the bootstrap replicates.
    """
    level = check_open_unit(level, "level")
    parts = _strata(scores)
    pooled = np.concatenate(parts)
    est = float(statistic(pooled, axis=-1))
    reps = bootstrap_replicates(parts, statistic, n_boot, seed)
    lo, hi = np.quantile(reps, [(1 - level) / 2, (1 + level) / 2])
    return {"estimate": est, "ci": [float(lo), float(hi)], "n_runs": int(pooled.size)}


def _mean(a, axis=-1):
    return np.mean(a, axis=axis)


def sign_flip_pvalue(differences, n_flips: int = N_SIGN_FLIPS, seed: int = SEED) -> float:
    """Two-sided p-value of "mean difference = 0" by the sign-flip permutation test.

    Exact (all ``2^n`` sign patterns) for up to :data:`EXACT_MAX_SEEDS` differences,
    otherwise from ``n_flips`` random patterns (plus the observed one). 1.0 when every
    difference is 0.
    """
    d = _scores(differences, "differences").reshape(-1)
    observed = abs(d.mean())
    if observed == 0.0:
        return 1.0
    if d.size <= EXACT_MAX_SEEDS:
        signs = np.array(list(itertools.product((1.0, -1.0), repeat=d.size)))
        stats = np.abs(signs @ d) / d.size
        # a relative tolerance: equal sums reached in another order must count as ties
        return float(np.mean(stats >= observed * (1 - 1e-12)))
    rng = np.random.default_rng(seed)
    signs = rng.choice((1.0, -1.0), size=(check_int(n_flips, "n_flips", 1), d.size))
    stats = np.abs(signs @ d) / d.size
    return float((1 + np.sum(stats >= observed * (1 - 1e-12))) / (1 + len(stats)))


def paired_comparison(a: Mapping, b: Mapping, level: float = 0.95, n_boot: int = N_BOOT,
                      seed: int = SEED) -> dict:
    """Variant ``a`` against ``b`` on their common seeds (``a - b``).

    ``a`` and ``b`` map seed -> score (seeds present in only one are left out). Returns
    ``n_seeds``, ``seeds``, ``mean_diff`` and ``iqm_diff`` (each ``{"estimate", "ci"}``,
    the interval from resampling the common seeds jointly) and ``p_value`` (sign-flip test
    of the mean difference, :func:`sign_flip_pvalue`); ``None`` entries when fewer than two
    seeds are common or a score is not finite.
    """
    level = check_open_unit(level, "level")
    n_boot = check_int(n_boot, "n_boot", 1)
    common = sorted(set(a) & set(b))
    xa = np.array([float(a[s]) for s in common])
    xb = np.array([float(b[s]) for s in common])
    out: dict = {"n_seeds": len(common), "seeds": common}
    if len(common) < 2 or not (np.all(np.isfinite(xa)) and np.all(np.isfinite(xb))):
        out.update(mean_diff=None, iqm_diff=None, p_value=None)
        return out
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(common), size=(n_boot, len(common)))
    q = [(1 - level) / 2, (1 + level) / 2]
    for key, stat in (("mean_diff", _mean), ("iqm_diff", iqm)):
        est = float(stat(xa, axis=-1) - stat(xb, axis=-1))
        reps = stat(xa[idx], axis=-1) - stat(xb[idx], axis=-1)
        lo, hi = np.quantile(reps, q)
        out[key] = {"estimate": est, "ci": [float(lo), float(hi)]}
    out["p_value"] = sign_flip_pvalue(xa - xb, seed=seed)
    return out


def min_sign_flip_pvalue(n_seeds: int) -> float:
    """The smallest p-value the exact sign-flip test can give with ``n_seeds`` seeds."""
    n = check_int(n_seeds, "n_seeds", 1)
    return min(1.0, 2.0 / 2.0 ** n) if n <= EXACT_MAX_SEEDS else 1.0 / (1 + N_SIGN_FLIPS)


def finite(values) -> list[float]:
    """The finite entries of ``values`` (None, NaN and inf dropped), as floats."""
    out = []
    for v in values:
        if v is None:
            continue
        f = float(v)
        if math.isfinite(f):
            out.append(f)
    return out


__all__ = [
    "N_BOOT",
    "bootstrap_replicates",
    "finite",
    "iqm",
    "min_sign_flip_pvalue",
    "paired_comparison",
    "sign_flip_pvalue",
    "stratified_bootstrap_ci",
]
