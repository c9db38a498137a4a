"""Evaluation records: one episode's outcome, metrics and trajectory, and the per-step log
that builds it, shared by the single-env path (:mod:`.episodes`) and the batched one
(:mod:`.batched`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from .. import metrics as nav_metrics

#: The environment the evaluator builds unless told otherwise.
DEFAULT_ENV_ID = "HRCrossing-v0"


@dataclass
class EpisodeResult:
    """Outcome and metrics of one evaluation episode (module docstring for definitions).

    ``trajectory`` (recorded for ``n_trajectories`` episodes of a run, see
    :func:`run_episodes`) is a dict of numpy arrays over the ``steps + 1`` states (reset
    state first): ``t`` (s),
    ``robot`` (x, y, theta, v), ``pedestrian`` (true x, y, heading, speed),
    ``ped_estimate`` (tracked x, y, heading, speed), ``crossing_mean`` (n, 2),
    ``crossing_cov`` (n, 2, 2), ``crossing_valid`` (n,), ``cost`` (n,), ``shield_active``
    (n,), plus ``robot_goal``, ``ped_goal`` (x, y), ``robot_radius``, ``ped_radius`` (m).
    On a crowd (HRCrowd-v0) ``pedestrian``, ``ped_estimate`` and ``ped_goal`` are those of
    pedestrian 0, ``crossing_*`` the riskiest pedestrian's (the env's ``info["crossing"]``),
    and ``pedestrians`` (n, K, 4) and ``ped_goals`` (K, 2) hold every pedestrian.
    ``conflict`` is the scenario's conflict flag (``info["scenario"].conflict``: the
    straight paths would meet within the scenario's gap), or None if unknown.
    ``metrics`` holds the social-navigation metrics of the episode
    (:func:`agents.metrics.episode_metrics`, every episode). ``cost_bins`` is the
    episode's binned pairs of each step's cost with its realised conflict event
    (:func:`agents.metrics.cost_event_pairs`, :func:`agents.metrics.reliability_bins`).
    """

    seed: int
    success: bool
    collision: bool
    timeout: bool
    steps: int
    time_to_goal: float | None
    min_separation: float
    discomfort_steps: int
    discomfort: bool
    cost: float
    mean_cost: float
    path_length: float
    shield_steps: int
    trajectory: dict | None = field(default=None, repr=False)
    conflict: bool | None = None
    metrics: dict = field(default_factory=dict, repr=False)
    # Not a dataclass field (no annotation): the episode tables built from the fields
    # (to_dict, the evaluator's CSV) stay as they were; a run's summary is the sum over its
    # episodes (agents.metrics.merge_reliability_bins). Set by the evaluator.
    cost_bins = None

    def to_dict(self, trajectory: bool = False) -> dict:
        """Plain dict (JSON-ready); the trajectory only if asked (as lists)."""
        d = {k: v for k, v in asdict(self).items() if k != "trajectory"}
        if trajectory and self.trajectory is not None:
            d["trajectory"] = {k: np.asarray(v).tolist() for k, v in self.trajectory.items()}
        return d


def check_obs_shape(policy, env_shape) -> None:
    """``ValueError`` unless the policy's observation space (if it has one) has the shape
    ``env_shape`` of one env's observation."""
    space = getattr(policy, "observation_space", None)
    shape = getattr(space, "shape", None)
    if shape is not None and tuple(shape) != tuple(env_shape):
        raise ValueError(
            f"policy expects observations of shape {tuple(shape)} but the environment gives "
            f"{tuple(env_shape)}; pass the env_kwargs it was trained with "
            "(naive: observe_crossing=False, mean-only: crossing_covariance=False)"
        )


def _pedestrian_states(info) -> tuple[np.ndarray, np.ndarray]:
    """True positions ``(K, 2)`` and velocities ``(K, 2)`` of the pedestrians of a step's
    ``info``: the rows ``(x, y, heading, speed)`` of ``info["pedestrians"]["true"]`` (or of
    ``info["pedestrians"]`` itself) when an env reports a crowd, else the single
    ``info["pedestrian"]["true"]``."""
    peds = info.get("pedestrians")
    if peds is None:
        rows = [info["pedestrian"]["true"]]
    else:
        rows = peds["true"] if isinstance(peds, dict) else peds
    a = np.asarray(rows, dtype=float)
    a = a.reshape(-1, a.shape[-1])
    vel = a[:, 3:4] * np.stack([np.cos(a[:, 2]), np.sin(a[:, 2])], axis=1)
    return a[:, :2], vel


def _scenario(info):
    """The episode's scenario spec from a reset's ``info`` (a crowd's: the first of its one
    spec per pedestrian, which all share the robot), or None."""
    spec = info.get("scenario")
    if isinstance(spec, (tuple, list)):
        spec = spec[0] if spec else None
    return spec


