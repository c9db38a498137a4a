"""Input validation shared by the core: shapes, finiteness, symmetric PSD covariances.

Every public function of :mod:`hrnav_env.core` validates its inputs here so that bad input
fails early with a ``ValueError`` that names the parameter and what is allowed, instead
of surfacing later as a NaN.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

#: Relative tolerance for symmetry and positive semi-definiteness checks.
SYM_RTOL = 1e-9
#: Pivots below ``PSD_RTOL * max(diag)`` count as zero in the semi-definite Cholesky factors.
PSD_RTOL = 1e-10


def as_vector(value, name: str, size: int | None = None) -> np.ndarray:
    """``value`` as a float64 array of shape (..., size), finite."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim < 1 or (size is not None and arr.shape[-1] != size):
        want = f"(..., {size})" if size is not None else "(..., n)"
        raise ValueError(f"{name} must have shape {want}; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite; got NaN or inf entries")
    return arr


def as_covariance(value, name: str, n: int, batch_shape: tuple[int, ...] | None = None):
    """``value`` as a float64 symmetric PSD array of shape (..., n, n).

    Symmetry is checked to a relative tolerance and the matrix is then symmetrised
    exactly. Positive semi-definiteness is checked with a semi-definite Cholesky
    factorisation (:func:`psd_cholesky`), which the sigma-point code needs anyway.
    Returns ``(cov, chol)``.
    """
    cov = np.asarray(value, dtype=np.float64)
    if cov.ndim < 2 or cov.shape[-2:] != (n, n):
        raise ValueError(f"{name} must have shape (..., {n}, {n}); got shape {cov.shape}")
    if batch_shape is not None:
        try:
            np.broadcast_shapes(cov.shape[:-2], batch_shape)
        except ValueError:
            raise ValueError(
                f"{name} batch shape {cov.shape[:-2]} does not broadcast with the mean's "
                f"batch shape {batch_shape}"
            ) from None
    if not np.all(np.isfinite(cov)):
        raise ValueError(f"{name} must be finite; got NaN or inf entries")
    diag = np.diagonal(cov, axis1=-2, axis2=-1)
    if np.any(diag < 0.0):
        raise ValueError(f"{name} must have non-negative variances on its diagonal")
    scale = np.max(np.abs(diag), axis=-1, keepdims=True)[..., None]
    asym = np.abs(cov - np.swapaxes(cov, -1, -2))
    if np.any(asym > SYM_RTOL * scale + 1e-300):
        raise ValueError(f"{name} must be symmetric (within relative tolerance {SYM_RTOL})")
    cov = 0.5 * (cov + np.swapaxes(cov, -1, -2))
    chol, ok = psd_cholesky(cov)
    if not np.all(ok):
        raise ValueError(f"{name} must be positive semi-definite")
    return cov, chol


def psd_cholesky(cov: np.ndarray, rtol: float = PSD_RTOL):
    """Lower Cholesky factor of a batch of symmetric PSD matrices, tolerating zero pivots.

    ``L @ L.T == cov`` for PSD input, including singular matrices such as a covariance
    whose position block is zero (the paper's 2-input case embedded in 6 inputs): a
    pivot below ``rtol * max(diag)`` is set to zero with its column. Loops over the
    (small) matrix dimension, vectorised over the batch. Returns ``(L, ok)``; ``ok`` is
    ``False`` where ``L @ L.T`` does not reproduce ``cov`` to ``sqrt(rtol)`` relative
    accuracy, which is what happens when ``cov`` has a negative eigenvalue.
    """
    n = cov.shape[-1]
    scale = np.max(np.diagonal(cov, axis1=-2, axis2=-1), axis=-1)
    tol = rtol * scale
    chol = np.zeros_like(cov)
    for j in range(n):
        row_j = chol[..., j, :j]
        pivot = cov[..., j, j] - np.sum(row_j * row_j, axis=-1)
        positive = pivot > tol
        diag = np.sqrt(np.where(positive, pivot, 0.0))
        chol[..., j, j] = diag
        if j + 1 < n:
            done = np.einsum("...ik,...k->...i", chol[..., j + 1 :, :j], row_j)
            below = cov[..., j + 1 :, j] - done
            safe = np.where(positive, diag, 1.0)[..., None]
            chol[..., j + 1 :, j] = np.where(positive[..., None], below / safe, 0.0)
    err = np.max(np.abs(chol @ np.swapaxes(chol, -1, -2) - cov), axis=(-2, -1))
    ok = err <= np.sqrt(rtol) * scale + 1e-300
    return chol, ok


def check_choice(value: str, name: str, allowed) -> str:
    if value not in allowed:
        raise ValueError(f"{name} must be one of {sorted(allowed)}; got {value!r}")
    return value


def check_int(value, name: str, minimum: int) -> int:
    """``value`` as an ``int >= minimum`` (bools and non-integers rejected)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}; got {value!r}")
    return int(value)


def _as_real(value) -> float:
    """``float(value)`` for a real number (or 0-d array); NaN for anything else, bools too."""
    if type(value) is float:  # the common case, and on per-step paths: skip the ABC checks
        return value
    if isinstance(value, bool) or not (
        isinstance(value, numbers.Real) or (isinstance(value, np.ndarray) and value.ndim == 0)
    ):
        return math.nan
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def check_positive(value, name: str, *, allow_zero: bool = False) -> float:
    """``value`` as a finite float ``> 0`` (``>= 0`` with ``allow_zero``)."""
    v = _as_real(value)
    if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be a finite number {bound}; got {value!r}")
    return v


def check_finite(value, name: str) -> float:
    """``value`` as a finite float (any sign)."""
    v = _as_real(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite; got {value!r}")
    return v


def check_open_unit(value, name: str) -> float:
    """``value`` as a float in the open interval (0, 1) (tolerances)."""
    v = _as_real(value)
    if not (math.isfinite(v) and 0.0 < v < 1.0):
        raise ValueError(f"{name} must be in (0, 1); got {value!r}")
    return v
