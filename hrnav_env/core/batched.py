"""Vectorised crossing estimates for many problems at once (structure of arrays).

:func:`estimate_crossing` sends batches of the ``"linearization"`` and ``"sigma_point"``
methods here. The generic :func:`hrnav_env.core.sigma_points.unscented_transform` works on
``(..., 2n+1, n)`` point arrays and evaluates four trigonometric functions per point;
this module computes the same numbers (tests check agreement to 1e-12) from one
contiguous array per input and per covariance entry, and

* validates the covariance on its 21 distinct entries only, with a semi-definite
  Cholesky over the inputs that carry variance anywhere in the batch;
* builds sigma points only along the Cholesky columns, and evaluates cosines and sines
  of the mean headings once: a lower-triangular factor moves a heading only in its first
  two columns, whose images reuse those values through the angle-sum formulas;
* groups problems by their set of known (zero-variance) inputs, so that a batch equals a
  loop over its problems exactly (the sigma-point weights depend on that set).
"""

from __future__ import annotations

import math

import numpy as np

from ._checks import PSD_RTOL, SYM_RTOL, check_crossing_limits
from .fastpath import rotated_pair
from .geometry import _safe_denominator

_PAIRS = [(i, j) for i in range(6) for j in range(i + 1)]  # lower triangle, row-major
_OFF_I = np.array([i for i, j in _PAIRS if i != j])
_OFF_J = np.array([j for i, j in _PAIRS if i != j])
_LO = np.array([6 * i + j for i, j in _PAIRS if i != j])
_UP = np.array([6 * j + i for i, j in _PAIRS if i != j])


def validate(mean: np.ndarray, cov: np.ndarray):
    """Check a batch ``mean (M, 6)``, ``cov (M, 6, 6)`` and split it into entry arrays.

    Returns ``(m, s, var_mask, scale)``: ``m[i]`` the (M,) array of input ``i``,
    ``s[(i, j)]`` (``i >= j``) the symmetrised covariance entries, ``var_mask`` (M, 6) the
    inputs with non-zero variance and ``scale`` (M,) the largest variance. Raises
    ``ValueError`` naming ``mean`` or ``cov``, also beyond the crossing limits of
    :func:`~._checks.check_crossing_limits`.
    """
    if not math.isfinite(float(mean.sum())) and not np.all(np.isfinite(mean)):
        raise ValueError("mean must be finite; got NaN or inf entries")
    # one contiguous row per covariance entry: every check below reads whole rows
    ft = np.ascontiguousarray(cov.reshape(-1, 36).T)
    if not math.isfinite(float(ft.sum())) and not np.all(np.isfinite(ft)):
        raise ValueError("cov must be finite; got NaN or inf entries")
    diag = ft[::7]
    if diag.min() < 0.0:
        raise ValueError("cov must have non-negative variances on its diagonal")
    scale = diag.max(axis=0)
    check_crossing_limits(float(np.max(np.abs(mean[:, 2:]))), float(diag[:2].max()),
                          float(diag[2:].max()))
    a, b = ft[_LO], ft[_UP]
    if not np.array_equal(a, b):
        tol = SYM_RTOL * scale + 1e-300
        if np.any(np.abs(a - b) > tol):
            raise ValueError(f"cov must be symmetric (within relative tolerance {SYM_RTOL})")
        a = 0.5 * (a + b)
    mask = diag > 0.0
    # a known input (zero variance) must have zero covariances, or cov is not PSD
    if not mask.all():
        known = ~mask
        touches = known[_OFF_I] | known[_OFF_J]
        tol = SYM_RTOL * scale + 1e-300
        if np.any(touches & (np.abs(a) > tol)):
            raise ValueError("cov must be positive semi-definite")
    s = {}
    k = 0
    for i, j in _PAIRS:
        if i == j:
            s[(i, i)] = diag[i]
        else:
            s[(i, j)] = a[k]
            k += 1
    m = [mean[:, i] for i in range(6)]
    return m, s, mask.T, scale


