"""Inverse task: heading noise that produces a wanted crossing uncertainty (Section 4.2.3, 5.6).

The direct task maps the input noise (heading standard deviations ``sigma_phiR``,
``sigma_phiH``) to the crossing-point covariance ``P``. The inverse task asks the
opposite: which heading noise gives a *wanted* crossing uncertainty? This module
answers it for both of the paper's transformations and in a practical form.

**Statistical linearization (eq 27-28).** With the heading Jacobian
``J~ = [[a, b], [c, d]]`` (eq 8, 15) and uncorrelated headings ``S_x = diag(v1, v2)``
(``v = sigma^2``), the linearized output is ``P = J~ S_x J~^T`` (eq 13), so

    P11 = a^2 v1 + b^2 v2,    P22 = c^2 v1 + d^2 v2,    P12 = a c v1 + b d v2.

Wanting the two output stds fixes ``P11, P22``: a 2x2 *linear* system in ``(v1, v2)``
with determinant ``a^2 d^2 - b^2 c^2 = (a d - b c)(a d + b c)``. ``a d - b c = det J~``
vanishes only for parallel paths; ``a d + b c = -(s_R s_H / s^2) sin(phi_R + phi_H)``
(``s_R, s_H`` the distances to the crossing, ``s = sin(phi_H - phi_R)``) vanishes when
the two paths are mirror images about a coordinate axis, or an agent stands on the
crossing -- then the ratio ``std_xc / std_yc`` is the same for every heading noise
and the two stds cannot be set independently (*degenerate*). Otherwise the solution
is unique; it is *feasible* iff both variances are ``>= 0``. The output correlation is
not free: ``rho = (a c v1 + b d v2) / (std_xc std_yc)`` follows from the solution.

The paper reaches the same result through the output density (eq 27-28): writing
``e_z = J~ e_x`` into the output exponent and asking that the mixed ``e_x1 e_x2`` term
vanishes (uncorrelated inputs) gives ``rho`` from a condition *linear* in ``rho``, and then
``1/sigma_x1^2, 1/sigma_x2^2`` (:func:`linearization_inverse_eq28`). Both routes are the
same statement ``J~^T P^{-1} J~ = S_x^{-1}`` (diagonal), so they agree wherever the target
is feasible, and a test checks it. Printed eq 28 is consistent; eq 27 has two slips of
notation that do not change the result: the matrix labelled ``S_x^{-1}`` holds the
*output* stds (it is ``S_z^{-1}`` without its correlation part, which is written as the
separate ``-2 rho e_z1 e_z2 / (sigma_z1 sigma_z2)`` term, in ``e_z`` rather than ``e_x``),
and the text says the output correlation is *given*, while eq 28 *derives* it -- with
two input stds only two of the three output numbers can be prescribed. The paper's
denominator ``J~11 J~22 + J~12 J~21`` in the ``rho`` of eq 28 is the ``a d + b c`` above, so
eq 28 fails exactly for the degenerate geometries. Prescribing all three numbers (a
full 2x2 covariance) is an over-determined problem, solved by least squares in
:func:`linearization_inverse_cov`.

**Six inputs (4.3.1).** With noisy positions the problem is under-determined (the paper
gives no inverse); the practical question "how much heading noise may there be on
top of a known position noise" is answered by :func:`max_equal_heading_std`.

**Sigma points (eq 59).** The paper inverts the map, ``x = F^{-1}(x_c)``, and pushes the
wanted output covariance through ``F^{-1}`` with the unscented transformation
(:func:`inverse_map_transform`). That gives a *correlated* heading covariance, and it is
not an exact inverse: transforming the result forward does not return the wanted
output exactly. :func:`sigma_point_inverse` instead solves the inverse exactly for the
forward transformation actually used: it finds uncorrelated heading stds whose
unscented-transform output stds equal the wanted ones, by damped Newton iteration with
a finite-difference Jacobian started from the linearization inverse (with continuation
and multi-start fallbacks for strongly nonlinear cases).

*Table 2, "Inverse solution".* The paper reports heading stds 0.0215 / 0.0217 (from
``Q = 1e-3 [[0.4666, 0.0522], [0.0522, 0.4744]]``, i.e. 0.0216 / 0.0218 and a heading
correlation of 0.11) recovered from its "direct solution" for 0.02 / 0.02 rad. Here the
round trip is exact: the forward output of the paper scenario (0.1450 / 0.1248 m)
inverts to 0.02 / 0.02 rad to round-off (linearization, eq 28, sigma points), and the
pushed-through covariance of :func:`inverse_map_transform` is ``diag(0.02^2, 0.02^2)``
to ``2e-4`` relative. Inverting
the printed direct ``P = [[0.0234, 0.0133], [0.0133, 0.0151]]`` gives 0.0211 / 0.0181
(two stds), 0.0213 / 0.0178 (least-squares covariance fit) or 0.0212 / 0.0174 with
correlation 0.03 (through ``F^{-1}``) -- none gives the printed ``Q``, and the printed
``P`` is itself off the exact forward result (0.0210 / 0.0156 on its diagonal), so the
paper's deviation from 0.02 comes from its numerical procedure, not from the problem.

**Reporting.** An unreachable target is a normal outcome, never an exception and never
a NaN: every result carries ``feasible`` (bool), ``code`` (int, see :data:`REASONS`)
and ``reason`` (the text of ``code``: a ``str`` for a single problem, an array of
``str`` for a batch). Infeasible entries hold finite stand-in values, documented with
each function. All functions take ``x`` of shape (..., 6) in the order
``(phi_R, phi_H, x_R, y_R, x_H, y_H)`` (only the heading means and the positions are
used); leading axes are a batch and broadcast with the batch axes of the target.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import as_covariance, as_vector, check_choice, check_int, check_open_unit
from .geometry import PARALLEL_TOL, _check_tol, _crossing_unchecked, _jacobian_unchecked
from .linearization import std_and_rho
from .sigma_points import (
    DEFAULT_ALPHA,
    DEFAULT_BETA,
    DEFAULT_KAPPA,
    sigma_weights,
    unscented_transform,
)

__all__ = [
    "CRITERIA",
    "DEGENERATE_TOL",
    "METHODS",
    "REASONS",
    "CovarianceFit",
    "EqualHeadingStd",
    "HeadingInverse",
    "SigmaPointInverse",
    "inverse_map_transform",
    "linearization_inverse",
    "linearization_inverse_cov",
    "linearization_inverse_eq28",
    "max_equal_heading_std",
    "sigma_point_inverse",
]

#: The heading-variance map ``[[a^2, b^2], [c^2, d^2]]`` counts as singular (degenerate
#: geometry) where ``|det| <= DEGENERATE_TOL * ||.||_F^2``, about a condition number of
#: ``1 / DEGENERATE_TOL``.
DEGENERATE_TOL = 1e-8

# reason codes
OK = 0
PARALLEL = 1
DEGENERATE = 2
NEGATIVE_PHI_R = 3
NEGATIVE_PHI_H = 4
UNIT_RHO = 5
NOT_CONVERGED = 6
POSITION_NOISE = 7
UNBOUNDED = 8

#: Text of each reason code (index = code).
REASONS = (
    "ok",
    "paths (nearly) parallel: the crossing Jacobian is singular",
    "degenerate geometry (J11 J22 + J12 J21 = 0, i.e. sin(phi_R + phi_H) = 0 or an agent "
    "on the crossing): the ratio of the output stds is fixed, they cannot be set "
    "independently",
    "unreachable with uncorrelated headings: phi_R would need a negative variance",
    "unreachable with uncorrelated headings: phi_H would need a negative variance",
    "eq 28 is singular: the target makes |rho| = 1 (one heading std is 0)",
    "the iteration did not converge within max_iter",
    "position noise alone exceeds the bound",
    "the crossing std does not grow with the heading std here: no finite maximum",
)

METHODS = ("linearization", "sigma_point")

#: Step halvings of the sigma-point Newton line search.
_HALVINGS = 20
#: A sigma-point Newton iteration that can no longer decrease its residual counts as
#: converged when its relative std error is within this (the unscented transformation
#: with ``alpha = 1e-3`` is itself only accurate to about 1e-10 relative, see
#: :mod:`.sigma_points`).
_STALL_TOL = 1e-8
CRITERIA = ("max_axis", "major_axis")


@dataclass(frozen=True)
class HeadingInverse:
    """Uncorrelated heading stds reaching a wanted crossing uncertainty.

    Attributes
    ----------
    input_std : ndarray (..., 2)
        ``(sigma_phiR, sigma_phiH)`` in rad; finite and ``>= 0`` everywhere (see each
        function for the stand-in value of infeasible entries).
    rho : ndarray (...)
        Correlation coefficient of the crossing point that these stds produce (for a
        feasible target: the correlation implied by the wanted stds).
    feasible : ndarray of bool (...)
        The target is reached exactly (up to the solver's tolerance).
    code : ndarray of int (...)
        Reason code, index into :data:`REASONS` (0 where feasible).
    reason : str or ndarray of str (...)
        ``REASONS[code]``.
    crossing_valid : ndarray of bool (...)
        The mean crossing lies ahead of both agents (:class:`~.geometry.Crossing`). The
        inverse is computed either way; this only reports it.
    """

    input_std: np.ndarray
    rho: np.ndarray
    feasible: np.ndarray
    code: np.ndarray
    reason: object
    crossing_valid: np.ndarray


@dataclass(frozen=True)
class CovarianceFit(HeadingInverse):
    """:class:`HeadingInverse` for a full 2x2 target covariance (least squares).

    Extra attributes
    ----------------
    output_cov : ndarray (..., 2, 2)
        The linearized output covariance of ``input_std`` (the fit).
    residual : ndarray (...)
        Frobenius norm ``||P_wanted - output_cov||``.
    exact : ndarray of bool (...)
        ``residual <= exact_rtol * ||P_wanted||``: the wanted covariance is reachable.
    """

    output_cov: np.ndarray
    residual: np.ndarray
    exact: np.ndarray


@dataclass(frozen=True)
class SigmaPointInverse(HeadingInverse):
    """:class:`HeadingInverse` for the unscented transformation (numerical inversion).

    Extra attributes
    ----------------
    output_std : ndarray (..., 2)
        Output stds of the unscented transformation at ``input_std``.
    residual : ndarray (...)
        ``max |output_std / wanted - 1|``.
    converged : ndarray of bool (...)
        ``residual <= rtol`` was reached.
    iterations : ndarray of int (...)
        Newton iterations used (all stages and starts added up).
    """

    output_std: np.ndarray
    residual: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray


@dataclass(frozen=True)
class EqualHeadingStd:
    """Largest common heading std keeping the crossing std within a bound.

    Attributes
    ----------
    std : ndarray (...)
        Common ``sigma_phiR = sigma_phiH`` in rad; 0 where infeasible.
    output_std : ndarray (...)
        The criterion's crossing std at ``std`` (equals the bound where feasible).
    feasible, code, reason, crossing_valid
        As in :class:`HeadingInverse`.
    """

    std: np.ndarray
    output_std: np.ndarray
    feasible: np.ndarray
    code: np.ndarray
    reason: object
    crossing_valid: np.ndarray


# ----------------------------------------------------------------------------- helpers


def _reason(code: np.ndarray):
    return np.take(np.asarray(REASONS), code)


def _positive(arr: np.ndarray, name: str) -> None:
    if np.any(arr <= 0.0):
        raise ValueError(f"{name} must be > 0; got a value <= 0")


def _prepare(x, target, name: str, ndim_target: int):
    """Validate ``x`` (..., 6) and broadcast it with the batch axes of ``target``."""
    x = as_vector(x, "x", 6)
    tshape = target.shape[target.ndim - ndim_target:] if ndim_target else ()
    try:
        batch = np.broadcast_shapes(x.shape[:-1], target.shape[: target.ndim - ndim_target])
    except ValueError:
        raise ValueError(
            f"{name} batch shape {target.shape[: target.ndim - ndim_target]} does not "
            f"broadcast with the batch shape {x.shape[:-1]} of x"
        ) from None
    return (np.broadcast_to(x, (*batch, 6)), np.broadcast_to(target, (*batch, *tshape)), batch)


def _check_output_std(output_std) -> np.ndarray:
    t = as_vector(output_std, "output_std", 2)
    _positive(t, "output_std")
    return t


def _check_ut(kind, alpha, beta, kappa) -> dict:
    sigma_weights(2, kind, alpha, beta, kappa)  # raises ValueError naming the parameter
    return {"kind": kind, "alpha": alpha, "beta": beta, "kappa": kappa}


def _heading_jacobian(x: np.ndarray, tol: float):
    crossing = _crossing_unchecked(x, tol)
    jac = _jacobian_unchecked(x, tol)
    return crossing, jac


def _singular_codes(jh: np.ndarray, sin_angle: np.ndarray, tol: float, degenerate_tol: float):
    """PARALLEL / DEGENERATE / OK for the 2x2 heading Jacobian ``jh`` (..., 2, 2)."""
    a, b, c, d = jh[..., 0, 0], jh[..., 0, 1], jh[..., 1, 0], jh[..., 1, 1]
    parallel = np.abs(sin_angle) < tol
    # det [[a^2, b^2], [c^2, d^2]] against its squared norm: ~ 1 / condition number
    det = np.abs((a * d - b * c) * (a * d + b * c))
    degenerate = det <= degenerate_tol * (a**4 + b**4 + c**4 + d**4)
    return np.where(parallel, PARALLEL, np.where(degenerate, DEGENERATE, OK))


def _nnls2(m: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``argmin_{v >= 0} ||m v - p||^2`` for ``m`` (..., k, 2), ``p`` (..., k).

    Enumerates the active sets of the two-variable problem (both free, one free, none).
    """
    g = np.einsum("...ki,...kj->...ij", m, m)
    h = np.einsum("...ki,...k->...i", m, p)
    det = g[..., 0, 0] * g[..., 1, 1] - g[..., 0, 1] ** 2
    ok = det > 1e-14 * g[..., 0, 0] * g[..., 1, 1]
    sdet = np.where(ok, det, 1.0)
    both = np.stack(((g[..., 1, 1] * h[..., 0] - g[..., 0, 1] * h[..., 1]) / sdet,
                     (g[..., 0, 0] * h[..., 1] - g[..., 0, 1] * h[..., 0]) / sdet), axis=-1)
    g00 = np.where(g[..., 0, 0] > 0, g[..., 0, 0], 1.0)
    g11 = np.where(g[..., 1, 1] > 0, g[..., 1, 1], 1.0)
    zero = np.zeros_like(h[..., 0])
    only0 = np.stack((np.maximum(h[..., 0] / g00, 0.0), zero), axis=-1)
    only1 = np.stack((zero, np.maximum(h[..., 1] / g11, 0.0)), axis=-1)
    cands = np.stack((both, only0, only1, np.zeros_like(both)), axis=-2)  # (..., 4, 2)
    res = np.einsum("...ki,...ci->...ck", m, cands) - p[..., None, :]
    cost = np.sum(res * res, axis=-1)
    allowed = np.ones(cost.shape, dtype=bool)
    allowed[..., 0] = ok & np.all(both >= 0.0, axis=-1)
    cost = np.where(allowed, cost, np.inf)
    best = np.argmin(cost, axis=-1)
    return np.take_along_axis(cands, best[..., None, None], axis=-2)[..., 0, :]


def _out_cov_diag_inputs(jh: np.ndarray, var: np.ndarray) -> np.ndarray:
    """``J~ diag(var) J~^T`` (..., 2, 2)."""
    return np.einsum("...ai,...i,...bi->...ab", jh, var, jh)


def _crossing_fn(tol: float):
    return lambda pts: _crossing_unchecked(pts, tol).point


def _ut_cov(x: np.ndarray, var: np.ndarray, pos_cov, tol: float, ut: dict) -> np.ndarray:
    """Unscented-transform crossing covariance for heading variances ``var`` (B, 2)."""
    cov = np.zeros((*var.shape[:-1], 6, 6))
    cov[..., 0, 0] = var[..., 0]
    cov[..., 1, 1] = var[..., 1]
    if pos_cov is not None:
        cov[..., 2:, 2:] = pos_cov
    _, p = unscented_transform(_crossing_fn(tol), x, cov, **ut)
    return p


# ------------------------------------------------------------------ linearization inverse


def _heading_setup(x, output_std, parallel_tol, degenerate_tol):
    """Validated target stds, the crossing, the 2x2 heading Jacobian and singularity codes."""
    t = _check_output_std(output_std)
    x, t, _ = _prepare(x, t, "output_std", 1)
    tol = _check_tol(parallel_tol)
    degenerate_tol = check_open_unit(degenerate_tol, "degenerate_tol")
    crossing, jac = _heading_jacobian(x, tol)
    jh = jac[..., :2]
    return t, crossing, jh, _singular_codes(jh, crossing.sin_angle, tol, degenerate_tol)


def linearization_inverse(x, output_std, *, parallel_tol: float = PARALLEL_TOL,
                          degenerate_tol: float = DEGENERATE_TOL) -> HeadingInverse:
    """Uncorrelated heading stds whose linearized crossing stds equal ``output_std`` (eq 27-28).

    Solves ``a^2 v1 + b^2 v2 = std_xc^2``, ``c^2 v1 + d^2 v2 = std_yc^2`` for the heading
    variances ``v = (sigma_phiR^2, sigma_phiH^2)``, with ``J~ = [[a, b], [c, d]]`` the heading
    Jacobian (eq 8), and returns ``rho = (a c v1 + b d v2) / (std_xc std_yc)``, the output
    correlation that follows (eq 28, whose literal form is
    :func:`linearization_inverse_eq28`; see the module docstring for why they agree).

    Parameters
    ----------
    x : array_like (..., 6)
        ``(phi_R, phi_H, x_R, y_R, x_H, y_H)``: heading means and known positions.
    output_std : array_like (..., 2)
        Wanted ``(std_xc, std_yc)`` in m, finite and ``> 0``.
    parallel_tol : float
        ``|sin(phi_H - phi_R)|`` below which the paths count as parallel.
    degenerate_tol : float
        The system counts as singular where ``|a^2 d^2 - b^2 c^2|`` is within
        ``degenerate_tol`` of ``a^4 + b^4 + c^4 + d^4`` (condition number ~ 1/tol).

    Returns
    -------
    HeadingInverse
        Infeasible entries: for a negative-variance solution (code 3 / 4) ``input_std`` is
        the nearest non-negative fit, ``argmin_{v >= 0}`` of the squared error of the two
        output variances (the other heading's std is then 0) and ``rho`` its correlation;
        for parallel or degenerate geometry (code 1 / 2) ``input_std = 0``, ``rho = 0``.
    """
    t, crossing, jh, code = _heading_setup(x, output_std, parallel_tol, degenerate_tol)
    a, b, c, d = jh[..., 0, 0], jh[..., 0, 1], jh[..., 1, 0], jh[..., 1, 1]
    solvable = code == OK
    t2 = t * t
    det = np.where(solvable, (a * d - b * c) * (a * d + b * c), 1.0)
    v = np.stack(((d * d * t2[..., 0] - b * b * t2[..., 1]) / det,
                  (a * a * t2[..., 1] - c * c * t2[..., 0]) / det), axis=-1)
    code = np.where(solvable & (v[..., 0] < 0.0), NEGATIVE_PHI_R, code)
    code = np.where(solvable & (v[..., 1] < 0.0), NEGATIVE_PHI_H, code)
    feasible = code == OK
    m = np.stack((np.stack((a * a, b * b), axis=-1), np.stack((c * c, d * d), axis=-1)), axis=-2)
    nearest = _nnls2(m, t2)
    v = np.where(feasible[..., None], v, np.where(solvable[..., None], nearest, 0.0))
    rho_exact = (a * c * v[..., 0] + b * d * v[..., 1]) / (t[..., 0] * t[..., 1])
    _, rho_fit = std_and_rho(_out_cov_diag_inputs(jh, v))
    rho = np.where(feasible, np.clip(rho_exact, -1.0, 1.0), rho_fit)
    return HeadingInverse(input_std=np.sqrt(v), rho=rho, feasible=feasible, code=code,
                          reason=_reason(code), crossing_valid=crossing.valid)


def linearization_inverse_eq28(x, output_std, *, parallel_tol: float = PARALLEL_TOL,
                               degenerate_tol: float = DEGENERATE_TOL) -> HeadingInverse:
    """The paper's eq 28, literally: ``rho`` from the vanishing mixed term, then the stds.

    With ``J~`` the heading Jacobian and ``(s1, s2) = output_std``:

        rho = (J~11 J~12 / s1^2 + J~21 J~22 / s2^2) s1 s2 / (J~11 J~22 + J~12 J~21)
        1/sigma_phiR^2 = (J~11^2/s1^2 + J~21^2/s2^2 - 2 rho J~11 J~21 / (s1 s2)) / (1 - rho^2)
        1/sigma_phiH^2 = (J~12^2/s1^2 + J~22^2/s2^2 - 2 rho J~12 J~22 / (s1 s2)) / (1 - rho^2)

    Feasible where ``|rho| < 1`` and both right-hand sides are ``> 0``; it then agrees with
    :func:`linearization_inverse`. Infeasible entries hold ``input_std = 0``, ``rho = 0``;
    the code says which heading's ``1/sigma^2`` came out ``<= 0`` (that heading would need a
    negative variance), or 5 when ``|rho| = 1`` (division by zero in eq 28), or 1 / 2 for
    parallel / degenerate geometry (the denominator ``J~11 J~22 + J~12 J~21`` is 0).
    Parameters as in :func:`linearization_inverse`.
    """
    t, crossing, jh, code = _heading_setup(x, output_std, parallel_tol, degenerate_tol)
    j11, j12, j21, j22 = jh[..., 0, 0], jh[..., 0, 1], jh[..., 1, 0], jh[..., 1, 1]
    s1, s2 = t[..., 0], t[..., 1]
    den = np.where(code == OK, j11 * j22 + j12 * j21, 1.0)
    rho = (j11 * j12 / s1**2 + j21 * j22 / s2**2) * s1 * s2 / den
    one_m = 1.0 - rho * rho
    unit = np.abs(one_m) <= 1e-12
    safe = np.where(unit, 1.0, one_m)
    w1 = (j11**2 / s1**2 + j21**2 / s2**2 - 2.0 * rho * j11 * j21 / (s1 * s2)) / safe
    w2 = (j12**2 / s1**2 + j22**2 / s2**2 - 2.0 * rho * j12 * j22 / (s1 * s2)) / safe
    # algebraically w_i = 1 / v_i of the linear system: |rho| > 1 makes exactly one w_i < 0
    neg_r = (w1 <= 0.0) | ((one_m < 0.0) & (w2 > 0.0) & (w1 <= w2))
    neg_h = ~neg_r & ((w2 <= 0.0) | (one_m < 0.0))
    ok = code == OK
    code = np.where(ok & neg_h, NEGATIVE_PHI_H, code)
    code = np.where(ok & neg_r, NEGATIVE_PHI_R, code)
    code = np.where(ok & unit, UNIT_RHO, code)
    feasible = code == OK
    std = np.stack((1.0 / np.sqrt(np.where(feasible, w1, 1.0)),
                    1.0 / np.sqrt(np.where(feasible, w2, 1.0))), axis=-1)
    std = np.where(feasible[..., None], std, 0.0)
    return HeadingInverse(input_std=std, rho=np.where(feasible, rho, 0.0), feasible=feasible,
                          code=code, reason=_reason(code), crossing_valid=crossing.valid)


def linearization_inverse_cov(x, output_cov, *, parallel_tol: float = PARALLEL_TOL,
                              degenerate_tol: float = DEGENERATE_TOL,
                              exact_rtol: float = 1e-9) -> CovarianceFit:
    """Uncorrelated heading stds whose linearized covariance best fits ``output_cov``.

    Three numbers ``(P11, P22, P12)`` for two unknowns ``v = (sigma_phiR^2, sigma_phiH^2)``:
    minimises the Frobenius norm ``||P - J~ diag(v) J~^T||`` (the off-diagonal counted twice)
    over ``v >= 0``, i.e. the least-squares solution of

        [a^2, b^2; c^2, d^2; sqrt2 a c, sqrt2 b d] v = [P11; P22; sqrt2 P12].

    Unlike the two-std form this is solvable in the mirror geometry ``a d + b c = 0`` (the
    off-diagonal separates the headings); it is singular (code 2) when the condition
    number of the 3x2 matrix exceeds about ``1 / degenerate_tol`` -- its columns parallel
    or one heading without effect (an agent on the crossing) -- or for parallel paths.

    Parameters
    ----------
    output_cov : array_like (..., 2, 2)
        Wanted crossing covariance, symmetric PSD with positive variances.
    exact_rtol : float
        ``exact`` is set where the residual is within ``exact_rtol * ||P||``.
    Other parameters as in :func:`linearization_inverse`.

    Returns
    -------
    CovarianceFit
        ``feasible``: the unconstrained least-squares solution has non-negative variances
        (the fit is then the true least-squares fit; ``exact`` says whether it reproduces
        ``output_cov``). Where it does not (code 3 / 4), ``input_std`` is the constrained
        fit (``v >= 0``, one heading std 0); for singular problems (code 1 / 2) it is 0.
    """
    x = as_vector(x, "x", 6)
    p, _ = as_covariance(output_cov, "output_cov", 2, x.shape[:-1])
    _positive(np.diagonal(p, axis1=-2, axis2=-1), "the variances of output_cov")
    x, p, _ = _prepare(x, p, "output_cov", 2)
    tol = _check_tol(parallel_tol)
    degenerate_tol = check_open_unit(degenerate_tol, "degenerate_tol")
    rtol = check_open_unit(exact_rtol, "exact_rtol")
    crossing, jac = _heading_jacobian(x, tol)
    jh = jac[..., :2]
    a, b, c, d = jh[..., 0, 0], jh[..., 0, 1], jh[..., 1, 0], jh[..., 1, 1]
    r2 = np.sqrt(2.0)
    m = np.stack((np.stack((a * a, b * b), axis=-1), np.stack((c * c, d * d), axis=-1),
                  np.stack((r2 * a * c, r2 * b * d), axis=-1)), axis=-2)
    rhs = np.stack((p[..., 0, 0], p[..., 1, 1], r2 * p[..., 0, 1]), axis=-1)
    # rank of m: sine of the angle between its columns
    n0 = np.sum(m[..., 0] ** 2, axis=-1)
    n1 = np.sum(m[..., 1] ** 2, axis=-1)
    dot = np.sum(m[..., 0] * m[..., 1], axis=-1)
    gram_det = n0 * n1 - dot * dot
    rank_def = gram_det <= (degenerate_tol**2) * (n0 + n1) ** 2  # ~ 1 / condition^2
    parallel = np.abs(crossing.sin_angle) < tol
    code = np.where(parallel, PARALLEL, np.where(rank_def, DEGENERATE, OK))
    solvable = code == OK
    q, r = np.linalg.qr(m)  # batched: m = q r, q (..., 3, 2), r (..., 2, 2)
    qtb = np.einsum("...ki,...k->...i", q, rhs)
    r11 = np.where(solvable, r[..., 1, 1], 1.0)
    r00 = np.where(solvable, r[..., 0, 0], 1.0)
    v1 = qtb[..., 1] / r11
    v0 = (qtb[..., 0] - r[..., 0, 1] * v1) / r00
    v = np.stack((v0, v1), axis=-1)
    code = np.where(solvable & (v[..., 0] < 0.0), NEGATIVE_PHI_R, code)
    code = np.where(solvable & (v[..., 1] < 0.0), NEGATIVE_PHI_H, code)
    feasible = code == OK
    v = np.where(feasible[..., None], v, np.where(solvable[..., None], _nnls2(m, rhs), 0.0))
    fit = _out_cov_diag_inputs(jh, v)
    residual = np.sqrt(np.sum((p - fit) ** 2, axis=(-2, -1)))
    scale = np.sqrt(np.sum(p * p, axis=(-2, -1)))
    _, rho = std_and_rho(fit)
    return CovarianceFit(input_std=np.sqrt(v), rho=rho, feasible=feasible, code=code,
                         reason=_reason(code), crossing_valid=crossing.valid, output_cov=fit,
                         residual=residual, exact=residual <= rtol * scale)


# ------------------------------------------------------------------ sigma-point inverse


def sigma_point_inverse(x, output_std, *, kind: str = "merwe", alpha: float = DEFAULT_ALPHA,
                        beta: float = DEFAULT_BETA, kappa: float = DEFAULT_KAPPA,
                        rtol: float = 1e-10, max_iter: int = 50,
                        parallel_tol: float = PARALLEL_TOL,
                        degenerate_tol: float = DEGENERATE_TOL) -> SigmaPointInverse:
    """Uncorrelated heading stds whose unscented-transform crossing stds equal ``output_std``.

    The numerical inverse of the forward sigma-point transformation (eq 37-42, 2-input
    case: positions known) -- the exact counterpart of Section 5.6 / eq 59 (see the
    module docstring for how it differs from the paper's transform of ``F^{-1}``). Solves
    ``diag P_UT(v) / output_std^2 = 1`` for the heading variances ``v`` by damped Newton
    iteration: finite-difference Jacobian (step ``1e-4`` of the larger variance, central,
    or forward next to zero; the linearization matrix ``[[a^2, b^2], [c^2, d^2]]`` is the
    fallback where it comes out singular), steps cut so a variance shrinks by at most
    95 % per iteration, then halved until the squared residual decreases. Problems in a
    batch iterate together. Three stages, each only for the problems the previous one
    left unsolved:

    1. Newton from :func:`linearization_inverse` (from its nearest fit, the zeroed
       variance lifted to 1 % of the other, where that is infeasible);
    2. continuation: the targets scaled by 0.02 ... 1 in 12 geometric steps, each solved
       from the previous solution -- the root that joins the linearization inverse in the
       small-noise limit;
    3. multi-start from ten variance ratios; the converged root nearest (in log std) to
       the stage-1 start is kept.

    With ``alpha = 1e-3`` the sigma-point output is, to round-off, ``J~ S J~^T`` plus
    ``(beta - alpha^2) delta delta^T`` with ``delta`` linear in ``v``: two *quadratic*
    equations in ``v``, so for strong nonlinearity (output stds of metres) there can be
    more than one root. The result is one root that reproduces the wanted stds, not
    necessarily the input a forward run started from (in a test of 5000 random
    geometries with heading stds up to 0.2 rad, 3 returned such a different root).

    A variance driven below ``1e-8`` of the other one with the Newton step still pointing
    below zero means that heading would need a negative variance: code 3 / 4,
    ``feasible = False`` (decided by the continuation stage when stage 1 fails). Parallel
    or degenerate geometry (code 1 / 2) is reported from the linearization and not
    iterated. Infeasible or unconverged entries hold the continuation's last iterate
    (finite, ``>= 0``, not an optimum; 0 for singular geometry) and ``output_std`` /
    ``rho`` are those of that iterate. A Newton run that can no longer decrease its
    residual counts as converged if the std error is within 1e-8 (the round-off of the
    forward transformation itself is about 1e-10), else it stops unconverged (code 6).

    Parameters
    ----------
    x, output_std, parallel_tol, degenerate_tol
        As in :func:`linearization_inverse`.
    kind, alpha, beta, kappa
        Sigma-point set, as in :func:`~.sigma_points.unscented_transform`.
    rtol : float
        Convergence: ``max |output_std_UT / output_std - 1| <= rtol``.
    max_iter : int
        Maximum Newton iterations per run (>= 1); ``iterations`` in the result adds up
        the runs of all stages.
    """
    t = _check_output_std(output_std)
    ut = _check_ut(kind, alpha, beta, kappa)
    rtol = check_open_unit(rtol, "rtol")
    check_int(max_iter, "max_iter", 1)
    lin = linearization_inverse(x, t, parallel_tol=parallel_tol, degenerate_tol=degenerate_tol)
    tol = _check_tol(parallel_tol)
    x, t, batch = _prepare(x, t, "output_std", 1)
    xf = x.reshape(-1, 6)
    tf = t.reshape(-1, 2)
    nb = xf.shape[0]
    code = np.array(lin.code, dtype=np.int64).reshape(nb)
    v0 = (np.asarray(lin.input_std).reshape(nb, 2)) ** 2
    # infeasible linear start: lift the zeroed variance so the iteration can move it
    vmax = np.max(v0, axis=-1, keepdims=True)
    v0 = np.where((code[:, None] >= NEGATIVE_PHI_R) & (v0 < 1e-2 * vmax), 1e-2 * vmax, v0)
    singular = (code == PARALLEL) | (code == DEGENERATE)
    jh = _jacobian_unchecked(xf, tol)[..., :2]
    m_lin = np.stack((jh[..., 0, :] ** 2, jh[..., 1, :] ** 2), axis=-2)  # d P_ii / d v_j
    solver = _SigmaPointNewton(xf, tol, ut, m_lin, max_iter)

    v = np.zeros((nb, 2))
    p_out = np.zeros((nb, 2, 2))
    converged = np.zeros(nb, dtype=bool)
    iterations = np.zeros(nb, dtype=np.int64)
    idx = np.nonzero(~singular)[0]
    if idx.size:
        out = solver.solve(idx, tf[idx], v0[idx], rtol)
        v[idx], p_out[idx], code[idx], converged[idx], iterations[idx] = out
    # strong nonlinearity can lead Newton from the linear start astray (the sigma-point
    # equations are quadratic in v and may have several roots): retry by continuation,
    # following the root that starts at the linearization inverse for small targets
    idx = np.nonzero(~singular & ~converged)[0]
    if idx.size:
        vv = v0[idx] * _LAMBDAS[0] ** 2
        total = np.zeros(idx.size, dtype=np.int64)
        for k, lam in enumerate(_LAMBDAS):
            if k:
                vv = vv * (lam / _LAMBDAS[k - 1]) ** 2
            last = k == len(_LAMBDAS) - 1
            vv, pp, cc, ok, its = solver.solve(idx, lam * tf[idx], vv, rtol if last else 1e-6)
            total += its
        v[idx], p_out[idx], code[idx], converged[idx] = vv, pp, cc, ok
        iterations[idx] += total
    # last resort: multi-start from a fan of variance ratios, keeping the root nearest
    # (in log std) to the start
    idx = np.nonzero(~singular & ~converged)[0]
    if idx.size:
        w = np.stack((np.cos(_FAN) ** 2, np.sin(_FAN) ** 2), axis=-1)  # (F, 2)
        mw = np.einsum("bij,fj->bfi", m_lin[idx], w) / (tf[idx, None, :] ** 2)
        scale = 1.0 / np.max(mw, axis=-1)  # linear output meets the larger target
        starts = scale[..., None] * w  # (B, F, 2)
        nf = w.shape[0]
        rep = np.repeat(idx, nf)
        vv, pp, cc, ok, its = solver.solve(rep, tf[rep], starts.reshape(-1, 2), rtol)
        vv, pp, cc, ok = (vv.reshape(-1, nf, 2), pp.reshape(-1, nf, 2, 2), cc.reshape(-1, nf),
                          ok.reshape(-1, nf))
        ref = np.log(np.maximum(v0[idx], 1e-300))[:, None, :]
        dist = np.where(ok, np.sum((np.log(np.maximum(vv, 1e-300)) - ref) ** 2, axis=-1), np.inf)
        best = np.argmin(dist, axis=-1)
        found = np.any(ok, axis=-1)
        rows = np.arange(idx.size)
        hit = idx[found]
        v[hit] = vv[rows, best][found]
        p_out[hit] = pp[rows, best][found]
        code[hit] = OK
        converged[hit] = True
        iterations[idx] += its.reshape(-1, nf).sum(axis=-1)
    code = np.where(singular, code, np.where(converged, OK, code))
    feasible = code == OK
    out_std, rho = std_and_rho(p_out)
    res = np.where(singular, 1.0, np.max(np.abs(out_std / tf - 1.0), axis=-1))
    v = np.where(singular[:, None], 0.0, np.maximum(v, 0.0))

    def shaped(arr, *tail):
        return arr.reshape((*batch, *tail))

    return SigmaPointInverse(
        input_std=shaped(np.sqrt(v), 2), rho=shaped(rho), feasible=shaped(feasible),
        code=shaped(code), reason=_reason(shaped(code)),
        crossing_valid=np.asarray(lin.crossing_valid), output_std=shaped(out_std, 2),
        residual=shaped(res), converged=shaped(converged), iterations=shaped(iterations))


#: Continuation stages (fractions of the wanted output stds) of the sigma-point fallback.
_LAMBDAS = tuple(np.geomspace(0.02, 1.0, 12))
#: Directions ``(cos^2, sin^2)`` of the multi-start variance ratios of the last fallback.
_FAN = np.deg2rad([3.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 87.0])


class _SigmaPointNewton:
    """Damped Newton iteration for ``diag P_UT(v) = target^2`` over a flat batch."""

    def __init__(self, xf, tol, ut, m_lin, max_iter):
        self.xf, self.tol, self.ut, self.m_lin, self.max_iter = xf, tol, ut, m_lin, max_iter

    def _residual(self, idx, vv, t2):
        p = _ut_cov(self.xf[idx], vv, None, self.tol, self.ut)
        return np.diagonal(p, axis1=-2, axis2=-1) / t2 - 1.0, p

    def solve(self, sel, target, v0, rtol):
        """Returns ``(v, P, code, converged, iterations)`` for problems ``sel`` (B,)."""
        nb = sel.size
        t2_all = target * target
        v = v0.copy()
        code = np.full(nb, NOT_CONVERGED, dtype=np.int64)
        converged = np.zeros(nb, dtype=bool)
        iterations = np.zeros(nb, dtype=np.int64)
        p_out = np.zeros((nb, 2, 2))

        def residual(loc, vv):
            return self._residual(sel[loc], vv, t2_all[loc])

        act = np.arange(nb)
        r, p = residual(act, v)
        for _ in range(self.max_iter + 1):
            if act.size == 0:
                break
            p_out[act] = p
            err = np.max(np.abs(np.sqrt(np.maximum(r + 1.0, 0.0)) - 1.0), axis=-1)
            done = err <= rtol
            converged[act[done]] = True
            keep = ~done & (iterations[act] < self.max_iter)
            act, r, p, err = act[keep], r[keep], p[keep], err[keep]
            if act.size == 0:
                break
            va = v[act]
            jr = _fd_jacobian(residual, act, va)
            lin_j = self.m_lin[sel[act]] / t2_all[act][..., None]
            detj = jr[..., 0, 0] * jr[..., 1, 1] - jr[..., 0, 1] * jr[..., 1, 0]
            detl = lin_j[..., 0, 0] * lin_j[..., 1, 1] - lin_j[..., 0, 1] * lin_j[..., 1, 0]
            bad = ~np.isfinite(detj) | (np.abs(detj) <= 1e-6 * np.abs(detl))
            jr = np.where(bad[:, None, None], lin_j, jr)
            step = -np.linalg.solve(jr, r[..., None])[..., 0]
            floor = 1e-8 * np.max(va, axis=-1, keepdims=True)
            stuck = (va <= floor) & (va + step < 0.0)
            infeasible = np.any(stuck, axis=-1)
            code[act[infeasible & stuck[:, 0]]] = NEGATIVE_PHI_R
            code[act[infeasible & ~stuck[:, 0]]] = NEGATIVE_PHI_H
            iterations[act[infeasible]] += 1
            feas = ~infeasible
            act, r, p, va, step, err = act[feas], r[feas], p[feas], va[feas], step[feas], err[feas]
            if act.size == 0:
                break
            shrink = np.where(step < 0.0, 0.95 * va / np.where(step < 0.0, -step, 1.0), np.inf)
            tau = np.minimum(1.0, np.min(shrink, axis=-1))
            best_norm = np.sum(r * r, axis=-1)
            v_new, r_new, p_new = va.copy(), r.copy(), p.copy()
            pending = np.ones(act.size, dtype=bool)
            for _halving in range(_HALVINGS):
                loc = np.nonzero(pending)[0]
                vt = va[loc] + tau[loc, None] * step[loc]
                rt, pt = residual(act[loc], vt)
                better = np.sum(rt * rt, axis=-1) < best_norm[loc]
                ok = loc[better]
                v_new[ok], r_new[ok], p_new[ok] = vt[better], rt[better], pt[better]
                pending[ok] = False
                tau[loc[~better]] *= 0.5
                if not pending.any():
                    break
            # no decrease along the Newton direction: the round-off floor of the forward
            # transformation is reached (or the iteration is lost); stop these problems
            stall = pending
            converged[act[stall & (err <= _STALL_TOL)]] = True
            iterations[act] += 1
            v[act] = v_new
            act, r, p = act[~stall], r_new[~stall], p_new[~stall]
        code = np.where(converged, OK, code)
        return v, p_out, code, converged, iterations


def _fd_jacobian(residual, idx: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Finite differences of ``residual(idx, v)`` (B, 2) w.r.t. ``v`` (B, 2): (B, 2, 2).

    The step is ``1e-4`` of the larger variance for both; central where the variance
    exceeds the step, forward otherwise (a variance never becomes negative).
    """
    nb = v.shape[0]
    h = np.broadcast_to(1e-4 * np.max(v, axis=-1, keepdims=True), v.shape)
    central = v > h
    stack = []
    for j in range(2):
        e = np.zeros_like(v)
        e[:, j] = h[:, j]
        lower = np.where(central[:, j, None], v - e, v)
        stack += [v + e, lower]
    rr, _ = residual(np.tile(idx, 4), np.concatenate(stack, axis=0))
    rr = rr.reshape(4, nb, 2)
    jac = np.empty((nb, 2, 2))
    for j in range(2):
        span = np.where(central[:, j], 2.0 * h[:, j], h[:, j])
        jac[:, :, j] = (rr[2 * j] - rr[2 * j + 1]) / span[:, None]
    return jac


def inverse_map_transform(x, output_cov, *, method: str = "sigma_point", kind: str = "merwe",
                          alpha: float = DEFAULT_ALPHA, beta: float = DEFAULT_BETA,
                          kappa: float = DEFAULT_KAPPA, parallel_tol: float = PARALLEL_TOL):
    """The paper's inverse of Section 5.6: push ``N(x_c, output_cov)`` through ``F^{-1}`` (eq 59).

    With the positions known, ``F^{-1}`` is closed-form: each heading is the direction from
    the agent to the crossing point, ``phi = atan2(y_c - y, x_c - x)``, taken modulo ``pi``
    on the branch of the mean heading in ``x`` (so it also holds for a crossing behind an
    agent). The crossing's mean is ``x_c(x)``. ``method="sigma_point"`` transforms with
    sigma points (eq 37-42 applied to ``F^{-1}``), ``"linearization"`` with
    ``J~^{-1} P J~^{-T}``.

    The result is in general a *correlated* heading covariance and it is not an exact
    inverse of the forward transformation; use :func:`sigma_point_inverse` or
    :func:`linearization_inverse` for uncorrelated stds that reproduce the wanted output.
    Undefined (a crossing on an agent's position) gives the numbers of a clamped
    distance, finite.

    Returns ``(heading_mean (..., 2), heading_cov (..., 2, 2))``.
    """
    check_choice(method, "method", METHODS)
    ut = _check_ut(kind, alpha, beta, kappa)
    x = as_vector(x, "x", 6)
    p, _ = as_covariance(output_cov, "output_cov", 2, x.shape[:-1])
    x, p, _ = _prepare(x, p, "output_cov", 2)
    tol = _check_tol(parallel_tol)
    crossing, jac = _heading_jacobian(x, tol)
    if method == "linearization":
        jh = jac[..., :2]
        det = jh[..., 0, 0] * jh[..., 1, 1] - jh[..., 0, 1] * jh[..., 1, 0]
        det = np.where(np.abs(det) > 0.0, det, 1e-300)
        inv = np.stack((np.stack((jh[..., 1, 1], -jh[..., 0, 1]), axis=-1),
                        np.stack((-jh[..., 1, 0], jh[..., 0, 0]), axis=-1)), axis=-2)
        inv = inv / det[..., None, None]
        q = np.einsum("...ai,...ij,...bj->...ab", inv, p, inv)
        return x[..., :2].copy(), 0.5 * (q + np.swapaxes(q, -1, -2))
    # state (x_c, y_c, phi_R, phi_H, x_R, y_R, x_H, y_H); only (x_c, y_c) is uncertain
    state = np.concatenate((crossing.point, x), axis=-1)
    cov = np.zeros((*x.shape[:-1], 8, 8))
    cov[..., :2, :2] = p
    mean, q = unscented_transform(_inverse_map, state, cov, **ut)
    return mean, q


def _inverse_map(state: np.ndarray) -> np.ndarray:
    """``F^{-1}``: headings from a crossing point and the known positions (state of 8)."""
    out = []
    for k, (px, py) in enumerate(((4, 5), (6, 7))):
        ref = state[..., 2 + k]
        ang = np.arctan2(state[..., 1] - state[..., py], state[..., 0] - state[..., px])
        out.append(ref + (ang - ref + 0.5 * np.pi) % np.pi - 0.5 * np.pi)
    return np.stack(out, axis=-1)


# ------------------------------------------------------------------ practical form


def max_equal_heading_std(x, max_output_std, method: str = "linearization",
                          position_cov=None, *, criterion: str = "max_axis",
                          kind: str = "merwe", alpha: float = DEFAULT_ALPHA,
                          beta: float = DEFAULT_BETA, kappa: float = DEFAULT_KAPPA,
                          rtol: float = 1e-13, parallel_tol: float = PARALLEL_TOL
                          ) -> EqualHeadingStd:
    """Largest common heading std ``sigma`` (both headings) keeping the crossing std in bound.

    The crossing covariance is ``P(sigma) = sigma^2 A + B`` for linearization (eq 13, 29-33),
    with ``A = J~ J~^T`` (heading columns) and ``B = J_p S_p J_p^T`` the position part
    (0 when positions are known). Criteria for "the crossing std":

    * ``"max_axis"``: ``max(std_xc, std_yc)`` -- both axis stds within the bound; closed
      form ``sigma^2 = min_i (bound^2 - B_ii) / A_ii``;
    * ``"major_axis"``: ``sqrt(lambda_max(P))``, the std along the major axis of the error
      ellipse (``>=`` both axis stds, rotation invariant); ``sigma^2`` is the largest ``t``
      with ``t A <= bound^2 I - B`` (Loewner order), the smaller root of the quadratic
      ``det(bound^2 I - B - t A) = 0``, computed in its cancellation-free form.

    ``method="sigma_point"`` uses the unscented transformation (headings and, when given,
    positions as its inputs) and finds ``sigma`` by bisection to ``rtol`` relative
    (``P`` grows with ``sigma``).

    Parameters
    ----------
    x : array_like (..., 6)
        Heading means and positions.
    max_output_std : float or array_like (...)
        The bound in m, finite and ``> 0``.
    method : ``"linearization"`` or ``"sigma_point"``
    position_cov : array_like (..., 4, 4), optional
        Covariance of ``(x_R, y_R, x_H, y_H)``, independent of the headings; ``None`` for
        known positions.
    criterion : ``"max_axis"`` or ``"major_axis"``
    kind, alpha, beta, kappa
        Sigma-point set for ``method="sigma_point"``.
    rtol : float
        Bisection tolerance on ``sigma`` (sigma-point method).

    Returns
    -------
    EqualHeadingStd
        Infeasible (``std = 0``): position noise alone exceeds the bound (code 7),
        parallel paths (code 1), or a crossing that does not move with the headings (an
        agent on the crossing, code 8).
    """
    check_choice(method, "method", METHODS)
    check_choice(criterion, "criterion", CRITERIA)
    ut = _check_ut(kind, alpha, beta, kappa) if method == "sigma_point" else None
    rtol = check_open_unit(rtol, "rtol")
    x = as_vector(x, "x", 6)
    bound = np.asarray(max_output_std, dtype=np.float64)
    if not np.all(np.isfinite(bound)):
        raise ValueError("max_output_std must be finite; got NaN or inf entries")
    _positive(bound, "max_output_std")
    x, bound, batch = _prepare(x, bound, "max_output_std", 0)
    pos = None
    if position_cov is not None:
        pos, _ = as_covariance(position_cov, "position_cov", 4, batch)
        pos = np.broadcast_to(pos, (*batch, 4, 4))
    tol = _check_tol(parallel_tol)
    crossing, jac = _heading_jacobian(x, tol)
    jh = jac[..., :2]
    a_mat = np.einsum("...ai,...bi->...ab", jh, jh)
    b_mat = (np.einsum("...ai,...ij,...bj->...ab", jac[..., 2:], pos, jac[..., 2:])
             if pos is not None else np.zeros((*batch, 2, 2)))
    b2 = bound * bound
    base = _criterion(b_mat, criterion)  # crossing std from positions alone
    if method == "sigma_point" and pos is not None:
        # the sigma-point crossing std of the position noise alone
        zero_var = np.zeros((*batch, 2))
        base = _criterion(_ut_cov(x, zero_var, pos, tol, ut), criterion)
    code = np.where(np.abs(crossing.sin_angle) < tol, PARALLEL,
                    np.where(base > bound, POSITION_NOISE, OK))
    # closed form (also the bracket for the sigma-point bisection)
    c_mat = b2[..., None, None] * np.eye(2) - b_mat
    if criterion == "max_axis":
        diag_a = np.diagonal(a_mat, axis1=-2, axis2=-1)
        diag_c = np.diagonal(c_mat, axis1=-2, axis2=-1)
        pos_a = diag_a > 0.0
        ratio = np.where(pos_a, np.maximum(diag_c, 0.0) / np.where(pos_a, diag_a, 1.0), np.inf)
        t_lin = np.min(ratio, axis=-1)
    else:
        det_c = np.maximum(c_mat[..., 0, 0] * c_mat[..., 1, 1] - c_mat[..., 0, 1] ** 2, 0.0)
        det_a = np.maximum(a_mat[..., 0, 0] * a_mat[..., 1, 1] - a_mat[..., 0, 1] ** 2, 0.0)
        trp = (a_mat[..., 0, 0] * c_mat[..., 1, 1] + a_mat[..., 1, 1] * c_mat[..., 0, 0]
               - 2.0 * a_mat[..., 0, 1] * c_mat[..., 0, 1])
        disc = np.maximum(trp * trp - 4.0 * det_a * det_c, 0.0)
        den = trp + np.sqrt(disc)
        t_lin = np.where(den > 0.0, 2.0 * det_c / np.where(den > 0.0, den, 1.0), np.inf)
    code = np.where((code == OK) & ~np.isfinite(t_lin), UNBOUNDED, code)
    feasible = code == OK
    sigma = np.where(feasible, np.sqrt(np.where(np.isfinite(t_lin), t_lin, 0.0)), 0.0)
    if method == "linearization":
        out = _criterion(sigma[..., None, None] ** 2 * a_mat + b_mat, criterion)
    else:
        sigma, out = _bisect_sigma(x, bound, pos, sigma, feasible, criterion, tol, ut, rtol)
    return EqualHeadingStd(std=sigma, output_std=out, feasible=feasible, code=code,
                           reason=_reason(code), crossing_valid=crossing.valid)


def _criterion(p: np.ndarray, criterion: str) -> np.ndarray:
    var = np.diagonal(p, axis1=-2, axis2=-1)
    if criterion == "max_axis":
        return np.sqrt(np.maximum(np.max(var, axis=-1), 0.0))
    half = 0.5 * (var[..., 0] - var[..., 1])
    lam = 0.5 * (var[..., 0] + var[..., 1]) + np.hypot(half, p[..., 0, 1])
    return np.sqrt(np.maximum(lam, 0.0))


def _bisect_sigma(x, bound, pos, sigma_lin, feasible, criterion, tol, ut, rtol):
    """Bisection on the common heading std for the sigma-point crossing std."""
    shape = bound.shape
    xf = x.reshape(-1, 6)
    bf = bound.reshape(-1)
    sl = sigma_lin.reshape(-1)
    pf = None if pos is None else pos.reshape(-1, 4, 4)
    ok = feasible.reshape(-1).copy()
    sigma = np.zeros(bf.shape)
    idx = np.nonzero(ok)[0]

    def crit(ii, s):
        var = np.stack((s * s, s * s), axis=-1)
        return _criterion(_ut_cov(xf[ii], var, None if pf is None else pf[ii], tol, ut),
                          criterion)

    if idx.size:
        lo = np.zeros(idx.size)
        hi = np.maximum(2.0 * sl[idx], 1e-6)
        for _ in range(200):  # grow the bracket until it holds the crossing of the bound
            above = crit(idx, hi) > bf[idx]
            if above.all():
                break
            lo = np.where(above, lo, hi)
            hi = np.where(above, hi, 2.0 * hi)
        for _ in range(200):
            if np.all(hi - lo <= rtol * hi):
                break
            mid = 0.5 * (lo + hi)
            above = crit(idx, mid) > bf[idx]
            lo = np.where(above, lo, mid)
            hi = np.where(above, mid, hi)
        sigma[idx] = lo
    out = np.zeros(bf.shape)
    all_idx = np.arange(bf.size)
    out[:] = crit(all_idx, sigma) if bf.size else out
    return sigma.reshape(shape), out.reshape(shape)
