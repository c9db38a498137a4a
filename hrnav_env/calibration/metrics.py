"""Calibration metrics for the env's predicted probabilities and predicted crossing points.

A calibration study pairs every step's predicted probability ``p`` (the env's
``info["cost"]``) with the binary event ``y`` that was realised, and every step's predicted
2-D Gaussian for the crossing point (mean ``m``, covariance ``P``) with the realised crossing
point ``x``. This module scores both; it needs numpy only.

A tracked quantity with a reported variance (the tracker's speed, :func:`speed_scores`)
gets the z-score std and the Gaussian NLL of its error.

Probabilities (``p``: 1-D, finite, in [0, 1]; ``y``: 1-D, same length, entries 0 or 1;
``N`` steps):

* **Reliability table** -- ``n_bins`` equal-width bins on [0, 1]; bin ``b`` holds the steps
  with ``e_b <= p < e_{b+1}`` (the last bin also holds ``p = 1``). Per bin: the count
  ``n_b``, the mean prediction ``pred_b``, the observed event rate ``obs_b`` and its Wilson
  score 95 % interval (empty bins: NaN).
* **ECE** (expected calibration error) -- ``sum_b (n_b / N) |obs_b - pred_b|`` over the
  non-empty bins of the reliability table.
* **Brier score** -- ``mean((p - y)^2)``; **Brier skill** -- ``1 - BS(p) / BS(p_ref)``
  against a reference forecast (by default the base rate ``mean(y)``).
* **Log loss** -- ``-mean(y log q + (1 - y) log(1 - q))`` with ``q = clip(p, eps, 1 - eps)``
  (nats), so that a confident wrong prediction costs ``-log(eps)`` instead of infinity.
* **AUROC** -- the Mann-Whitney probability that a random positive step gets a higher ``p``
  than a random negative one, ties counting 1/2 (computed from average ranks, O(N log N));
  NaN when only one class is present.
* **Maximum bin gap** -- the largest ``|obs_b - pred_b|`` among bins with at least
  ``min_count`` steps (a bin that small has a Wilson half-width of a few percent at most).
* **Bootstrap CI** -- 95 % percentile interval of any of these metrics; steps of one
  episode are correlated, so whole episodes (``groups``) are resampled with replacement.
  :func:`bin_gap_intervals` gives each reliability bin's ``obs_b - pred_b`` such an
  interval, and :func:`brier_ratio_ci` the ratio of two forecasts' Brier scores on the same
  resamples. A bin's Wilson interval treats its steps as independent; when the steps of an
  episode share one outcome it is far too narrow, and the episode intervals are the ones
  to judge a bin's gap by.

Crossing points (``x``, ``mean``: (N, 2); ``cov``: (N, 2, 2) symmetric PSD):

* **Squared Mahalanobis distance** ``d2 = (x - m)^T P^-1 (x - m)``. A singular ``P`` (rank
  decided by the core's semi-definite Cholesky factor, :func:`~hrnav_env.core._checks.
  psd_cholesky`; e.g. the mean-only baseline whose covariance is zero) gives ``d2 = 0`` where
  ``x == m`` exactly and ``d2 = inf`` elsewhere: the prediction claims certainty and missed.
* **Ellipse coverage** -- the fraction of steps with ``d2 <= k^2``, i.e. inside the
  ``k``-sigma ellipse. For a correct 2-D Gaussian ``d2`` is chi-square with 2 degrees of
  freedom, so the expected coverage is ``1 - exp(-k^2 / 2)``: 39.3 % (k = 1), 86.5 % (k = 2).
* **Gaussian NLL** -- ``-log N(x; m, P + f^2 I)`` in nats, with the floor ``f`` (metres,
  ``cov_floor``) added to both variances so that a zero covariance gives a finite, large
  value rather than infinity.

Bad input raises ``ValueError`` naming the argument.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable

import numpy as np

from hrnav_env.core._checks import (
    as_covariance,
    as_vector,
    check_int,
    check_open_unit,
    check_positive,
)

#: Two-sided 95 % standard-normal quantile (Wilson intervals).
Z95 = 1.959963984540054

__all__ = [
    "Z95",
    "auroc",
    "bin_gap_intervals",
    "bootstrap_ci",
    "brier_ratio_ci",
    "brier_score",
    "brier_skill",
    "ellipse_coverage",
    "expected_calibration_error",
    "expected_gaussian_coverage",
    "gaussian_nll",
    "log_loss",
    "mahalanobis_sq",
    "max_bin_gap",
    "reliability_table",
    "summarize_crossing",
    "summarize_probabilities",
    "wilson_bounds",
]


# ----------------------------------------------------------------------------- validation


def _check_probabilities(p, name: str = "p") -> np.ndarray:
    arr = np.asarray(p, dtype=np.float64)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0.0) or np.any(arr > 1.0):
        raise ValueError(f"{name} must hold finite probabilities in [0, 1]")
    return arr


def _check_pairs(p, y) -> tuple[np.ndarray, np.ndarray]:
    """``p`` (float64) and ``y`` (float64 of 0.0 / 1.0), validated as a pair."""
    p = _check_probabilities(p)
    try:
        yy = np.asarray(y, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError("y must be a 1-D array of 0 / 1 events") from None
    if yy.ndim != 1:
        raise ValueError(f"y must be a 1-D array of 0 / 1 events; got shape {yy.shape}")
    if yy.shape != p.shape:
        raise ValueError(f"y must have the same length as p ({p.size}); got {yy.size}")
    if not np.all((yy == 0.0) | (yy == 1.0)):
        raise ValueError("y must hold events 0 or 1 (bools or integers) only")
    return p, yy


def _group_index(groups, n: int) -> np.ndarray:
    """Integer group id 0 .. G-1 per step (``None``: every step is its own group)."""
    if groups is None:
        return np.arange(n)
    g = np.asarray(groups)
    if g.ndim != 1 or g.size != n:
        raise ValueError(f"groups must be a 1-D array of length {n} (one id per step); "
                         f"got shape {g.shape}")
    if g.dtype.kind == "f" and not np.all(np.isfinite(g)):
        raise ValueError("groups must not contain NaN or inf ids")
    return np.unique(g, return_inverse=True)[1].reshape(-1)


def _check_crossing(x, mean, cov):
    """``x`` (N, 2), ``mean`` broadcast to (N, 2), ``cov`` broadcast to (N, 2, 2) and its
    semi-definite Cholesky factor."""
    x = as_vector(x, "x", 2)
    if x.ndim != 2 or x.shape[0] == 0:
        raise ValueError(f"x must have shape (N, 2) with N >= 1; got shape {x.shape}")
    n = x.shape[0]
    mean = as_vector(mean, "mean", 2)
    if mean.shape not in ((2,), (n, 2)):
        raise ValueError(f"mean must have shape (2,) or ({n}, 2) like x; got {mean.shape}")
    cov_arr = np.asarray(cov, dtype=np.float64)
    if cov_arr.shape not in ((2, 2), (n, 2, 2)):
        raise ValueError(f"cov must have shape (2, 2) or ({n}, 2, 2); got {cov_arr.shape}")
    cov_arr, chol = as_covariance(cov_arr, "cov", 2)
    mean = np.broadcast_to(mean, (n, 2))
    cov_arr = np.broadcast_to(cov_arr, (n, 2, 2))
    chol = np.broadcast_to(chol, (n, 2, 2))
    return x, mean, cov_arr, chol


# ----------------------------------------------------------------------------- probabilities


def wilson_bounds(k, n, z: float = Z95) -> tuple[np.ndarray, np.ndarray]:
    """Wilson score interval ``(lo, hi)`` for ``k`` events in ``n`` trials, elementwise.

    ``centre = (r + z^2 / 2n) / (1 + z^2 / n)``, ``half = z sqrt(r (1 - r) / n + z^2 / 4n^2)
    / (1 + z^2 / n)`` with ``r = k / n``; exactly 0 at ``k = 0`` and 1 at ``k = n``; NaN
    where ``n = 0``.
    """
    k = np.asarray(k, dtype=np.float64)
    n = np.asarray(n, dtype=np.float64)
    if np.any(n < 0) or np.any(k < 0) or np.any(k > n):
        raise ValueError("wilson_bounds needs 0 <= k <= n")
    z = check_positive(z, "z")
    has = n > 0
    safe_n = np.where(has, n, 1.0)
    r = k / safe_n
    z2 = z * z
    den = 1.0 + z2 / safe_n
    centre = (r + z2 / (2.0 * safe_n)) / den
    half = z * np.sqrt(r * (1.0 - r) / safe_n + z2 / (4.0 * safe_n**2)) / den
    lo = np.where(k == 0, 0.0, np.maximum(0.0, centre - half))
    hi = np.where(k == n, 1.0, np.minimum(1.0, centre + half))
    return np.where(has, lo, np.nan), np.where(has, hi, np.nan)


def reliability_table(p, y, n_bins: int = 10) -> dict[str, np.ndarray]:
    """Equal-width reliability table of predictions ``p`` against events ``y``.

    Returns a dict of arrays: ``edges`` (n_bins + 1), and per bin ``count`` (int),
    ``n_events`` (int), ``mean_predicted``, ``observed_rate``, and the Wilson 95 % interval
    ``lo``, ``hi`` of the observed rate. Bins are ``[e_b, e_{b+1})``, the last one closed;
    the float entries are NaN for empty bins.
    """
    p, y = _check_pairs(p, y)
    n_bins = check_int(n_bins, "n_bins", 1)
    # b / n_bins is correctly rounded, so an edge is the double nearest b / n_bins and a p of
    # 0.3 opens bin 3 (linspace gives 3 * 0.1 = 0.30000000000000004, floor(p * n) is off too);
    # searchsorted against these edges keeps the binning and the reported edges consistent
    edges = np.arange(n_bins + 1) / n_bins
    idx = np.minimum(np.searchsorted(edges, p, side="right") - 1, n_bins - 1)
    count = np.bincount(idx, minlength=n_bins)
    n_events = np.bincount(idx, weights=y, minlength=n_bins)
    sum_p = np.bincount(idx, weights=p, minlength=n_bins)
    has = count > 0
    safe = np.where(has, count, 1)
    lo, hi = wilson_bounds(n_events, count)
    return {
        "edges": edges,
        "count": count,
        "n_events": np.rint(n_events).astype(np.int64),
        "mean_predicted": np.where(has, sum_p / safe, np.nan),
        "observed_rate": np.where(has, n_events / safe, np.nan),
        "lo": lo,
        "hi": hi,
    }


def _ece_from_table(table: dict) -> float:
    has = table["count"] > 0
    n = table["count"][has]
    gap = np.abs(table["observed_rate"][has] - table["mean_predicted"][has])
    return float(np.sum(n * gap) / np.sum(n))


def expected_calibration_error(p, y, n_bins: int = 10) -> float:
    """``sum_b (n_b / N) |obs_b - pred_b|`` over the non-empty equal-width bins."""
    return _ece_from_table(reliability_table(p, y, n_bins))


def max_bin_gap(table: dict, min_count: int = 200) -> float:
    """Largest ``|observed_rate - mean_predicted|`` over bins with ``count >= min_count``.

    ``table`` is a :func:`reliability_table`; NaN when no bin is that full.
    """
    min_count = check_int(min_count, "min_count", 1)
    full = np.asarray(table["count"]) >= min_count
    if not np.any(full):
        return math.nan
    gap = np.abs(table["observed_rate"][full] - table["mean_predicted"][full])
    return float(np.max(gap))


def brier_score(p, y) -> float:
    """Mean squared error ``mean((p - y)^2)`` of the probabilities."""
    p, y = _check_pairs(p, y)
    return float(np.mean((p - y) ** 2))


def brier_skill(p, y, p_ref=None) -> float:
    """Brier skill score ``1 - BS(p) / BS(p_ref)``.

    ``p_ref``: a probability or an array like ``p``; ``None`` uses the base rate
    ``mean(y)`` (climatology). 1 is perfect, 0 no better than the reference, negative worse;
    NaN when the reference is itself perfect (``BS(p_ref) = 0``).
    """
    p, y = _check_pairs(p, y)
    if p_ref is None:
        ref = np.full_like(p, np.mean(y))
    else:
        ref = np.asarray(p_ref, dtype=np.float64)
        if ref.ndim == 0:
            ref = np.full_like(p, ref)
        if ref.shape != p.shape:
            raise ValueError(f"p_ref must be a probability or an array of length {p.size} "
                             f"like p; got shape {ref.shape}")
        ref = _check_probabilities(ref, "p_ref")
    bs_ref = float(np.mean((ref - y) ** 2))
    if bs_ref == 0.0:
        return math.nan
    return 1.0 - float(np.mean((p - y) ** 2)) / bs_ref


def log_loss(p, y, eps: float = 1e-12) -> float:
    """Mean negative log-likelihood (nats) of the events, ``p`` clipped to [eps, 1 - eps]."""
    p, y = _check_pairs(p, y)
    eps = check_open_unit(eps, "eps")
    if eps >= 0.5:
        raise ValueError(f"eps must be in (0, 0.5); got {eps!r}")
    q = np.clip(p, eps, 1.0 - eps)
    return float(-np.mean(y * np.log(q) + (1.0 - y) * np.log1p(-q)))


def auroc(p, y) -> float:
    """Area under the ROC curve: ``P(p_pos > p_neg) + P(p_pos == p_neg) / 2``.

    Mann-Whitney U from average ranks (tied predictions share the mean of their ranks),
    O(N log N). NaN when ``y`` holds only one class.
    """
    p, y = _check_pairs(p, y)
    pos = y == 1.0
    n_pos = int(np.count_nonzero(pos))
    n_neg = p.size - n_pos
    if n_pos == 0 or n_neg == 0:
        return math.nan
    _, inverse, counts = np.unique(p, return_inverse=True, return_counts=True)
    # 1-based rank of a tie block = (ranks before it) + (block size + 1) / 2
    before = np.cumsum(counts) - counts
    avg_rank = before + 0.5 * (counts + 1.0)
    rank_sum = float(np.sum(avg_rank[inverse.reshape(-1)][pos]))
    u = rank_sum - n_pos * (n_pos + 1) / 2.0
    return u / (n_pos * n_neg)


def bootstrap_ci(metric_fn: Callable, p, y, n_boot: int = 200, seed: int = 0,
                 groups=None, level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap interval ``(lo, hi)`` of ``metric_fn(p, y)``.

    Resamples whole groups (``groups``: one episode id per step) with replacement: each of
    the ``G`` groups is drawn ``G`` times, and a drawn group brings all its steps. With
    ``groups=None`` every step is its own group (the ordinary bootstrap). Replicates where
    the metric is NaN (e.g. AUROC of a resample with one class) are left out; ``(nan, nan)``
    when all are. Deterministic for a given ``seed``.
    """
    if not callable(metric_fn):
        raise ValueError(f"metric_fn must be callable; got {type(metric_fn).__name__}")
    p, y = _check_pairs(p, y)
    n_boot = check_int(n_boot, "n_boot", 1)
    seed = check_int(seed, "seed", 0)
    level = check_open_unit(level, "level")
    gid = _group_index(groups, p.size)
    n_groups = int(gid.max()) + 1
    steps = np.arange(p.size)
    values = np.empty(n_boot)
    for i, mult in enumerate(_group_draws(n_groups, n_boot, seed)):
        # a step is repeated as often as its group is drawn
        take = np.repeat(steps, mult[gid])
        values[i] = metric_fn(p[take], y[take])
    return _percentile_interval(values, level)


