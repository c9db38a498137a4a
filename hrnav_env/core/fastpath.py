"""Scalar fast path: one crossing problem in pure Python floats.

The environment estimates one crossing per step, where numpy's per-call overhead (about a
microsecond per operation on tiny arrays) would dominate. These functions compute exactly
what :func:`hrnav_env.core.linearization.linearize` and the sigma-point transformation of
:mod:`hrnav_env.core.sigma_points` compute (tests check agreement to 1e-12), for a single
problem given as plain floats:

* ``m``: the six inputs ``(phi_R, phi_H, x_R, y_R, x_H, y_H)``;
* ``C``: the 6x6 input covariance as a list of 6 row lists, symmetric PSD (validated by
  the caller, e.g. :func:`check_cov_scalar`).

Both return the tuple ``(x_c, y_c, P_xx, P_xy, P_yy, s_R, s_H, sin_angle, valid)``.

The environments' input covariance has two independent blocks (robot odometry,
pedestrian tracker): :func:`block_cov` builds it, :func:`block_cholesky` writes out its
factor and :func:`linearize_blocks` sums ``J C J^T`` over the blocks only. Which of these
kernels serves which method is recorded in :mod:`hrnav_env.core.registry`.

The sigma-point version exploits the lower-triangular Cholesky factor: only its first two
columns move a heading, so the images of the other ``2 (k - 2)`` points reuse the
cosines and sines of the mean headings, and ``cos(phi +- d)`` comes from one ``cos d`` and
``sin d`` by the angle-sum formulas.
"""

from __future__ import annotations

import math

from ._checks import MAX_HEADING_STD, MAX_POSITION, PSD_RTOL, SYM_RTOL, check_crossing_limits
from .geometry import PARALLEL_TOL

_NAN_SENTINEL_MSG = "cov must be finite; got NaN or inf entries"
# the smaller of the two variance limits: below it no limit can be exceeded, one comparison
_MAX_HEADING_VAR = min(MAX_HEADING_STD, MAX_POSITION) ** 2


def check_cov_scalar(cov_rows: list, rtol: float = SYM_RTOL):
    """Validate a 6x6 covariance given as nested lists; return ``(C, L, active)``.

    The rows are symmetrised in place (pass a copy, e.g. ``ndarray.tolist()``).

    ``C`` is the exactly symmetrised matrix, ``L`` its semi-definite lower Cholesky factor
    restricted to the *active* inputs (non-zero variance), ``active`` their indices.
    Raises ``ValueError`` (naming ``cov``) for non-finite, asymmetric or non-PSD input and
    for variances beyond the crossing limits of :func:`~._checks.check_crossing_limits`.
    """
    if len(cov_rows) != 6 or any(len(r) != 6 for r in cov_rows):
        raise ValueError("cov must have shape (6, 6)")
    # one NaN or inf anywhere makes the sum non-finite; only then look closer
    if not math.isfinite(sum(map(sum, cov_rows))) and not all(
        math.isfinite(v) for r in cov_rows for v in r
    ):
        raise ValueError(_NAN_SENTINEL_MSG)
    diag = [cov_rows[i][i] for i in range(6)]
    if min(diag) < 0.0:
        raise ValueError("cov must have non-negative variances on its diagonal")
    scale = max(diag)
    if scale > _MAX_HEADING_VAR:
        check_crossing_limits(heading_var_max=max(diag[0], diag[1]),
                              position_var_max=max(diag[2:]))
    tol = rtol * scale + 1e-300
    C = cov_rows  # callers pass a fresh list (ndarray.tolist()), safe to symmetrise in place
    for i in range(5):
        ri = C[i]
        for j in range(i + 1, 6):
            a = ri[j]
            b = C[j][i]
            if a != b:
                if abs(a - b) > tol:
                    raise ValueError(
                        f"cov must be symmetric (within relative tolerance {rtol})"
                    )
                ri[j] = C[j][i] = 0.5 * (a + b)
    active = [i for i in range(6) if diag[i] > 0.0]
    if len(active) < 6:
        # an input with zero variance must have zero covariances, or cov is not PSD
        for i in range(6):
            if diag[i] == 0.0:
                lo, hi = min(C[i]), max(C[i])
                if hi > tol or lo < -tol:
                    raise ValueError("cov must be positive semi-definite")
    return C, cholesky_active(C, active, scale), active


