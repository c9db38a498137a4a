"""Collision risk from a crossing-point estimate: the cost signal of ``HRCrossing-v0``.

The event
---------
The cost is a probability, so it is calibrated against one event, defined here and
nowhere else (:func:`conflict_event`): **a conflict** is the robot's and the pedestrian's
bodies coming within ``margin`` of each other (centre distance below
``d = r_R + r_H + margin``) at this step or a later one. The model below predicts it
assuming the robot *holds its current command* (drives on along its heading at the
commanded speed) and the pedestrian walks on as its tracked state and its heading
process say; ``python -m hrnav_env.calibration`` measures how well it does
(docs/calibration/report.md).

The model (arrival-time gap at the crossing)
--------------------------------------------
Each agent reaches the crossing ``x_c`` of the two paths after ``t_R`` (the robot: from its
current speed ``v_0`` to the commanded ``v_c`` at the acceleration limit, then cruising,
:func:`robot_arrival`) and ``t_H = s_H / v_H``, with ``s`` the signed distance along the
agent's heading. For two discs on straight lines at constant speeds, the smallest centre
distance is ``|dt| |sin theta| / |a|`` with ``dt = t_R - t_H`` the arrival-time gap,
``theta`` the crossing angle and ``a = u_R / v_R - u_H / v_H`` (``u`` the headings, ``v_R``
the robot's speed when it arrives), so the bodies come within ``d`` exactly when

    |dt| < w,   w = d |a| / |sin theta|                         (exact window)

To first order in the crossing point and the pedestrian's speed,

    dt ~ N(mu, sigma^2),   mu = t_R(s_R) - s_H / v_H,
    sigma^2 = a^T Sigma_c a + (s_H / v_H^2)^2 var(v_H) + sigma_floor^2,

with ``(s_R, s_H)`` the method's crossing *mean* projected on both paths and ``Sigma_c`` its
covariance: the paper's estimate (any method of :func:`hrnav_env.core.estimate_crossing`)
of the inputs' uncertainty propagated **to the time of arrival**
(:mod:`hrnav_env.perception.arrival`: the paper's moving case, Table 3, recomputed every
step), and ``var(v_H)`` the tracker's speed variance. The risk is

    risk = P(|dt| < w) = Phi((w - m) / s) - Phi((-w - m) / s)   in [0, 1],

with ``(m, s)`` the gap's posterior under a prior over encounters (next paragraph).

The prior over arrival-time gaps
--------------------------------
``N(mu, sigma^2)`` is what the tracked state says about the gap with nothing known
beforehand: a flat prior over the pedestrian's timing. The encounters of the default
scenario are not spread that way: 80 % of its episodes are drawn as conflicts, with a gap
uniform in ``+-max_gap`` (2 s). With a flat prior the forecast ignores that population
(no regression to its mean), and it under-predicted by 0.04-0.13 in every middle
reliability bin, mostly in an episode's first two seconds, where ``sigma`` is largest
(README, Calibration).
A Gaussian prior ``dt ~ N(0, s_p^2)`` (``RiskConfig.gap_prior_std``) combined with the
tracked gap as its likelihood gives the conjugate posterior (:func:`gap_posterior`)

    m = k mu,   s^2 = k sigma^2,   k = s_p^2 / (s_p^2 + sigma^2),

which shrinks an uncertain timing towards a conflict and leaves a sure one (``sigma <<
s_p``) as it is: the crossing covariance decides how far the prior pulls. ``s_p`` is
fitted on the calibration-fit seeds (``python -m hrnav_env.calibration --fit``);
``RiskConfig.gap_prior = False`` gives back the flat prior (``k = 1``, bit for bit). The
prior acts on the crossing's arrival-time gap only; the closest-approach fallback keeps
its flat prior.

Where this gives no answer -- a pedestrian who stands, paths within ``parallel_sin`` of
parallel (head-on, or walking along the robot's path), a crossing behind an agent
(``s < -d``: cleared, or the lines of a shallow head-on course crossing behind the
pedestrian), or a first arrival beyond ``horizon`` seconds -- :func:`passing_risk` scores
the closest approach of the two straight motions instead; for straight motions at
constant speeds the two are the same geometry, and the closest approach is defined at
every angle. It is 0 for bodies moving apart. A robot commanded below ``v_min`` is
stopping: it stands at its stopping point (:func:`halted_robot`) and the closest approach
is scored with it standing there. The robot's episode ends at its goal
(:func:`robot_path_end`): a conflict it cannot reach before then narrows the window by
:func:`goal_window_factor` (to nothing if the goal comes first).
:func:`conflict_probability` is the last formula alone, so the calibration study can
score variants (a zero crossing covariance, the "mean only" baseline) from the same
terms.

Everything above works on plain floats (one problem per call, as the environment needs
it every step) and uses only :mod:`math`; the ``*_batch`` twins at the end of the module
compute the same numbers on numpy arrays (one call per step for a vector of envs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .._validate import check_flag, check_integer, check_real
from ..core._checks import float64_broadcast as _f64
from ..perception.arrival import grown_heading_variances, grown_heading_variances_batch

_SQRT1_2 = 1.0 / math.sqrt(2.0)


@dataclass(frozen=True)
class RiskConfig:
    """Parameters of the arrival-time collision-risk model (units in brackets).

    Attributes
    ----------
    margin : float
        Clearance between the bodies that counts as a conflict [m], in [0, 5]. Default 0.2.
    v_min : float
        Speed floor for times to the crossing [m/s], in [0.01, 5]. Default 0.1.
    sigma_floor : float
        Minimum std of the arrival-time gap [s], in [0.001, 10]: the timing error left when
        every input is known (the discrete control step, the bodies not being discs on
        lines). Default 0.05.
    horizon : float
        No risk when the earlier agent arrives later than this [s], in (0, 1000].
        Default 10.
    parallel_sin : float
        Below this ``|sin(crossing angle)|`` the crossing is ill-defined (paths nearly
        parallel) and :func:`passing_risk` takes over, in [0, 1). Default 0.05.
    robot_heading_rate : float
        Growth of the robot's heading variance per second of look-ahead [rad^2/s], in
        [0, 10]: how much the robot's own path may bend before the crossing (its
        controller, odometry corrections). Default 0, fitted on calibration-fit seeds
        only (``python -m hrnav_env.calibration --fit``; the fit's table is in
        docs/calibration/report.md).
    grow_to_arrival : bool
        Grow the input uncertainty to the time of arrival before the crossing is
        estimated (:mod:`hrnav_env.perception.arrival`). False gives the paper's static
        estimate from the present uncertainty only (an ablation: overconfident, see the
        calibration report). Default True.
    goal_direction : bool
        Estimate the pedestrian's goal direction from its track
        (:mod:`hrnav_env.perception.intent`) and predict its straight line along the
        *chord heading* that reverts from the tracked heading toward it, with the smaller
        variance that knowing the direction leaves (:mod:`hrnav_env.perception.arrival`).
        The robot then uses that heading everywhere (crossing, risk, observation); the
        closest-approach fallback keeps the unconditioned growth. Needs
        ``grow_to_arrival``. Default False (off in every shipped model; the calibration
        report scores it beside the default).
    heading_nodes : int
        0 (default) or 2-21: score the risk as the expectation over the pedestrian's
        chord heading by Gauss-Hermite quadrature with this many nodes
        (:func:`hrnav_env.perception.arrival.heading_quadrature`) instead of folding the
        heading's growth into the Gaussian arrival-time gap: at each node the crossing is
        re-estimated with the tracker's present covariance and scored by
        :func:`conflict_risk` (no growth), and the node risks are averaged with the
        quadrature weights. The crossing the robot observes stays the grown estimate.
        ``n`` times the risk's cost per step; the calibration report scores 7 nodes.
        Each node's gap gets the prior of ``gap_prior_std`` (a per-node posterior).
    gap_prior : bool
        Score the arrival-time gap's posterior under a prior over encounters (module
        docstring, "The prior over arrival-time gaps"). False gives the flat prior: the
        tracked gap alone, the model before stop 20, bit for bit. Default True.
    gap_prior_std : float
        Std ``s_p`` of that prior [s], in [0.1, 1000]. Default 2.0, fitted on
        calibration-fit seeds only (``python -m hrnav_env.calibration --fit``; the fit's
        table is in docs/calibration/report.md). It describes the encounters of the
        default scenario; refit it for another population of encounters.
    """

    margin: float = 0.2
    v_min: float = 0.1
    sigma_floor: float = 0.05
    horizon: float = 10.0
    parallel_sin: float = 0.05
    robot_heading_rate: float = 0.0
    grow_to_arrival: bool = True
    goal_direction: bool = False
    heading_nodes: int = 0
    gap_prior: bool = True
    gap_prior_std: float = 2.0

    def __post_init__(self):
        check_real(self.margin, "risk.margin", 0.0, 5.0, unit="m")
        check_real(self.v_min, "risk.v_min", 0.01, 5.0, unit="m/s")
        check_real(self.sigma_floor, "risk.sigma_floor", 1e-3, 10.0, unit="s")
        check_real(self.horizon, "risk.horizon", 0.0, 1000.0, lo_open=True, unit="s")
        check_real(self.parallel_sin, "risk.parallel_sin", 0.0, 1.0, hi_open=True)
        check_real(self.robot_heading_rate, "risk.robot_heading_rate", 0.0, 10.0,
                   unit="rad^2/s")
        # frozen dataclass: store the plain bool (numpy bools accepted)
        object.__setattr__(self, "grow_to_arrival",
                           check_flag(self.grow_to_arrival, "risk.grow_to_arrival"))
        object.__setattr__(self, "goal_direction",
                           check_flag(self.goal_direction, "risk.goal_direction"))
        nodes = check_integer(self.heading_nodes, "risk.heading_nodes", 0, 21)
        if nodes == 1:
            raise ValueError("risk.heading_nodes must be 0 (off) or an integer in [2, 21]; "
                             "got 1")
        object.__setattr__(self, "heading_nodes", nodes)
        object.__setattr__(self, "gap_prior", check_flag(self.gap_prior, "risk.gap_prior"))
        object.__setattr__(self, "gap_prior_std", check_real(
            self.gap_prior_std, "risk.gap_prior_std", 0.1, 1000.0, unit="s"))
        if self.goal_direction and not self.grow_to_arrival:
            raise ValueError("risk.goal_direction needs risk.grow_to_arrival=True (the "
                             "goal estimate acts through the growth to the arrival time)")

    @property
    def prior_std(self) -> float:
        """The prior's std for :func:`gap_posterior`: ``gap_prior_std`` with the prior on,
        ``math.inf`` (a flat prior) without it."""
        return self.gap_prior_std if self.gap_prior else math.inf


class ConflictRisk(NamedTuple):
    """One step's risk and the terms it is made of (module docstring).

    ``risk`` in [0, 1]; ``mu``/``sigma`` mean and std of the arrival-time gap (s);
    ``window`` the exact half-width ``w`` (s); ``var_crossing = a^T Sigma_c a`` and
    ``var_speed`` the crossing's and the pedestrian speed's parts of ``sigma^2`` (s^2);
    ``t_robot``/``t_human`` the arrival times (s) and ``v_arrival`` the robot's speed when
    it arrives (m/s). ``applies`` is False (and all terms 0) where the model gives no risk.
    Where the paths have no usable crossing (:func:`passing_risk`: a standing pedestrian,
    or parallel paths) ``passing`` is True and ``mu``, ``sigma``, ``window`` are the miss
    distance, its std and the clearance ``d`` (m), ``var_crossing`` its variance (m^2).
    """

    risk: float
    mu: float
    sigma: float
    window: float
    var_crossing: float
    var_speed: float
    t_robot: float
    t_human: float
    v_arrival: float
    applies: bool
    passing: bool = False


NO_RISK = ConflictRisk(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False)


def robot_arrival(s: float, v0: float, v_cmd: float, accel: float,
                  v_min: float) -> tuple[float, float]:
    """Time (s) for the robot to cover ``s`` metres, and its speed then (m/s).

    The robot goes from its speed ``v0`` to the commanded ``v_cmd`` (floored at ``v_min``) at
    ``accel`` (m/s^2, up or down), then cruises (the floor keeps a stopped robot's time
    finite: it "arrives" late). ``s <= 0`` (the crossing is behind) gives
    ``s / max(v0, v_min)`` (<= 0) at the current speed.
    """
    vc = v_cmd if v_cmd > v_min else v_min
    if s <= 0.0:
        return s / (v0 if v0 > v_min else v_min), (v0 if v0 > v_min else v_min)
    v0 = v0 if v0 > 0.0 else 0.0  # the ramp starts from the true speed, even from rest
    dv = vc - v0
    d_ramp = abs(vc * vc - v0 * v0) / (2.0 * accel)
    if s >= d_ramp:
        return abs(dv) / accel + (s - d_ramp) / vc, vc
    if dv > 0.0:  # still speeding up when it arrives
        v = math.sqrt(v0 * v0 + 2.0 * accel * s)
        return (v - v0) / accel, v
    v = math.sqrt(max(v0 * v0 - 2.0 * accel * s, vc * vc))  # still slowing down
    return (v0 - v) / accel, v


def conflict_probability(mu: float, sigma: float, window: float,
                         prior_std: float = math.inf) -> float:
    """``P(|dt| < window)`` for ``dt ~ N(mu, sigma^2)``, ``sigma > 0`` (module docstring);
    with a finite ``prior_std``, for ``dt`` from the gap's posterior under that prior
    (:func:`gap_posterior`)."""
    if prior_std != math.inf:
        mu, sigma = gap_posterior(mu, sigma, prior_std)
    k = _SQRT1_2 / sigma
    p = 0.5 * (math.erf((window - mu) * k) - math.erf((-window - mu) * k))
    return 0.0 if p < 0.0 else (1.0 if p > 1.0 else p)


def gap_posterior(mu: float, sigma: float, prior_std: float) -> tuple[float, float]:
    """Posterior mean and std (s) of the arrival-time gap: the tracked gap ``N(mu,
    sigma^2)`` as the likelihood, ``N(0, prior_std^2)`` as the prior (module docstring):
    ``(k mu, sqrt(k) sigma)``, ``k = prior_std^2 / (prior_std^2 + sigma^2)``. An infinite
    ``prior_std`` returns ``(mu, sigma)`` unchanged."""
    if prior_std == math.inf:
        return mu, sigma
    p2 = prior_std * prior_std
    k = p2 / (p2 + sigma * sigma)
    return k * mu, math.sqrt(k) * sigma


def robot_path_end(phi: float, x: float, y: float, goal_x: float, goal_y: float,
                   goal_tolerance: float, trig=None) -> float:
    """How far (m) the robot drives along its heading ``phi`` from ``(x, y)`` before its
    episode ends at the goal: where the straight line first enters the disc of radius
    ``goal_tolerance`` (m) around ``(goal_x, goal_y)``; 0 inside the disc, ``inf`` when
    the line misses it or the goal is behind.

    The risk model's robot holds its command, so this is as far as its path goes: the
    episode (and with it every later step's event, :func:`conflict_event`) stops there.
    ``trig``: ``(cos, sin)`` of ``phi`` when the caller has them.
    """
    gx, gy = goal_x - x, goal_y - y
    c, s = (math.cos(phi), math.sin(phi)) if trig is None else trig
    along = gx * c + gy * s
    across = gy * c - gx * s
    rest = goal_tolerance * goal_tolerance - across * across
    if rest < 0.0:
        return math.inf
    half = math.sqrt(rest)
    if along + half < 0.0:
        return math.inf
    return along - half if along > half else 0.0


def _arrival(
    xc: float, yc: float, cov_xx: float, cov_xy: float, cov_yy: float,
    phi_robot: float, x_robot: float, y_robot: float,
    phi_human: float, x_human: float, y_human: float,
    v0_robot: float, v_cmd: float, v_human: float, var_v_human: float,
    radius_sum: float, accel: float, cfg: RiskConfig, window_scale: float = 1.0,
) -> ConflictRisk | None:
    """:func:`arrival_risk`, or None where it gives no risk: the paths are within
    ``cfg.parallel_sin`` of parallel, the crossing is behind an agent (``s < -d``) or
    the earlier arrival beyond the horizon. :func:`conflict_risk` then scores the
    closest approach instead: on a shallow-angled (e.g. head-on) course the lines may
    cross behind the pedestrian, or far ahead, while the bodies meet within seconds."""
    cr, sr = math.cos(phi_robot), math.sin(phi_robot)
    ch, sh = math.cos(phi_human), math.sin(phi_human)
    sin_a = cr * sh - sr * ch
    d = radius_sum + cfg.margin
    s_r = (xc - x_robot) * cr + (yc - y_robot) * sr
    s_h = (xc - x_human) * ch + (yc - y_human) * sh
    if abs(sin_a) < cfg.parallel_sin or s_r < -d or s_h < -d:
        return None
    v_min = cfg.v_min
    vh = v_human if v_human > v_min else v_min
    t_r, vr = robot_arrival(s_r, v0_robot, v_cmd, accel, v_min)
    t_h = s_h / vh
    if (t_r if t_r < t_h else t_h) > cfg.horizon:
        return None
    ax = cr / vr - ch / vh
    ay = sr / vr - sh / vh
    var_c = ax * ax * cov_xx + 2.0 * ax * ay * cov_xy + ay * ay * cov_yy
    var_c = var_c if var_c > 0.0 else 0.0
    g = s_h / (vh * vh)
    var_v = g * g * var_v_human
    floor = cfg.sigma_floor
    sigma = math.sqrt(var_c + var_v + floor * floor)
    mu = t_r - t_h
    # |v_R u_R - v_H u_H| / (v_R v_H) = |u_R / v_H - u_H / v_R| has the norm of ``a``
    # (both squared are 1/v_R^2 + 1/v_H^2 - 2 cos(theta) / (v_R v_H)): the exact window
    w = d * window_scale * math.hypot(ax, ay) / abs(sin_a)
    return ConflictRisk(conflict_probability(mu, sigma, w, cfg.prior_std), mu, sigma, w,
                        var_c, var_v, t_r, t_h, vr, True)


def arrival_risk(
    xc: float, yc: float, cov_xx: float, cov_xy: float, cov_yy: float,
    phi_robot: float, x_robot: float, y_robot: float,
    phi_human: float, x_human: float, y_human: float,
    v0_robot: float, v_cmd: float, v_human: float, var_v_human: float,
    radius_sum: float, accel: float, cfg: RiskConfig, *, window_scale: float = 1.0,
) -> ConflictRisk:
    """Probability that the bodies come within ``cfg.margin`` (module docstring).

    ``(xc, yc)`` and ``cov_*`` are the crossing mean and covariance (m, m^2) by the chosen
    method; ``phi_*, x_*, y_*`` the agents' estimated poses (rad, m); ``v0_robot`` the
    robot's present and ``v_cmd`` its commanded speed (m/s), ``accel`` its acceleration
    limit (m/s^2); ``v_human`` the pedestrian's speed and ``var_v_human`` its variance
    ((m/s)^2); ``radius_sum = r_R + r_H`` (m). No risk where the crossing is behind an
    agent, beyond the horizon, or the paths are (nearly) parallel. ``window_scale`` in
    [0, 1] shrinks the window ``w`` (:func:`goal_window_factor`).
    """
    res = _arrival(xc, yc, cov_xx, cov_xy, cov_yy, phi_robot, x_robot, y_robot, phi_human,
                   x_human, y_human, v0_robot, v_cmd, v_human, var_v_human, radius_sum,
                   accel, cfg, window_scale)
    return NO_RISK if res is None else res


def _relative_motion(phi_robot: float, x_robot: float, y_robot: float, phi_human: float,
                     x_human: float, y_human: float, v_cmd: float, v_human: float):
    """Pedestrian minus robot for two straight motions at constant speeds (the robot at
    ``v_cmd`` along ``phi_robot``, floored at 0): ``(rx, ry, wx, wy, w2, vr)``, relative
    position, relative velocity, its squared norm and the robot's speed. The closest
    approach is at ``t* = -(r . w) / w2``."""
    vr = v_cmd if v_cmd > 0.0 else 0.0
    wx = v_human * math.cos(phi_human) - vr * math.cos(phi_robot)
    wy = v_human * math.sin(phi_human) - vr * math.sin(phi_robot)
    return x_human - x_robot, y_human - y_robot, wx, wy, wx * wx + wy * wy, vr


def passing_risk(
    phi_robot: float, x_robot: float, y_robot: float, var_phi_robot: float,
    var_pos_robot: float, phi_human: float, x_human: float, y_human: float, cov_pos_human,
    var_phi_human: float, v_cmd: float, v_human: float, radius_sum: float,
    walk_sigma: float, walk_tau: float, cfg: RiskConfig, *, window_scale: float = 1.0,
) -> ConflictRisk:
    """Probability of a conflict where the paths have no usable crossing: the pedestrian
    stands (``v_human = 0``), walks (nearly) parallel to the robot -- head-on or along
    its path --, or the crossing of the two lines is behind one of them.

    Both keep their velocities (the robot at ``v_cmd`` along ``phi_robot``): the relative
    position ``r`` (pedestrian minus robot) and velocity ``w`` give the time of closest
    approach ``t* = -r.w / |w|^2`` and the miss distance ``e = (r x w) / |w|``, the offset
    across the relative motion. The conflict is ``|e| < d = r_R + r_H + margin`` at some
    ``t*`` in ``[0, horizon]``, or now if the bodies are already that close; with

        e ~ N(e, n^T (Sigma_H + var(p_R) I) n + t*^2 (v_H^2 var(phi_H) + v_R^2 var(phi_R))
                + (sigma_floor |w|)^2),

    ``n`` the unit normal to ``w``, ``Sigma_H`` the pedestrian's position covariance
    ``cov_pos_human`` (2x2 nested sequence) and ``var(phi_*)`` the present heading
    variances grown over ``t*`` as for the crossing
    (:func:`hrnav_env.perception.grown_heading_variances`, with the pedestrian's heading
    process ``walk_sigma``, ``walk_tau``), the risk is
    ``P(|e| < d)``. ``mu``, ``sigma`` and ``window`` of the result are ``e``, its std and
    ``d`` (m); ``t_robot`` is ``t*``. ``window_scale`` in [0, 1] shrinks ``d`` in ``P(|e| <
    d)`` (:func:`goal_window_factor`).
    """
    d = radius_sum + cfg.margin
    rx, ry, wx, wy, w2, vr = _relative_motion(phi_robot, x_robot, y_robot, phi_human,
                                              x_human, y_human, v_cmd, v_human)
    dist = math.hypot(rx, ry)
    if w2 < 1e-12:  # neither moves relative to the other: a conflict only if it is now
        return NO_RISK if dist >= d else ConflictRisk(1.0, dist, 0.0, d, 0.0, 0.0, 0.0, 0.0,
                                                     vr, True, True)
    t_star = -(rx * wx + ry * wy) / w2
    if t_star > cfg.horizon or (t_star < 0.0 and dist >= d):
        return NO_RISK  # too far ahead, or moving apart and clear
    t = t_star if t_star > 0.0 else 0.0
    wn = math.sqrt(w2)
    nx, ny = -wy / wn, wx / wn
    e = rx * nx + ry * ny
    (sxx, sxy), (_, syy) = cov_pos_human
    g_r, g_h = grown_heading_variances(t, var_phi_robot, var_phi_human, walk_sigma, walk_tau,
                                       cfg.robot_heading_rate)
    var = (nx * nx * sxx + 2.0 * nx * ny * sxy + ny * ny * syy + var_pos_robot
           + t * t * (v_human * v_human * g_h + vr * vr * g_r))
    floor = cfg.sigma_floor * wn
    sigma = math.sqrt((var if var > 0.0 else 0.0) + floor * floor)
    dw = d * window_scale
    return ConflictRisk(conflict_probability(e, sigma, dw), e, sigma, dw, var, 0.0, t, 0.0,
                        vr, True, True)


def goal_window_factor(phi_robot: float, x_robot: float, y_robot: float,
                       phi_human: float, x_human: float, y_human: float, v0_robot: float,
                       v_cmd: float, v_human: float, radius_sum: float, accel: float,
                       cfg: RiskConfig, path_end: float) -> float:
    """How much of the conflict window is left when the robot's episode ends at its goal.

    For straight motions at constant speeds (the robot at ``v_cmd``) the centre distance
    is ``sqrt(e^2 + |w|^2 (t - t*)^2)`` (miss distance ``e``, relative speed ``|w|``,
    closest approach at ``t*``, :func:`passing_risk`), so the bodies first come within
    ``d = r_R + r_H + margin`` at ``t* - sqrt(d^2 - e^2) / |w|``. The robot covers the
    ``path_end`` metres to its goal (:func:`robot_path_end`) in :func:`robot_arrival`'s
    time ``t_end``; the episode, and every event it could hold (:func:`conflict_event`),
    is over then. A conflict before ``t_end`` needs ``|e| < d f`` with

        f = sqrt(1 - ((t* - t_end) |w| / d)^2)   (t_end < t*; 1 otherwise; 0 if negative).

    The arrival-time window shrinks by the same ``f`` (``|dt| < w`` exactly when
    ``|e| < d``, linearly). ``path_end = inf`` gives 1.
    """
    if path_end == math.inf:
        return 1.0
    rx, ry, wx, wy, w2, _ = _relative_motion(phi_robot, x_robot, y_robot, phi_human,
                                             x_human, y_human, v_cmd, v_human)
    if w2 < 1e-12:  # no relative motion: touching now or never, the goal changes nothing
        return 1.0
    t_star = -(rx * wx + ry * wy) / w2
    t_end = robot_arrival(path_end, v0_robot, v_cmd, accel, cfg.v_min)[0]
    if t_end >= t_star:
        return 1.0
    q = (t_star - t_end) * math.sqrt(w2) / (radius_sum + cfg.margin)
    return math.sqrt(1.0 - q * q) if q < 1.0 else 0.0


def halted_robot(phi_robot: float, x_robot: float, y_robot: float, v0_robot: float,
                 accel: float, path_end: float) -> tuple[float, float, float, float]:
    """Where a robot commanded below ``v_min`` stands: ``(x, y, 0.0, path_end)``.

    :func:`robot_arrival` floors the commanded speed at ``v_min`` so that an arrival time
    stays finite; for a robot that is stopping, that models a creep onto every crossing
    ahead of it, and a robot waiting for a crowd to pass would be charged for conflicts
    that never come. A stopping robot instead brakes at ``accel`` from ``v0_robot`` and
    stands at its stopping point ``x + v0^2 / (2 accel) u`` (``u`` its heading); the risk
    is the closest approach of the pedestrian to a robot standing there
    (:func:`passing_risk` with ``v_cmd = 0``). Its episode ends at the goal only if the
    goal comes within the braking distance: ``path_end`` beyond it becomes ``inf``. (The
    robot is placed at its stopping point at once: the braking lasts ``v0 / accel``, under
    a second at the default limits.)
    """
    v0 = v0_robot if v0_robot > 0.0 else 0.0
    d_stop = v0 * v0 / (2.0 * accel)
    return (x_robot + d_stop * math.cos(phi_robot), y_robot + d_stop * math.sin(phi_robot),
            0.0, path_end if path_end <= d_stop else math.inf)


def conflict_risk(
    xc: float, yc: float, cov_xx: float, cov_xy: float, cov_yy: float,
    phi_robot: float, x_robot: float, y_robot: float, var_phi_robot: float,
    var_pos_robot: float, phi_human: float, x_human: float, y_human: float, cov_human,
    v0_robot: float, v_cmd: float, v_human: float, var_v_human: float, radius_sum: float,
    accel: float, walking_speed: float, walk_sigma: float, walk_tau: float, cfg: RiskConfig,
    *, path_end: float = math.inf,
) -> ConflictRisk:
    """The step's risk: :func:`arrival_risk` where the paths cross usably, else
    :func:`passing_risk` -- the pedestrian stands (``v_human < walking_speed``), the robot
    is stopping (``v_cmd < cfg.v_min``: it stands at its stopping point,
    :func:`halted_robot`), or :func:`arrival_risk` gives no risk (parallel paths, the
    crossing behind an agent or beyond the horizon, the episode ending at the goal first):
    for straight motions at
    constant speeds the two are the same geometry (``|dt| < w`` exactly when the miss
    distance is below ``d``), and the closest approach stays well defined where the
    crossing point is not (a shallow-angled head-on course).

    Crossing ``(xc, yc, cov_*)`` as for :func:`arrival_risk`; ``cov_human`` the tracker's
    present ``(phi, x, y)`` covariance (3x3 nested sequence) and ``var_phi_robot``,
    ``var_pos_robot`` the odometry's present variances, which :func:`passing_risk` grows
    over its own look-ahead; ``path_end`` where the robot's episode ends at its goal
    (m along its heading, :func:`robot_path_end`), which shrinks the window
    (:func:`goal_window_factor`; no risk when the robot gets there before the bodies can
    touch).
    """
    standing = v_human < walking_speed
    halted = v_cmd < cfg.v_min
    if halted:
        x_robot, y_robot, v_cmd, path_end = halted_robot(phi_robot, x_robot, y_robot,
                                                         v0_robot, accel, path_end)
    f = goal_window_factor(phi_robot, x_robot, y_robot, phi_human, x_human, y_human,
                           v0_robot, v_cmd, 0.0 if standing else v_human, radius_sum, accel,
                           cfg, path_end)
    if f == 0.0:
        return NO_RISK
    if not (standing or halted):
        res = _arrival(xc, yc, cov_xx, cov_xy, cov_yy, phi_robot, x_robot, y_robot,
                       phi_human, x_human, y_human, v0_robot, v_cmd, v_human, var_v_human,
                       radius_sum, accel, cfg, f)
        if res is not None:
            return res
    ch = cov_human
    return passing_risk(phi_robot, x_robot, y_robot, var_phi_robot, var_pos_robot,
                        phi_human, x_human, y_human,
                        ((ch[1][1], ch[1][2]), (ch[2][1], ch[2][2])), ch[0][0], v_cmd,
                        0.0 if standing else v_human, radius_sum, walk_sigma, walk_tau, cfg,
                        window_scale=f)


def conflict_event(gaps, margin: float, window_steps: int | None = None) -> list[bool]:
    """The event the risk is calibrated against, for every step of one episode.

    ``gaps[k]`` is the gap between the bodies (centre distance minus ``r_R + r_H``, m)
    after step ``k`` (``k = 0`` the reset). Step ``k``'s event is True when the gap is
    below ``margin`` at that step or one of the next ``window_steps`` steps of the
    episode, ``k <= j <= k + window_steps`` (all later steps if None). The present step
    counts because the cost covers a conflict under way (both bodies at the crossing
    now); a collision, which ends an episode, has a gap <= 0 and counts. The calibration
    study uses the risk's ``horizon`` as the window: the model predicts conflicts whose
    first arrival is within it, and a much later encounter (a robot that has missed its
    goal meeting the pedestrian again) is another event. An episode cut by its time limit
    leaves the last steps' events unknown; :mod:`hrnav_env.calibration` drops them.
    """
    n = len(gaps)
    below = [g < margin for g in gaps]
    out = [False] * n
    nxt = math.inf  # index of the nearest step j >= k with a gap below the margin
    for k in range(n - 1, -1, -1):
        if below[k]:
            nxt = k
        out[k] = nxt != math.inf and (window_steps is None or nxt - k <= window_steps)
    return out


def event_known(n_steps: int, dt: float, horizon: float) -> np.ndarray:
    """Which of an episode's steps ``1..n_steps`` have their :func:`conflict_event` fully
    inside the episode: step ``k`` (time ``k dt``) looks ``horizon`` seconds ahead, so
    after a time-limit cut only ``k dt <= n_steps dt - horizon`` are known. Boolean
    array of length ``n_steps``; an episode that *ended* (goal or collision) knows all
    its steps' events, which the caller decides."""
    t = (np.arange(n_steps) + 1) * dt
    return t <= n_steps * dt - horizon


# -- batched kernels ---------------------------------------------------------------------
# The same formulas on numpy arrays (any leading shape, broadcast together), for the vector
# environment: one call scores N envs (x K pedestrians). Every branch of the scalar
# functions above becomes a mask; tests/test_risk_batch.py ties each kernel to its scalar
# twin. The scalar functions stay the per-step path of the single environment.

def _erf(x: np.ndarray) -> np.ndarray:
    """math.erf elementwise: numpy has no erf, and the scalar model's own erf keeps both
    paths on the same numbers (scipy is only a development dependency). Mapped straight
    into a float64 array: about twice np.frompyfunc's speed, which builds objects."""
    return np.fromiter(map(math.erf, x.ravel().tolist()), np.float64, x.size).reshape(x.shape)


def robot_arrival_batch(s, v0, v_cmd, accel: float, v_min: float):
    """:func:`robot_arrival` elementwise: ``(t, v)`` arrays for arrays ``s, v0, v_cmd``."""
    s, v0, v_cmd = _f64(s, v0, v_cmd)
    vc = np.where(v_cmd > v_min, v_cmd, v_min)
    v0_floor = np.where(v0 > v_min, v0, v_min)
    behind = s <= 0.0
    v0p = np.where(v0 > 0.0, v0, 0.0)
    dv = vc - v0p
    d_ramp = np.abs(vc * vc - v0p * v0p) / (2.0 * accel)
    cruise = s >= d_ramp
    up = dv > 0.0
    with np.errstate(invalid="ignore"):  # the unselected ramp branches of s <= 0
        v_up = np.sqrt(v0p * v0p + 2.0 * accel * s)
        v_down = np.sqrt(np.maximum(v0p * v0p - 2.0 * accel * s, vc * vc))
    t = np.where(up, (v_up - v0p) / accel, (v0p - v_down) / accel)
    v = np.where(up, v_up, v_down)
    t = np.where(cruise, np.abs(dv) / accel + (s - d_ramp) / vc, t)
    v = np.where(cruise, vc, v)
    t = np.where(behind, s / v0_floor, t)
    v = np.where(behind, v0_floor, v)
    return t, v


def conflict_probability_batch(mu, sigma, window, prior_std: float = math.inf) -> np.ndarray:
    """:func:`conflict_probability` elementwise (``sigma > 0``; one ``prior_std``)."""
    mu, sigma, window = _f64(mu, sigma, window)
    mu, sigma = gap_posterior_batch(mu, sigma, prior_std)
    k = _SQRT1_2 / sigma
    hi = _erf((window - mu) * k)
    lo = _erf((-window - mu) * k)
    return np.clip(0.5 * (hi - lo), 0.0, 1.0)


def gap_posterior_batch(mu, sigma, prior_std: float):
    """:func:`gap_posterior` elementwise (``mu``, ``sigma`` arrays, one ``prior_std``)."""
    if prior_std == math.inf:
        return mu, sigma
    p2 = prior_std * prior_std
    k = p2 / (p2 + sigma * sigma)
    return k * mu, np.sqrt(k) * sigma


def _risk_of(applies: np.ndarray, mu, sigma, window, prior_std: float = math.inf
             ) -> np.ndarray:
    """The conflict probability where ``applies``, 0 elsewhere (erf, and the prior's
    posterior, only where needed)."""
    risk = np.zeros(applies.shape)
    if applies.any():
        risk[applies] = conflict_probability_batch(mu[applies], sigma[applies],
                                                   window[applies], prior_std)
    return risk


def _masked(applies: np.ndarray, risk: np.ndarray, terms: tuple, passing: bool
            ) -> ConflictRisk:
    """A :class:`ConflictRisk` of arrays, every term 0 where the model gives no risk (as
    :data:`NO_RISK` is for the scalar functions)."""
    out = [np.where(applies, t, 0.0) for t in terms]
    return ConflictRisk(risk, *out, applies.copy(), np.full(applies.shape, passing) & applies)


def robot_path_end_batch(phi, x, y, goal_x, goal_y, goal_tolerance) -> np.ndarray:
    """:func:`robot_path_end` elementwise (all arguments broadcast)."""
    phi, x, y, goal_x, goal_y = _f64(phi, x, y, goal_x, goal_y)
    # converted, not broadcast: it enters through tol * tol, so the result has the
    # broadcast shape either way (and the env's scalar costs no view)
    tol = np.asarray(goal_tolerance, dtype=np.float64)
    gx, gy = goal_x - x, goal_y - y
    c, s = np.cos(phi), np.sin(phi)
    along = gx * c + gy * s
    across = gy * c - gx * s
    rest = tol * tol - across * across
    half = np.sqrt(np.where(rest >= 0.0, rest, 0.0))
    end = np.where(along > half, along - half, 0.0)
    return np.where((rest < 0.0) | (along + half < 0.0), np.inf, end)


def _arrival_batch(xc, yc, cov_xx, cov_xy, cov_yy, phi_robot, x_robot, y_robot, phi_human,
                   x_human, y_human, v0_robot, v_cmd, v_human, var_v_human,
                   radius_sum: float, accel: float, cfg: RiskConfig, window_scale=1.0):
    """:func:`_arrival` elementwise: ``(risk, undefined)``, ``undefined`` marking the rows
    where the scalar returns None (``~risk.applies``)."""
    (xc, yc, cov_xx, cov_xy, cov_yy, phi_robot, x_robot, y_robot, phi_human, x_human,
     y_human, v0_robot, v_cmd, v_human, var_v_human) = _f64(
        xc, yc, cov_xx, cov_xy, cov_yy, phi_robot, x_robot, y_robot, phi_human, x_human,
        y_human, v0_robot, v_cmd, v_human, var_v_human)
    cr, sr = np.cos(phi_robot), np.sin(phi_robot)
    ch, sh = np.cos(phi_human), np.sin(phi_human)
    sin_a = cr * sh - sr * ch
    d = radius_sum + cfg.margin
    s_r = (xc - x_robot) * cr + (yc - y_robot) * sr
    s_h = (xc - x_human) * ch + (yc - y_human) * sh
    v_min = cfg.v_min
    vh = np.where(v_human > v_min, v_human, v_min)
    t_r, vr = robot_arrival_batch(s_r, v0_robot, v_cmd, accel, v_min)
    t_h = s_h / vh
    applies = ~((np.abs(sin_a) < cfg.parallel_sin) | (s_r < -d) | (s_h < -d)
                | (np.where(t_r < t_h, t_r, t_h) > cfg.horizon))
    ax = cr / vr - ch / vh
    ay = sr / vr - sh / vh
    var_c = ax * ax * cov_xx + 2.0 * ax * ay * cov_xy + ay * ay * cov_yy
    var_c = np.where(var_c > 0.0, var_c, 0.0)
    g = s_h / (vh * vh)
    var_v = g * g * var_v_human
    floor = cfg.sigma_floor
    sigma = np.sqrt(var_c + var_v + floor * floor)
    mu = t_r - t_h
    with np.errstate(divide="ignore", invalid="ignore"):  # parallel rows do not apply
        w = d * window_scale * np.hypot(ax, ay) / np.abs(sin_a)
    risk = _risk_of(applies, mu, sigma, w, cfg.prior_std)
    return _masked(applies, risk, (mu, sigma, w, var_c, var_v, t_r, t_h, vr), False), ~applies


def arrival_risk_batch(
    xc, yc, cov_xx, cov_xy, cov_yy, phi_robot, x_robot, y_robot, phi_human, x_human,
    y_human, v0_robot, v_cmd, v_human, var_v_human, radius_sum: float, accel: float,
    cfg: RiskConfig, *, window_scale=1.0,
) -> ConflictRisk:
    """:func:`arrival_risk` elementwise: a :class:`ConflictRisk` whose fields are arrays
    of the broadcast shape (``applies`` and ``passing`` boolean; ``passing`` all False)."""
    return _arrival_batch(xc, yc, cov_xx, cov_xy, cov_yy, phi_robot, x_robot, y_robot,
                          phi_human, x_human, y_human, v0_robot, v_cmd, v_human, var_v_human,
                          radius_sum, accel, cfg, window_scale)[0]


def _relative_motion_batch(phi_robot, x_robot, y_robot, phi_human, x_human, y_human, v_cmd,
                           v_human):
    """:func:`_relative_motion` elementwise (float64 arrays)."""
    vr = np.where(v_cmd > 0.0, v_cmd, 0.0)
    wx = v_human * np.cos(phi_human) - vr * np.cos(phi_robot)
    wy = v_human * np.sin(phi_human) - vr * np.sin(phi_robot)
    return x_human - x_robot, y_human - y_robot, wx, wy, wx * wx + wy * wy, vr


def passing_risk_batch(
    phi_robot, x_robot, y_robot, var_phi_robot, var_pos_robot, phi_human, x_human, y_human,
    cov_pos_human, var_phi_human, v_cmd, v_human, radius_sum: float, walk_sigma: float,
    walk_tau: float, cfg: RiskConfig, *, window_scale=1.0,
) -> ConflictRisk:
    """:func:`passing_risk` elementwise; ``cov_pos_human`` is an array of shape
    ``(..., 2, 2)`` (the pedestrian's position covariance per problem). Returns a
    :class:`ConflictRisk` of arrays (``passing`` True where ``applies``)."""
    cov = np.asarray(cov_pos_human, dtype=np.float64)
    (phi_robot, x_robot, y_robot, var_phi_robot, var_pos_robot, phi_human, x_human,
     y_human, var_phi_human, v_cmd, v_human, sxx, sxy, syy) = _f64(
        phi_robot, x_robot, y_robot, var_phi_robot, var_pos_robot, phi_human, x_human,
        y_human, var_phi_human, v_cmd, v_human, cov[..., 0, 0], cov[..., 0, 1],
        cov[..., 1, 1])
    d = radius_sum + cfg.margin
    rx, ry, wx, wy, w2, vr = _relative_motion_batch(phi_robot, x_robot, y_robot, phi_human,
                                                    x_human, y_human, v_cmd, v_human)
    dist = np.hypot(rx, ry)
    still = w2 < 1e-12  # neither moves relative to the other: a conflict only if it is now
    with np.errstate(divide="ignore", invalid="ignore"):
        t_star = -(rx * wx + ry * wy) / w2
        wn = np.sqrt(w2)
        nx, ny = -wy / wn, wx / wn
    moving = ~still & ~((t_star > cfg.horizon) | ((t_star < 0.0) & (dist >= d)))
    t = np.where(moving & (t_star > 0.0), t_star, 0.0)
    e = rx * nx + ry * ny
    g_r, g_h = grown_heading_variances_batch(t, var_phi_robot, var_phi_human, walk_sigma,
                                             walk_tau, cfg.robot_heading_rate)
    var = (nx * nx * sxx + 2.0 * nx * ny * sxy + ny * ny * syy + var_pos_robot
           + t * t * (v_human * v_human * g_h + vr * vr * g_r))
    floor = cfg.sigma_floor * wn
    sigma = np.sqrt(np.where(var > 0.0, var, 0.0) + floor * floor)
    dw = np.broadcast_to(d * np.asarray(window_scale, dtype=np.float64), e.shape)
    risk = _risk_of(moving, e, sigma, dw)
    out = _masked(moving, risk, (e, sigma, dw, var, np.zeros(e.shape), t, np.zeros(e.shape),
                                 vr), True)
    touching = still & (dist < d)
    if touching.any():
        # ConflictRisk(1.0, dist, 0.0, d, 0, 0, 0, 0, vr, True, True) of the scalar rule
        out = out._replace(
            risk=np.where(touching, 1.0, out.risk), mu=np.where(touching, dist, out.mu),
            window=np.where(touching, d, out.window),
            v_arrival=np.where(touching, vr, out.v_arrival),
            applies=out.applies | touching, passing=out.passing | touching)
    return out


def goal_window_factor_batch(phi_robot, x_robot, y_robot, phi_human, x_human, y_human,
                             v0_robot, v_cmd, v_human, radius_sum: float, accel: float,
                             cfg: RiskConfig, path_end) -> np.ndarray:
    """:func:`goal_window_factor` elementwise."""
    (phi_robot, x_robot, y_robot, phi_human, x_human, y_human, v0_robot, v_cmd, v_human,
     path_end) = _f64(phi_robot, x_robot, y_robot, phi_human, x_human, y_human, v0_robot,
                      v_cmd, v_human, path_end)
    rx, ry, wx, wy, w2, _ = _relative_motion_batch(phi_robot, x_robot, y_robot, phi_human,
                                                   x_human, y_human, v_cmd, v_human)
    finite = np.isfinite(path_end)
    t_end = robot_arrival_batch(np.where(finite, path_end, 0.0), v0_robot, v_cmd, accel,
                                cfg.v_min)[0]
    with np.errstate(divide="ignore", invalid="ignore"):  # rows without relative motion
        t_star = -(rx * wx + ry * wy) / w2
        q = (t_star - t_end) * np.sqrt(w2) / (radius_sum + cfg.margin)
        f = np.where(q < 1.0, np.sqrt(np.maximum(1.0 - q * q, 0.0)), 0.0)
    return np.where(finite & (w2 >= 1e-12) & (t_end < t_star), f, 1.0)


def halted_robot_batch(halted, phi_robot, x_robot, y_robot, v0_robot, v_cmd, accel: float,
                       path_end):
    """:func:`halted_robot` on the rows where ``halted``; the other rows pass through:
    ``(x, y, v_cmd, path_end)`` arrays."""
    v0 = np.where(v0_robot > 0.0, v0_robot, 0.0)
    d_stop = np.where(halted, v0 * v0 / (2.0 * accel), 0.0)
    return (x_robot + d_stop * np.cos(phi_robot), y_robot + d_stop * np.sin(phi_robot),
            np.where(halted, 0.0, v_cmd),
            np.where(halted & (path_end > d_stop), np.inf, path_end))


def conflict_risk_batch(
    xc, yc, cov_xx, cov_xy, cov_yy, phi_robot, x_robot, y_robot, var_phi_robot,
    var_pos_robot, phi_human, x_human, y_human, cov_human, v0_robot, v_cmd, v_human,
    var_v_human, radius_sum: float, accel: float, walking_speed: float, walk_sigma: float,
    walk_tau: float, cfg: RiskConfig, *, path_end=math.inf,
) -> ConflictRisk:
    """:func:`conflict_risk` elementwise (1-D problems; ``cov_human`` of shape (M, 3, 3)):
    :func:`arrival_risk_batch` on every row, :func:`passing_risk_batch` on the rows
    without a usable crossing."""
    phi_robot, phi_human, v_human, v_cmd, path_end, x_robot, y_robot, v0_robot = _f64(
        phi_robot, phi_human, v_human, v_cmd, path_end, x_robot, y_robot, v0_robot)
    standing = v_human < walking_speed
    halted = v_cmd < cfg.v_min
    if halted.any():  # halted_robot's standing robot, on the rows that stop
        x_robot, y_robot, v_cmd, path_end = halted_robot_batch(
            halted, phi_robot, x_robot, y_robot, v0_robot, v_cmd, accel, path_end)
    f = goal_window_factor_batch(phi_robot, x_robot, y_robot, phi_human, x_human, y_human,
                                 v0_robot, v_cmd, np.where(standing, 0.0, v_human),
                                 radius_sum, accel, cfg, path_end)
    gone = f == 0.0
    res, undefined = _arrival_batch(xc, yc, cov_xx, cov_xy, cov_yy, phi_robot, x_robot,
                                    y_robot, phi_human, x_human, y_human, v0_robot, v_cmd,
                                    v_human, var_v_human, radius_sum, accel, cfg, f)
    if gone.any():
        res = _masked(res.applies & ~gone, np.where(gone, 0.0, res.risk), tuple(res[1:-2]),
                      False)
    passing = (standing | undefined | halted) & ~gone
    if not passing.any():
        return res
    j = np.flatnonzero(passing)
    ch = np.asarray(cov_human, dtype=np.float64)[j]

    def rows(a):
        # what broadcast_to(a, shape)[j] gives, without the view for the env's arguments
        # (float64 arrays of the batch shape, and scalars)
        if type(a) is np.ndarray and a.dtype == np.float64 and a.shape == phi_robot.shape:
            return a[j]
        a = np.asarray(a, dtype=np.float64)
        if a.ndim == 0:
            return np.full(len(j), a)
        return np.broadcast_to(a, phi_robot.shape)[j]

    pr = passing_risk_batch(phi_robot[j], rows(x_robot), rows(y_robot),
                            rows(var_phi_robot), rows(var_pos_robot), phi_human[j],
                            rows(x_human), rows(y_human), ch[:, 1:, 1:], ch[:, 0, 0],
                            v_cmd[j], np.where(standing[j], 0.0, v_human[j]), radius_sum,
                            walk_sigma, walk_tau, cfg, window_scale=f[j])
    out = []
    for a, b in zip(res, pr, strict=True):
        a = a.copy()
        a[j] = b
        out.append(a)
    return ConflictRisk(*out)