def _group_draws(n_groups: int, n_boot: int, seed: int) -> np.ndarray:
    """(n_boot, n_groups) multiplicities: how often each group is drawn in each resample
    of ``n_groups`` draws with replacement (the one resampling rule of this module)."""
    rng = np.random.default_rng(seed)
    out = np.empty((n_boot, n_groups), dtype=np.int64)
    for i in range(n_boot):
        out[i] = np.bincount(rng.integers(0, n_groups, size=n_groups), minlength=n_groups)
    return out


def _percentile_interval(values: np.ndarray, level: float, axis: int = 0):
    """Percentile interval of bootstrap replicates along ``axis``, NaN replicates left out
    (NaN where all are)."""
    a = 0.5 * (1.0 - level)
    values = np.asarray(values, dtype=np.float64)
    if values.ndim == 1:
        values = values[np.isfinite(values)]
        if values.size == 0:
            return math.nan, math.nan
        lo, hi = np.quantile(values, [a, 1.0 - a])
        return float(lo), float(hi)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN column gives NaN
        lo, hi = np.nanquantile(values, [a, 1.0 - a], axis=axis)
    return lo, hi


def _group_sums(gid: np.ndarray, n_groups: int, *columns) -> np.ndarray:
    """(n_groups, len(columns)) per-group sums of each 1-D step column."""
    return np.stack([np.bincount(gid, weights=c, minlength=n_groups) for c in columns],
                    axis=1)


