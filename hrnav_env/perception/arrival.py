"""Input uncertainty propagated to the time of arrival: the paper's moving case, every step.

The paper's crossing covariance (Sections 4-5) maps the *present* uncertainty of the two
headings and positions through the crossing geometry. A collision, though, is decided
when the agents arrive, seconds later, and by then the pedestrian's heading has wandered
on. Its Section 6.2 / Table 3 treats agents in motion by recomputing the estimate as
they move; here the same idea is applied forward: before the crossing is estimated, the
input covariance is grown to what it will be over the look-ahead ``t`` (the pedestrian's
time to the crossing), and the paper's methods then turn it into crossing uncertainty.

Pedestrian heading
------------------
The walker of :mod:`hrnav_env.world.world` heads along ``psi(s) = g + e(s)`` with ``g`` its
(unknown to the robot) goal direction and ``e`` a stationary Ornstein-Uhlenbeck process
(std ``sigma``, correlation time ``tau``). Over ``[0, t]`` it moves along the *chord*
direction, the mean heading ``psi_bar = g + (1/t) int_0^t e``, while the robot's tracker
sees ``psi(0)``. With ``g`` unknown the best straight-line guess is ``psi(0)`` and its error
``psi_bar - psi(0) = (1/t) int_0^t e ds - e(0)`` has (``x = t / tau``)

    Var = sigma^2 [1 + 2 (x - 1 + e^-x) / x^2 - 2 (1 - e^-x) / x],

zero at ``t = 0``, ``2 sigma^2 x / 3`` for short look-aheads (a random walk's chord) and
``sigma^2`` for long ones (by then the walk has forgotten ``e(0)``):
:func:`ou_chord_variance`. It adds to the tracker's heading variance.

With a goal-direction estimate (``risk.goal_direction``)
--------------------------------------------------------
The walk reverts to ``g``, so the pedestrian's past track says where ``g`` lies:
:class:`hrnav_env.perception.intent.GoalDirection` estimates it (``g_hat``, error variance
``V_g``). Given ``e(0)``, the chord heading's mean is ``g + e(0) h(x)`` with
``h(x) = (1 - e^-x) / x``, and what is left of ``(1/t) int_0^t e`` has variance
``sigma^2 c(x)``, ``c(x) = 2 (x - 1 + e^-x) / x^2 - h(x)^2``. With ``e(0) ~ psi(0) - g_hat``
the robot's best straight line is the **predicted chord heading**

    psi_bar = g_hat + h(x) wrap(psi(0) - g_hat),
    Var(psi_bar - chord) = sigma^2 c(x) + (1 - h(x))^2 V_g

(:func:`goal_chord_heading`, :func:`goal_chord_variance`): the future innovation is
independent of the past (the OU process is Markov), so the two terms add. ``V_g = sigma^2``
with ``g_hat = psi(0)`` (no track yet) gives back :func:`ou_chord_variance` exactly.

Robot heading
-------------
The robot's own path bends a little before the crossing (its controller steering to the
goal, odometry corrections): its heading variance grows by ``rate * t``
(:attr:`hrnav_env.safety.risk.RiskConfig.robot_heading_rate`, fitted on calibration-fit
seeds). Positions are not grown: the along-path part of their future uncertainty is the
speeds', which the risk model takes from the tracker.

Plain floats and :mod:`math`: the environment calls this every step. The ``*_batch``
twins at the end compute the same on numpy arrays, for the vector environment.
"""

from __future__ import annotations

import math

import numpy as np

from ..core._checks import float64_broadcast


def ou_chord_variance(t: float, sigma: float, tau: float) -> float:
    """Variance (rad^2) of the chord heading's error over a look-ahead of ``t`` s.

    ``sigma`` (rad) and ``tau`` (s) are the stationary std and correlation time of the
    pedestrian's Ornstein-Uhlenbeck heading noise (module docstring). ``t <= 0`` gives 0.
    """
    if t <= 0.0 or sigma == 0.0:
        return 0.0
    return sigma * sigma * _chord_factor(t / tau)


