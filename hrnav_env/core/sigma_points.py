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
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np

from ._checks import as_covariance, as_vector, check_choice

#: Default Merwe parameters (the paper's, Cao's UKF).
DEFAULT_ALPHA = 1e-3
DEFAULT_BETA = 2.0
DEFAULT_KAPPA = 0.0

SIGMA_KINDS = ("merwe", "julier")


def _check_params(kind: str, alpha: float, beta: float, kappa: float, n: int):
    check_choice(kind, "kind", SIGMA_KINDS)
    if kind == "merwe" and not (np.isfinite(alpha) and alpha > 0.0):
        raise ValueError(f"alpha must be a finite number > 0; got {alpha!r}")
    if not np.isfinite(beta):
        raise ValueError(f"beta must be finite; got {beta!r}")
    if not np.isfinite(kappa) or n + kappa <= 0.0:
        raise ValueError(f"kappa must be finite with n + kappa > 0 (n = {n}); got {kappa!r}")


def sigma_weights(n: int, kind: str = "merwe", alpha: float = DEFAULT_ALPHA,
                  beta: float = DEFAULT_BETA, kappa: float = DEFAULT_KAPPA):
    """Spread ``c`` and weights of the ``2n + 1`` sigma points (eq 38-40).

    Returns ``(c, wm, wc)``: points are ``m +- sqrt(c) L[:, i]``; ``wm`` and ``wc`` are the
    mean and covariance weights (length ``2n + 1``, ``sum(wm) == 1``).
    """
    _check_params(kind, alpha, beta, kappa, n)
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
    return c, wm, wc


@functools.lru_cache(maxsize=64)
def point_weights(n: int, kind: str = "merwe", alpha: float = DEFAULT_ALPHA,
                  beta: float = DEFAULT_BETA, kappa: float = DEFAULT_KAPPA):
    """``(c, w, wc_sum)`` as plain floats: spread, weight of every non-centre point and the
    sum of the covariance weights -- all the centred accumulation (module docstring) needs.

    Cached per parameter set. ``n = 0`` (no uncertain input, no points besides the centre)
    gives ``(1.0, 0.0, 2.0)``, which makes every centred sum vanish; the parameters are
    still validated.
    """
    if n == 0:
        sigma_weights(1, kind, alpha, beta, kappa)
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
    results of a loop over its problems. Returns ``(mean_out, cov_out)``.
    """
    if _validated is None:
        mean = as_vector(mean, "mean")
        cov, chol = as_covariance(cov, "cov", mean.shape[-1], mean.shape[:-1])
    else:
        mean, cov, chol = _validated
    n = mean.shape[-1]
    _check_params(kind, alpha, beta, kappa, n)
    shape = np.broadcast_shapes(mean.shape[:-1], cov.shape[:-2])
    mean = np.broadcast_to(mean, (*shape, n))
    cov = np.broadcast_to(cov, (*shape, n, n))
    chol = np.broadcast_to(chol, (*shape, n, n))
    mask = uncertain_mask(cov)
    if mask.size == 0:  # an empty batch: one (empty) group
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
    if k == 0:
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