def bin_gap_intervals(p, y, groups, *, n_bins: int = 10, n_boot: int = 200, seed: int = 0,
                      level: float = 0.95) -> dict[str, np.ndarray]:
    """Episode-bootstrap intervals of every reliability bin's gap ``obs_b - pred_b``.

    The resamples are those of :func:`bootstrap_ci` (whole groups, same ``seed``): in each,
    a bin's count, events and summed predictions are the drawn groups' sums, so its gap is
    exactly :func:`reliability_table`'s on the resampled steps. Returns per bin (arrays of
    ``n_bins``): ``gap`` (the point estimate), ``gap_lo``, ``gap_hi`` (percentile interval
    at ``level``; NaN for an empty bin), ``obs_lo``, ``obs_hi`` (the same for the observed
    rate) and ``episodes`` (groups with a step in the bin).
    """
    p, y = _check_pairs(p, y)
    if groups is None:
        raise ValueError("groups must be given (one episode id per step): the intervals "
                         "resample whole episodes")
    n_bins = check_int(n_bins, "n_bins", 1)
    n_boot = check_int(n_boot, "n_boot", 1)
    seed = check_int(seed, "seed", 0)
    level = check_open_unit(level, "level")
    gid = _group_index(groups, p.size)
    n_groups = int(gid.max()) + 1
    edges = np.arange(n_bins + 1) / n_bins
    idx = np.minimum(np.searchsorted(edges, p, side="right") - 1, n_bins - 1)
    # per (group, bin): steps, events, summed predictions
    cell = gid * n_bins + idx
    size = n_groups * n_bins
    sums = np.stack([np.bincount(cell, minlength=size),
                     np.bincount(cell, weights=y, minlength=size),
                     np.bincount(cell, weights=p, minlength=size)], axis=1)
    sums = sums.reshape(n_groups, n_bins, 3).astype(np.float64)

    def gaps(total):
        count = total[..., 0]
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(count > 0, (total[..., 1] - total[..., 2]) / count, np.nan)

    def observed(total):
        count = total[..., 0]
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(count > 0, total[..., 1] / count, np.nan)

    draws = _group_draws(n_groups, n_boot, seed).astype(np.float64)
    boot = np.einsum("bg,gkc->bkc", draws, sums)
    gap_lo, gap_hi = _percentile_interval(gaps(boot), level)
    obs_lo, obs_hi = _percentile_interval(observed(boot), level)
    return {"gap": gaps(sums.sum(axis=0)), "gap_lo": gap_lo, "gap_hi": gap_hi,
            "obs_lo": obs_lo, "obs_hi": obs_hi,
            "episodes": np.count_nonzero(sums[..., 0] > 0, axis=0)}