class _EpisodeLog:
    """The per-step record of one episode, fed the single env's info dicts (or a vector
    env's row for one env, the same keys), and its :class:`EpisodeResult`: one place for
    what an evaluation records, whichever path runs the episode."""

    def __init__(self, seed: int, info: dict, record: bool, radii):
        self.seed = seed
        self.spec = spec = _scenario(info)
        self.poses = [tuple(info["robot"])]
        ped_pos, ped_vel = _pedestrian_states(info)
        self.peds, self.peds_v = [ped_pos], [ped_vel]
        self.gaps = [float(info["separation"])]
        self.costs: list[float] = []
        self.discomfort_steps = self.shield_steps = 0
        self.collision = self.success = False
        self.traj = _Recorder(info, spec, radii) if record else None

    def add(self, info: dict, t: float) -> None:
        """One step's info (``t``: the time after the step, s)."""
        self.poses.append(tuple(info["robot"]))
        ped_pos, ped_vel = _pedestrian_states(info)
        self.peds.append(ped_pos)
        self.peds_v.append(ped_vel)
        self.gaps.append(float(info["separation"]))
        self.costs.append(float(info["cost"]))
        self.discomfort_steps += int(info["costs"]["discomfort"] > 0.0)
        sh = info.get("shield")
        self.shield_steps += int(bool(sh and sh.get("active")))
        if self.traj is not None:
            self.traj.add(info, t)
        self.collision = self.collision or bool(info["collision"])
        self.success = bool(info["is_success"]) and not self.collision

    def finish(self, info: dict, truncated: bool, dt: float, radii, goal_tolerance: float,
               risk) -> EpisodeResult:
        """The episode's result; ``info`` is its last step's, ``risk`` the env's
        ``config.risk`` (margin and horizon of the cost's realised event)."""
        steps = len(self.costs)
        success, collision = self.success, self.collision
        x, y = self.poses[0][0], self.poses[0][1]
        path = 0.0
        for pose in self.poses[1:]:  # in step order, as the distance was travelled
            path += math.hypot(pose[0] - x, pose[1] - y)
            x, y = pose[0], pose[1]
        cost = 0.0
        for c in self.costs:
            cost += c
        goal = getattr(self.spec, "robot_goal", None)
        nav = nav_metrics.episode_metrics(
            np.asarray(self.poses)[:, :4], np.asarray(self.peds), self.costs, dt, radii[0],
            radii[1], goal if goal is not None else self.poses[0][:2], goal_tolerance,
            success, collision, ped_velocities=np.asarray(self.peds_v))
        p, y_ev = nav_metrics.cost_event_pairs(self.costs, self.gaps, bool(truncated), dt,
                                               risk.margin, risk.horizon)
        res = EpisodeResult(
            seed=self.seed, success=success, collision=collision,
            timeout=not (success or collision), steps=steps,
            time_to_goal=steps * dt if success else None,
            min_separation=float(info["min_separation"]),
            discomfort_steps=self.discomfort_steps, discomfort=self.discomfort_steps > 0,
            cost=cost, mean_cost=cost / steps, path_length=path,
            shield_steps=self.shield_steps,
            trajectory=self.traj.finish() if self.traj is not None else None,
            conflict=bool(self.spec.conflict) if hasattr(self.spec, "conflict") else None,
            metrics=nav,
        )
        res.cost_bins = nav_metrics.reliability_bins(p, y_ev)
        return res


class _Recorder:
    """Collects the per-step arrays of :attr:`EpisodeResult.trajectory`."""

    def __init__(self, info, spec, radii):
        self.rows: dict[str, list] = {k: [] for k in (
            "t", "robot", "pedestrian", "ped_estimate", "crossing_mean", "crossing_cov",
            "crossing_valid", "cost", "shield_active")}
        self.static = {
            "robot_goal": tuple(getattr(spec, "robot_goal", (math.nan, math.nan))),
            "ped_goal": tuple(getattr(spec, "ped_goal", (math.nan, math.nan))),
            "robot_radius": radii[0], "ped_radius": radii[1],
        }
        # a crowd's info holds (K, ...) arrays under "pedestrians" instead of "pedestrian"
        self.crowd = "pedestrian" not in info
        if self.crowd:
            self.rows["pedestrians"] = []
            specs = info.get("scenario") or ()
            self.static["ped_goals"] = np.asarray([s.ped_goal for s in specs], dtype=float)
        self.add(info, 0.0)

    def add(self, info, t):
        r = self.rows
        cr = info["crossing"]
        r["t"].append(t)
        r["robot"].append(tuple(info["robot"]))
        if self.crowd:
            peds = info["pedestrians"]
            r["pedestrians"].append(np.asarray(peds["true"], dtype=float))
            r["pedestrian"].append(tuple(peds["true"][0]))
            r["ped_estimate"].append(tuple(peds["estimate"][0]))
        else:
            r["pedestrian"].append(tuple(info["pedestrian"]["true"]))
            r["ped_estimate"].append(tuple(info["pedestrian"]["estimate"]))
        r["crossing_mean"].append(tuple(cr["mean"]))
        r["crossing_cov"].append(np.asarray(cr["cov"], dtype=float))
        r["crossing_valid"].append(bool(cr["valid"]))
        r["cost"].append(float(info["cost"]))
        sh = info.get("shield")
        r["shield_active"].append(bool(sh and sh.get("active")))

    def finish(self) -> dict:
        out = {k: np.asarray(v) for k, v in self.rows.items()}
        out.update({k: np.asarray(v) if isinstance(v, tuple) else v
                    for k, v in self.static.items()})
        return out