#: Below this ``x = t / tau`` the chord factor is summed as its Taylor series: the closed
#: form cancels like ``eps / x`` there (1e-13 at 0.01).
_SERIES_BELOW = 0.5
#: Series terms ``2 (-1)^(k+1) (k+1) / (k+2)!``, k = 1.., enough for x < 0.5 to rounding.
_SERIES = tuple(2.0 * (-1) ** (k + 1) * (k + 1) / math.factorial(k + 2) for k in range(1, 19))


def _series(coeffs, x):
    """``x (c1 + x (c2 + ...))`` by Horner's rule, for a float or elementwise on an array.

    Each step is ``f = x (c + f)``; written as ``f += c; f *= x`` it updates one array in
    place instead of making two (the same operations: addition and multiplication
    commute exactly). The first step, ``x (c_n + 0)``, is ``x c_n`` (no coefficient is 0).
    """
    rev = coeffs[::-1]
    f = x * rev[0]
    for c in rev[1:]:
        f += c
        f *= x
    return f


def _chord_factor(x: float) -> float:
    """``Var / sigma^2`` of the module docstring for ``x = t / tau > 0``."""
    if x < _SERIES_BELOW:
        return _series(_SERIES, x)
    ex = math.exp(-x)
    return 1.0 + 2.0 * (x - 1.0 + ex) / (x * x) - 2.0 * (1.0 - ex) / x


def _reversion(x: float) -> float:
    """``h(x) = (1 - e^-x) / x`` (1 at ``x = 0``): how much of today's offset the chord keeps."""
    return 1.0 if x <= 0.0 else -math.expm1(-x) / x


#: Series of ``c(x) = 2 (x - 1 + e^-x) / x^2 - h(x)^2`` (``c_0 = 0``): the closed form
#: cancels at small ``x`` as the chord factor's does.
_A = [2.0 * (-1) ** k / math.factorial(k + 2) for k in range(20)]
_H = [(-1) ** k / math.factorial(k + 1) for k in range(20)]
_COND = tuple(_A[k] - sum(_H[i] * _H[k - i] for i in range(k + 1)) for k in range(1, 20))
del _A, _H


def _conditional_factor(x: float) -> float:
    """``c(x)`` of the module docstring for ``x = t / tau >= 0``."""
    if x <= 0.0:
        return 0.0
    if x < _SERIES_BELOW:
        return _series(_COND, x)
    h = _reversion(x)
    return 2.0 * (x - 1.0 + math.exp(-x)) / (x * x) - h * h


def goal_chord_heading(t: float, heading: float, goal_heading: float, tau: float) -> float:
    """Predicted chord heading (rad) over a look-ahead of ``t`` s (module docstring).

    ``heading`` is the tracker's present heading ``psi(0)``, ``goal_heading`` the estimate
    ``g_hat`` of the walk's goal direction, ``tau`` (s) the OU correlation time. ``t <= 0``
    gives ``heading`` (to the branch nearest ``goal_heading``: the result is not wrapped,
    it lies within pi of ``goal_heading``).
    """
    off = math.remainder(heading - goal_heading, 2.0 * math.pi)
    return goal_heading + _reversion(t / tau) * off


def goal_chord_variance(t: float, goal_var: float, sigma: float, tau: float) -> float:
    """Variance (rad^2) of the predicted chord heading's error (module docstring):
    ``sigma^2 c(t / tau) + (1 - h(t / tau))^2 goal_var``; 0 for ``t <= 0``."""
    if t <= 0.0:
        return 0.0
    x = t / tau
    one_minus_h = 1.0 - _reversion(x)
    return sigma * sigma * _conditional_factor(x) + one_minus_h * one_minus_h * goal_var


def grown_heading_variances(t: float, robot_heading_var: float, human_heading_var: float,
                            walk_sigma: float, walk_tau: float,
                            robot_heading_rate: float,
                            goal_var: float | None = None) -> tuple[float, float]:
    """Heading variances ``(phi_R, phi_H)`` (rad^2) grown over a look-ahead of ``t`` s.

    ``robot_heading_var`` is the odometry's and ``human_heading_var`` the tracker's present
    variance; the pedestrian's grows by :func:`ou_chord_variance` (no goal estimate:
    ``goal_var`` None) or by :func:`goal_chord_variance` around the predicted chord heading
    of a goal estimate of variance ``goal_var``, the robot's by ``robot_heading_rate * t``
    (module docstring).
    """
    if t <= 0.0:
        return robot_heading_var, human_heading_var
    grow = (ou_chord_variance(t, walk_sigma, walk_tau) if goal_var is None
            else goal_chord_variance(t, goal_var, walk_sigma, walk_tau))
    return robot_heading_var + robot_heading_rate * t, human_heading_var + grow