def brier_ratio_ci(p, p_ref, y, groups, *, n_boot: int = 200, seed: int = 0,
                   level: float = 0.95) -> tuple[float, float]:
    """Episode-bootstrap interval of ``BS(p) / BS(p_ref)``, both forecasts scored on the
    same resamples (those of :func:`bootstrap_ci` with this ``seed``), so the interval is
    the paired one; NaN where a resample's reference Brier score is 0."""
    p, y = _check_pairs(p, y)
    ref = _check_probabilities(p_ref, "p_ref")
    if ref.shape != p.shape:
        raise ValueError(f"p_ref must have the same length as p ({p.size}); got {ref.size}")
    if groups is None:
        raise ValueError("groups must be given (one episode id per step): the interval "
                         "resamples whole episodes")
    n_boot = check_int(n_boot, "n_boot", 1)
    seed = check_int(seed, "seed", 0)
    level = check_open_unit(level, "level")
    gid = _group_index(groups, p.size)
    n_groups = int(gid.max()) + 1
    sq = _group_sums(gid, n_groups, (p - y) ** 2, (ref - y) ** 2)
    tot = _group_draws(n_groups, n_boot, seed).astype(np.float64) @ sq
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(tot[:, 1] > 0, tot[:, 0] / tot[:, 1], np.nan)
    return _percentile_interval(ratio, level)