def cholesky_active(C, active, scale, rtol=PSD_RTOL):
    """Semi-definite Cholesky of the active sub-block; rows/cols indexed like ``active``.

    A pivot below ``-sqrt(rtol) * scale``, or a zero pivot whose column below is not zero,
    means a negative eigenvalue: ``ValueError``.
    """
    k = len(active)
    L = [[0.0] * k for _ in range(k)]
    ptol = rtol * scale
    ntol = math.sqrt(rtol) * scale
    for jj in range(k):
        j = active[jj]
        Lj = L[jj]
        piv = C[j][j]
        for q in range(jj):
            piv -= Lj[q] * Lj[q]
        if piv < -ntol:
            raise ValueError("cov must be positive semi-definite")
        zero = piv <= ptol
        d = 1.0 if zero else math.sqrt(piv)
        if not zero:
            Lj[jj] = d
        inv = 1.0 / d
        for ii in range(jj + 1, k):
            Li = L[ii]
            v = C[active[ii]][j]
            for q in range(jj):
                v -= Li[q] * Lj[q]
            if zero:
                if abs(v) > ntol:
                    raise ValueError("cov must be positive semi-definite")
            else:
                Li[jj] = v * inv
    return L



def block_cov(hv: float, pv: float, ph) -> list[list[float]]:
    """The environments' 6x6 input covariance as row lists, order (phi_R, phi_H, x_R, y_R,
    x_H, y_H): independent robot odometry (heading variance ``hv``, the same position
    variance ``pv`` for x and y, no correlations) and the pedestrian's 3x3 block ``ph``
    (nested sequence over (phi_H, x_H, y_H)) at indices (1, 4, 5)."""
    return [
        [hv, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, ph[0][0], 0.0, 0.0, ph[0][1], ph[0][2]],
        [0.0, 0.0, pv, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, pv, 0.0, 0.0],
        [0.0, ph[1][0], 0.0, 0.0, ph[1][1], ph[1][2]],
        [0.0, ph[2][0], 0.0, 0.0, ph[2][1], ph[2][2]],
    ]


def block_cholesky(hv: float, pv: float, ph):
    """Lower Cholesky factor of :func:`block_cov` over all six inputs, or None.

    The two blocks are independent, so the factor has no fill-in across them and is
    written out directly. Returns None (use :func:`cholesky_active`) unless every pivot
    is clearly positive (``1e-12`` relative, the rule of
    :func:`hrnav_env.core.batched.block_entries`).
    """
    ph00, ph10, ph11 = ph[0][0], ph[1][0], ph[1][1]
    ph20, ph21, ph22 = ph[2][0], ph[2][1], ph[2][2]
    if hv <= 0.0 or ph00 <= 0.0 or pv <= 0.0:
        return None
    l11 = math.sqrt(ph00)
    l41 = ph10 / l11
    l51 = ph20 / l11
    a = ph11 - l41 * l41
    if a <= 1e-12 * ph11:
        return None
    l44 = math.sqrt(a)
    l54 = (ph21 - l51 * l41) / l44
    b = ph22 - l51 * l51 - l54 * l54
    if b <= 1e-12 * ph22:
        return None
    r = math.sqrt(pv)
    return [
        [math.sqrt(hv), 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, l11, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, r, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, r, 0.0, 0.0],
        [0.0, l41, 0.0, 0.0, l44, 0.0],
        [0.0, l51, 0.0, 0.0, l54, math.sqrt(b)],
    ]


def rotated_pair(c, s, cd, sd):
    """``cos, sin`` of ``phi + d`` and of ``phi - d`` from those of ``phi`` and ``d``.

    Angle-sum formulas; works on floats and on arrays alike.
    """
    return c * cd - s * sd, s * cd + c * sd, c * cd + s * sd, s * cd - c * sd