def cholesky(s: dict, active: list[int], scale: np.ndarray, rtol: float = PSD_RTOL) -> dict:
    """Semi-definite lower Cholesky factor over ``active`` inputs, as entry arrays.

    Returns ``L[(r, q)]`` for active-index pairs ``r >= q``. A clearly negative pivot, or
    a zero pivot with a non-zero column below it, raises ``ValueError`` (not PSD).
    """
    L: dict = {}
    ptol = rtol * scale
    ntol = math.sqrt(rtol) * scale
    k = len(active)
    for q in range(k):
        piv = s[(active[q], active[q])].copy()
        for p in range(q):
            piv -= L[(q, p)] ** 2
        if np.any(piv < -ntol):
            raise ValueError("cov must be positive semi-definite")
        zero = piv <= ptol
        d = np.sqrt(np.where(zero, 1.0, piv))
        L[(q, q)] = np.where(zero, 0.0, d)
        inv = 1.0 / d
        for r in range(q + 1, k):
            v = s[(active[r], active[q])].copy()
            for p in range(q):
                v -= L[(r, p)] * L[(q, p)]
            if np.any(zero & (np.abs(v) > ntol)):
                raise ValueError("cov must be positive semi-definite")
            L[(r, q)] = np.where(zero, 0.0, v * inv)
    return L


def _crossing(cr, sr, ch, sh, xr, yr, xh, yh, tol):
    s = cr * sh - sr * ch
    den = _safe_denominator(s, tol)
    dx = xh - xr
    dy = yh - yr
    inv = 1.0 / den
    s_r = (dx * sh - dy * ch) * inv
    s_h = (dx * sr - dy * cr) * inv
    return xr + s_r * cr, yr + s_r * sr, s_r, s_h, s, inv


def _trig(m):
    return np.cos(m[0]), np.sin(m[0]), np.cos(m[1]), np.sin(m[1])


def linearize(m, s, active, tol):
    """Linearized crossing (eq 13-33) from entry arrays; returns the 9-tuple of arrays."""
    cr, sr, ch, sh = _trig(m)
    xc, yc, s_r, s_h, s_ang, inv = _crossing(cr, sr, ch, sh, m[2], m[3], m[4], m[5], tol)
    # only the Jacobian columns of inputs that carry variance are needed
    j0, j1 = {}, {}
    if 0 in active:
        a_r = s_r * inv
        j0[0], j1[0] = a_r * ch, a_r * sh
    if 1 in active:
        a_h = s_h * inv
        j0[1], j1[1] = -a_h * cr, -a_h * sr
    if any(i >= 2 for i in active):
        m00, m01 = -cr * sh * inv, cr * ch * inv
        m10, m11 = -sr * sh * inv, sr * ch * inv
        j0.update({2: 1.0 + m00, 3: m01, 4: -m00, 5: -m01})
        j1.update({2: m10, 3: 1.0 + m11, 4: -m10, 5: -m11})
    pxx = np.zeros_like(xc)
    pxy = np.zeros_like(xc)
    pyy = np.zeros_like(xc)
    for a in active:
        for b in active:
            if b > a:
                continue
            c = s.get((a, b))
            if c is None:  # a structural zero (block_entries): the term vanishes
                continue
            if a == b:
                pxx += j0[a] * j0[a] * c
                pxy += j0[a] * j1[a] * c
                pyy += j1[a] * j1[a] * c
            else:
                pxx += 2.0 * j0[a] * j0[b] * c
                pxy += (j0[a] * j1[b] + j0[b] * j1[a]) * c
                pyy += 2.0 * j1[a] * j1[b] * c
    valid = (np.abs(s_ang) >= tol) & (s_r >= 0.0) & (s_h >= 0.0)
    return xc, yc, pxx, pxy, pyy, s_r, s_h, s_ang, valid


def _image(cr, sr, ch, sh, xr, yr, xh, yh, tol, inv=None, dx=None, dy=None):
    """The crossing ``(x_c, y_c)`` of one sigma point: :func:`_crossing`'s first two
    outputs by the same operations. ``inv`` (1 / the safe sine), ``dx`` and ``dy`` are
    passed when the point's offsets leave them as they are at the centre (the same
    inputs give the same bits), and not recomputed."""
    if inv is None:
        inv = 1.0 / _safe_denominator(cr * sh - sr * ch, tol)
    if dx is None:
        dx = xh - xr
    if dy is None:
        dy = yh - yr
    s_r = (dx * sh - dy * ch) * inv
    return xr + s_r * cr, yr + s_r * sr


