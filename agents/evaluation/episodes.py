"""Evaluation episodes: one policy on fixed seeds, each episode's outcome and metrics.

Seeds and metric definitions: :mod:`agents.evaluation` (package docstring).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from .. import metrics as nav_metrics
from ..seeds import EVAL_SEED_START

#: The environment the evaluator builds unless told otherwise.
DEFAULT_ENV_ID = "HRCrossing-v0"



# ======================================================================================
# episodes
# ======================================================================================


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


def make_env(env_kwargs: dict | None = None, shield: float | None = None,
             env_id: str = DEFAULT_ENV_ID, one_pedestrian: bool = False):
    """``gym.make(env_id, **env_kwargs)`` (default ``HRCrossing-v0``), wrapped in
    ``SafetyShield(threshold=shield)`` unless ``shield`` is None. ``one_pedestrian``: a
    crowd env (HRCrowd-v0) is seen through
    :class:`hrnav_env.envs.crowd.RiskiestPedestrianView` (HRCrossing-v0's layout, for the
    rule-based baselines)."""
    import gymnasium as gym

    import hrnav_env  # noqa: F401  (registers the envs)
    from hrnav_env.envs.crowd import HRCrowdEnv, RiskiestPedestrianView
    from hrnav_env.safety import SafetyShield

    env = gym.make(env_id, **dict(env_kwargs or {}))
    if one_pedestrian and isinstance(env.unwrapped, HRCrowdEnv):
        env = RiskiestPedestrianView(env)
    if shield is not None:
        env = SafetyShield(env, threshold=shield)
    return env


def check_policy_obs(policy, env) -> None:
    check_obs_shape(policy, env.observation_space.shape)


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


def _progress(iterable, total: int, desc: str, enabled: bool):
    if not enabled:
        return iterable
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover - tqdm is in the train extra
        return iterable
    return tqdm(iterable, total=total, desc=desc, leave=False, dynamic_ncols=True)


def run_episodes(
    policy,
    env_kwargs: dict | None = None,
    n_episodes: int = 500,
    seed_start: int = EVAL_SEED_START,
    deterministic: bool = True,
    shield: float | None = None,
    n_trajectories: int = 0,
    progress: bool = False,
    trajectories_from: str = "conflict",
    label: str | None = None,
    env_id: str = DEFAULT_ENV_ID,
    batch: int | str | None = "auto",
    exact: bool = True,
) -> list[EpisodeResult]:
    """Run ``policy`` for ``n_episodes`` episodes, episode ``i`` seeded ``seed_start + i``.

    Parameters
    ----------
    policy
        Anything with SB3's ``predict``; it gets one unbatched observation per call, with
        ``state`` carried over and ``episode_start`` True on an episode's first step.
    env_kwargs : dict, optional
        Overrides for ``gym.make("HRCrossing-v0", ...)`` (e.g. ``observe_crossing=False``
        for a naive policy, ``heading_std=0.2``, ``max_episode_steps=N``).
    deterministic : bool
        Passed to ``predict`` (default True). With ``False`` and an SB3 model, the model's
        ``set_random_seed(seed_start)`` is called first so sampled actions repeat too.
    shield : float, optional
        Wrap the env in ``SafetyShield(env, threshold=shield)``.
    n_trajectories : int
        Record :attr:`EpisodeResult.trajectory` for this many episodes: the first ones
        whose scenario is a conflict (``trajectories_from="conflict"``, the default: the
        encounters worth plotting) or simply the first ones (``"first"``). The conflict
        flag is drawn at reset from the seed alone, so every policy run on the same seeds
        records the same episodes.
    progress : bool
        Show a tqdm progress bar (stderr), labelled ``label`` (default: the policy's
        ``name`` or class).
    env_id : str
        The registered env to build (default ``HRCrossing-v0``).
    batch : "auto", int or None
        How the episodes run. None: one single env (``gym.make``), episode after episode.
        An integer in [1, 1024]: the batched path
        (:func:`agents.evaluation.batched.run_episodes_batched`), ``min(batch,
        n_episodes)`` episodes at a time on the env's native vector env with the policy
        called on the whole batch; it needs an env with one (HRCrossing-v0, HRCrowd-v0)
        and, for a policy with ``set_random_seed`` (SB3), ``deterministic=True``.
        ``"auto"`` (default): the batched path with
        :data:`~agents.evaluation.batched.AUTO_BATCH` envs where it repeats the single
        path bit for bit -- HRCrowd-v0, whose single env is the vector engine at N = 1,
        with a deterministic policy -- else the single path (HRCrossing-v0's single env is
        a separate scalar path that agrees with the vector env to about 1e-9 only).
    exact : bool
        On the batched path, call policies other than the rule-based baselines one
        observation at a time (default True): a torch network on a batch rounds
        differently from one row at a time, so ``exact=False`` (the whole batch in one
        call, faster) gives an SB3 model's episodes to float32 rounding (equal outcomes
        in the tests) rather than bit for bit. Ignored on the single path.
    """
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, (int, np.integer)) \
            or n_episodes < 1:
        raise ValueError(f"n_episodes must be an integer >= 1; got {n_episodes!r}")
    if not hasattr(policy, "predict"):
        raise ValueError(f"policy must have an SB3-style predict(); got {type(policy).__name__}")
    if trajectories_from not in ("conflict", "first"):
        raise ValueError("trajectories_from must be 'conflict' or 'first'; got "
                         f"{trajectories_from!r}")
    from hrnav_env.core._checks import check_bool

    from ..baselines import Baseline
    from . import batched as _batched

    exact = check_bool(exact, "exact")
    sampled = not deterministic and hasattr(policy, "set_random_seed")
    if isinstance(batch, str) and batch == "auto":
        batch = (_batched.AUTO_BATCH if not sampled and _batched.engine_view(env_id)
                 else None)
    elif batch is not None:
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) \
                or not 1 <= batch <= _batched.MAX_BATCH:
            raise ValueError(f"batch must be 'auto', None or an integer in [1, "
                             f"{_batched.MAX_BATCH}]; got {batch!r}")
        if sampled:
            raise ValueError("batch needs deterministic=True for a policy with sampled "
                             "actions (they would not repeat the single path's); pass "
                             "batch=None")
        if not _batched.vector_native(env_id):
            raise ValueError(f"batch needs an env with hrnav's native vector env "
                             f"(HRCrossing-v0, HRCrowd-v0); {env_id!r} has none: pass "
                             "batch=None")
    if batch is not None:
        return _batched.run_episodes_batched(
            policy, env_kwargs, n_episodes, seed_start, deterministic, shield,
            n_trajectories, progress, trajectories_from, label, env_id, int(batch),
            exact=bool(exact))

    # the rule-based baselines read one pedestrian's entries: a crowd is shown to them as
    # its riskiest pedestrian; learned policies see the env's own observation
    env = make_env(env_kwargs, shield, env_id, one_pedestrian=isinstance(policy, Baseline))
    try:
        check_policy_obs(policy, env)
        if not deterministic and hasattr(policy, "set_random_seed"):
            policy.set_random_seed(int(seed_start))
        base = env.unwrapped
        cfg = base.config
        dt = float(cfg.world.control_dt)
        radii = (float(cfg.robot.radius), float(cfg.pedestrian.radius))
        goal_tolerance = float(cfg.robot.goal_tolerance)
        name = label if label is not None else getattr(policy, "name", type(policy).__name__)
        out = []
        n_rec = 0

        def want(spec) -> bool:
            return n_rec < n_trajectories and (trajectories_from == "first"
                                               or bool(getattr(spec, "conflict", True)))

        for i in _progress(range(int(n_episodes)), int(n_episodes), str(name), progress):
            res = _episode(env, policy, int(seed_start) + i, deterministic, dt, radii, want,
                           goal_tolerance)
            n_rec += res.trajectory is not None
            out.append(res)
        return out
    finally:
        env.close()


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


def _episode(env, policy, seed: int, deterministic: bool, dt: float, radii, want,
             goal_tolerance: float = 0.0):
    obs, info = env.reset(seed=seed)
    log = _EpisodeLog(seed, info, want(_scenario(info)), radii)
    state = None
    episode_start = np.ones((1,), dtype=bool)
    steps = 0
    while True:
        action, state = policy.predict(obs, state=state, episode_start=episode_start,
                                       deterministic=deterministic)
        episode_start = np.zeros((1,), dtype=bool)
        obs, _, terminated, truncated, info = env.step(np.asarray(action).reshape(2))
        steps += 1
        log.add(info, steps * dt)
        if terminated or truncated:
            break
    return log.finish(info, truncated, dt, radii, goal_tolerance, env.unwrapped.config.risk)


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
