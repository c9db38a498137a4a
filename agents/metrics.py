"""Social-navigation metrics of one episode, computed from the arrays an evaluator records.

The list follows the guidelines for evaluating social robot navigation of Francis et al.
(2023) plus the cost rate of Safety-Gym-style work. Everything is plain numpy on arrays, so
the same functions serve :mod:`agents.evaluate` (one episode at a time) and
:mod:`agents.benchmark` (runs of many episodes), for one pedestrian or a crowd of ``K``.

Inputs of :func:`episode_metrics` (``T`` control steps, states ``0..T``, state 0 the reset):

* ``robot``: ``(T + 1, 4)`` rows ``(x, y, theta, v)`` as in ``info["robot"]`` (m, rad, m/s);
* ``pedestrians``: ``(T + 1, K, 2)`` true pedestrian positions (m), any ``K >= 1``;
* ``costs``: ``(T,)`` the per-step ``info["cost"]``;
* ``dt``: the control period (s); radii (m); the robot's goal and goal tolerance (m);
  the episode's success and collision flags.

Definitions (``p_t`` robot position, ``u_t = v_t (cos theta_t, sin theta_t)`` robot
velocity, ``q_{t,k}`` pedestrian ``k``'s position, ``gap_{t,k} = |p_t - q_{t,k}| - r_robot -
r_k`` the distance between the body surfaces):

``success``, ``collision``, ``timeout``
    The episode's outcome (1.0 or 0.0); timeout means neither of the other two.
``time_to_goal`` (s)
    ``T * dt`` of a successful episode; NaN otherwise.
``path_length`` (m)
    ``sum_t |p_{t+1} - p_t|``.
``shortest_path`` (m)
    ``max(|goal - p_0| - goal_tolerance, 0)``: the straight line from the start to the edge
    of the goal region (the episode succeeds on entering it).
``spl``
    Success weighted by path length (Anderson et al. 2018):
    ``success * shortest / max(path_length, shortest)`` (1.0 for a success with both 0).
``mean_speed`` (m/s)
    ``path_length / (T * dt)``: the average speed along the path.
``mean_abs_acceleration`` (m/s^2), ``mean_abs_jerk`` (m/s^3)
    Means of ``|a_t|`` with ``a_t = (u_{t+1} - u_t) / dt`` (``T`` values) and of ``|j_t|``
    with ``j_t = (a_{t+1} - a_t) / dt`` (``T - 1`` values; NaN for ``T < 2``): finite
    differences of the robot's velocity vector at the control period, so turning counts
    as well as speeding up.
``min_distance`` (m)
    ``min_{t,k} gap_{t,k}`` over all states: the smallest body-to-body gap to any human.
``personal_space_compliance``
    Fraction of the states after each step (``t = 1..T``) in which every gap is at least
    ``personal_distance`` (default :data:`PERSONAL_DISTANCE` = 0.5 m).
``min_ttc`` (s)
    Smallest constant-velocity time to collision over states and pedestrians: at state
    ``t``, with relative position ``d = q - p`` and relative velocity ``w = u_q - u``, the
    first ``tau >= 0`` at which ``|d + w tau| = r_robot + r_k`` (0 if the bodies already
    touch); ``inf`` when the pair is not closing (``d . w >= 0``) or, closing, the straight
    lines pass each other without contact. The pedestrian's velocity is the backward
    difference of its positions unless given.
``cost_sum``, ``cost_rate``
    ``sum_t cost_t`` and its mean per step (the risk the env reports in ``info["cost"]``).
``steps``
    ``T``.

The cost's reliability (:func:`cost_event_pairs`, :func:`reliability_bins`): each step's
``info["cost"]`` is paired with its realised event, :func:`hrnav_env.safety.risk.conflict_event`
(the one definition: the gap to the nearest pedestrian below ``risk.margin`` at that step or
within ``risk.horizon``), and the pairs are kept as a compact binned summary (per equal-width
bin: step count, sum of the predicted costs, sum of the events) that adds up over episodes and
seeds.
"""