def _crossing(cr, sr, ch, sh, xr, yr, xh, yh, tol):
    s = cr * sh - sr * ch
    den = s if abs(s) >= tol else (-tol if s < 0.0 else tol)
    dx = xh - xr
    dy = yh - yr
    s_r = (dx * sh - dy * ch) / den
    s_h = (dx * sr - dy * cr) / den
    return xr + s_r * cr, yr + s_r * sr, s_r, s_h, s


def heading_trig(m) -> tuple[float, float, float, float]:
    """``(cos phi_R, sin phi_R, cos phi_H, sin phi_H)`` of the inputs ``m``: what the
    ``trig`` arguments below take, so that a caller computing them anyway passes them on."""
    return math.cos(m[0]), math.sin(m[0]), math.cos(m[1]), math.sin(m[1])


def _jacobian(trig, m, tol):
    """The mean crossing and the rows ``j0``, ``j1`` of its Jacobian (eq 13-24)."""
    cr, sr, ch, sh = trig
    _, _, xr, yr, xh, yh = m
    xc, yc, s_r, s_h, s = _crossing(cr, sr, ch, sh, xr, yr, xh, yh, tol)
    den = s if abs(s) >= tol else (-tol if s < 0.0 else tol)
    inv = 1.0 / den
    a_r = s_r * inv
    a_h = s_h * inv
    m00, m01 = -cr * sh * inv, cr * ch * inv
    m10, m11 = -sr * sh * inv, sr * ch * inv
    j0 = (a_r * ch, -a_h * cr, 1.0 + m00, m01, -m00, -m01)
    j1 = (a_r * sh, -a_h * sr, m10, 1.0 + m11, -m10, -m11)
    return xc, yc, s_r, s_h, s, j0, j1


def linearize_blocks(m, hv: float, pv: float, ph, tol: float = PARALLEL_TOL, trig=None):
    """:func:`linearize_scalar` for the environments' block-structured covariance.

    The covariance is :func:`block_cov` of ``hv``, ``pv`` and ``ph``: independent robot
    variances ``hv`` (phi_R) and ``pv`` (x_R and y_R) and the pedestrian's 3x3 block
    ``ph`` (nested sequence) at (phi_H, x_H, y_H) = (1, 4, 5). ``J C J^T`` is then
    summed over the two blocks only (the same terms as the full 6x6 sum, re-associated).
    ``trig`` as from :func:`heading_trig` (computed when None).
    """
    if trig is None:
        trig = heading_trig(m)
    xc, yc, s_r, s_h, s, j0, j1 = _jacobian(trig, m, tol)
    a0, a2, a3 = j0[0], j0[2], j0[3]
    b0, b2, b3 = j1[0], j1[2], j1[3]
    pxx = hv * a0 * a0 + pv * (a2 * a2 + a3 * a3)
    pxy = hv * a0 * b0 + pv * (a2 * b2 + a3 * b3)
    pyy = hv * b0 * b0 + pv * (b2 * b2 + b3 * b3)
    u0, u1, u2 = j0[1], j0[4], j0[5]
    v0, v1, v2 = j1[1], j1[4], j1[5]
    (h00, h01, h02), (h10, h11, h12), (h20, h21, h22) = ph
    t0 = h00 * u0 + h01 * u1 + h02 * u2  # (ph u)
    t1 = h10 * u0 + h11 * u1 + h12 * u2
    t2 = h20 * u0 + h21 * u1 + h22 * u2
    pxx += u0 * t0 + u1 * t1 + u2 * t2
    pxy += v0 * t0 + v1 * t1 + v2 * t2
    t0 = h00 * v0 + h01 * v1 + h02 * v2  # (ph v)
    t1 = h10 * v0 + h11 * v1 + h12 * v2
    t2 = h20 * v0 + h21 * v1 + h22 * v2
    pyy += v0 * t0 + v1 * t1 + v2 * t2
    valid = abs(s) >= tol and s_r >= 0.0 and s_h >= 0.0
    return xc, yc, pxx, pxy, pyy, s_r, s_h, s, valid


