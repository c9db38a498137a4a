"""Rollouts for the calibration study: each step's prediction paired with what then happened.

A *condition* is one scenario, one pedestrian heading noise and one non-reactive policy;
for each estimation method the environment is rolled out on the same seeds and every step
(after the first action) records

* the cost ``info["cost"]`` and its terms (:class:`hrnav_env.safety.risk.ConflictRisk`),
  from which the baselines are scored without another rollout (:mod:`.baselines`);
* the crossing mean and covariance the observation carries, and the robot's and the
  tracked pedestrian's estimated state;
* the true positions and the gap between the bodies, from which the realised event
  (:func:`hrnav_env.safety.risk.conflict_event`, the one definition) and the realised
  crossing point (:func:`realised_crossings`) follow.

Policies are *non-reactive*: they never look at the pedestrian, so the trajectories do not
depend on the estimate being scored, and the risk model's assumption (the robot holds its
command) is what they do, up to steering to their goal.

Seeds
-----
Training uses seeds below 1,000,000 and the agents' evaluation seeds 1,000,000 + i
(``agents.evaluate.EVAL_SEED_START``; held below 2,000,000). The study uses
:data:`FIT_SEED_START` + i to fit the risk model's free parameter and
:data:`TEST_SEED_START` + i for every reported figure, so no seed is shared.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..safety.risk import conflict_event, event_known

#: First seed of the episodes the risk model's free parameter is fitted on.
FIT_SEED_START = 2_000_000
#: First seed of the held-out episodes every reported figure comes from.
TEST_SEED_START = 3_000_000

class Policy(NamedTuple):
    """A non-reactive policy: it stands (commands speed 0) for the first ``wait`` seconds,
    then drives at ``speed`` x max_v, steering to the goal if ``steer``."""

    speed: float
    steer: bool
    wait: float = 0.0


#: Non-reactive policies by name.
POLICIES = {
    "go_to_goal": Policy(1.0, True),      # full speed, steering to the goal (agents.GoToGoal)
    "go_to_goal_slow": Policy(0.6, True),
    "straight": Policy(0.8, False),       # holds its initial heading
    # a robot that stops (the risk model's halted_robot), which the moving policies never
    # do: "stand" holds its command for the whole episode, as the risk model assumes;
    # "wait_then_go" changes it after 3 s, which no model of a held command can foresee
    "stand": Policy(0.0, False, math.inf),
    "wait_then_go": Policy(1.0, True, 3.0),
}
#: The policies pooled in the study's primary set (the issue's targets).
PRIMARY_POLICIES = ("go_to_goal", "go_to_goal_slow", "straight")

#: Proportional gain of the goal steering (rad/s per rad), as agents.GoToGoal.
STEER_GAIN = 3.0

#: What the robot predicted at each step (filled as the step is taken).
PREDICTION_FIELDS = (
    "episode", "step", "time", "cost", "applies", "passing", "mu", "sigma", "window",
    "var_crossing", "var_speed", "t_robot", "t_human", "lookahead", "valid",
    "xc", "yc", "pxx", "pxy", "pyy",
    "robot_phi", "robot_x", "robot_y", "robot_v", "v_cmd",
    "ped_phi", "ped_x", "ped_y", "ped_v", "ped_var_v", "ped_cov", "path_end",
    "ped_true_v",  # the pedestrian's true speed (the tracker's own calibration, report.py)
)
#: What then happened (filled once the episode is over).
OUTCOME_FIELDS = ("event", "known", "real_x", "real_y", "has_real", "real_gap")
#: Fields recorded per step (arrays of this length in :class:`Rollouts`).
STEP_FIELDS = PREDICTION_FIELDS + OUTCOME_FIELDS


@dataclass(frozen=True)
class Condition:
    """One cell of the study: scenario, pedestrian heading noise (rad) and policy."""

    scenario: str = "crossing"
    heading_std: float = 0.1
    policy: str = "go_to_goal"

    def label(self) -> str:
        return f"{self.scenario}/{self.heading_std:g}/{self.policy}"


@dataclass
class Rollouts:
    """Per-step records of one method under one condition (field names: :data:`STEP_FIELDS`).

    ``ped_cov`` is (n, 3, 3) (the tracker's heading-position covariance at present); every
    other field is (n,). ``event`` is the realised conflict, ``known`` False where a time
    limit cut the episode too early to tell; ``has_real`` marks steps whose two actual
    futures cross (``real_x, real_y``).
    """

    condition: Condition
    method: str
    data: dict = field(default_factory=dict)
    episodes: int = 0
    collisions: int = 0

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    @property
    def n(self) -> int:
        return len(self.data["cost"])


def policy_action(obs: np.ndarray, speed: float, steer: bool, max_omega: float) -> np.ndarray:
    """The non-reactive action: speed fraction ``speed``, turning toward the goal if ``steer``."""
    a_w = 0.0
    if steer:
        e = math.atan2(float(obs[2]), float(obs[1]))
        a_w = max(-1.0, min(1.0, STEER_GAIN * e / max_omega))
    return np.array([2.0 * speed - 1.0, a_w], dtype=np.float32)


def scheduled_action(policy: Policy, obs: np.ndarray, t: float, max_omega: float
                     ) -> np.ndarray:
    """``policy``'s action at time ``t`` (s since the reset): stop while ``t < wait``, then
    :func:`policy_action`."""
    if t < policy.wait:
        return np.array([-1.0, 0.0], dtype=np.float32)
    return policy_action(obs, policy.speed, policy.steer, max_omega)


def realised_crossings(robot_xy: np.ndarray, ped_xy: np.ndarray):
    """Where the two actual trajectories cross, seen from every step of one episode.

    ``robot_xy`` and ``ped_xy`` are (n, 2) true positions at steps 0..n-1. For step ``k``
    the realised crossing is the first intersection, along the robot's future path, of
    the robot's polyline from step ``k`` on with the pedestrian's from step ``k`` on.
    Returns ``(points (n, 2), found (n,), at_robot (n,), at_human (n,))``: the point,
    whether there is one (steps whose futures do not cross -- the episode ended first, or
    the paths never meet -- have ``found = False``), and when (in steps since the reset,
    fractional) each agent passed it.
    """
    n = len(robot_xy)
    pts = np.zeros((n, 2))
    found = np.zeros(n, dtype=bool)
    at_r = np.zeros(n)
    at_h = np.zeros(n)
    if n < 2:
        return pts, found, at_r, at_h
    a0, a1 = robot_xy[:-1, None, :], robot_xy[1:, None, :]
    b0, b1 = ped_xy[None, :-1, :], ped_xy[None, 1:, :]
    r = a1 - a0
    s = b1 - b0
    den = r[..., 0] * s[..., 1] - r[..., 1] * s[..., 0]
    q = b0 - a0
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (q[..., 0] * s[..., 1] - q[..., 1] * s[..., 0]) / den
        v = (q[..., 0] * r[..., 1] - q[..., 1] * r[..., 0]) / den
    hit = (np.abs(den) > 1e-12) & (u >= 0.0) & (u < 1.0) & (v >= 0.0) & (v < 1.0)
    ii, jj = np.nonzero(hit)
    if len(ii) == 0:
        return pts, found, at_r, at_h
    order = np.lexsort((jj, ii))  # earliest along the robot's path first
    ii, jj = ii[order], jj[order]
    points = a0[ii, 0] + u[ii, jj][:, None] * r[ii, 0]
    when_r = ii + u[ii, jj]
    when_h = jj + v[ii, jj]
    first_k = np.minimum(ii, jj)  # the pair lies in the future of steps 0..min(i, j)
    # for each step k the first pair (in robot order) with min(i, j) >= k
    best = np.full(n, -1)
    for idx in range(len(ii) - 1, -1, -1):
        best[: first_k[idx] + 1] = idx
    ok = best >= 0
    pts[ok] = points[best[ok]]
    found[ok] = True
    at_r[ok] = when_r[best[ok]]
    at_h[ok] = when_h[best[ok]]
    return pts, found, at_r, at_h


def rollout(condition: Condition, method: str, seeds, *, env_kwargs: dict | None = None,
            method_params: dict | None = None) -> Rollouts:
    """Roll out ``condition`` with the estimation ``method`` on ``seeds``; record every step."""
    import gymnasium as gym  # importing hrnav_env has registered HRCrossing-v0

    if condition.policy not in POLICIES:
        raise ValueError(f"policy must be one of {sorted(POLICIES)}; got {condition.policy!r}")
    kwargs = dict(env_kwargs or {})
    kwargs.setdefault("scenario", condition.scenario)
    ped = dict(kwargs.pop("pedestrian", {}))
    ped["heading_std"] = condition.heading_std
    # stepped through gym.make's wrappers, whose TimeLimit ends a standing robot's episode
    wrapped = gym.make("HRCrossing-v0", uncertainty=method, pedestrian=ped,
                       method_params=dict(method_params or {}), **kwargs)
    env = wrapped.unwrapped
    policy = POLICIES[condition.policy]
    cfg = env.config
    max_omega = cfg.robot.max_omega
    margin = cfg.risk.margin
    horizon = cfg.risk.horizon
    window = math.ceil(horizon / env.control_dt)  # the event's look-ahead, in steps
    rows: dict[str, list] = {k: [] for k in STEP_FIELDS}
    out = Rollouts(condition, method)
    for ep, seed in enumerate(seeds):
        obs, info = wrapped.reset(seed=int(seed))
        gaps = [info["separation"]]
        robot_xy = [info["robot"][:2]]
        ped_xy = [info["pedestrian"]["true"][:2]]
        truncated = terminated = False
        k = 0
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = wrapped.step(
                scheduled_action(policy, obs, k * env.control_dt, max_omega))
            k += 1
            _record(rows, wrapped, info, ep, k)
            gaps.append(info["separation"])
            robot_xy.append(info["robot"][:2])
            ped_xy.append(info["pedestrian"]["true"][:2])
        out.collisions += bool(info["collision"])
        events = conflict_event(gaps, margin, window)[1:]
        # a time limit leaves what would have happened next unknown for the last steps
        # (an episode that ended on the limit's last step knows its events)
        cut = truncated and not terminated
        known = event_known(k, env.control_dt, horizon) if cut else [True] * k
        pts, found, at_r, at_h = realised_crossings(np.array(robot_xy), np.array(ped_xy))
        rows["event"].extend(events)
        rows["known"].extend(known)
        rows["real_x"].extend(pts[1:, 0].tolist())
        rows["real_y"].extend(pts[1:, 1].tolist())
        rows["has_real"].extend(found[1:].tolist())
        # realised arrival-time gap at the realised crossing (s)
        rows["real_gap"].extend(((at_r[1:] - at_h[1:]) * env.control_dt).tolist())
        out.episodes += 1
    wrapped.close()
    out.data = {k: np.asarray(v) for k, v in rows.items()}
    if out.data["ped_cov"].size == 0:
        out.data["ped_cov"] = np.zeros((0, 3, 3))
    return out


def _record(rows: dict, env, info: dict, ep: int, k: int) -> None:
    # ``env``: the env as rollout steps it (gym.make's wrappers around HRCrossingEnv)
    base = env.unwrapped
    e = base.estimate()
    c, cr = e.conflict, e.crossing
    phr, xr, yr = e.robot_pose
    phh, xh, yh = e.pedestrian_pose
    values = (
        ep, k, k * base.control_dt, info["cost"], c.applies, c.passing, c.mu, c.sigma,
        c.window, c.var_crossing, c.var_speed, c.t_robot, c.t_human, e.lookahead, cr.valid,
        cr.xc, cr.yc, cr.pxx, cr.pxy, cr.pyy,
        phr, xr, yr, e.robot_speed, e.commanded_speed,
        phh, xh, yh, e.pedestrian_speed, e.pedestrian_speed_var, e.pedestrian_cov,
        e.path_end, info["pedestrian"]["true"][3],
    )
    for name, v in zip(PREDICTION_FIELDS, values, strict=True):
        rows[name].append(v)
