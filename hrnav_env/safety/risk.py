"""Collision risk from a crossing-point estimate: the cost signal of ``HRCrossing-v0``.

The model asks: *what is the probability that robot and human occupy the crossing at
the same time?*

Each agent reaches the crossing ``x_c`` after ``t = (x_c - p) . u / v`` (distance along its
heading over its speed). The arrival-time gap ``dt = t_R - t_H`` is, to first order in the
crossing point,

    dt ~ N(mu, sigma^2),   mu = s_R / v_R - s_H / v_H,
    sigma^2 = a^T Sigma_c a + sigma_floor^2,   a = u_R / v_R - u_H / v_H,

with ``Sigma_c`` the crossing covariance (from any method of
:func:`hrnav_env.core.estimate_crossing`) and ``sigma_floor`` a small floor that keeps the
risk a smooth function when ``Sigma_c`` vanishes. Two discs of radii ``r_R, r_H`` moving
through the crossing overlap in time when ``|dt| < w`` with the window

    w = d (1 / v_R + 1 / v_H),   d = r_R + r_H + margin,

(each agent is within ``d`` of the crossing for ``2 d / v`` seconds). The risk is

    risk = P(|dt| < w) = Phi((w - mu) / sigma) - Phi((-w - mu) / sigma)   in [0, 1].

Speeds are floored at ``v_min`` (a stopped robot far from the crossing arrives "late",
one standing on it occupies it for a long window). The risk is 0 when the paths are
(nearly) parallel, when an agent has already cleared the crossing (``s < -d``), or when
the earlier arrival is beyond ``horizon`` seconds.

Everything here works on plain floats (one problem per call, as the environment needs
it every step) and imports only :mod:`math`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..core._checks import check_positive

_SQRT1_2 = 1.0 / math.sqrt(2.0)


@dataclass(frozen=True)
class RiskConfig:
    """Parameters of the crossing-time collision-risk model (units in brackets).

    Attributes
    ----------
    margin : float
        Extra clearance added to the sum of the radii [m]. Default 0.2.
    v_min : float
        Speed floor for times to the crossing [m/s]. Default 0.1.
    sigma_floor : float
        Minimum std of the arrival-time gap [s]. Default 0.1.
    horizon : float
        No risk when the earlier agent arrives later than this [s]. Default 10.
    parallel_sin : float
        No risk when ``|sin(crossing angle)|`` is below this (paths nearly parallel: the
        crossing is ill-defined; proximity is covered by the discomfort cost). Default 0.05.
    """

    margin: float = 0.2
    v_min: float = 0.1
    sigma_floor: float = 0.1
    horizon: float = 10.0
    parallel_sin: float = 0.05

    def __post_init__(self):
        check_positive(self.margin, "risk.margin", allow_zero=True)
        for name in ("v_min", "sigma_floor", "horizon"):
            check_positive(getattr(self, name), f"risk.{name}")
        if not (0.0 <= check_positive(self.parallel_sin, "risk.parallel_sin",
                                      allow_zero=True) < 1.0):
            raise ValueError(f"risk.parallel_sin must be in [0, 1); got {self.parallel_sin!r}")


def collision_risk(
    s_robot: float,
    s_human: float,
    sin_angle: float,
    cov_xx: float,
    cov_xy: float,
    cov_yy: float,
    phi_robot: float,
    phi_human: float,
    v_robot: float,
    v_human: float,
    radius_sum: float,
    cfg: RiskConfig,
) -> tuple[float, float, float]:
    """Probability that both agents occupy the crossing together (module docstring).

    ``s_robot, s_human`` are the signed distances to the crossing (m), ``cov_*`` the
    crossing covariance entries (m^2), ``phi_*`` the headings (rad), ``v_*`` the speeds
    (m/s), ``radius_sum = r_R + r_H`` (m). Returns ``(risk, mu, sigma)`` with ``mu`` and
    ``sigma`` the mean and std of the arrival-time gap ``t_R - t_H`` (s); ``risk`` is 0
    (and ``mu = sigma = 0``) where the model does not apply.
    """
    d = radius_sum + cfg.margin
    if abs(sin_angle) < cfg.parallel_sin or s_robot < -d or s_human < -d:
        return 0.0, 0.0, 0.0
    vr = v_robot if v_robot > cfg.v_min else cfg.v_min
    vh = v_human if v_human > cfg.v_min else cfg.v_min
    t_r = s_robot / vr
    t_h = s_human / vh
    if min(t_r, t_h) > cfg.horizon:
        return 0.0, 0.0, 0.0
    ax = math.cos(phi_robot) / vr - math.cos(phi_human) / vh
    ay = math.sin(phi_robot) / vr - math.sin(phi_human) / vh
    var = ax * ax * cov_xx + 2.0 * ax * ay * cov_xy + ay * ay * cov_yy
    sigma = math.sqrt(max(var, 0.0) + cfg.sigma_floor * cfg.sigma_floor)
    mu = t_r - t_h
    w = d * (1.0 / vr + 1.0 / vh)
    k = _SQRT1_2 / sigma
    risk = 0.5 * (math.erf((w - mu) * k) - math.erf((-w - mu) * k))
    return min(1.0, max(0.0, risk)), mu, sigma