from __future__ import annotations

import math

import numpy as np

from hrnav_env.calibration.metrics import max_bin_gap, reliability_table, wilson_bounds
from hrnav_env.core._checks import check_bool, check_positive
from hrnav_env.safety.risk import conflict_event, event_known

#: Default personal-space distance (m) between body surfaces for the compliance metric.
PERSONAL_DISTANCE = 0.5

#: Names of the per-episode metrics :func:`episode_metrics` returns, in order.
EPISODE_METRICS = (
    "success", "collision", "timeout", "time_to_goal", "path_length", "shortest_path", "spl",
    "mean_speed", "mean_abs_acceleration", "mean_abs_jerk", "min_distance",
    "personal_space_compliance", "min_ttc", "cost_sum", "cost_rate", "steps",
)


def _array(name: str, value, ndim: int, last: int | None = None) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim != ndim or (last is not None and a.shape[-1] != last):
        want = f"{ndim}-D" + (f" with {last} columns" if last is not None else "")
        raise ValueError(f"{name} must be a {want} array; got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must hold finite numbers only")
    return a


def robot_velocity(robot: np.ndarray) -> np.ndarray:
    """``(n, 2)`` velocity vectors ``v (cos theta, sin theta)`` of ``(n, 4)`` robot states."""
    r = np.asarray(robot, dtype=float)
    return r[:, 3:4] * np.stack([np.cos(r[:, 2]), np.sin(r[:, 2])], axis=1)


def backward_velocity(positions: np.ndarray, dt: float) -> np.ndarray:
    """Backward-difference velocities of ``(T + 1, K, 2)`` positions; state 0 copies state 1
    (all zero for a single state)."""
    q = np.asarray(positions, dtype=float)
    v = np.zeros_like(q)
    if q.shape[0] > 1:
        v[1:] = np.diff(q, axis=0) / dt
        v[0] = v[1]
    return v