def sigma_point(m, L, active, c_spread, wc_sum, w, tol):
    """Sigma-point crossing (eq 37-42) from entry arrays and the Cholesky entries.

    Moments accumulate around the centre image as in
    :func:`hrnav_env.core.sigma_points.moments_around_centre`. An entry missing from
    ``L`` is a structural zero (:func:`block_entries`): the points along that column do
    not move that input, and what depends only on unmoved inputs is the centre's.
    """
    cr, sr, ch, sh = _trig(m)
    x0, y0, s_r, s_h, s_ang, inv0 = _crossing(cr, sr, ch, sh, m[2], m[3], m[4], m[5], tol)
    valid = (np.abs(s_ang) >= tol) & (s_r >= 0.0) & (s_h >= 0.0)
    dx0 = m[4] - m[2]
    dy0 = m[5] - m[3]
    k = len(active)
    zero = np.zeros_like(x0)
    sdx, sdy, sxx, sxy, syy = (zero.copy() for _ in range(5))
    root = math.sqrt(c_spread)
    for q in range(k):
        off = {active[r]: root * L[(r, q)] for r in range(q, k) if (r, q) in L}
        if 0 in off:
            crp, srp, crm, srm = rotated_pair(cr, sr, np.cos(off[0]), np.sin(off[0]))
        else:
            crp = crm = cr
            srp = srm = sr
        if 1 in off:
            chp, shp, chm, shm = rotated_pair(ch, sh, np.cos(off[1]), np.sin(off[1]))
        else:
            chp = chm = ch
            shp = shm = sh
        pos = [off.get(i) for i in range(2, 6)]
        plus = [m[i + 2] if p is None else m[i + 2] + p for i, p in enumerate(pos)]
        minus = [m[i + 2] if p is None else m[i + 2] - p for i, p in enumerate(pos)]
        # the centre's pieces where this column leaves their inputs alone
        inv = inv0 if 0 not in off and 1 not in off else None
        dx = dx0 if pos[0] is None and pos[2] is None else None
        dy = dy0 if pos[1] is None and pos[3] is None else None
        ax, ay = _image(crp, srp, chp, shp, *plus, tol, inv, dx, dy)
        bx, by = _image(crm, srm, chm, shm, *minus, tol, inv, dx, dy)
        ax, ay, bx, by = ax - x0, ay - y0, bx - x0, by - y0
        sdx += ax + bx
        sdy += ay + by
        sxx += ax * ax + bx * bx
        sxy += ax * ay + bx * by
        syy += ay * ay + by * by
    dx, dy = w * sdx, w * sdy
    g = wc_sum - 2.0
    return (x0 + dx, y0 + dy, w * sxx + g * dx * dx, w * sxy + g * dx * dy,
            w * syy + g * dy * dy, s_r, s_h, s_ang, valid)


def group_by_known_inputs(mask: np.ndarray):
    """Index arrays of the problems sharing each set of uncertain inputs.

    Returns a list of ``(active, index)``; ``index`` is ``None`` when every problem shares
    one set (the common case, no gathering needed).
    """
    codes = mask.astype(np.int64) @ (1 << np.arange(6))
    first = int(codes[0])
    if np.all(codes == first):
        return [([i for i in range(6) if first >> i & 1], None)]
    out = []
    for code in np.unique(codes):
        out.append(([i for i in range(6) if int(code) >> i & 1], np.nonzero(codes == code)[0]))
    return out


#: Inputs of the environments' two independent blocks: the robot's (phi_R, x_R, y_R) and
#: the pedestrian's (phi_H, x_H, y_H).
_ROBOT_BLOCK = (0, 2, 3)
_HUMAN_BLOCK = (1, 4, 5)
_CROSS = np.array([6 * i + j for i in range(6) for j in range(6)
                   if (i in _ROBOT_BLOCK) != (j in _ROBOT_BLOCK)
                   or (i in _ROBOT_BLOCK and j in _ROBOT_BLOCK and i != j)])