def summarize_probabilities(p, y, groups=None, *, n_bins: int = 10, min_count: int = 200,
                            n_boot: int = 200, seed: int = 0) -> dict:
    """All probability metrics of one method.

    Returns ``n``, ``base_rate``, ``ece``, ``brier``, ``log_loss``, ``auroc``,
    ``max_bin_gap`` (with its ``min_count``) and the ``reliability`` table; with ``groups``
    also ``ece_ci``, ``brier_ci`` and ``auroc_ci`` (95 % episode bootstrap, ``n_boot``
    resamples, ``seed``) and, in the table, each bin's episode intervals
    (:func:`bin_gap_intervals`: ``gap_lo``, ``gap_hi``, ``obs_lo``, ``obs_hi``,
    ``episodes``). ECE is biased upwards on small samples (every bin's noise adds to
    it) and more so on a resample, so its interval may sit mostly above the point estimate.
    """
    p, y = _check_pairs(p, y)
    table = reliability_table(p, y, n_bins)
    out = {
        "n": int(p.size),
        "base_rate": float(np.mean(y)),
        "ece": _ece_from_table(table),
        "brier": brier_score(p, y),
        "log_loss": log_loss(p, y),
        "auroc": auroc(p, y),
        "max_bin_gap": max_bin_gap(table, min_count),
        "min_count": int(min_count),
        "reliability": table,
    }
    if groups is not None:
        def ece(pp, yy):
            return expected_calibration_error(pp, yy, n_bins)

        for key, fn in (("ece", ece), ("brier", brier_score), ("auroc", auroc)):
            out[f"{key}_ci"] = bootstrap_ci(fn, p, y, n_boot=n_boot, seed=seed, groups=groups)
        intervals = bin_gap_intervals(p, y, groups, n_bins=n_bins, n_boot=n_boot, seed=seed)
        table.update((k, v) for k, v in intervals.items() if k != "gap")
    return out


