"""Baseline predictions scored on the same steps as the risk model (no second rollout).

* **mean only** -- the risk model's formula with the crossing covariance set to zero:
  ``P(|dt| < w)`` with ``sigma^2 = var_speed + sigma_floor^2`` (the crossing *mean* still
  drives ``mu``) and the same prior over gaps (``risk.gap_prior``, whose pull now
  follows the smaller ``sigma``); steps without a usable crossing keep the passing
  model's risk. For the crossing point: the mean with a zero covariance.
* **constant velocity** -- the usual tracker-only predictor: both agents keep their present
  velocity (the robot its heading and commanded speed, the pedestrian its tracked heading
  and speed), the pedestrian's present state drawn from the tracker's Gaussian; the risk
  is the fraction of draws whose closest approach within the horizon is below
  ``d = r_R + r_H + margin``. No crossing point, no growth of the uncertainty.
* **sampled straight motions** -- the risk model's own inputs and assumptions without its
  Gaussian arrival-time gap: the pedestrian's ``(phi, x, y)`` drawn from the tracker's
  Gaussian with the heading variance grown to the step's look-ahead (the same OU chord
  growth as the model, :func:`hrnav_env.perception.arrival.ou_chord_variance_batch`), its
  speed from the tracker's; the robot from its odometry estimate, holding its command
  (from its speed to the command at the acceleration limit, then cruising; its episode
  ends where its path enters the goal disc, ``path_end``). The risk is the fraction of
  draws whose bodies come within ``d`` within the horizon (a fine time grid). It scores
  what the covariance is worth when nothing is linearised after it.
"""

from __future__ import annotations

import numpy as np

from ..perception.arrival import ou_chord_variance_batch
from ..safety.risk import RiskConfig, conflict_probability_batch


def _tracker_draws(r, sl: slice, rng, n_draws: int, heading_growth=None):
    """The pedestrian's ``(phi, x, y, v)`` drawn ``n_draws`` times for each step of the rows
    ``sl`` of the records ``r``: the pose from the tracker's Gaussian (its heading variance
    plus ``heading_growth[sl]`` if given), the speed from the tracker's speed variance;
    four arrays of shape ``(steps, n_draws)``."""
    cov = r["ped_cov"][sl]
    if heading_growth is not None:
        cov = cov.copy()
        cov[:, 0, 0] += heading_growth[sl]
    m = len(cov)
    chol = np.linalg.cholesky(cov + 1e-12 * np.eye(3))
    draw = np.einsum("mij,mkj->mki", chol, rng.standard_normal((m, n_draws, 3)))
    vh = r["ped_v"][sl, None] + np.sqrt(r["ped_var_v"][sl])[:, None] * rng.standard_normal(
        (m, n_draws))
    return (r["ped_phi"][sl, None] + draw[..., 0], r["ped_x"][sl, None] + draw[..., 1],
            r["ped_y"][sl, None] + draw[..., 2], vh)


def mean_only_risk(r, risk: RiskConfig) -> np.ndarray:
    """Mean-only risk (module docstring) for the records ``r`` of :class:`.study.Rollouts`
    scored with the risk model ``risk`` (its ``sigma_floor`` and gap prior).

    Rows scored by the passing model (no usable crossing: ``passing``) have no crossing
    covariance to drop and keep the model's own risk.
    """
    sigma = np.sqrt(r["var_speed"] + risk.sigma_floor * risk.sigma_floor)
    return rescored_risk(r, sigma, risk.prior_std)


def rescored_risk(r, sigma, prior_std: float) -> np.ndarray:
    """The recorded risk re-scored with another arrival-time-gap std ``sigma`` (per step)
    or prior ``prior_std`` (:func:`hrnav_env.safety.risk.gap_posterior`): the crossing
    rows get ``P(|dt| < w)`` from the recorded ``mu`` and ``window``; the passing rows keep
    the recorded risk and the others are 0. Exact for the records of the default,
    Gaussian-gap risk (``risk.heading_nodes = 0``): the policies are non-reactive, so a
    different cost changes no trajectory."""
    crossing = r["applies"] & ~r["passing"]
    out = np.where(r["passing"], r["cost"], 0.0)
    sigma = np.broadcast_to(sigma, crossing.shape)[crossing]
    out[crossing] = conflict_probability_batch(r["mu"][crossing], sigma,
                                               r["window"][crossing], prior_std)
    return out


