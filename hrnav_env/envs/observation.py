"""Observation layout of ``HRCrossing-v0``: a flat float32 vector in the robot's frame.

Every entry lies in [-1, 1] (the ``Box`` bounds); distances are divided by
``observation.distance_scale`` (``D``, 15 m), times by ``observation.time_scale`` (``T``,
10 s), and clipped. "Robot frame": x forward along the robot's (estimated) heading, y to
its left.

=====  ==============  =====================================================================
index  name            meaning
=====  ==============  =====================================================================
0      goal_dist       distance to the goal / D
1      goal_cos        cos of the goal bearing in the robot frame
2      goal_sin        sin of the goal bearing in the robot frame
3      v               forward speed / max_v
4      omega           turn rate / max_omega
5      ped_x           tracked pedestrian position, robot frame, x / D
6      ped_y           ... y / D
7      ped_vx          tracked pedestrian velocity relative to the robot, robot frame, x / V
8      ped_vy          ... y / V  (V = max_v + the pedestrian's top walking speed)
-----  --------------  ---------------------------------------------------------------------
                       *crossing features* (``observe_crossing=True``)
9      cross_x         crossing mean, robot frame, x / D
10     cross_y         ... y / D
11     s_robot         robot's signed distance to the crossing along its heading / D
12     s_human         pedestrian's signed distance to the crossing / D
13     t_robot         robot's time to the crossing holding its command (speed ramp) / T
14     t_human         pedestrian's time to the crossing / T
15     valid           1 if the paths cross ahead of both agents, else 0
-----  --------------  ---------------------------------------------------------------------
                       *crossing uncertainty* (also ``crossing_covariance=True``), of the
                       inputs grown to the arrival time (:mod:`hrnav_env.perception`)
16     std_x           crossing std along the robot's heading, squashed s / (s + S)
17     std_y           crossing std across the robot's heading, squashed
18     rho             correlation of the two, robot frame
19     risk            collision-risk cost of this step (``info["cost"]``), in [0, 1]
=====  ==============  =====================================================================

No crossing (``valid = 0``: parallel paths, crossing behind an agent, a standing
pedestrian) has a fixed encoding: ``cross_x = cross_y = 0``, ``s_* = t_* = 1`` (far),
``std_* = rho = 0``; ``risk`` is still the step's cost, which stays non-zero while an agent
that has just passed the crossing point is within the bodies' clearance of it. Nothing is
ever NaN or inf.
"""

from __future__ import annotations

import math

import numpy as np

BASE_NAMES = ("goal_dist", "goal_cos", "goal_sin", "v", "omega", "ped_x", "ped_y",
              "ped_vx", "ped_vy")
CROSSING_NAMES = ("cross_x", "cross_y", "s_robot", "s_human", "t_robot", "t_human", "valid")
COVARIANCE_NAMES = ("std_x", "std_y", "rho", "risk")


def observation_names(observe_crossing: bool, crossing_covariance: bool) -> tuple[str, ...]:
    """Names of the observation entries, in order, for the given observation options."""
    names = BASE_NAMES
    if observe_crossing:
        names += CROSSING_NAMES
        if crossing_covariance:
            names += COVARIANCE_NAMES
    return names


def unit_float32(vals: list[float]) -> np.ndarray:
    """The observation entries ``vals`` clipped to [-1, 1] as a float32 array.

    Clipped as Python floats, then converted: rounding to float32 keeps the order and
    +-1 exactly, so this equals clipping the float32 array (NaN stays NaN), and costs
    less than ``ndarray.clip`` on the single env's short vector.
    """
    return np.array([-1.0 if v < -1.0 else (1.0 if v > 1.0 else v) for v in vals],
                    dtype=np.float32)


def crossing_features(
    valid: bool, xc: float, yc: float, pxx: float, pxy: float, pyy: float,
    s_r: float, s_h: float, t_r: float, t_h: float, risk: float,
    rx: float, ry: float, c: float, s: float, inv_d: float, inv_t: float, std_scale: float,
    with_cov: bool,
) -> list[float]:
    """Entries 9-19 (module docstring) from the crossing estimate, before clipping.

    The caller clips the whole observation to [-1, 1] once (as float32, which preserves
    the order, so it equals clipping each entry here).

    ``(rx, ry)`` is the robot's position and ``(c, s)`` the cosine and sine of its heading
    (the frame the features are expressed in).
    """
    if not valid:
        out = [0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 0.0]
        if with_cov:
            out += [0.0, 0.0, 0.0, risk]
        return out
    dx, dy = xc - rx, yc - ry
    out = [
        (c * dx + s * dy) * inv_d,
        (-s * dx + c * dy) * inv_d,
        s_r * inv_d,
        s_h * inv_d,
        t_r * inv_t,
        t_h * inv_t,
        1.0,
    ]
    if with_cov:
        # R^T P R with R the robot's heading rotation
        cc, ss, cs = c * c, s * s, c * s
        qxx = cc * pxx + 2.0 * cs * pxy + ss * pyy
        qyy = ss * pxx - 2.0 * cs * pxy + cc * pyy
        qxy = (cc - ss) * pxy + cs * (pyy - pxx)
        sx = math.sqrt(qxx) if qxx > 0.0 else 0.0
        sy = math.sqrt(qyy) if qyy > 0.0 else 0.0
        rho = qxy / (sx * sy) if sx > 0.0 and sy > 0.0 else 0.0
        out += [sx / (sx + std_scale), sy / (sy + std_scale), rho, risk]
    return out


def crossing_features_batch(
    valid, xc, yc, pxx, pxy, pyy, s_r, s_h, t_r, t_h, risk, rx, ry, c, s, inv_d: float,
    inv_t: float, std_scale: float, with_cov: bool, out: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`crossing_features` for arrays of shape ``(...,)``: shape ``(..., 7)`` or
    ``(..., 11)`` (``with_cov``), before clipping; the same numbers row by row.

    ``out`` (float64, that shape; e.g. a column block of a larger observation) receives
    the entries and is returned; by default a new array.
    """
    valid = np.asarray(valid, dtype=bool)
    n_cols = 11 if with_cov else 7
    if out is None:
        out = np.empty((*valid.shape, n_cols))
    dx, dy = np.subtract(xc, rx), np.subtract(yc, ry)
    cols = [
        (c * dx + s * dy) * inv_d,
        (-s * dx + c * dy) * inv_d,
        np.multiply(s_r, inv_d),
        np.multiply(s_h, inv_d),
        np.multiply(t_r, inv_t),
        np.multiply(t_h, inv_t),
        1.0,
    ]
    invalid = (0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 0.0)
    if with_cov:
        cc, ss, cs = c * c, s * s, c * s
        qxx = cc * pxx + 2.0 * cs * pxy + ss * pyy
        qyy = ss * pxx - 2.0 * cs * pxy + cc * pyy
        qxy = (cc - ss) * pxy + cs * (np.subtract(pyy, pxx))
        sx = np.sqrt(np.where(qxx > 0.0, qxx, 0.0))
        sy = np.sqrt(np.where(qyy > 0.0, qyy, 0.0))
        both = (sx > 0.0) & (sy > 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            rho = np.where(both, qxy / (sx * sy), 0.0)
        cols += [sx / (sx + std_scale), sy / (sy + std_scale), rho]
        invalid += (0.0, 0.0, 0.0)
    for j, col in enumerate(cols):
        out[..., j] = col
    out[~valid, :len(invalid)] = invalid
    if with_cov:
        out[..., 10] = risk  # the step's cost, shown whether or not the paths cross
    return out