def time_to_crossing(phi_robot: float, x_robot: float, y_robot: float, phi_human: float,
                     x_human: float, y_human: float, v_human: float,
                     parallel_sin: float, trig=None) -> float:
    """The pedestrian's time (s) to the crossing of the two mean paths, the look-ahead.

    ``s_H / v_H`` with ``s_H`` its signed distance along its heading to the robot's line;
    0 when the paths are within ``parallel_sin`` of parallel or the crossing is behind the
    pedestrian (nothing ahead to grow the uncertainty for). ``v_human > 0``. ``trig``:
    ``(cos, sin)`` of ``phi_robot`` then of ``phi_human``, when the caller has them.
    """
    if trig is None:
        cr, sr = math.cos(phi_robot), math.sin(phi_robot)
        ch, sh = math.cos(phi_human), math.sin(phi_human)
    else:
        cr, sr, ch, sh = trig
    den = ch * sr - sh * cr  # u_H x u_R
    if abs(den) < parallel_sin:
        return 0.0
    s_h = ((x_robot - x_human) * sr - (y_robot - y_human) * cr) / den
    return s_h / v_human if s_h > 0.0 else 0.0


def goal_chord_lookahead(phi_robot: float, x_robot: float, y_robot: float, heading: float,
                         x_human: float, y_human: float, v_human: float, goal_heading: float,
                         tau: float, parallel_sin: float, horizon: float
                         ) -> tuple[float, float]:
    """The predicted chord heading and the look-ahead it implies: ``(psi_bar, t)``.

    The look-ahead (:func:`time_to_crossing`, capped at ``horizon``) depends on the heading
    and the chord heading (:func:`goal_chord_heading`) on the look-ahead: starting from the
    tracker's ``heading``, :data:`CHORD_PASSES` substitutions settle both (the crossing
    moves little once the heading is within the walk's std of its chord).
    """
    psi = heading
    t = min(time_to_crossing(phi_robot, x_robot, y_robot, psi, x_human, y_human, v_human,
                             parallel_sin), horizon)
    for _ in range(CHORD_PASSES):
        psi = goal_chord_heading(t, heading, goal_heading, tau)
        t = min(time_to_crossing(phi_robot, x_robot, y_robot, psi, x_human, y_human,
                                 v_human, parallel_sin), horizon)
    return psi, t


#: Substitutions of :func:`goal_chord_lookahead`.
CHORD_PASSES = 2