def constant_velocity_risk(r, d: float, horizon: float, n_draws: int = 256,
                           seed: int = 0) -> np.ndarray:
    """Constant-velocity risk (module docstring), ``n_draws`` tracker draws per step."""
    n = r.n
    out = np.zeros(n)
    if n == 0:
        return out
    rng = np.random.default_rng(seed)
    chunk = max(1, 200_000 // n_draws)
    for lo in range(0, n, chunk):
        sl = slice(lo, min(n, lo + chunk))
        # pedestrian (phi, x, y) draws from the tracker; speed from its own variance
        phi, xh, yh, vh = _tracker_draws(r, sl, rng, n_draws)
        vr = r["v_cmd"][sl, None]
        ux, uy = np.cos(r["robot_phi"][sl])[:, None], np.sin(r["robot_phi"][sl])[:, None]
        # relative position and velocity, pedestrian minus robot
        px = xh - r["robot_x"][sl, None]
        py = yh - r["robot_y"][sl, None]
        wx = vh * np.cos(phi) - vr * ux
        wy = vh * np.sin(phi) - vr * uy
        w2 = wx * wx + wy * wy
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(w2 > 1e-12, -(px * wx + py * wy) / w2, 0.0)
        t = np.clip(t, 0.0, horizon)
        dx, dy = px + wx * t, py + wy * t
        out[sl] = np.mean(dx * dx + dy * dy < d * d, axis=1)
    return out


def sampled_risk(r, d: float, horizon: float, accel: float, walk_sigma: float,
                 walk_tau: float, n_draws: int = 256, dt: float = 0.05,
                 seed: int = 0) -> np.ndarray:
    """Sampled-straight-motions risk (module docstring), ``n_draws`` draws per step on a
    time grid of ``dt`` s over ``[0, horizon]``; ``accel`` (m/s^2) is the robot's
    acceleration limit, ``walk_sigma``/``walk_tau`` the pedestrian's heading process."""
    n = r.n
    out = np.zeros(n)
    if n == 0:
        return out
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, horizon + 0.5 * dt, dt)
    grow = ou_chord_variance_batch(r["lookahead"], walk_sigma, walk_tau)
    chunk = max(1, 2_000_000 // (n_draws * len(t)))
    for lo in range(0, n, chunk):
        sl = slice(lo, min(n, lo + chunk))
        phi, xh, yh, vh = _tracker_draws(r, sl, rng, n_draws, grow)
        vh = np.maximum(vh, 0.0)
        # the robot's distance along its heading at each grid time, (m, T): the ramp from
        # its speed to the command, then cruising (a command of 0 brakes it to a stop)
        v0 = r["robot_v"][sl, None]
        vc = np.maximum(r["v_cmd"][sl, None], 0.0)
        t_ramp = np.abs(vc - v0) / accel
        a = np.sign(vc - v0) * accel
        tt = np.minimum(t, t_ramp)
        s_r = v0 * tt + 0.5 * a * tt * tt + vc * (t - tt)
        alive = s_r <= r["path_end"][sl, None]  # the episode ends at the goal
        c, s = np.cos(r["robot_phi"][sl])[:, None], np.sin(r["robot_phi"][sl])[:, None]
        # pedestrian minus robot, (m, draws, T)
        px = (xh - r["robot_x"][sl, None])[..., None]
        py = (yh - r["robot_y"][sl, None])[..., None]
        dx = px + (vh * np.cos(phi))[..., None] * t - (c * s_r)[:, None, :]
        dy = py + (vh * np.sin(phi))[..., None] * t - (s * s_r)[:, None, :]
        close = (dx * dx + dy * dy < d * d) & alive[:, None, :]
        out[sl] = close.any(axis=2).mean(axis=1)
    return out
