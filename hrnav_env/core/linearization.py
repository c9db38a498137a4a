"""Statistical linearization of the crossing point (paper Section 4, eq 13-33).

Around the mean input the crossing map is replaced by its tangent, ``e_z = J~ e_x``
(eq 13), so a Gaussian input ``N(m, S_x)`` maps to a Gaussian output with mean
``x_c(m)`` and covariance ``P = J~ S_x J~^T``.

The paper derives the same output by inverting ``J~`` and matching the exponent of the
output density (eq 16-24 for two inputs, eq 29-33 for six), which yields the correlation
coefficient and the two standard deviations through the quantities ``A, B, C``
(``A, C, D`` for six inputs). :func:`paper_abc` and :func:`output_from_abc` reproduce
that route; for an invertible ``J~`` and a diagonal ``S_x`` it agrees with ``J~ S_x
J~^T`` exactly (a test checks this). The covariance form is used in practice because
it needs no inverse: it stays finite and PSD for a singular ``J~`` and for any full
(correlated) input covariance, and it covers the 2-input case (positions known: zero
rows in ``S_x``) and the 6-input case in one expression.
"""

from __future__ import annotations

import numpy as np

from ._checks import as_covariance, as_vector, check_crossing_scale
from .geometry import PARALLEL_TOL, _check_tol, _crossing_unchecked, _jacobian_unchecked


def linearize(mean, cov, *, parallel_tol: float = PARALLEL_TOL):
    """Output mean and covariance by statistical linearization (eq 13-24, 29-33).

    ``mean`` (..., 6) in the order ``(phi_R, phi_H, x_R, y_R, x_H, y_H)``, ``cov``
    (..., 6, 6) symmetric PSD. Returns ``(x_c (..., 2), P (..., 2, 2))``.
    """
    mean = as_vector(mean, "mean", 6)
    cov, _ = as_covariance(cov, "cov", 6, mean.shape[:-1])
    check_crossing_scale(mean, cov)
    tol = _check_tol(parallel_tol)
    crossing = _crossing_unchecked(mean, tol)
    return crossing.point, propagate(_jacobian_unchecked(mean, tol), cov)


def propagate(jac: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """``J S J^T`` restricted to the inputs that carry variance anywhere in the batch.

    Zero-variance inputs contribute nothing, so skipping them is exact; it makes the
    2-input case (4 of 6 inputs known) cost a 2x2 product instead of a 6x6 one.
    """
    active = np.nonzero(np.any(np.diagonal(cov, axis1=-2, axis2=-1) > 0.0,
                               axis=tuple(range(cov.ndim - 2))))[0]
    if active.size == 0:
        return np.zeros((*np.broadcast_shapes(jac.shape[:-2], cov.shape[:-2]), 2, 2))
    j = jac[..., :, active]
    s = cov[..., active[:, None], active[None, :]]
    out = np.einsum("...ai,...ij,...bj->...ab", j, s, j)
    return 0.5 * (out + np.swapaxes(out, -1, -2))


def std_and_rho(cov: np.ndarray):
    """Standard deviations ``(..., 2)`` and correlation coefficient ``(...)`` of a 2x2 cov.

    ``rho`` is 0 where a standard deviation is 0 (a degenerate, not an undefined, case).
    """
    var = np.diagonal(cov, axis1=-2, axis2=-1)
    std = np.sqrt(np.maximum(var, 0.0))
    den = std[..., 0] * std[..., 1]
    rho = np.where(den > 0.0, cov[..., 0, 1] / np.where(den > 0.0, den, 1.0), 0.0)
    return std, np.clip(rho, -1.0, 1.0)


def cov_from_std_rho(std: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """The 2x2 covariance ``[[s1^2, rho s1 s2], [rho s1 s2, s2^2]]`` (..., 2, 2), the inverse
    of :func:`std_and_rho`; PSD whenever ``|rho| <= 1``."""
    s1, s2 = std[..., 0], std[..., 1]
    off = rho * s1 * s2
    return np.stack((np.stack((s1 * s1, off), axis=-1), np.stack((off, s2 * s2), axis=-1)),
                    axis=-2)


def paper_abc(jac_inv: np.ndarray, input_var: np.ndarray):
    """The paper's exponent coefficients ``A, B, C`` (eq 22; eq 33 for six inputs).

    ``jac_inv`` is the inverse Jacobian ``J = J~^{-1}`` (..., 2, 2) of eq 16-17 and
    ``input_var`` the diagonal input variances (..., 2). With two inputs:
    ``A = J11^2/s1^2 + J21^2/s2^2``, ``B = J12^2/s1^2 + J22^2/s2^2``,
    ``C = J11 J12/s1^2 + J21 J22/s2^2``.
    """
    w = 1.0 / np.asarray(input_var, dtype=np.float64)
    a = np.sum(w * jac_inv[..., :, 0] ** 2, axis=-1)
    b = np.sum(w * jac_inv[..., :, 1] ** 2, axis=-1)
    c = np.sum(w * jac_inv[..., :, 0] * jac_inv[..., :, 1], axis=-1)
    return a, b, c


def output_from_abc(a, b, c):
    """Output stds and correlation from ``A, B, C`` (eq 24; eq 32 with ``D = B``).

    ``rho = -C / sqrt(A B)``, ``1/s_z1^2 = A - C^2/B``, ``1/s_z2^2 = B - C^2/A``.
    Returns ``(std (..., 2), rho)``.
    """
    rho = -c / np.sqrt(a * b)
    s1 = 1.0 / np.sqrt(a - c * c / b)
    s2 = 1.0 / np.sqrt(b - c * c / a)
    return np.stack((s1, s2), axis=-1), rho
