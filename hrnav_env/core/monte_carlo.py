"""Monte Carlo reference for the crossing-point distribution (the "measured" values of Section 6).

The paper checks its computed covariances (statistical linearization, eq 13-33; sigma points,
eq 37-42) against a "measured" covariance obtained by simulation: draw noisy inputs, intersect
the two paths for every draw, take the sample statistics (Tables 1-3). This module does that
for any batch of problems.

**Sampling.** Inputs ``x ~ N(mean, cov)`` in the 6-input order ``(phi_R, phi_H, x_R, y_R, x_H,
y_H)`` are drawn as ``x = mean + L z`` with ``z`` standard normal and ``L`` the semi-definite
Cholesky factor of ``cov`` (:func:`hrnav_env.core._checks.psd_cholesky`): an input with zero
variance has a zero row in ``L`` and stays *exactly* at its mean, so the paper's 2-input case
is ``cov`` with a zero position block. Each draw is intersected with
:func:`hrnav_env.core.geometry.crossing_point` (direction-vector form, finite for every
heading; a near-parallel draw lands far away and is flagged invalid).

**Common random numbers.** All problems of one call use the *same* ``n_samples`` standard-normal
draws ``z`` (one ``(n_samples, 6)`` array from the seeded generator). Hence a batch gives the
results of calling the function on each problem separately with the same seed (to float64
round-off: the draws of a chunk of problems are transformed by one matrix product), results do
not depend on ``chunk_size`` beyond round-off, and differences between problems (e.g. along a
trajectory) are not swamped by sampling noise. The price: the errors of different problems in
one call are correlated; use different seeds for independent replicates.

**Memory.** The draws ``z`` take ``48 * n_samples`` bytes. Problems are processed in chunks of
``max(1, chunk_size // n_samples)`` problems, and inside a chunk the samples in blocks of at most
``chunk_size`` (problem, sample) pairs, so the sampling temporaries stay around
``150 * chunk_size`` bytes (~40 MB at the default ``2**18``; measured peak 48 MB for 40 problems
of 1e5 samples). The crossing points of the problems of the current chunk are kept (16 bytes
per sample) because the robust estimates need medians of the whole sample, and the medians
need a few temporaries of the same size. Memory therefore does not grow with the number of
problems; a single problem with ``n_samples > chunk_size`` needs about 120 bytes per sample
(measured 240 MB at 2e6 samples).

**Heavy tails, and which estimate to trust.** The crossing is a ratio with ``sin(phi_H - phi_R)``
in the denominator. With Gaussian headings the density of that denominator at 0 is positive, so
the crossing has Cauchy-like tails, ``P(|x_c| > r) ~ 1/r``: its mean and variance do not exist
in theory. In practice the tail is only *sampled* when near-parallel headings are not
astronomically rare. :attr:`MonteCarloResult.parallel_margin` is the distance of the mean
crossing angle ``phi_H - phi_R`` from parallel (0 or pi, whichever is nearer) in standard
deviations of ``phi_H - phi_R``:

* margin >~ 8 (the paper's scenario at 0.02 rad has ~43): with any feasible number of samples
  no draw comes near parallel, the sample behaves like a light-tailed one and the plain mean
  and covariance (with their standard errors) are meaningful -- this is what the paper's
  "measured" values are;
* margin <~ 5 (e.g. 0.3 rad heading noise: ~3): near-parallel draws occur, single draws land
  hundreds of metres away and the plain mean and covariance are dominated by the few most
  extreme draws; they change wildly with the seed and do not converge as ``n_samples`` grows,
  and their "standard errors" are meaningless. Use the robust estimates.

**Robust estimates** (``robust=True``), per problem, over the same samples as the plain ones:

* location: the coordinate-wise sample median;
* scale: ``1.4826 * MAD`` per axis, ``MAD = median |x - median x|``; for a Gaussian sample this
  is a consistent estimate of the standard deviation; in general it is the standard deviation of
  the Gaussian whose central 50 % interval has the same half-width;
* correlation: the Gnanadesikan-Kettenring identity on the robustly standardised coordinates
  ``u = (x_c - med_x) / s_x``, ``v = (y_c - med_y) / s_y``:
  ``rho = (s(u + v)^2 - s(u - v)^2) / (s(u + v)^2 + s(u - v)^2)``, with ``s`` the MAD scale
  again (it follows from ``Var(u +- v) = 2 +- 2 rho`` for unit variances); always in [-1, 1];
* covariance: ``[[s_x^2, rho s_x s_y], [rho s_x s_y, s_y^2]]`` (positive semi-definite).

These are consistent for a Gaussian sample (so they agree with the plain ones within sampling
error when the crossing is close to Gaussian) and describe the *core* of a heavy-tailed one --
the quantity that the linearization and the sigma-point transformation approximate -- with a
50 % breakdown point, so they are stable across seeds where the plain ones explode. Their
reported standard errors are Gaussian-reference values (``sqrt(pi/2) s / sqrt(N)`` for the
median, ``1.1664 s / sqrt(N)`` for the MAD scale, the asymptotic values at the normal model).

``valid_only=True`` restricts every statistic to the draws whose crossing is valid (not parallel,
ahead of both agents); the default uses all draws, like the paper.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from ._checks import as_covariance, as_vector, check_bool, check_crossing_scale, check_int
from .geometry import PARALLEL_TOL, _check_tol, _crossing_unchecked
from .linearization import cov_from_std_rho, std_and_rho

#: MAD -> standard deviation factor for the normal distribution, 1 / Phi^-1(3/4).
MAD_TO_STD = 1.482602218505602
#: Asymptotic standard error factors at the normal model (times s / sqrt(N)).
MEDIAN_SE_FACTOR = math.sqrt(math.pi / 2.0)
MAD_STD_SE_FACTOR = 1.1664
#: Default number of (problem, sample) pairs processed at once.
DEFAULT_CHUNK_SIZE = 2**18
#: Largest accepted ``n_samples`` and ``chunk_size`` (the draws take 48 bytes per sample).
MAX_SAMPLES = 10**8


@dataclass(frozen=True)
class MonteCarloResult:
    """Sample statistics of the crossing point over Monte Carlo draws of the inputs.

    Shapes are for a batch ``...`` of problems (none for a single problem). All plain and robust
    statistics are over the ``n_used`` draws (all draws, or the valid ones if ``valid_only``);
    where ``n_used < 2`` they are NaN.

    Attributes
    ----------
    mean : ndarray (..., 2)
        Sample mean of the crossing points.
    cov : ndarray (..., 2, 2)
        Sample covariance (``ddof = 1``).
    std : ndarray (..., 2)
        ``sqrt(diag(cov))``.
    rho : ndarray (...)
        Sample correlation coefficient (0 where a std is 0).
    mean_se : ndarray (..., 2)
        Standard error of ``mean``: ``std / sqrt(n_used)``.
    cov_se : ndarray (..., 2, 2)
        Standard error of each entry of ``cov`` from the fourth central moments,
        ``sqrt((E[d_a^2 d_b^2] - cov_ab^2) / n_used)`` (asymptotic, distribution-free).
    std_se : ndarray (..., 2)
        Standard error of ``std`` by the delta method, ``cov_se_aa / (2 std_a)``.
    valid_fraction : ndarray (...)
        Fraction of all ``n_samples`` draws with a valid crossing.
    n_used : ndarray of int (...)
        Number of draws the statistics are over.
    n_samples : int
        Number of draws per problem.
    parallel_margin : ndarray (...)
        Distance of the mean ``phi_H - phi_R`` from parallel (0 or pi) in standard deviations
        of ``phi_H - phi_R`` (inf if that std is 0); see the module docstring.
    robust_location, robust_std, robust_rho, robust_cov, robust_location_se, robust_std_se
        Median, ``1.4826 * MAD`` scales, Gnanadesikan-Kettenring correlation, the covariance
        built from them, and Gaussian-reference standard errors of location and scale;
        ``None`` unless ``robust=True``.
    valid_only : bool
        Whether the statistics are conditioned on valid crossings.
    """

    mean: np.ndarray
    cov: np.ndarray
    std: np.ndarray
    rho: np.ndarray
    mean_se: np.ndarray
    cov_se: np.ndarray
    std_se: np.ndarray
    valid_fraction: np.ndarray
    n_used: np.ndarray
    n_samples: int
    parallel_margin: np.ndarray
    valid_only: bool
    robust_location: np.ndarray | None = None
    robust_std: np.ndarray | None = None
    robust_rho: np.ndarray | None = None
    robust_cov: np.ndarray | None = None
    robust_location_se: np.ndarray | None = None
    robust_std_se: np.ndarray | None = None


# ----------------------------------------------------------------------------- estimators


def sample_moments(points, mask=None):
    """Plain sample statistics of samples ``points (..., N, 2)``, optionally of ``mask (..., N)``.

    Returns ``(mean (..., 2), cov (..., 2, 2), cov_se (..., 2, 2), n (...))`` with the
    ``ddof = 1`` covariance and the fourth-moment standard errors of :class:`MonteCarloResult`;
    NaN where fewer than 2 samples are used.
    """
    points = np.asarray(points, dtype=np.float64)
    if mask is None:
        n = np.full(points.shape[:-2], points.shape[-2], dtype=np.int64)
        mu = points.mean(axis=-2)
        d = points - mu[..., None, :]
    else:
        w = np.asarray(mask, dtype=bool)
        n = w.sum(axis=-1)
        wf = w.astype(np.float64)[..., None]
        with np.errstate(invalid="ignore", divide="ignore"):
            mu = (points * wf).sum(axis=-2) / n[..., None]
        d = (points - mu[..., None, :]) * wf
    nf = n.astype(np.float64)[..., None, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        m2 = np.matmul(np.swapaxes(d, -1, -2), d)
        cov = m2 / (nf - 1.0)
        d2 = d * d
        m22 = np.matmul(np.swapaxes(d2, -1, -2), d2) / nf
        c_b = m2 / nf
        cov_se = np.sqrt(np.maximum(m22 - c_b * c_b, 0.0) / nf)
    small = n < 2
    if np.any(small):
        mu = np.where(small[..., None], np.nan, mu)
        cov = np.where(small[..., None, None], np.nan, cov)
        cov_se = np.where(small[..., None, None], np.nan, cov_se)
    return mu, 0.5 * (cov + np.swapaxes(cov, -1, -2)), cov_se, n


def _mad_scale(a: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """``1.4826 * median |a - centre|`` along the last axis."""
    return MAD_TO_STD * np.median(np.abs(a - centre[..., None]), axis=-1)


def _robust_full(px: np.ndarray, py: np.ndarray):
    """Robust location, scales and correlation of samples along the last axis."""
    mx = np.median(px, axis=-1)
    my = np.median(py, axis=-1)
    sx = _mad_scale(px, mx)
    sy = _mad_scale(py, my)
    ok = (sx > 0.0) & (sy > 0.0)
    u = (px - mx[..., None]) / np.where(ok, sx, 1.0)[..., None]
    v = (py - my[..., None]) / np.where(ok, sy, 1.0)[..., None]
    a = u + v
    b = u - v
    sa = _mad_scale(a, np.median(a, axis=-1))
    sb = _mad_scale(b, np.median(b, axis=-1))
    den = sa * sa + sb * sb
    good = ok & (den > 0.0)
    rho = np.where(good, (sa * sa - sb * sb) / np.where(good, den, 1.0), 0.0)
    return np.stack((mx, my), axis=-1), np.stack((sx, sy), axis=-1), np.clip(rho, -1.0, 1.0)


def robust_moments(points, mask=None):
    """Robust location, scale and correlation of samples ``points (..., N, 2)``.

    Coordinate-wise median, ``1.4826 * MAD`` per axis and the Gnanadesikan-Kettenring
    correlation of the robustly standardised coordinates (definitions in the module
    docstring), over all samples or those with ``mask (..., N)`` true. Returns
    ``(location (..., 2), std (..., 2), rho (...), cov (..., 2, 2), n (...))``; NaN where
    fewer than 2 samples are used.
    """
    points = np.asarray(points, dtype=np.float64)
    batch = points.shape[:-2]
    if mask is None:
        loc, std, rho = _robust_full(points[..., 0], points[..., 1])
        n = np.full(batch, points.shape[-2], dtype=np.int64)
    else:
        mask = np.broadcast_to(np.asarray(mask, dtype=bool), points.shape[:-1])
        flat_p = points.reshape(-1, *points.shape[-2:])
        flat_m = mask.reshape(-1, points.shape[-2])
        loc = np.full((flat_p.shape[0], 2), np.nan)
        std = np.full((flat_p.shape[0], 2), np.nan)
        rho = np.full(flat_p.shape[0], np.nan)
        for i in range(flat_p.shape[0]):
            sel = flat_p[i][flat_m[i]]
            if sel.shape[0] >= 2:
                loc[i], std[i], rho[i] = _robust_full(sel[:, 0], sel[:, 1])
        loc, std, rho = loc.reshape(*batch, 2), std.reshape(*batch, 2), rho.reshape(batch)
        n = flat_m.sum(axis=-1).reshape(batch)
    small = n < 2
    if np.any(small):
        loc = np.where(small[..., None], np.nan, loc)
        std = np.where(small[..., None], np.nan, std)
        rho = np.where(small, np.nan, rho)
    return loc, std, rho, cov_from_std_rho(std, rho), n


# ----------------------------------------------------------------------------- driver


def _make_rng(seed) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None:
        return np.random.default_rng()
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ValueError(
            f"seed must be a non-negative integer, a numpy Generator or None; got {seed!r}"
        )
    return np.random.default_rng(int(seed))


def parallel_margin(mean: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Distance of ``phi_H - phi_R`` from parallel (0 or pi) in its standard deviations (...)."""
    delta = mean[..., 1] - mean[..., 0]
    var = cov[..., 0, 0] + cov[..., 1, 1] - 2.0 * cov[..., 0, 1]
    r = np.mod(delta, np.pi)
    dist = np.minimum(r, np.pi - r)
    sd = np.sqrt(np.maximum(var, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(sd > 0.0, dist / np.where(sd > 0.0, sd, 1.0), np.inf)
    return out


def _squeeze(arr, shape, tail=()):
    out = np.asarray(arr).reshape((*shape, *tail))
    return out[()] if out.ndim == 0 else out


def monte_carlo_crossing(mean, cov, n_samples: int = 100_000, *, seed=0, robust: bool = True,
                         valid_only: bool = False, parallel_tol: float = PARALLEL_TOL,
                         chunk_size: int = DEFAULT_CHUNK_SIZE) -> MonteCarloResult:
    """Monte Carlo statistics of the crossing point for ``x ~ N(mean, cov)`` (Section 6 "measured").

    Parameters
    ----------
    mean : array_like (..., 6)
        Input means ``(phi_R, phi_H, x_R, y_R, x_H, y_H)``; leading axes are a batch.
    cov : array_like (..., 6, 6)
        Input covariances, symmetric PSD (zero-variance inputs stay fixed).
    n_samples : int
        Draws per problem, in ``[2, MAX_SAMPLES]`` (1e8: the common draws alone take
        ``48 * n_samples`` bytes, 4.8 GB at the limit).
    seed : int >= 0, numpy Generator or None
        Same integer seed -> identical numbers. A Generator is used (and advanced) as is;
        ``None`` takes fresh OS entropy (not reproducible).
    robust : bool
        Also compute the robust estimates (medians; costs about as much as the sampling).
    valid_only : bool
        Condition all statistics on draws with a valid crossing.
    parallel_tol : float
        ``|sin(phi_H - phi_R)|`` below which a draw counts as parallel (invalid), in (0, 1).
    chunk_size : int
        Maximum number of (problem, sample) pairs processed at once, in
        ``[1, MAX_SAMPLES]`` (memory bound).

    Returns
    -------
    MonteCarloResult
        Plain statistics with standard errors, valid fraction, parallel margin and (if
        ``robust``) the robust estimates; see the module docstring for when each holds.
    """
    mean = as_vector(mean, "mean", 6)
    cov, chol = as_covariance(cov, "cov", 6, mean.shape[:-1])
    check_crossing_scale(mean, cov)
    n = check_int(n_samples, "n_samples", 2, MAX_SAMPLES)
    chunk = check_int(chunk_size, "chunk_size", 1, MAX_SAMPLES)
    tol = _check_tol(parallel_tol)
    check_bool(robust, "robust")
    check_bool(valid_only, "valid_only")
    rng = _make_rng(seed)

    shape = np.broadcast_shapes(mean.shape[:-1], cov.shape[:-2])
    mean_f = np.broadcast_to(mean, (*shape, 6)).reshape(-1, 6)
    cov_f = np.broadcast_to(cov, (*shape, 6, 6)).reshape(-1, 6, 6)
    chol_t = np.swapaxes(np.broadcast_to(chol, (*shape, 6, 6)).reshape(-1, 6, 6), -1, -2)
    n_prob = mean_f.shape[0]
    # columns 6p..6p+5 hold L_p^T, so z @ lcat stacks L_p z for every problem p
    lcat = np.ascontiguousarray(np.swapaxes(chol_t, 0, 1).reshape(6, 6 * n_prob))

    z = rng.standard_normal((n, 6))  # common random numbers for every problem

    out_mean = np.empty((n_prob, 2))
    out_cov = np.empty((n_prob, 2, 2))
    out_cov_se = np.empty((n_prob, 2, 2))
    out_n = np.empty(n_prob, dtype=np.int64)
    out_valid = np.empty(n_prob)
    if robust:
        r_loc = np.empty((n_prob, 2))
        r_std = np.empty((n_prob, 2))
        r_rho = np.empty(n_prob)
        r_cov = np.empty((n_prob, 2, 2))

    per_chunk = max(1, chunk // n)
    block = max(1, chunk // per_chunk)
    for p0 in range(0, n_prob, per_chunk):
        p1 = min(n_prob, p0 + per_chunk)
        m = p1 - p0
        pts = np.empty((m, n, 2))
        val = np.empty((m, n), dtype=bool)
        for s0 in range(0, n, block):
            s1 = min(n, s0 + block)
            # x[s, p, :] = mean_p + L_p z_s for all problems of the chunk in one product
            x = (z[s0:s1] @ lcat[:, 6 * p0:6 * p1]).reshape(s1 - s0, m, 6)
            x += mean_f[p0:p1]
            cr = _crossing_unchecked(x, tol)
            pts[:, s0:s1] = np.swapaxes(cr.point, 0, 1)
            val[:, s0:s1] = cr.valid.T
        mask = val if valid_only else None
        mu, c, c_se, cnt = sample_moments(pts, mask)
        out_mean[p0:p1], out_cov[p0:p1], out_cov_se[p0:p1], out_n[p0:p1] = mu, c, c_se, cnt
        out_valid[p0:p1] = val.mean(axis=-1)
        if robust:
            loc, std, rho, rc, _ = robust_moments(pts, mask)
            r_loc[p0:p1], r_std[p0:p1], r_rho[p0:p1], r_cov[p0:p1] = loc, std, rho, rc
        del pts, val

    nf = out_n.astype(np.float64)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        std, rho = std_and_rho(out_cov)  # NaN std (n_used < 2) propagates; rho made NaN too
        rho = np.where(np.isnan(std[:, 0] * std[:, 1]), np.nan, rho)
        mean_se = std / np.sqrt(nf)
        se_diag = np.diagonal(out_cov_se, axis1=-2, axis2=-1)
        std_se = np.where(std > 0.0, se_diag / (2.0 * np.where(std > 0.0, std, 1.0)), 0.0)
        std_se = np.where(np.isnan(std), np.nan, std_se)
    margin = parallel_margin(mean_f, cov_f)

    robust_fields = {}
    if robust:
        with np.errstate(invalid="ignore", divide="ignore"):
            sq = np.sqrt(nf)
            robust_fields = dict(
                robust_location=_squeeze(r_loc, shape, (2,)),
                robust_std=_squeeze(r_std, shape, (2,)),
                robust_rho=_squeeze(r_rho, shape),
                robust_cov=_squeeze(r_cov, shape, (2, 2)),
                robust_location_se=_squeeze(MEDIAN_SE_FACTOR * r_std / sq, shape, (2,)),
                robust_std_se=_squeeze(MAD_STD_SE_FACTOR * r_std / sq, shape, (2,)),
            )
    return MonteCarloResult(
        mean=_squeeze(out_mean, shape, (2,)),
        cov=_squeeze(out_cov, shape, (2, 2)),
        std=_squeeze(std, shape, (2,)),
        rho=_squeeze(rho, shape),
        mean_se=_squeeze(mean_se, shape, (2,)),
        cov_se=_squeeze(out_cov_se, shape, (2, 2)),
        std_se=_squeeze(std_se, shape, (2,)),
        valid_fraction=_squeeze(out_valid, shape),
        n_used=_squeeze(out_n, shape),
        n_samples=n,
        parallel_margin=_squeeze(margin, shape),
        valid_only=bool(valid_only),
        **robust_fields,
    )