# ----------------------------------------------------------------------------- crossing points


def mahalanobis_sq(x, mean, cov) -> np.ndarray:
    """Squared Mahalanobis distances (N,) of points ``x`` (N, 2) from Gaussians (mean, cov).

    ``mean`` is (N, 2) or (2,), ``cov`` (N, 2, 2) or (2, 2), symmetric PSD. Where ``cov`` is
    singular (a zero pivot of its semi-definite Cholesky factor, as in the core) the result
    is 0 if ``x == mean`` exactly and ``inf`` otherwise -- no NaN and no warning.
    """
    x, mean, _, chol = _check_crossing(x, mean, cov)
    d = x - mean
    l00, l10, l11 = chol[:, 0, 0], chol[:, 1, 0], chol[:, 1, 1]
    regular = (l00 > 0.0) & (l11 > 0.0)
    z0 = d[:, 0] / np.where(regular, l00, 1.0)
    z1 = (d[:, 1] - l10 * z0) / np.where(regular, l11, 1.0)
    at_mean = np.all(d == 0.0, axis=1)
    singular = np.where(at_mean, 0.0, np.inf)
    return np.where(regular, z0 * z0 + z1 * z1, singular)


def expected_gaussian_coverage(level: float) -> float:
    """Probability that a 2-D Gaussian draw lies inside its ``level``-sigma ellipse:
    ``1 - exp(-level^2 / 2)`` (0.393 for 1, 0.865 for 2)."""
    level = check_positive(level, "level")
    return -math.expm1(-0.5 * level * level)


def ellipse_coverage(d2, levels=(1, 2)) -> dict:
    """Fraction of squared Mahalanobis distances ``d2`` with ``d2 <= level^2``, per level.

    ``d2`` is 1-D, non-negative, ``inf`` allowed (singular covariances). Returns
    ``{level: fraction}``; compare with :func:`expected_gaussian_coverage`.
    """
    d2 = np.asarray(d2, dtype=np.float64)
    if d2.ndim != 1 or d2.size == 0:
        raise ValueError(f"d2 must be a non-empty 1-D array; got shape {d2.shape}")
    if np.any(np.isnan(d2)) or np.any(d2 < 0.0):
        raise ValueError("d2 must hold squared distances >= 0 (inf allowed, NaN not)")
    try:
        levels = tuple(levels)
    except TypeError:
        raise ValueError(f"levels must be a sequence of positive numbers; got {levels!r}") \
            from None
    if not levels:
        raise ValueError("levels must name at least one sigma level")
    for k in levels:
        check_positive(k, "levels")
    return {k: float(np.mean(d2 <= float(k) ** 2)) for k in levels}