def heading_quadrature(n: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Gauss-Hermite nodes and weights for an expectation over a Gaussian heading.

    ``E[f(psi)] ~ sum_j w_j f(psi_bar + z_j s)`` for ``psi ~ N(psi_bar, s^2)``: the ``n``
    (>= 1) standard-normal nodes ``z_j`` (the Hermite nodes times sqrt 2) and weights
    ``w_j`` (summing to 1), exact for polynomials of degree ``2n - 1``. The risk uses it
    over the chord heading's growth (``risk.heading_nodes``).
    """
    x, w = np.polynomial.hermite.hermgauss(int(n))
    return tuple((math.sqrt(2.0) * x).tolist()), tuple((w / math.sqrt(math.pi)).tolist())


# -- batched twins ------------------------------------------------------------------------
# The same formulas on numpy arrays (leading axes broadcast), for the vector environment;
# tests/test_risk_batch.py ties each to its scalar function above.


def ou_chord_variance_batch(t, sigma, tau) -> np.ndarray:
    """:func:`ou_chord_variance` elementwise (``t``, ``sigma``, ``tau`` broadcast)."""
    # converted, not broadcast: every operation below broadcasts, so the result has the
    # broadcast shape either way (and scalar sigma, tau -- the env's -- cost no views)
    t, sigma, tau = (np.asarray(a, dtype=np.float64) for a in (t, sigma, tau))
    x = t / tau
    none = (t <= 0.0) | (sigma == 0.0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ex = np.exp(-x)
        f = 1.0 + 2.0 * (x - 1.0 + ex) / (x * x) - 2.0 * (1.0 - ex) / x
    # the series (36 array operations) only on the rows that use it: the others are
    # the closed form's, or 0 (what a look-ahead of 0 gives, the most common small x)
    small = (x < _SERIES_BELOW) & ~none
    if small.any():
        shape = np.broadcast_shapes(f.shape, small.shape)
        f = np.array(np.broadcast_to(f, shape))
        f[small] = _series(_SERIES, np.broadcast_to(x, shape)[small])
    return np.where(none, 0.0, sigma * sigma * f)


def _reversion_batch(x: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        h = -np.expm1(-x) / x
    return np.where(x <= 0.0, 1.0, h)


def goal_chord_heading_batch(t, heading, goal_heading, tau) -> np.ndarray:
    """:func:`goal_chord_heading` elementwise."""
    t, heading, goal_heading = (np.asarray(a, dtype=np.float64) for a in (t, heading,
                                                                         goal_heading))
    off = np.remainder(heading - goal_heading + math.pi, 2.0 * math.pi) - math.pi
    return goal_heading + _reversion_batch(t / tau) * off


def goal_chord_variance_batch(t, goal_var, sigma, tau) -> np.ndarray:
    """:func:`goal_chord_variance` elementwise."""
    t, goal_var = float64_broadcast(t, goal_var)
    x = np.maximum(t / tau, 0.0)
    series = _series(_COND, x)
    h = _reversion_batch(x)
    with np.errstate(divide="ignore", invalid="ignore"):
        closed = 2.0 * (x - 1.0 + np.exp(-x)) / (x * x) - h * h
    f = np.where(x < _SERIES_BELOW, series, closed)
    out = sigma * sigma * f + (1.0 - h) ** 2 * goal_var
    return np.where(t <= 0.0, 0.0, out)


def grown_heading_variances_batch(t, robot_heading_var, human_heading_var, walk_sigma,
                                  walk_tau, robot_heading_rate, goal_var=None):
    """:func:`grown_heading_variances` elementwise: ``(phi_R, phi_H)`` variance arrays."""
    t, rv, hv = float64_broadcast(t, robot_heading_var, human_heading_var)
    ahead = t > 0.0
    grown_r = np.where(ahead, rv + robot_heading_rate * t, rv)
    grow = (ou_chord_variance_batch(t, walk_sigma, walk_tau) if goal_var is None
            else goal_chord_variance_batch(t, goal_var, walk_sigma, walk_tau))
    grown_h = np.where(ahead, hv + grow, hv)
    return grown_r, grown_h


def time_to_crossing_batch(phi_robot, x_robot, y_robot, phi_human, x_human, y_human,
                           v_human, parallel_sin: float) -> np.ndarray:
    """:func:`time_to_crossing` elementwise (``v_human > 0``)."""
    cr, sr = np.cos(phi_robot), np.sin(phi_robot)
    ch, sh = np.cos(phi_human), np.sin(phi_human)
    den = ch * sr - sh * cr  # u_H x u_R
    with np.errstate(divide="ignore", invalid="ignore"):  # parallel rows give 0
        s_h = ((np.asarray(x_robot) - x_human) * sr - (np.asarray(y_robot) - y_human) * cr
               ) / den
        t = s_h / v_human
    return np.where((np.abs(den) < parallel_sin) | ~(s_h > 0.0), 0.0, t).astype(np.float64)


def goal_chord_lookahead_batch(phi_robot, x_robot, y_robot, heading, x_human, y_human,
                               v_human, goal_heading, tau: float, parallel_sin: float,
                               horizon: float):
    """:func:`goal_chord_lookahead` elementwise: ``(psi_bar, t)`` arrays."""
    psi = np.asarray(heading, dtype=np.float64)
    t = np.minimum(time_to_crossing_batch(phi_robot, x_robot, y_robot, psi, x_human, y_human,
                                          v_human, parallel_sin), horizon)
    for _ in range(CHORD_PASSES):
        psi = goal_chord_heading_batch(t, heading, goal_heading, tau)
        t = np.minimum(time_to_crossing_batch(phi_robot, x_robot, y_robot, psi, x_human,
                                              y_human, v_human, parallel_sin), horizon)
    return psi, t