def linearize_scalar(m, C, active, tol: float = PARALLEL_TOL, trig=None):
    """Statistical linearization of one problem (eq 13-24, 29-33) in pure Python.

    ``trig`` as from :func:`heading_trig` (computed when None)."""
    if trig is None:
        trig = heading_trig(m)
    xc, yc, s_r, s_h, s, j0, j1 = _jacobian(trig, m, tol)
    pxx = pxy = pyy = 0.0
    for i in active:
        ci = C[i]
        t0 = t1 = 0.0
        for j in active:
            c = ci[j]
            t0 += c * j0[j]
            t1 += c * j1[j]
        pxx += j0[i] * t0
        pxy += j1[i] * t0
        pyy += j1[i] * t1
    valid = abs(s) >= tol and s_r >= 0.0 and s_h >= 0.0
    return xc, yc, pxx, pxy, pyy, s_r, s_h, s, valid


def sigma_point_scalar(m, L, active, c_spread, wc_sum, w, tol: float = PARALLEL_TOL,
                       trig=None):
    """Sigma-point transformation of one problem (eq 37-42) in pure Python.

    ``L`` is the Cholesky factor over ``active`` inputs (from :func:`check_cov_scalar`);
    ``c_spread, wc_sum, w`` are the spread ``n + lambda``, the sum of covariance weights
    and the common weight of the non-centre points for ``n = len(active)``; ``trig`` as
    from :func:`heading_trig` (computed when None).
    Moments are accumulated around the centre image.
    """
    _, _, xr, yr, xh, yh = m
    cr, sr, ch, sh = heading_trig(m) if trig is None else trig
    x0, y0, s_r, s_h, s = _crossing(cr, sr, ch, sh, xr, yr, xh, yh, tol)
    valid = abs(s) >= tol and s_r >= 0.0 and s_h >= 0.0
    k = len(active)
    if k == 0:
        return x0, y0, 0.0, 0.0, 0.0, s_r, s_h, s, valid
    root = math.sqrt(c_spread)
    sdx = sdy = 0.0
    sxx = sxy = syy = 0.0
    for col in range(k):
        off = [0.0] * 6
        nonzero = False
        for row in range(col, k):
            v = L[row][col]
            if v != 0.0:
                off[active[row]] = v * root
                nonzero = True
        if not nonzero:
            # zero pivot: both points coincide with the centre, images d = 0
            continue
        dr, dh = off[0], off[1]
        if dr != 0.0:
            crp, srp, crm, srm = rotated_pair(cr, sr, math.cos(dr), math.sin(dr))
        else:
            crp = crm = cr
            srp = srm = sr
        if dh != 0.0:
            chp, shp, chm, shm = rotated_pair(ch, sh, math.cos(dh), math.sin(dh))
        else:
            chp = chm = ch
            shp = shm = sh
        ax, ay, _, _, _ = _crossing(crp, srp, chp, shp, xr + off[2], yr + off[3],
                                    xh + off[4], yh + off[5], tol)
        bx, by, _, _, _ = _crossing(crm, srm, chm, shm, xr - off[2], yr - off[3],
                                    xh - off[4], yh - off[5], tol)
        ax -= x0
        ay -= y0
        bx -= x0
        by -= y0
        sdx += ax + bx
        sdy += ay + by
        sxx += ax * ax + bx * bx
        sxy += ax * ay + bx * by
        syy += ay * ay + by * by
    dx_ = w * sdx
    dy_ = w * sdy
    g = wc_sum - 2.0
    pxx = w * sxx + g * dx_ * dx_
    pxy = w * sxy + g * dx_ * dy_
    pyy = w * syy + g * dy_ * dy_
    return x0 + dx_, y0 + dy_, pxx, pxy, pyy, s_r, s_h, s, valid