def gaussian_nll(x, mean, cov, cov_floor: float = 1e-6) -> np.ndarray:
    """Negative log-likelihood (nats, (N,)) of ``x`` under ``N(mean, cov + cov_floor^2 I)``.

    ``cov_floor`` (> 0, metres) is a standard-deviation floor: its square is added to both
    variances, so a zero covariance gives a finite, large NLL. The determinant and the
    quadratic form are expanded in the floor (``det(P + f^2 I) = det P + f^2 tr P + f^4``)
    so that a singular ``P`` does not lose the floor to cancellation.
    """
    x, mean, cov, _ = _check_crossing(x, mean, cov)
    f2 = check_positive(cov_floor, "cov_floor") ** 2
    d = x - mean
    a, b, c = cov[:, 0, 0], cov[:, 0, 1], cov[:, 1, 1]
    det = np.maximum(a * c - b * b, 0.0) + f2 * (a + c) + f2 * f2
    # d^T adj(P) d >= 0 for PSD P; clip the round-off of a singular P
    quad = np.maximum(c * d[:, 0] ** 2 - 2.0 * b * d[:, 0] * d[:, 1] + a * d[:, 1] ** 2, 0.0)
    quad = (quad + f2 * np.sum(d * d, axis=1)) / det
    return 0.5 * quad + 0.5 * np.log(det) + math.log(2.0 * math.pi)


def summarize_crossing(x, mean, cov, cov_floor: float = 1e-6, groups=None, *,
                       n_boot: int = 200, seed: int = 0) -> dict:
    """Crossing-point metrics of one method.

    Returns ``n``, ``coverage_1sigma``, ``coverage_2sigma`` (with their Gaussian targets
    ``expected_1sigma``, ``expected_2sigma``), ``median_d2`` and ``mean_nll``; with
    ``groups`` (one episode id per point) also ``coverage_1sigma_ci``,
    ``coverage_2sigma_ci`` and ``mean_nll_ci``, 95 % episode-bootstrap intervals on the
    resamples of :func:`bootstrap_ci` (``n_boot``, ``seed``).
    """
    d2 = mahalanobis_sq(x, mean, cov)
    cov_k = ellipse_coverage(d2, (1, 2))
    nll = gaussian_nll(x, mean, cov, cov_floor)
    out = {
        "n": int(d2.size),
        "coverage_1sigma": cov_k[1],
        "coverage_2sigma": cov_k[2],
        "expected_1sigma": expected_gaussian_coverage(1.0),
        "expected_2sigma": expected_gaussian_coverage(2.0),
        "median_d2": float(np.median(d2)),
        "mean_nll": float(np.mean(nll)),
    }
    if groups is not None:
        n_boot = check_int(n_boot, "n_boot", 1)
        seed = check_int(seed, "seed", 0)
        gid = _group_index(groups, d2.size)
        n_groups = int(gid.max()) + 1
        # every metric here is a mean over points: per resample, drawn sums / drawn counts
        sums = _group_sums(gid, n_groups, np.ones_like(d2), (d2 <= 1.0).astype(float),
                           (d2 <= 4.0).astype(float), nll)
        tot = _group_draws(n_groups, n_boot, seed).astype(np.float64) @ sums
        for j, key in enumerate(("coverage_1sigma", "coverage_2sigma", "mean_nll"), 1):
            out[f"{key}_ci"] = list(_percentile_interval(tot[:, j] / tot[:, 0], 0.95))
    return out


def speed_scores(v_hat, var_v, v_true) -> dict:
    """How honest a tracked speed is: the std of its z-score ``(v_hat - v) / sd`` (1 for an
    honest variance) and its mean Gaussian NLL ``0.5 log(2 pi sd^2) + 0.5 z^2`` (a proper
    score: smallest for the right variance), over the given rows."""
    var = np.maximum(np.asarray(var_v, dtype=np.float64), 1e-12)
    err = np.asarray(v_hat, dtype=np.float64) - np.asarray(v_true, dtype=np.float64)
    if err.size == 0:
        return {"z_std": math.nan, "nll": math.nan, "n": 0}
    return {"z_std": float(np.std(err / np.sqrt(var))),
            "nll": float(np.mean(0.5 * np.log(2.0 * np.pi * var) + 0.5 * err * err / var)),
            "n": int(err.size)}