def time_to_collision(rel_pos, rel_vel, contact: float | np.ndarray) -> np.ndarray:
    """Constant-velocity time to contact (s) of pairs, elementwise over leading axes.

    ``rel_pos`` and ``rel_vel`` (``(..., 2)``) are the other body's position and velocity
    relative to the robot; ``contact`` the sum of the radii (broadcast). Returns the first
    ``tau >= 0`` with ``|rel_pos + rel_vel tau| = contact``: 0 for touching bodies, ``inf``
    for a pair that is not closing or whose straight lines pass without contact.
    """
    d = np.asarray(rel_pos, dtype=float)
    w = np.asarray(rel_vel, dtype=float)
    R = np.asarray(contact, dtype=float)
    a = np.sum(w * w, axis=-1)
    b = np.sum(d * w, axis=-1)  # half of the linear coefficient
    c = np.sum(d * d, axis=-1) - R * R
    disc = b * b - a * c
    closing = (b < 0.0) & (a > 0.0) & (disc >= 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = (-b - np.sqrt(np.where(closing, disc, 0.0))) / np.where(closing, a, 1.0)
    out = np.where(closing, np.maximum(tau, 0.0), np.inf)
    return np.where(c <= 0.0, 0.0, out)


def episode_metrics(
    robot,
    pedestrians,
    costs,
    dt: float,
    robot_radius: float,
    ped_radius,
    goal,
    goal_tolerance: float,
    success: bool,
    collision: bool,
    personal_distance: float = PERSONAL_DISTANCE,
    ped_velocities=None,
) -> dict:
    """The metrics of one episode (module docstring for the definitions and array shapes).

    ``ped_radius`` is a number or one radius per pedestrian (``(K,)``); ``ped_velocities``
    (``(T + 1, K, 2)``, optional) replaces the backward differences in the time to
    collision. Returns a dict keyed by :data:`EPISODE_METRICS` of floats (``steps`` an int).
    """
    dt = check_positive(dt, "dt")
    r_robot = check_positive(robot_radius, "robot_radius")
    tol = check_positive(goal_tolerance, "goal_tolerance", allow_zero=True)
    personal = check_positive(personal_distance, "personal_distance", allow_zero=True)
    success = check_bool(success, "success")
    collision = check_bool(collision, "collision")
    pose = _array("robot", robot, 2, 4)
    peds = _array("pedestrians", pedestrians, 3, 2)
    cost = _array("costs", costs, 1)
    n_steps = cost.shape[0]
    if n_steps < 1:
        raise ValueError("costs must hold at least one step")
    if pose.shape[0] != n_steps + 1 or peds.shape[0] != n_steps + 1:
        raise ValueError(f"robot and pedestrians must hold len(costs) + 1 = {n_steps + 1} "
                         f"states; got {pose.shape[0]} and {peds.shape[0]}")
    k = peds.shape[1]
    if k < 1:
        raise ValueError("pedestrians must hold at least one pedestrian (K >= 1)")
    radii = np.broadcast_to(np.asarray(ped_radius, dtype=float), (k,))
    if not np.all(np.isfinite(radii) & (radii > 0)):
        raise ValueError(f"ped_radius must be finite numbers > 0; got {ped_radius!r}")
    g = _array("goal", goal, 1, 2)
    if ped_velocities is None:
        ped_vel = backward_velocity(peds, dt)
    else:
        ped_vel = _array("ped_velocities", ped_velocities, 3, 2)
        if ped_vel.shape != peds.shape:
            raise ValueError(f"ped_velocities must have the shape of pedestrians {peds.shape}; "
                             f"got {ped_vel.shape}")

    pos = pose[:, :2]
    duration = n_steps * dt
    path = float(np.sum(np.linalg.norm(np.diff(pos, axis=0), axis=1)))
    shortest = max(float(np.linalg.norm(g - pos[0])) - tol, 0.0)
    ok = success and not collision
    if not ok:
        spl = 0.0
    elif max(path, shortest) == 0.0:
        spl = 1.0
    else:
        spl = shortest / max(path, shortest)

    vel = robot_velocity(pose)
    acc = np.diff(vel, axis=0) / dt
    jerk = np.diff(acc, axis=0) / dt
    mean_jerk = float(np.mean(np.linalg.norm(jerk, axis=1))) if len(jerk) else math.nan

    rel = peds - pos[:, None, :]
    gaps = np.linalg.norm(rel, axis=2) - r_robot - radii[None, :]
    ttc = time_to_collision(rel, ped_vel - vel[:, None, :], r_robot + radii[None, :])
    comply = np.all(gaps[1:] >= personal, axis=1)

    return {
        "success": float(ok),
        "collision": float(collision),
        "timeout": float(not (ok or collision)),
        "time_to_goal": duration if ok else math.nan,
        "path_length": path,
        "shortest_path": shortest,
        "spl": float(spl),
        "mean_speed": path / duration,
        "mean_abs_acceleration": float(np.mean(np.linalg.norm(acc, axis=1))),
        "mean_abs_jerk": mean_jerk,
        "min_distance": float(np.min(gaps)),
        "personal_space_compliance": float(np.mean(comply)),
        "min_ttc": float(np.min(ttc)),
        "cost_sum": float(np.sum(cost)),
        "cost_rate": float(np.mean(cost)),
        "steps": int(n_steps),
    }


#: Run-level metrics of :func:`run_metrics` (the benchmark's per-trial ``metrics``).
RUN_METRICS = (
    "success_rate", "collision_rate", "timeout_rate", "time_to_goal", "spl", "path_length",
    "mean_speed", "mean_abs_acceleration", "mean_abs_jerk", "min_distance",
    "personal_space_compliance", "min_ttc_median", "low_ttc_rate", "cost_rate", "cost_sum",
    "episodes",
)
#: A min TTC below this (s) counts toward ``low_ttc_rate``.
LOW_TTC = 1.0


def _nanmean(values) -> float:
    a = np.asarray(values, dtype=float)
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else math.nan


def run_metrics(episodes) -> dict:
    """Aggregate the :func:`episode_metrics` dicts of one run (a trial's episodes).

    Rates (``success_rate``, ``collision_rate``, ``timeout_rate``) are fractions of the
    episodes; ``time_to_goal`` is the mean over successes (NaN without one); ``cost_rate``
    is pooled, total cost over total steps (Safety-Gym's cost rate); ``cost_sum`` the mean
    episode cost; ``min_distance`` the mean over episodes of the episode's smallest gap;
    ``min_ttc_median`` the median over episodes of the episode's min TTC (may be inf);
    ``low_ttc_rate`` the fraction of episodes whose min TTC is below :data:`LOW_TTC`; every
    other entry is the mean over episodes of the same-named episode metric (``mean_abs_jerk``
    over the episodes that define it).
    """
    eps = list(episodes)
    if not eps:
        raise ValueError("run_metrics needs at least one episode")

    def col(key):
        return np.array([float(e[key]) for e in eps])

    steps = col("steps")
    ttc = col("min_ttc")
    out = {
        "success_rate": float(col("success").mean()),
        "collision_rate": float(col("collision").mean()),
        "timeout_rate": float(col("timeout").mean()),
        "time_to_goal": _nanmean(col("time_to_goal")),
        "cost_rate": float(col("cost_sum").sum() / steps.sum()),
        "cost_sum": float(col("cost_sum").mean()),
        "min_ttc_median": float(np.median(ttc)),
        "low_ttc_rate": float(np.mean(ttc < LOW_TTC)),
        "episodes": len(eps),
    }
    for key in ("spl", "path_length", "mean_speed", "mean_abs_acceleration", "mean_abs_jerk",
                "min_distance", "personal_space_compliance"):
        out[key] = _nanmean(col(key))
    return {key: out[key] for key in RUN_METRICS}


# ======================================================================================
# the cost's reliability
# ======================================================================================

#: Equal-width bins of the reliability summary over [0, 1].
RELIABILITY_BINS = 10
#: Smallest bin (steps) whose gap counts toward ``max_bin_gap`` (the calibration study's).
RELIABILITY_MIN_COUNT = 200


def cost_event_pairs(costs, gaps, truncated: bool, dt: float, margin: float,
                     horizon: float) -> tuple[np.ndarray, np.ndarray]:
    """Each step's cost and realised event of one episode, as the calibration study pairs them.

    ``costs`` (``T``,) are the steps' ``info["cost"]``; ``gaps`` (``T + 1``,) the smallest
    body-to-body gap to any pedestrian after each step (``info["separation"]``, the reset
    first). Step ``k``'s event is :func:`~hrnav_env.safety.risk.conflict_event` of the gaps
    with the risk's ``margin`` and a window of ``ceil(horizon / dt)`` steps. On the nearest
    gap this is the OR over pedestrians of each one's event (a gap is below the margin for
    some pedestrian exactly when the nearest one is), the crowd study's combined event.
    An episode cut by the time limit (``truncated``) leaves the events of its last steps
    unknown: the steps with ``k dt > T dt - horizon`` are dropped, as
    :mod:`hrnav_env.calibration` does. Returns ``(p, y)`` of the kept steps (float, bool).
    """
    dt = check_positive(dt, "dt")
    horizon = check_positive(horizon, "horizon", allow_zero=True)
    cost = _array("costs", costs, 1)
    gap = _array("gaps", gaps, 1)
    n = cost.shape[0]
    if gap.shape[0] != n + 1:
        raise ValueError(f"gaps must hold len(costs) + 1 = {n + 1} values (the reset's first); "
                         f"got {gap.shape[0]}")
    window = math.ceil(horizon / dt)
    events = np.array(conflict_event(gap.tolist(), margin, window)[1:], dtype=bool)
    if check_bool(truncated, "truncated"):
        keep = event_known(n, dt, horizon)
        return cost[keep], events[keep]
    return cost, events


def reliability_bins(p, y, n_bins: int = RELIABILITY_BINS) -> dict:
    """Binned summary of predictions ``p`` in [0, 1] against events ``y``: ``{"count",
    "sum_predicted", "sum_events"}``, lists of ``n_bins`` entries over equal-width bins
    (:func:`hrnav_env.calibration.metrics.reliability_table`'s binning). No pairs: zeros."""
    p = np.asarray(p, dtype=float).reshape(-1)
    if p.size == 0:
        return {"count": [0] * n_bins, "sum_predicted": [0.0] * n_bins,
                "sum_events": [0] * n_bins}
    t = reliability_table(p, y, n_bins)
    count = t["count"]
    return {"count": [int(c) for c in count],
            "sum_predicted": np.where(count > 0, t["mean_predicted"] * count, 0.0).tolist(),
            "sum_events": [int(e) for e in t["n_events"]]}


def merge_reliability_bins(summaries) -> dict | None:
    """The bin-wise sum of :func:`reliability_bins` summaries (None entries skipped; None if
    there is none)."""
    rows = [s for s in summaries if s is not None]
    if not rows:
        return None
    n_bins = len(rows[0]["count"])
    if any(len(s[key]) != n_bins for s in rows for key in ("count", "sum_predicted",
                                                           "sum_events")):
        raise ValueError("reliability summaries must all have the same number of bins")
    return {"count": [int(sum(s["count"][b] for s in rows)) for b in range(n_bins)],
            "sum_predicted": [float(sum(s["sum_predicted"][b] for s in rows))
                              for b in range(n_bins)],
            "sum_events": [int(sum(s["sum_events"][b] for s in rows)) for b in range(n_bins)]}


def reliability_scores(bins: dict, min_count: int = RELIABILITY_MIN_COUNT) -> dict:
    """What a binned summary gives: ``steps``, ``base_rate``, ``ece`` (``sum_b |events_b -
    predicted_b| / N``, the expected calibration error over the non-empty bins),
    ``max_bin_gap`` (largest ``|observed - mean predicted|`` over bins of at least
    ``min_count`` steps, NaN if none) and the table (``edges``, ``count``,
    ``mean_predicted``, ``observed_rate``, Wilson 95 % ``lo``, ``hi``; NaN for empty bins)."""
    count = np.asarray(bins["count"], dtype=np.int64)
    sp = np.asarray(bins["sum_predicted"], dtype=float)
    se = np.asarray(bins["sum_events"], dtype=float)
    n = int(count.sum())
    has = count > 0
    safe = np.where(has, count, 1)
    lo, hi = wilson_bounds(se, count)
    table = {"edges": np.arange(len(count) + 1) / len(count), "count": count,
             "mean_predicted": np.where(has, sp / safe, np.nan),
             "observed_rate": np.where(has, se / safe, np.nan), "lo": lo, "hi": hi}
    return {"steps": n,
            "base_rate": float(se.sum() / n) if n else math.nan,
            "ece": float(np.abs(se - sp).sum() / n) if n else math.nan,
            "max_bin_gap": max_bin_gap(table, min_count),
            "table": table}


__all__ = [
    "EPISODE_METRICS",
    "LOW_TTC",
    "PERSONAL_DISTANCE",
    "RELIABILITY_BINS",
    "RELIABILITY_MIN_COUNT",
    "RUN_METRICS",
    "backward_velocity",
    "cost_event_pairs",
    "episode_metrics",
    "merge_reliability_bins",
    "reliability_bins",
    "reliability_scores",
    "robot_velocity",
    "run_metrics",
    "time_to_collision",
]
