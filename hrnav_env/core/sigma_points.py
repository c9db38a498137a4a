"""Sigma-point (unscented) transformation (paper Section 5, eq 37-42).

A Gaussian input ``N(m, P)`` of dimension ``n`` is represented by ``2n + 1`` weighted
points (eq 37): the mean and the mean plus/minus the columns of a matrix square root of
a scaled ``P`` (eq 38-39). Each point is pushed through the nonlinearity (eq 41) and the
output mean and covariance are the weighted sample moments of the images (eq 42).

Two point sets are offered:

* **Merwe scaled** (``alpha``, ``beta``, ``kappa``), ``lambda = alpha^2 (n + kappa) - n``:
  points ``m +- sqrt(n + lambda) L[:, i]`` with ``P = L L^T``; mean weights
  ``Wm_0 = lambda / (n + lambda)``, covariance weight ``Wc_0 = Wm_0 + 1 - alpha^2 + beta``,
  and ``W_i = 1 / (2 (n + lambda))`` for the other points. This is the set of
  Cao's MATLAB UKF that the paper used (ref. [25]) and of filterpy's
  ``MerweScaledSigmaPoints``.
* **Julier** (``kappa``): ``W_0 = kappa / (n + kappa)``, points
  ``m +- sqrt(n + kappa) L[:, i]``. With ``W_0`` as the free parameter this is exactly the
  paper's eq 38: ``n / (1 - W_0) = n + kappa``.

**Defaults.** ``alpha = 1e-3, beta = 2, kappa = 0``, as in the paper's simulations, so that
the published numbers are reproduced. Such a small ``alpha`` makes ``Wm_0 ~ -1/alpha^2 =
-1e6``; summing the weighted images directly (as filterpy does) then cancels
catastrophically -- about 6 digits lost in float64 and the answer lost in float32. The
transformation here accumulates *around the centre image* ``y_0``: with ``d_j = y_j - y_0``
and ``delta = sum_{j>0} W_j d_j``,

    mean = y_0 + delta
    cov  = sum_{j>0} W_j d_j d_j^T + (sum_j Wc_j - 2) delta delta^T

which is algebraically identical to eq 42 (it uses ``sum_j Wm_j = 1`` and ``Wc_j = Wm_j``
for ``j > 0``) but never forms the huge, nearly cancelling terms.

**Known inputs.** Inputs whose variance is exactly zero are not random: the point set is
built over the uncertain inputs only, so the paper's 2-input case (headings noisy,
positions known) uses 5 points and the 6-input case 13 (Section 5.7), with the weights of
the corresponding ``n``.

**Accepted parameters** (checked by :func:`sigma_weights`, so by every entry point: the
transformation, :func:`point_weights`, ``estimate_crossing``, the fuzzy sigma-point method,
the inverse and the Kalman filter). Each is a real number (not a bool), and

* the spread ``c = n + lambda`` (``alpha^2 (n + kappa)`` Merwe, ``n + kappa`` Julier) lies in
  ``[SPREAD_MIN, SPREAD_MAX] = [1e-8, 1e4]``: the points sit between ``1e-4`` and ``100``
  standard deviations from the mean. With ``kappa = 0`` this is ``alpha`` in
  ``[1e-4 / sqrt(n), 100 / sqrt(n)]``, so ``1e-4 <= alpha <= 40`` is accepted for every
  ``n <= 6``.
  *Why the lower end*: the centred sums recover the mean from ``delta = W sum_j d_j``
  with ``W = 1 / (2c)``; the images' rounding, ``eps |y|``, is amplified by ``1/c``. Measured
  against a 60-digit (mpmath) evaluation of the same transformation for the paper's
  scenario, the mean error is about ``eps |y| / c``: ``1e-9`` output standard deviations at
  ``alpha = 1e-3``, ``1e-6`` at ``1e-4``, ``1e-4`` at ``1e-5``, ``0.2`` at ``1e-7`` and
  several standard deviations (the mean 1 m off) at ``1e-8``; below ``alpha ~ 1e-8`` the
  weights themselves overflow the division. A heading noise 200 times smaller (1e-4 rad)
  costs another factor 200, so ``1e-4`` is where float64 stops being comfortably accurate.
  *Why the upper end*: nothing is inaccurate there (1e-9 at ``alpha = 1e8``), but points
  hundreds of standard deviations out describe no distribution, and without a bound
  ``alpha = 1e300`` overflowed to a math domain error;
* ``beta <= BETA_MAX = 1e3`` (2 is optimal for Gaussian inputs; larger values inflate the
  covariance along ``delta`` without bound);
* **the output covariance is positive semi-definite for every** ``fn``. With ``a_j = u . d_j``
  the centred form gives ``u^T cov u = W sum a_j^2 + g W^2 (sum a_j)^2`` with
  ``g = sum_j Wc_j - 2`` (``beta - alpha^2`` Merwe, ``-1`` Julier). By Cauchy-Schwarz
  ``(sum a_j)^2 <= 2n sum a_j^2``, with equality when all residuals agree (``y = x^2``), so it
  is non-negative for every set of images exactly when ``g >= -c / n``: for Merwe
  ``beta >= -alpha^2 kappa / n`` (``beta >= 0`` with ``kappa = 0``), for Julier ``kappa >= 0``
  (a non-negative centre weight). The condition is checked again with the weights as
  computed, because at small ``alpha`` their rounding (``eps / alpha^4`` in the margin) can
  cross it: ``beta = 0`` (the bound for ``kappa = 0``) is accepted for ``alpha >= 1e-3`` but
  not at ``1e-4``, where ``beta`` must exceed the bound by about ``1e-7``. On the bound
  itself a variance may fall below 0 by up to ``1e-4`` of its point terms (rounding).
  Parameters outside this (e.g. ``beta = -1e6``, which gave ``cov[0, 0] = -1.3``) are
  rejected rather than the result projected: a projected
  covariance would no longer be the transformation of eq 42, and the caller asked for
  weights that cannot give one.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np

from ._checks import as_covariance, as_vector, check_choice, check_finite, check_int, show

#: Default Merwe parameters (the paper's, Cao's UKF).
DEFAULT_ALPHA = 1e-3
DEFAULT_BETA = 2.0
DEFAULT_KAPPA = 0.0

SIGMA_KINDS = ("merwe", "julier")

#: Accepted range of the spread ``c = n + lambda`` (module docstring, "Accepted parameters").
SPREAD_MIN = 1e-8
SPREAD_MAX = 1e4
#: Largest accepted ``beta``.
BETA_MAX = 1e3
# the spread bounds are applied with this relative slack, so that alpha = 1e-4 at n = 1
# (c = 1e-8 up to one rounding) is inside
_SPREAD_SLACK = 1e-9
# A computed PSD margin 1 + g n / c down to -1e-4 counts as rounding of an exact 0: on the
# bound itself (Julier with kappa = 0; Merwe with beta = -alpha^2 kappa / n, e.g. the paper
# module's beta = 0 at alpha = 1e-3, margin +-7e-5 for n = 1..6) a variance can then fall
# below 0 by at most 1e-4 of its point terms. At alpha = 1e-4 the margin of beta = 0 is
# -0.5 to -1.6, which is rejected.
_PSD_MARGIN = 1e-4


def _check_params(kind, alpha, beta, kappa, n: int):
    """The parameters as ``(kind, alpha, beta, kappa)`` floats, or ``ValueError``.

    The rules are those of the module docstring; ``n >= 1`` is the number of uncertain inputs
    (the spread and the PSD condition depend on it).
    """
    kind = check_choice(kind, "kind", SIGMA_KINDS)
    alpha = check_finite(alpha, "alpha")
    beta = check_finite(beta, "beta")
    kappa = check_finite(kappa, "kappa")
    if kind == "merwe" and not alpha > 0.0:
        raise ValueError(f"alpha must be a finite number > 0; got {show(alpha)}")
    if not n + kappa > 0.0:
        raise ValueError(f"kappa must be finite with n + kappa > 0 (n = {n}); got {kappa!r}")
    c = alpha * alpha * (n + kappa) if kind == "merwe" else n + kappa
    lo, hi = SPREAD_MIN * (1.0 - _SPREAD_SLACK), SPREAD_MAX * (1.0 + _SPREAD_SLACK)
    if not lo <= c <= hi:
        expr = "alpha^2 (n + kappa)" if kind == "merwe" else "n + kappa"
        raise ValueError(
            f"alpha and kappa must give a sigma-point spread {expr} in [{SPREAD_MIN:g}, "
            f"{SPREAD_MAX:g}] (points 1e-4 to 100 standard deviations from the mean; with "
            f"kappa = 0: alpha in [1e-4, 100] / sqrt(n)); got {c:.3g} for alpha={alpha!r}, "
            f"kappa={kappa!r}, n={n}"
        )
    if kind == "merwe":
        if beta > BETA_MAX:
            raise ValueError(f"beta must be <= {BETA_MAX:g}; got {beta!r}")
        beta_min = -alpha * alpha * kappa / n + 0.0  # + 0.0: no "-0" in the message
        if beta < beta_min:
            raise ValueError(
                f"beta must be >= -alpha^2 kappa / n = {beta_min:g} (n = {n}) "
                f"so that the centre covariance weight cannot make the output covariance "
                f"indefinite; got {beta!r}"
            )
    elif kappa < 0.0:
        raise ValueError(
            f"kappa must be >= 0 for kind='julier': a negative centre weight kappa / (n + "
            f"kappa) can make the output covariance indefinite; got {kappa!r}"
        )
    return kind, alpha, beta, kappa


def sigma_weights(n: int, kind: str = "merwe", alpha: float = DEFAULT_ALPHA,
                  beta: float = DEFAULT_BETA, kappa: float = DEFAULT_KAPPA):
    """Spread ``c`` and weights of the ``2n + 1`` sigma points (eq 38-40).

    Returns ``(c, wm, wc)``: points are ``m +- sqrt(c) L[:, i]``; ``wm`` and ``wc`` are the
    mean and covariance weights (length ``2n + 1``, ``sum(wm) == 1``). ``n >= 1``; the
    accepted ``alpha``, ``beta``, ``kappa`` are listed in the module docstring (spread
    ``c`` in ``[1e-8, 1e4]``, ``beta <= 1e3``, and no parameters that can make the output
    covariance indefinite); others raise ``ValueError`` naming the parameter.
    """
    n = check_int(n, "n", 1)
    kind, alpha, beta, kappa = _check_params(kind, alpha, beta, kappa, n)
    if kind == "merwe":
        lam = alpha * alpha * (n + kappa) - n
        c = n + lam
        w0m = lam / c
        w0c = w0m + 1.0 - alpha * alpha + beta
    else:
        c = n + kappa
        w0m = w0c = kappa / c
    wm = np.full(2 * n + 1, 0.5 / c)
    wc = wm.copy()
    wm[0], wc[0] = w0m, w0c
    # the PSD condition 1 + g n / c >= 0 once more with the weights as computed: for small
    # alpha, c = n + lambda and sum(wc) carry rounding of relative size eps / alpha^2, which
    # moves the margin by ~eps / alpha^4 (at alpha = 1e-4 and beta = 0, the exact bound for
    # kappa = 0, a variance of y = x^2 came out at -0.5 times its terms)
    margin = 1.0 + (float(wc.sum()) - 2.0) * (2 * n) * float(wm[-1])
    if margin < -_PSD_MARGIN:
        raise ValueError(
            f"beta must exceed -alpha^2 kappa / n = {-alpha * alpha * kappa / n + 0.0:g} "
            f"(n = {n}) by more than the weights' rounding at alpha = {alpha!r} so that the "
            f"output covariance cannot be indefinite; got beta={beta!r}"
        )
    return c, wm, wc


def point_weights(n: int, kind: str = "merwe", alpha: float = DEFAULT_ALPHA,
                  beta: float = DEFAULT_BETA, kappa: float = DEFAULT_KAPPA):
    """``(c, w, wc_sum)`` as plain floats: spread, weight of every non-centre point and the
    sum of the covariance weights -- all the centred accumulation (module docstring) needs.

    Cached per parameter set (after the parameters are checked, so that a list or a bool
    never reaches the cache). ``n = 0`` (no uncertain input, no points besides the centre)
    gives ``(1.0, 0.0, 2.0)``, which makes every centred sum vanish; the parameters are
    still validated (as for ``n = 1``). Accepted parameters as in :func:`sigma_weights`.
    """
    n = check_int(n, "n", 0)
    return _point_weights(n, *_check_params(kind, alpha, beta, kappa, max(n, 1)))


@functools.lru_cache(maxsize=64)
def _point_weights(n: int, kind: str, alpha: float, beta: float, kappa: float):
    if n == 0:
        sigma_weights(1, kind, alpha, beta, kappa)  # all checks, as for n = 1
        return 1.0, 0.0, 2.0
    c, wm, wc = sigma_weights(n, kind, alpha, beta, kappa)
    return float(c), float(wm[-1]), float(wc.sum())


def sigma_points(mean, cov, kind: str = "merwe", alpha: float = DEFAULT_ALPHA,
                 beta: float = DEFAULT_BETA, kappa: float = DEFAULT_KAPPA):
    """Sigma points of ``N(mean, cov)`` over *all* ``n`` inputs (eq 37-39).

    ``mean`` (..., n), ``cov`` (..., n, n) symmetric PSD. Returns ``(points, wm, wc)`` with
    ``points`` of shape (..., 2n + 1, n): index 0 the mean, ``1..n`` the plus points,
    ``n+1..2n`` the minus points, in the order of filterpy's ``MerweScaledSigmaPoints``.
    """
    mean = as_vector(mean, "mean")
    n = mean.shape[-1]
    _, chol = as_covariance(cov, "cov", n, mean.shape[:-1])
    c, wm, wc = sigma_weights(n, kind, alpha, beta, kappa)
    return _points_from_chol(mean, chol, c), wm, wc


def _points_from_chol(mean: np.ndarray, chol: np.ndarray, c: float) -> np.ndarray:
    offsets = np.sqrt(c) * np.swapaxes(chol, -1, -2)  # rows are the scaled columns of L
    shape = np.broadcast_shapes(mean.shape[:-1], chol.shape[:-2])
    mean = np.broadcast_to(mean, (*shape, mean.shape[-1]))
    offsets = np.broadcast_to(offsets, (*shape, *offsets.shape[-2:]))
    return np.concatenate((mean[..., None, :], mean[..., None, :] + offsets,
                           mean[..., None, :] - offsets), axis=-2)


def moments_around_centre(images: np.ndarray, wm: np.ndarray, wc: np.ndarray):
    """Weighted mean and covariance of sigma-point images (eq 42), accumulated stably.

    ``images`` (..., 2n + 1, m) with the centre image first. Uses the centred form in
    the module docstring; the output covariance is symmetrised.
    """
    y0 = images[..., 0, :]
    d = images[..., 1:, :] - y0[..., None, :]
    w = wm[1:]
    delta = np.einsum("j,...jk->...k", w, d)
    cov = np.einsum("j,...jk,...jl->...kl", w, d, d)
    cov += (wc.sum() - 2.0) * delta[..., :, None] * delta[..., None, :]
    cov = 0.5 * (cov + np.swapaxes(cov, -1, -2))
    return y0 + delta, cov


def uncertain_mask(cov: np.ndarray) -> np.ndarray:
    """Inputs with non-zero variance, per problem: (..., n) bool."""
    return np.diagonal(cov, axis1=-2, axis2=-1) > 0.0


def unscented_transform(fn: Callable[[np.ndarray], np.ndarray], mean, cov, *,
                        kind: str = "merwe", alpha: float = DEFAULT_ALPHA,
                        beta: float = DEFAULT_BETA, kappa: float = DEFAULT_KAPPA,
                        _validated: tuple | None = None):
    """Mean and covariance of ``fn(x)`` for ``x ~ N(mean, cov)`` by sigma points (eq 37-42).

    ``fn`` maps (..., n) to (..., m) and must accept any leading batch shape. Inputs with
    zero variance are held at their mean and left out of the point set, so ``n`` in the
    weights is the number of uncertain inputs; problems in a batch with different sets
    of uncertain inputs are transformed group by group, so a batch gives exactly the
    results of a loop over its problems. The parameters are checked for the number of
    uncertain inputs they are used with (at least 1). Returns ``(mean_out, cov_out)``;
    ``cov_out`` is positive semi-definite for every ``fn`` because parameters that could
    make it indefinite are rejected (accepted ranges in the module docstring).
    """
    if _validated is None:
        mean = as_vector(mean, "mean")
        cov, chol = as_covariance(cov, "cov", mean.shape[-1], mean.shape[:-1])
    else:
        mean, cov, chol = _validated
    n = mean.shape[-1]
    shape = np.broadcast_shapes(mean.shape[:-1], cov.shape[:-2])
    mean = np.broadcast_to(mean, (*shape, n))
    cov = np.broadcast_to(cov, (*shape, n, n))
    chol = np.broadcast_to(chol, (*shape, n, n))
    mask = uncertain_mask(cov)
    if mask.size == 0:  # an empty batch: one (empty) group, parameters checked as for n = 1
        sigma_weights(1, kind, alpha, beta, kappa)
        return _transform_group(fn, mean, chol, np.zeros(n, dtype=bool), kind, alpha, beta,
                                kappa)
    if shape == () or bool(np.all(mask == mask.reshape(-1, n)[0])):
        return _transform_group(fn, mean, chol, mask.reshape(-1, n)[0], kind, alpha, beta, kappa)
    flat_mask = mask.reshape(-1, n)
    patterns, inverse = np.unique(flat_mask, axis=0, return_inverse=True)
    flat_mean = mean.reshape(-1, n)
    flat_chol = chol.reshape(-1, n, n)
    out_mean = out_cov = None
    for g, pattern in enumerate(patterns):
        idx = np.nonzero(inverse.ravel() == g)[0]
        m_g, c_g = _transform_group(fn, flat_mean[idx], flat_chol[idx], pattern, kind,
                                    alpha, beta, kappa)
        if out_mean is None:
            out_mean = np.empty((flat_mean.shape[0], m_g.shape[-1]))
            out_cov = np.empty((flat_mean.shape[0], m_g.shape[-1], m_g.shape[-1]))
        out_mean[idx], out_cov[idx] = m_g, c_g
    m = out_mean.shape[-1]
    return out_mean.reshape(*shape, m), out_cov.reshape(*shape, m, m)


def _transform_group(fn, mean, chol, pattern, kind, alpha, beta, kappa):
    active = np.nonzero(pattern)[0]
    k = active.size
    if k == 0:  # no points: the parameters are still checked, as for n = 1
        sigma_weights(1, kind, alpha, beta, kappa)
        y = fn(mean)
        return y, np.zeros((*y.shape, y.shape[-1]))
    c, wm, wc = sigma_weights(k, kind, alpha, beta, kappa)
    # rows of L for inactive inputs are zero (zero variance), so the active columns of the
    # full factor give the sigma directions in the full input space
    sub = chol[..., :, active]
    offsets = np.sqrt(c) * np.swapaxes(sub, -1, -2)  # (..., k, n)
    centre = mean[..., None, :]
    points = np.concatenate((centre, centre + offsets, centre - offsets), axis=-2)
    images = fn(points)
    return moments_around_centre(images, wm, wc)
