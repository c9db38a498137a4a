"""Crossing geometry of two straight-line paths (paper Section 3.1, eq 1-5, 8).

The robot stands at ``p_R = (x_R, y_R)`` heading ``phi_R``; the human at
``p_H = (x_H, y_H)`` heading ``phi_H`` (angles counter-clockwise from the x axis).
Their intended paths are the rays ``p_R + s_R u_R`` and ``p_H + s_H u_H`` with unit
directions ``u = (cos phi, sin phi)``.

The paper writes the crossing with tangents (eq 3-5), which blows up at headings of
+-pi/2 -- exactly the heading of a robot driving "up" the floor. Here everything is
written with direction vectors and the 2-D cross product ``a x b = a_x b_y - a_y b_x``:

    s      = u_R x u_H = sin(phi_H - phi_R)
    s_R    = (p_H - p_R) x u_H / s          (signed distance of the crossing along the robot's path)
    s_H    = (p_H - p_R) x u_R / s          (the same along the human's path)
    x_c    = p_R + s_R u_R = p_H + s_H u_H

which is exact and finite for every heading except parallel paths (``s = 0``).

Conventions used across :mod:`hrnav_env.core`:

* the input vector is the paper's 6-input order ``(phi_R, phi_H, x_R, y_R, x_H, y_H)``
  (Section 4.3), stored in the last axis; every leading axis is a batch axis;
* a crossing is *valid* when the paths are not parallel (``|s| >= parallel_tol``) and the
  crossing lies ahead of both agents (``s_R >= 0`` and ``s_H >= 0``). An invalid crossing is a
  normal outcome, never an exception: the numbers stay finite because the denominator is
  clamped to ``+-parallel_tol`` (so a parallel pair "crosses" very far away, on the side
  the limit would approach) and ``valid`` is ``False``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._checks import check_crossing_scale, check_open_unit

_PI = math.pi
_TAU = 2.0 * math.pi

#: Default tolerance on ``|sin(phi_H - phi_R)|`` below which paths count as parallel.
PARALLEL_TOL = 1e-6
#: Smallest accepted ``parallel_tol``. The clamped denominator puts a parallel pair's
#: crossing ``|p_H - p_R| / parallel_tol`` away; with positions within
#: :data:`~._checks.MAX_POSITION` this keeps it, its Jacobian and their squares finite.
MIN_PARALLEL_TOL = 1e-12

#: Names of the six inputs, in the paper's order (Section 4.3).
INPUT_NAMES = ("phi_R", "phi_H", "x_R", "y_R", "x_H", "y_H")


@dataclass(frozen=True)
class Crossing:
    """Crossing point of the two paths and where it lies along each.

    Attributes
    ----------
    point : ndarray (..., 2)
        Crossing point ``x_c = (x_c, y_c)`` in the base frame (eq 4).
    s_robot, s_human : ndarray (...)
        Signed distances (m) from each agent to the crossing along its heading; negative
        means the crossing lies behind that agent. Divide by a speed for a time.
    sin_angle : ndarray (...)
        ``sin(phi_H - phi_R)``: the crossing angle's sine, 0 for parallel paths.
    valid : ndarray of bool (...)
        Not parallel and ahead of both agents.
    """

    point: np.ndarray
    s_robot: np.ndarray
    s_human: np.ndarray
    sin_angle: np.ndarray
    valid: np.ndarray


def _check_inputs(x, name: str = "x") -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim < 1 or x.shape[-1] != 6:
        raise ValueError(
            f"{name} must have shape (..., 6) in the order {INPUT_NAMES}; got shape {x.shape}"
        )
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} must be finite; got non-finite entries")
    check_crossing_scale(x, mean_name=name)
    return x


def _check_tol(parallel_tol: float) -> float:
    """``parallel_tol`` in ``[MIN_PARALLEL_TOL, 1)``, or ``ValueError``."""
    tol = check_open_unit(parallel_tol, "parallel_tol")
    if tol < MIN_PARALLEL_TOL:
        raise ValueError(
            f"parallel_tol must be in [{MIN_PARALLEL_TOL:g}, 1): |sin| below ~1e-15 is decided "
            f"by rounding, and a tinier clamp makes crossings overflow; got {parallel_tol!r}"
        )
    return tol


def wrap_angle(a):
    """Angle(s) ``a`` wrapped to ``(-pi, pi]`` (float or ndarray, elementwise)."""
    if isinstance(a, float | int):
        return _wrap_scalar(a)
    a = np.asarray(a, dtype=np.float64)
    r = _PI - np.mod(_PI - a, _TAU)
    return np.where(r <= -_PI, r + _TAU, r)


def _wrap_scalar(a: float) -> float:
    r = _PI - (_PI - a) % _TAU
    return r + _TAU if r <= -_PI else r


def _safe_denominator(s: np.ndarray, tol: float) -> np.ndarray:
    """Clamp ``s`` away from zero keeping its sign (``+tol`` for an exact 0)."""
    return np.where(np.abs(s) < tol, np.where(s < 0.0, -tol, tol), s)


def crossing_point(x, *, parallel_tol: float = PARALLEL_TOL) -> Crossing:
    """Crossing point of the robot's and the human's straight paths (eq 3-5).

    Parameters
    ----------
    x : array_like (..., 6)
        ``(phi_R, phi_H, x_R, y_R, x_H, y_H)``; leading axes are a batch.
    parallel_tol : float
        Paths with ``|sin(phi_H - phi_R)| < parallel_tol`` count as parallel.

    Returns
    -------
    Crossing
        Crossing point, signed distances along both paths and the validity flag.
    """
    x = _check_inputs(x)
    tol = _check_tol(parallel_tol)
    return _crossing_unchecked(x, tol)


def _crossing_unchecked(x: np.ndarray, tol: float) -> Crossing:
    cr, sr = np.cos(x[..., 0]), np.sin(x[..., 0])
    ch, sh = np.cos(x[..., 1]), np.sin(x[..., 1])
    dx = x[..., 4] - x[..., 2]
    dy = x[..., 5] - x[..., 3]
    s = cr * sh - sr * ch
    den = _safe_denominator(s, tol)
    s_r = (dx * sh - dy * ch) / den
    s_h = (dx * sr - dy * cr) / den
    point = np.stack((x[..., 2] + s_r * cr, x[..., 3] + s_r * sr), axis=-1)
    valid = (np.abs(s) >= tol) & (s_r >= 0.0) & (s_h >= 0.0)
    return Crossing(point=point, s_robot=s_r, s_human=s_h, sin_angle=s, valid=valid)


def crossing_jacobian(x, *, parallel_tol: float = PARALLEL_TOL) -> np.ndarray:
    """Analytic Jacobian ``d x_c / d x`` of the crossing point, shape (..., 2, 6).

    Columns follow the 6-input order. With ``n = (-sin phi, cos phi)`` the left normal:

    * ``d x_c / d phi_R = (s_R / s) u_H``  -- rotating the robot's path about ``p_R``
      slides the crossing along the human's path;
    * ``d x_c / d phi_H = -(s_H / s) u_R``;
    * ``d x_c / d p_R = I + u_R n_H^T / s`` and ``d x_c / d p_H = -u_R n_H^T / s``
      (their sum is ``I``: moving both agents moves the crossing with them).

    The first two columns are the paper's 2-input Jacobian ``J~`` (eq 8), written without
    tangents; all six are the Jacobian of Section 4.3 (eq 29-33).
    """
    x = _check_inputs(x)
    tol = _check_tol(parallel_tol)
    return _jacobian_unchecked(x, tol)


def _jacobian_unchecked(x: np.ndarray, tol: float) -> np.ndarray:
    cr, sr = np.cos(x[..., 0]), np.sin(x[..., 0])
    ch, sh = np.cos(x[..., 1]), np.sin(x[..., 1])
    dx = x[..., 4] - x[..., 2]
    dy = x[..., 5] - x[..., 3]
    den = _safe_denominator(cr * sh - sr * ch, tol)
    inv = 1.0 / den
    a_r = (dx * sh - dy * ch) * inv * inv  # s_R / s
    a_h = (dx * sr - dy * cr) * inv * inv  # s_H / s
    jac = np.empty((*x.shape[:-1], 2, 6))
    jac[..., 0, 0] = a_r * ch
    jac[..., 1, 0] = a_r * sh
    jac[..., 0, 1] = -a_h * cr
    jac[..., 1, 1] = -a_h * sr
    # u_R n_H^T / s with n_H = (-sin phi_H, cos phi_H)
    m00, m01 = -cr * sh * inv, cr * ch * inv
    m10, m11 = -sr * sh * inv, sr * ch * inv
    jac[..., 0, 2] = 1.0 + m00
    jac[..., 0, 3] = m01
    jac[..., 1, 2] = m10
    jac[..., 1, 3] = 1.0 + m11
    jac[..., 0, 4] = -m00
    jac[..., 0, 5] = -m01
    jac[..., 1, 4] = -m10
    jac[..., 1, 5] = -m11
    return jac


def a_rh_matrix(phi_r, phi_h, *, parallel_tol: float = PARALLEL_TOL) -> np.ndarray:
    """The paper's matrix ``A_RH(phi_R, phi_H)`` with ``x_c = A_RH x_RH`` (eq 5), (..., 2, 4).

    ``x_RH = (x_R, y_R, x_H, y_H)``. The paper's tangent form ``(1/G)[[tan phi_R, -1,
    -tan phi_H, 1], [tan phi_R tan phi_H, -tan phi_H, -tan phi_R tan phi_H, tan phi_R]]``
    with ``G = tan phi_R - tan phi_H`` is multiplied through by ``cos phi_R cos phi_H``,
    which turns ``G`` into ``sin(phi_R - phi_H)`` and leaves no tangent: the result is the
    same matrix wherever the tangent form exists, and finite at +-pi/2. This is the rule
    consequent of the Takagi-Sugeno crossing model (eq 6-7, 53-56).
    """
    tol = _check_tol(parallel_tol)
    phi_r = np.asarray(phi_r, dtype=np.float64)
    phi_h = np.asarray(phi_h, dtype=np.float64)
    if not (np.all(np.isfinite(phi_r)) and np.all(np.isfinite(phi_h))):
        raise ValueError("phi_r and phi_h must be finite")
    phi_r, phi_h = np.broadcast_arrays(phi_r, phi_h)
    cr, sr = np.cos(phi_r), np.sin(phi_r)
    ch, sh = np.cos(phi_h), np.sin(phi_h)
    inv = 1.0 / _safe_denominator(sr * ch - cr * sh, tol)
    a = np.empty((*phi_r.shape, 2, 4))
    a[..., 0, 0] = sr * ch * inv
    a[..., 0, 1] = -cr * ch * inv
    a[..., 0, 2] = -cr * sh * inv
    a[..., 0, 3] = cr * ch * inv
    a[..., 1, 0] = sr * sh * inv
    a[..., 1, 1] = -cr * sh * inv
    a[..., 1, 2] = -sr * sh * inv
    a[..., 1, 3] = sr * ch * inv
    return a
