"""Input validation shared by the core: shapes, finiteness, symmetric PSD covariances.

Every public function of :mod:`hrnav_env.core` validates its inputs here so that bad input
fails early with a ``ValueError`` that names the parameter and what is allowed, instead
of surfacing later as a NaN.
"""

from __future__ import annotations

import math
import numbers
import reprlib

import numpy as np

#: Relative tolerance for symmetry and positive semi-definiteness checks.
SYM_RTOL = 1e-9
#: Pivots below ``PSD_RTOL * max(diag)`` count as zero in the semi-definite Cholesky factors.
PSD_RTOL = 1e-10

#: Largest accepted ``|x_R|, |y_R|, |x_H|, |y_H|`` and position standard deviation (m) of a
#: crossing problem. A thousand kilometres is far beyond any navigation scene; the bound
#: keeps every square the methods form (crossing distances up to ``|p_H - p_R| /
#: parallel_tol``, their Jacobians and covariances) far below float64 overflow, where a
#: position of 1e200 m made the sigma-point and Monte Carlo results inf.
MAX_POSITION = 1e6
#: Largest accepted heading standard deviation (rad) of a crossing problem. Beyond ~2 pi
#: a heading spread carries no further meaning; the bound only keeps squares finite.
MAX_HEADING_STD = 1e3

# values in error messages: a 10**400 is shown shortened, not with its 401 digits
_REPR = reprlib.Repr()
_REPR.maxlong = 24
_REPR.maxstring = 60
_REPR.maxother = 60


def show(value) -> str:
    """``repr(value)`` shortened for an error message."""
    return _REPR.repr(value)


def as_vector(value, name: str, size: int | None = None) -> np.ndarray:
    """``value`` as a float64 array of shape (..., size), finite."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim < 1 or (size is not None and arr.shape[-1] != size):
        want = f"(..., {size})" if size is not None else "(..., n)"
        raise ValueError(f"{name} must have shape {want}; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite; got NaN or inf entries")
    return arr


def float64_broadcast(*arrays) -> tuple[np.ndarray, ...]:
    """The arguments as float64 arrays of their broadcast shape: what
    ``np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in arrays))`` returns,
    the input normalisation of the batch kernels of :mod:`hrnav_env.perception.arrival`
    and :mod:`hrnav_env.safety.risk`.

    Arguments that already are float64 ndarrays of one shape (what the vector env passes,
    about fifteen calls a step) come back as given, as ``broadcast_arrays`` returns them,
    without its shape computation (about 5 us a call with 15 arguments).
    """
    first = arrays[0]
    if type(first) is np.ndarray and first.dtype == np.float64:
        shape = first.shape
        for a in arrays:
            if type(a) is not np.ndarray or a.dtype != np.float64 or a.shape != shape:
                break
        else:
            return arrays
    return np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in arrays))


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


def check_choice(value, name: str, allowed) -> str:
    """``value`` if it is one of the strings ``allowed``.

    Anything else -- another string, a non-string, an unhashable list -- is a
    ``ValueError`` naming ``name`` and listing the allowed values (membership is tested
    only for strings, so a list never reaches a set or dict lookup).
    """
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{name} must be one of {sorted(allowed)}; got {show(value)}")
    return value


def check_int(value, name: str, minimum: int, maximum: int | None = None) -> int:
    """``value`` as an ``int`` in ``[minimum, maximum]`` (bools and non-integers rejected)."""
    if (isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum
            or (maximum is not None and value > maximum)):
        bound = f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum:g}]"
        raise ValueError(f"{name} must be an integer {bound}; got {show(value)}")
    return int(value)


def check_bool(value, name: str) -> bool:
    """``value`` as a ``bool`` (Python or numpy bool only: a string or 0/1 is rejected)."""
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{name} must be a bool; got {show(value)}")
    return bool(value)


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
    except (TypeError, ValueError, OverflowError):  # OverflowError: an int like 10**400
        return math.nan


def check_positive(value, name: str, *, allow_zero: bool = False) -> float:
    """``value`` as a finite float ``> 0`` (``>= 0`` with ``allow_zero``)."""
    v = _as_real(value)
    if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be a finite number {bound}; got {show(value)}")
    return v


def check_finite(value, name: str) -> float:
    """``value`` as a finite float (any sign)."""
    v = _as_real(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number; got {show(value)}")
    return v


def check_open_unit(value, name: str) -> float:
    """``value`` as a float in the open interval (0, 1) (tolerances)."""
    v = _as_real(value)
    if not (math.isfinite(v) and 0.0 < v < 1.0):
        raise ValueError(f"{name} must be in (0, 1); got {show(value)}")
    return v


def check_crossing_limits(pos_max: float = 0.0, heading_var_max: float = 0.0,
                          position_var_max: float = 0.0, mean_name: str = "mean",
                          cov_name: str = "cov") -> None:
    """Bound a crossing problem's scale (:data:`MAX_POSITION`, :data:`MAX_HEADING_STD`).

    Takes the largest ``|position|`` of the mean and the largest heading and position
    variances of the covariance, already known to be finite, so that the scalar fast path
    and the batched path apply the same rule to numbers they computed anyway.
    """
    if pos_max > MAX_POSITION:
        raise ValueError(
            f"{mean_name} positions (x_R, y_R, x_H, y_H) must lie within +-{MAX_POSITION:g} m; "
            f"got |position| = {pos_max:g}"
        )
    if heading_var_max > MAX_HEADING_STD * MAX_HEADING_STD:
        raise ValueError(
            f"{cov_name} heading variances must be <= {MAX_HEADING_STD ** 2:g} rad^2 (std <= "
            f"{MAX_HEADING_STD:g} rad); got {heading_var_max:g}"
        )
    if position_var_max > MAX_POSITION * MAX_POSITION:
        raise ValueError(
            f"{cov_name} position variances must be <= {MAX_POSITION ** 2:g} m^2 (std <= "
            f"{MAX_POSITION:g} m); got {position_var_max:g}"
        )


def check_crossing_scale(mean=None, cov=None, mean_name: str = "mean",
                         cov_name: str = "cov") -> None:
    """:func:`check_crossing_limits` for validated arrays ``mean (..., 6)``, ``cov (..., 6, 6)``."""
    pos = heading = position = 0.0
    if mean is not None and mean.size:
        pos = float(np.max(np.abs(mean[..., 2:])))
    if cov is not None and cov.size:
        diag = np.diagonal(cov, axis1=-2, axis2=-1)
        heading = float(np.max(diag[..., :2]))
        position = float(np.max(diag[..., 2:]))
    check_crossing_limits(pos, heading, position, mean_name, cov_name)