def block_entries(cov: np.ndarray):
    """Entry arrays and lower Cholesky factor of a batch ``cov (M, 6, 6)`` that has the
    environments' structure, or None when it does not.

    The structure (:meth:`hrnav_env.envs.HRCrossingEnv._sense`): independent robot
    variances -- heading at 0, the same position variance at 2 and 3, no correlations --
    and a full pedestrian block over (1, 4, 5), every pivot clearly positive (``1e-12``
    relative, the single env's ``_block_cholesky`` rule). Then the factor over all six
    inputs has no fill-in across the blocks and is written out directly; it equals
    :func:`cholesky` of the same matrix to rounding. Returns ``(s, L)`` as :func:`validate`
    and :func:`cholesky` do (keys ``(i, j)``, ``i >= j``), for :func:`linearize` and
    :func:`sigma_point` with ``active = [0, ..., 5]``.
    """
    flat = cov.reshape(-1, 36)
    hv, pv, pv2 = flat[:, 0], flat[:, 14], flat[:, 21]
    h00, h10, h20 = flat[:, 7], flat[:, 25], flat[:, 31]
    h11, h21, h22 = flat[:, 28], flat[:, 34], flat[:, 35]
    if (flat[:, _CROSS].any() or not np.array_equal(pv, pv2)
            or not np.array_equal(h10, flat[:, 10]) or not np.array_equal(h20, flat[:, 11])
            or not np.array_equal(h21, flat[:, 29])):
        return None
    return _block_factor(hv, pv, h00, h10, h20, h11, h21, h22)


def block_cov(hv, pv: float, ph: np.ndarray) -> np.ndarray:
    """:func:`hrnav_env.core.fastpath.block_cov` for a batch: the ``(M, 6, 6)`` input
    covariance of robot heading variances ``hv`` (M,), position variance ``pv`` and the
    pedestrians' ``(phi_H, x_H, y_H)`` blocks ``ph`` (M, 3, 3) at (1, 4, 5)."""
    C = np.zeros((len(ph), 6, 6))
    C[:, 0, 0] = hv
    C[:, 2, 2] = C[:, 3, 3] = pv
    C[:, [[1], [4], [5]], [1, 4, 5]] = ph
    return C


def block_factor(hv, pv: float, ph: np.ndarray):
    """:func:`block_entries` of :func:`block_cov` ``(hv, pv, ph)``, from the blocks
    themselves: the same entry arrays and factor (the same numbers), or None under the
    same conditions (``ph`` not exactly symmetric, a pivot not clearly positive)."""
    h00, h10, h20 = ph[:, 0, 0], ph[:, 1, 0], ph[:, 2, 0]
    h11, h21, h22 = ph[:, 1, 1], ph[:, 2, 1], ph[:, 2, 2]
    if (not np.array_equal(h10, ph[:, 0, 1]) or not np.array_equal(h20, ph[:, 0, 2])
            or not np.array_equal(h21, ph[:, 1, 2])):
        return None
    m = len(ph)
    return _block_factor(np.broadcast_to(np.asarray(hv, dtype=np.float64), (m,)),
                         np.full(m, float(pv)), h00, h10, h20, h11, h21, h22)


def _block_factor(hv, pv, h00, h10, h20, h11, h21, h22):
    """The entry arrays and the written-out factor of :func:`block_entries` from the
    distinct entries of the two blocks; None unless every pivot is clearly positive."""
    if not ((hv > 0.0).all() and (pv > 0.0).all() and (h00 > 0.0).all()):
        return None
    l11 = np.sqrt(h00)
    l41 = h10 / l11
    l51 = h20 / l11
    a = h11 - l41 * l41
    if not (a > 1e-12 * h11).all():
        return None
    l44 = np.sqrt(a)
    l54 = (h21 - l51 * l41) / l44
    b = h22 - l51 * l51 - l54 * l54
    if not (b > 1e-12 * h22).all():
        return None
    # the structural zeros are left out: the kernels skip the terms they would add
    s = {(0, 0): hv, (2, 2): pv, (3, 3): pv, (1, 1): h00, (4, 1): h10, (5, 1): h20,
         (4, 4): h11, (5, 4): h21, (5, 5): h22}
    r = np.sqrt(pv)
    L = {(0, 0): np.sqrt(hv), (1, 1): l11, (2, 2): r, (3, 3): r, (4, 1): l41,
         (5, 1): l51, (4, 4): l44, (5, 4): l54, (5, 5): np.sqrt(b)}
    return s, L
