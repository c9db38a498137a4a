"""Takagi-Sugeno fuzzy approximations of the crossing point (paper Sections 3.2, 4.2.2, 5.5).

The paper replaces the exact, nonlinear crossing ``x_c = A_RH(phi_R, phi_H) x_RH`` (eq 5)
by a Takagi-Sugeno (TS) rule base over the two headings (eq 6-7, 53-56):

    R_ij:  IF phi_R = Phi_Ri AND phi_H = Phi_Hj  THEN  x_c = A_RH(phi_Ri, phi_Hj) x_RH
    x_c  = sum_ij w_i(phi_R) w_j(phi_H) A_RH,ij x_RH

with one fuzzy set per heading sector (rule centres at ``k * sector``, ``k = 0 .. n-1``,
``n = 360 / sector``) and per-axis weights normalised to sum to 1 (eq 7). The same rule
grid carries the fuzzy statistical linearization (eq 25-26): each rule holds the output
standard deviations and correlation of the crossing linearized at its centre, and a query
blends ``rho``, ``1/sigma_1^2`` and ``1/sigma_2^2`` with the same weights.

Everything the rules need is tabulated once, offline, by :class:`TSCrossingModel`; use
:func:`get_model` so that each configuration is built once per process.

Sub-area selection (Section 3.2)
--------------------------------
With ``n x n`` rules (48 x 48 = 2304 at 7.5 deg), evaluating all of them per query would
defeat the purpose of a lookup model, so the paper selects a sub-area of the rule grid
from the measured headings. Here the sub-area is the ``k`` rule centres nearest to each
heading (``k_R = k_H = k``, so ``k^2`` active rules), gathered with index arrays so that a
batch of queries never loops in Python; the selected weights are renormalised. ``k`` is 2
for the default triangular sets (a partition of unity with compact support: nothing is
neglected) and, for Gaussian and bell sets, the smallest ``k`` for which the membership
mass left outside the sub-area is at most ``mass_tol`` (default :data:`MASS_TOL`) for
every heading. Sub-areas of neighbouring queries overlap and the weights are continuous
up to that tolerance, which is the paper's remedy for jumps at sub-area borders. The
heavy-tailed bell (``b = 2``) needs many more sets than the Gaussian for the same
tolerance (``k = 44`` of 48 at 7.5 deg for ``1e-6``); pass a larger ``mass_tol`` or a
steeper ``bell_slope`` if that is too slow.

Six inputs without 6^6 rules
----------------------------
Section 4.3.2 notes that fuzzifying all six inputs would need ``6^6`` rules. This geometry
does not need that: the crossing's Jacobian (see
:func:`hrnav_env.core.geometry.crossing_jacobian`) has heading columns that are *linear*
in ``x_RH = (x_R, y_R, x_H, y_H)`` and position columns that depend on the headings only.
So the Jacobian at a rule centre is tabulated as a heading-only tensor ``T_ij`` (2, 2, 4)
with ``J_heading = T_ij x_RH`` plus the position block (2, 4): the rule base stays
``n x n`` over the headings while the linearization uses all six inputs and their full
6 x 6 covariance.

Limitation near parallel paths
------------------------------
``A_RH`` has a pole at parallel headings (``sin(phi_H - phi_R) = 0``), and because both
axes share one grid, the rule centres with ``phi_Hj - phi_Ri = 0`` or ``180 deg`` lie *on*
the pole, where the consequent does not exist. Taken literally
(``parallel_rules="clamp"``) those rules get the clamped consequents of
:func:`~hrnav_env.core.geometry.a_rh_matrix` (denominator ``+-parallel_tol``, entries
~1e6), and a query whose sub-area reaches one is thrown off by that rule's weight times
~1e6 |x_RH|: 5e5 m for the paper's own scenario (110 deg between the headings) at 60 deg
sectors, 6e3 m at 30 deg. By default (``parallel_rules="drop"``) such rules do not fire
and the joint weights are renormalised over the remaining active rules, which keeps every
consequent within ``~|x_RH| / sin(sector)``. Either way a TS model interpolating across a
pole is poor: near-parallel queries interpolate between neighbouring rules of opposite,
large crossings, and coarse grids are poor well away from parallel (Table 1 at 60 and 30
deg; at 60 deg even the sign of ``rho`` comes out wrong, here as in the paper). In the
linearization a parallel rule carries no precision (``1/sigma^2 = 0``, the limit of its
unbounded variance), so it can only dilute the blend. Use fine sectors (7.5 deg) and treat
results for near-parallel headings as unreliable.

Conventions follow :mod:`hrnav_env.core.geometry`: the input ``x`` is (..., 6) in the
order ``(phi_R, phi_H, x_R, y_R, x_H, y_H)``, angles in radians, float64, every leading
axis a batch axis (a single query has none). Sector sizes and membership widths are in
degrees, as in the paper.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from hrnav_env.core._checks import (
    as_covariance,
    check_choice,
    check_crossing_scale,
    check_positive,
)
from hrnav_env.core.geometry import (
    PARALLEL_TOL,
    _check_inputs,
    _check_tol,
    _safe_denominator,
    a_rh_matrix,
    wrap_angle,
)
from hrnav_env.core.linearization import cov_from_std_rho

#: Membership function shapes accepted by :class:`TSCrossingModel`.
MEMBERSHIPS = ("gaussian", "bell", "triangular")

#: Treatments of the rules whose two centres are parallel (see the module docstring).
PARALLEL_RULES = ("drop", "clamp")

#: Default bound on the membership mass per axis neglected by the sub-area selection.
MASS_TOL = 1e-6

#: Default bell slope ``b`` in ``1 / (1 + |d / a|^(2 b))``.
BELL_SLOPE = 2.0

# Rule variances are floored here so that ``1/var`` stays finite; a rule with zero
# variance then means "certain", as the harmonic blend of eq 26 has it, without inf * 0.
_VAR_FLOOR = 1e-300

# Blended precisions are floored here: a query whose active rules are all parallel (no
# information) gets variances of 1e60 rather than inf, with room left to square them.
_PREC_FLOOR = 1e-60

# Offsets within one sector at which the neglected mass is measured. An odd count puts
# 0 and 1/2 on the grid, which is where the selected sub-area switches (even / odd k).
_N_OFFSETS = 513

_TWO_PI = 2.0 * math.pi
_MIN_SETS, _MAX_SETS = 3, 360

# d = p_H - p_R as a matrix on x_RH
_DIFF = np.array([[-1.0, 0.0, 1.0, 0.0], [0.0, -1.0, 0.0, 1.0]])


def default_width(membership: str, sector_deg: float) -> float:
    """Default membership width (deg) for a sector size (deg).

    * ``"gaussian"``: ``sigma = sector / 2`` (neighbouring sets cross at ``e^-0.5 = 0.61``);
    * ``"bell"``: ``a = sector / 2`` (neighbouring sets cross at exactly 0.5), with the
      slope ``b`` = :data:`BELL_SLOPE` unless overridden;
    * ``"triangular"``: half-width ``= sector``, the classic partition of unity in which
      exactly two neighbouring sets are non-zero.
    """
    _check_membership(membership)
    sector = _check_sector(sector_deg)
    return sector if membership == "triangular" else sector / 2.0


def _check_membership(membership) -> str:
    return check_choice(membership, "membership", MEMBERSHIPS)


def _check_sector(sector_deg) -> float:
    sector = check_positive(sector_deg, "sector_deg")
    n = 360.0 / sector
    if abs(n - round(n)) > 1e-9:
        raise ValueError(
            f"sector_deg must divide 360 into a whole number of sectors (e.g. 60, 30, 15, "
            f"7.5); got {sector_deg!r} (360 / sector_deg = {n:.6g})"
        )
    # Fewer than 3 sets leave no rule with non-parallel centres; beyond 360 the tables grow
    # quadratically (33 MB at 360) for no gain in a lookup model.
    if not _MIN_SETS <= round(n) <= _MAX_SETS:
        raise ValueError(
            f"sector_deg must be between {360.0 / _MAX_SETS:g} and {360.0 / _MIN_SETS:g} "
            f"degrees; got {sector_deg!r}"
        )
    return sector


def _log_membership(d: np.ndarray, membership: str, width: float, slope: float) -> np.ndarray:
    """Log of the unnormalised membership at wrapped distance ``d`` (rad) from a centre.

    Logs let very narrow sets be normalised without ``0 / 0``: the largest term is
    factored out before exponentiating.
    """
    if membership == "gaussian":
        return -0.5 * (d / width) ** 2
    r = np.abs(d) / width
    with np.errstate(divide="ignore"):
        if membership == "bell":
            # log(1 + r^(2b)) through logaddexp so that r^(2b) cannot overflow; r = 0 gives
            # log(0) = -inf and logaddexp(0, -inf) = 0 exactly.
            return -np.logaddexp(0.0, 2.0 * slope * np.log(r))
        return np.log(np.maximum(1.0 - r, 0.0))


def _normalise_log(logm: np.ndarray) -> np.ndarray:
    m = np.exp(logm - np.max(logm, axis=-1, keepdims=True))
    return m / np.sum(m, axis=-1, keepdims=True)


class TSCrossingModel:
    """Takagi-Sugeno rule base for the crossing point and its linearization (eq 6-7, 25-26).

    The configuration is fixed at construction, when all rule tables are built offline
    for the ``n x n`` grid of heading centres ``(phi_Ri, phi_Hj) = (i, j) * sector``:

    * ``A_RH`` at every centre, (n, n, 2, 4): the rule consequents of eq 6 / 55;
    * the crossing Jacobian at every centre as the heading tensor ``T`` (n, n, 2, 2, 4),
      with ``J[:, :2] = T @ x_RH``, and the position block (n, n, 2, 4) ``= J[:, 2:]``.

    Parameters
    ----------
    sector_deg : float
        Sector size in degrees; must divide 360 (the paper uses 60, 30, 15 and 7.5).
    membership : {"gaussian", "bell", "triangular"}
        Shape of the fuzzy sets over the (periodic) heading circle.
    width : float, optional
        Gaussian ``sigma``, bell ``a`` or triangle half-width, in degrees; defaults from
        :func:`default_width`. A triangle half-width must exceed ``sector / 2`` so that
        every heading belongs to some set.
    bell_slope : float
        The bell's ``b`` (ignored by the other shapes).
    mass_tol : float
        Largest membership mass per axis the sub-area selection may neglect (Gaussian and
        bell); the smallest ``k`` achieving it is used. See :attr:`neglected_mass`.
    parallel_tol : float
        ``|sin(phi_Hj - phi_Ri)|`` below which a rule centre counts as parallel and its
        tabulated denominator is clamped.
    parallel_rules : {"drop", "clamp"}
        ``"drop"`` (default): parallel rules do not fire, the remaining active rules'
        joint weights are renormalised (a query that has all its weight on parallel rules,
        possible only exactly on the grid with triangular sets, keeps them). ``"clamp"``:
        eq 7 literally, with the clamped consequents. In the linearization a parallel
        rule contributes no precision in either mode.
    """

    def __init__(
        self,
        sector_deg: float = 7.5,
        membership: str = "gaussian",
        width: float | None = None,
        *,
        bell_slope: float = BELL_SLOPE,
        mass_tol: float = MASS_TOL,
        parallel_tol: float = PARALLEL_TOL,
        parallel_rules: str = "drop",
    ) -> None:
        self._sector_deg = _check_sector(sector_deg)
        self._membership = _check_membership(membership)
        if width is None:
            width = default_width(membership, self._sector_deg)
        self._width_deg = check_positive(width, "width")
        if membership == "triangular" and self._width_deg <= self._sector_deg / 2.0:
            raise ValueError(
                f"width (triangle half-width) must exceed sector_deg / 2 = "
                f"{self._sector_deg / 2.0:g} so that the sets cover the circle; got {width!r}"
            )
        self._bell_slope = check_positive(bell_slope, "bell_slope")
        self._mass_tol = check_positive(mass_tol, "mass_tol")
        self._parallel_tol = _check_tol(parallel_tol)
        self._parallel_rules = check_choice(parallel_rules, "parallel_rules", PARALLEL_RULES)

        self._n = round(360.0 / self._sector_deg)
        self._sector = math.radians(self._sector_deg)
        self._width = math.radians(self._width_deg)
        self._centres = np.arange(self._n) * self._sector
        self._k, self._neglected = self._choose_k()
        self._offsets = np.arange(self._k)
        self._build_tables()

    # ------------------------------------------------------------------ configuration

    @property
    def sector_deg(self) -> float:
        """Sector size (deg)."""
        return self._sector_deg

    @property
    def membership(self) -> str:
        """Membership shape name."""
        return self._membership

    @property
    def width_deg(self) -> float:
        """Gaussian ``sigma``, bell ``a`` or triangle half-width (deg)."""
        return self._width_deg

    @property
    def bell_slope(self) -> float:
        """Bell exponent ``b`` (ignored by the other shapes)."""
        return self._bell_slope

    @property
    def parallel_rules(self) -> str:
        """How rules at parallel centres are treated (``"drop"`` or ``"clamp"``)."""
        return self._parallel_rules

    @property
    def n_sets(self) -> int:
        """Fuzzy sets per heading axis, ``n = 360 / sector``."""
        return self._n

    @property
    def n_rules(self) -> int:
        """Rules in the full table, ``n * n``."""
        return self._n * self._n

    @property
    def centres(self) -> np.ndarray:
        """Rule centres of one axis (rad), ``k * sector``, shape (n,), read-only."""
        return self._centres

    @property
    def sets_per_axis(self) -> int:
        """Sets evaluated per axis and query by the sub-area selection (``k``)."""
        return self._k

    @property
    def active_rules(self) -> int:
        """Rules evaluated per query, ``k_R * k_H`` (the same for every query)."""
        return self._k * self._k

    @property
    def neglected_mass(self) -> float:
        """Bound on the per-axis membership mass left outside the sub-area.

        The largest, over headings, sum of the fully normalised weights of the sets not
        selected (0 for triangular sets and when ``k = n``). Per axis, the renormalised
        sub-area weights then differ from the full ones by at most ``2 * neglected_mass``
        in L1 norm, so the joint rule weights by at most ``4 * neglected_mass`` (before
        any parallel rules are dropped).
        """
        return self._neglected

    def __repr__(self) -> str:
        return (
            f"TSCrossingModel(sector_deg={self._sector_deg:g}, membership={self._membership!r},"
            f" width={self._width_deg:g}, n_rules={self.n_rules},"
            f" active_rules={self.active_rules})"
        )

    # ------------------------------------------------------------------ memberships

    def axis_weights(self, phi) -> np.ndarray:
        """Normalised weights of all ``n`` sets of a heading axis, shape (..., n).

        The ``w_i(phi)`` of eq 7 without sub-area selection: in [0, 1], summing to 1 over
        ``i``, periodic in ``phi`` (distances to the centres are wrapped to ``(-pi, pi]``).
        """
        phi = _check_angles(phi)
        return _normalise_log(self._logm(wrap_angle(phi[..., None] - self._centres)))

    def active_weights(self, phi) -> tuple[np.ndarray, np.ndarray]:
        """Sub-area of a heading axis: set indices and renormalised weights, each (..., k).

        The ``k`` centres nearest to ``phi`` and their weights, renormalised to sum to 1.
        Against :meth:`axis_weights`, the mass left out is at most :attr:`neglected_mass`.
        """
        return self._select(_check_angles(phi), self._k)

    def _select(self, phi: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        t = np.mod(phi, _TWO_PI) / self._sector
        # The k consecutive centres centred on t are its k nearest: floor(t) - k/2 + 1 ...
        # for even k, round(t) - (k-1)/2 ... for odd k; both are this one expression.
        first = np.floor(t + 1.0 - 0.5 * k).astype(np.int64)
        idx = np.mod(first[..., None] + np.arange(k), self._n)
        d = wrap_angle(phi[..., None] - self._centres[idx])
        return idx, _normalise_log(self._logm(d))

    def _logm(self, d: np.ndarray) -> np.ndarray:
        return _log_membership(d, self._membership, self._width, self._bell_slope)

    def _choose_k(self) -> tuple[int, float]:
        # The selection repeats every sector, so headings in [0, sector] cover all cases.
        phi = np.linspace(0.0, self._sector, _N_OFFSETS)
        full = _normalise_log(self._logm(wrap_angle(phi[:, None] - self._centres)))
        for k in range(min(2, self._n), self._n):
            idx, _ = self._select(phi, k)
            kept = np.take_along_axis(full, idx, axis=-1).sum(axis=-1)
            neglected = float(np.max(np.clip(1.0 - kept, 0.0, 1.0)))
            if self._membership == "triangular":
                # Compact support: once the sub-area spans it, all that is left is rounding.
                if neglected <= 1e-12:
                    return k, 0.0
            elif neglected <= self._mass_tol:
                return k, neglected
        return self._n, 0.0

    # ------------------------------------------------------------------ rule tables

    def _build_tables(self) -> None:
        n = self._n
        pr, ph = np.meshgrid(self._centres, self._centres, indexing="ij")
        a = a_rh_matrix(pr, ph, parallel_tol=self._parallel_tol)

        cr, sr = np.cos(pr), np.sin(pr)
        ch, sh = np.cos(ph), np.sin(ph)
        s = cr * sh - sr * ch
        inv = 1.0 / _safe_denominator(s, self._parallel_tol)
        u_r = np.stack((cr, sr), axis=-1)
        u_h = np.stack((ch, sh), axis=-1)
        # (d x u) = (u_y, -u_x) . d is a row vector acting on x_RH through _DIFF.
        cross_h = np.stack((sh, -ch), axis=-1) @ _DIFF
        cross_r = np.stack((sr, -cr), axis=-1) @ _DIFF
        inv2 = (inv * inv)[..., None, None]
        t = np.empty((n, n, 2, 2, 4))
        # d x_c / d phi_R = (s_R / s) u_H with s_R = (d x u_H) / s
        t[..., :, 0, :] = inv2 * u_h[..., :, None] * cross_h[..., None, :]
        # d x_c / d phi_H = -(s_H / s) u_R with s_H = (d x u_R) / s
        t[..., :, 1, :] = -inv2 * u_r[..., :, None] * cross_r[..., None, :]

        n_h = np.stack((-sh, ch), axis=-1)
        m = inv[..., None, None] * u_r[..., :, None] * n_h[..., None, :]
        jp = np.concatenate((np.eye(2) + m, -m), axis=-1)

        self._parallel_flat = (np.abs(s) < self._parallel_tol).reshape(n * n)
        self._a_flat = a.reshape(n * n, 2, 4)
        self._t_flat = t.reshape(n * n, 2, 2, 4)
        self._jp_flat = jp.reshape(n * n, 2, 4)
        for arr in (self._a_flat, self._t_flat, self._jp_flat, self._parallel_flat, self._centres):
            arr.flags.writeable = False

    @property
    def a_table(self) -> np.ndarray:
        """``A_RH`` at every rule centre, (n, n, 2, 4); ``[i, j]`` is rule ``R_ij``."""
        return self._a_flat.reshape(self._n, self._n, 2, 4)

    @property
    def jacobian_tables(self) -> tuple[np.ndarray, np.ndarray]:
        """``(T, J_pos)`` of shapes (n, n, 2, 2, 4) and (n, n, 2, 4), read-only.

        The crossing Jacobian at centre ``(i, j)`` for positions ``x_RH`` is
        ``concatenate([T[i, j] @ x_RH, J_pos[i, j]], axis=-1)``, shape (2, 6).
        """
        return (
            self._t_flat.reshape(self._n, self._n, 2, 2, 4),
            self._jp_flat.reshape(self._n, self._n, 2, 4),
        )

    @property
    def parallel_table(self) -> np.ndarray:
        """Boolean (n, n): rule ``R_ij`` has parallel centres (``j - i = 0`` or ``n/2``)."""
        return self._parallel_flat.reshape(self._n, self._n)

    # ------------------------------------------------------------------ evaluation

    def rule_weights(self, x) -> tuple[np.ndarray, np.ndarray]:
        """Active rules of each query: flat rule indices ``i * n + j`` and their weights.

        Both of shape (..., k * k). The weights are ``w_i(phi_R) w_j(phi_H)`` over the
        sub-area (after dropping parallel rules, if so configured) and sum to 1.
        """
        return self._rules(_check_inputs(x))

    def _rules(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = self._k
        # both heading axes in one pass: (..., 2, k)
        idx, wa = self._select(x[..., :2], k)
        flat = idx[..., 0, :, None] * self._n + idx[..., 1, None, :]
        w = wa[..., 0, :, None] * wa[..., 1, None, :]
        flat = flat.reshape(*flat.shape[:-2], k * k)
        w = w.reshape(flat.shape)
        if self._parallel_rules == "drop":
            kept = np.where(self._parallel_flat[flat], 0.0, w)
            total = np.sum(kept, axis=-1, keepdims=True)
            ok = total > 1e-12
            w = np.where(ok, kept / np.where(ok, total, 1.0), w)
        return flat, w

    def _point_from_rules(self, x, flat, w) -> np.ndarray:
        a = np.einsum("...r,...rab->...ab", w, self._a_flat[flat])
        return np.einsum("...ab,...b->...a", a, x[..., 2:])

    def point(self, x) -> np.ndarray:
        """Fuzzy crossing point, (..., 2): eq 7, equivalently eq 54 / 56.

        ``x_c = sum_ij w_i(phi_R) w_j(phi_H) A_RH(phi_Ri, phi_Hj) x_RH`` over the active
        sub-area. Any leading batch shape is accepted, e.g. the sigma points of eq 55-57.
        Poor near parallel headings (see the module docstring).
        """
        return self._point(_check_inputs(x))

    def _point(self, x: np.ndarray) -> np.ndarray:
        # :meth:`point` on checked inputs; the sigma-point method's points (which may lie a
        # little beyond the input limits around a mean at the limit) come here directly
        return self._point_from_rules(x, *self._rules(x))

    def linearize(self, x, cov) -> tuple[np.ndarray, np.ndarray]:
        """Fuzzy statistical linearization of the crossing (eq 25-26; 6-input form, eq 32-33).

        Each active rule ``R_ij`` linearizes the crossing at its centre,
        ``J_ij = [T_ij x_RH, J_pos,ij]`` (2, 6), and ``P_ij = J_ij cov J_ij^T`` gives the
        rule's ``sigma_1,ij^2 = P_ij[0, 0]``, ``sigma_2,ij^2 = P_ij[1, 1]`` and
        ``rho_ij = P_ij[0, 1] / (sigma_1,ij sigma_2,ij)``: the paper's ``1 / (A - C^2/B)``,
        ``1 / (B - C^2/A)`` and ``-C / sqrt(AB)`` (eq 24, 32), obtained without inverting
        ``J``. They are blended with the rule weights as in eq 26,

            rho = sum w_ij rho_ij,   1/sigma_1^2 = sum w_ij / sigma_1,ij^2   (same for 2),

        and the output covariance is rebuilt as ``[[s1^2, rho s1 s2], [rho s1 s2, s2^2]]``,
        symmetric PSD because ``|rho| <= 1``.

        Parameters
        ----------
        x : array_like (..., 6)
            Mean input ``(phi_R, phi_H, x_R, y_R, x_H, y_H)``.
        cov : array_like (..., 6, 6)
            Input covariance in the same order; its leading axes broadcast against ``x``'s.
            The paper's 2-input case is ``diag(sigma_phiR^2, sigma_phiH^2, 0, 0, 0, 0)``.
            It must be symmetric positive semi-definite.

        Returns
        -------
        mean : ndarray (..., 2)
            The fuzzy crossing :meth:`point` of ``x``.
        cov : ndarray (..., 2, 2)
            Fuzzy covariance of ``(x_c, y_c)``.

        A rule at parallel centres has a rank-1 Jacobian (both heading columns along the
        common direction), so its ``P_ij`` would claim a *zero* variance across the paths
        and dominate the harmonic blend; its true spread is unbounded in every direction,
        so it contributes ``1/sigma^2 = 0``. Rule variances and blended precisions are
        floored at tiny positive values, so nothing divides by zero and the result is
        always finite: when every active rule is parallel (only possible for triangular
        sets exactly on the grid) the variances come out as 1e60, i.e. "unknown".
        """
        x = _check_inputs(x)
        cov = as_covariance(cov, "cov", 6)[0]
        check_crossing_scale(cov=cov)
        batch = np.broadcast_shapes(x.shape[:-1], cov.shape[:-2])
        x = np.broadcast_to(x, (*batch, 6))
        flat, w = self._rules(x)

        j_head = np.einsum("...rack,...k->...rac", self._t_flat[flat], x[..., 2:])
        jac = np.concatenate((j_head, self._jp_flat[flat]), axis=-1)
        p = jac @ cov[..., None, :, :] @ np.swapaxes(jac, -1, -2)

        v1 = np.maximum(p[..., 0, 0], _VAR_FLOOR)
        v2 = np.maximum(p[..., 1, 1], _VAR_FLOOR)
        # sqrt before multiplying: v1 * v2 of two floored variances underflows to 0
        rho_ij = np.clip(p[..., 0, 1] / (np.sqrt(v1) * np.sqrt(v2)), -1.0, 1.0)
        w_prec = np.where(self._parallel_flat[flat], 0.0, w)

        rho = np.clip(np.sum(w * rho_ij, axis=-1), -1.0, 1.0)
        s1 = 1.0 / np.sqrt(np.maximum(np.sum(w_prec / v1, axis=-1), _PREC_FLOOR))
        s2 = 1.0 / np.sqrt(np.maximum(np.sum(w_prec / v2, axis=-1), _PREC_FLOOR))
        out = cov_from_std_rho(np.stack((s1, s2), axis=-1), rho)
        return self._point_from_rules(x, flat, w), out


def _check_angles(phi) -> np.ndarray:
    phi = np.asarray(phi, dtype=np.float64)
    if not np.all(np.isfinite(phi)):
        raise ValueError("phi must be finite")
    return phi


_MODEL_OPTIONS = ("width", "bell_slope", "mass_tol", "parallel_tol", "parallel_rules")


def get_model(sector_deg: float = 7.5, membership: str = "gaussian", **options) -> TSCrossingModel:
    """Shared :class:`TSCrossingModel`, built once per configuration (``functools.lru_cache``).

    ``options`` are the keyword-only constructor arguments (``width``, ``bell_slope``,
    ``mass_tol``, ``parallel_tol``, ``parallel_rules``). The model's tables are read-only,
    so sharing one instance is safe. The arguments are checked before the cache is
    consulted, so a list or a bool is a ``ValueError`` naming the parameter (not
    "unhashable", and never a cache hit for an equal-hashing value such as ``True == 1``).
    """
    unknown = set(options) - set(_MODEL_OPTIONS)
    if unknown:
        raise ValueError(f"unknown model option(s) {sorted(unknown)}; allowed: "
                         f"{list(_MODEL_OPTIONS)}")
    key = {"sector_deg": _check_sector(sector_deg), "membership": _check_membership(membership)}
    for name, value in options.items():
        if name == "parallel_rules":
            key[name] = check_choice(value, name, PARALLEL_RULES)
        elif name == "parallel_tol":
            key[name] = _check_tol(value)
        elif not (name == "width" and value is None):
            key[name] = check_positive(value, name)
    return _cached_model(**key)


@functools.lru_cache(maxsize=32)
def _cached_model(sector_deg: float, membership: str, **options) -> TSCrossingModel:
    return TSCrossingModel(sector_deg, membership, **options)
