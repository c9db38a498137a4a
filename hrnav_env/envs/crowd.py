"""``HRCrowd-v0``: one robot among K pedestrians, each with its own crossing estimate.

The paper's estimate is pairwise: a robot among K pedestrians has K crossing points. This
env runs, for every pedestrian ``k``, what ``HRCrossing-v0`` runs for its one pedestrian
(tracker, input covariance grown to the arrival time, crossing mean and covariance by the
configured method, arrival-time risk ``p_k``) on the batched engine
(:class:`~hrnav_env.envs.vector.HRCrossingVectorEnv` with ``K = n_peds``), and combines:

* **cost** ``info["cost"] = 1 - prod_k (1 - p_k)``, the probability of at least one
  conflict if the pedestrians' conflicts are independent events (each ``p_k`` is the
  risk of :mod:`hrnav_env.safety.risk`, the event of
  :func:`~hrnav_env.safety.risk.conflict_event` for that pedestrian);
* **collision** with any pedestrian ends the episode; ``separation`` is the smallest gap
  to any pedestrian.

Two classes: :class:`HRCrowdVectorEnv` (``gym.make_vec("HRCrowd-v0", num_envs=N,
vectorization_mode="vector_entry_point")``) and :class:`HRCrowdEnv`
(``gym.make("HRCrowd-v0")``), the N = 1 view of the same engine (autoreset disabled),
so the single and the vector env share every line of dynamics.

**Observation** (float32 in [-1, 1], scales as in :mod:`hrnav_env.envs.observation`): the
robot block, then ``n_slots`` pedestrian slots in order of decreasing risk ``p_k`` (ties:
smallest gap first). Slot ``j`` holds ``mask`` (1 if the slot holds a pedestrian; slots
beyond ``n_peds`` are all zeros), then HRCrossing-v0's pedestrian entries 5-8 and
crossing entries 9-19 for that pedestrian (its own risk ``p_k`` last):

======  ====================================================================
index   entries
======  ====================================================================
0-4     goal_dist, goal_cos, goal_sin, v, omega (HRCrossing-v0's 0-4)
5       risk: the cost ``1 - prod (1 - p_k)`` (with ``crossing_covariance``)
then    per slot: mask, ped_x, ped_y, ped_vx, ped_vy, cross_x, cross_y, s_robot,
        s_human, t_robot, t_human, valid, std_x, std_y, rho, risk
======  ====================================================================

``observe_crossing=False`` keeps ``mask`` and the four pedestrian entries per slot (and no
risk entry); ``crossing_covariance=False`` drops std_x, std_y, rho and both risk entries,
as in HRCrossing-v0. :attr:`HRCrowdVectorEnv.observation_names` spells the layout out
(``slot0_mask``, ``slot0_ped_x``, ...).

**Info** as HRCrossing-v0's vector info, plus ``pedestrians`` with per-pedestrian arrays
of shape ``(N, K, ...)``: ``true`` and ``estimate`` (x, y, heading, speed), the tracked
speed's variance ``speed_var`` ((m/s)^2), ``risk``,
``separation``, ``crossing_mean``, ``crossing_cov``, ``crossing_valid``, ``t_robot``,
``t_human``, and ``slots`` (N, n_slots): the pedestrian index in each slot, -1 for an
empty one. ``crossing`` holds the riskiest pedestrian's crossing (slot 0).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from .._gym import MAX_EPISODE_STEPS, info_row, masked_info
from .._validate import check_action
from .config import HRCrowdConfig
from .observation import BASE_NAMES, COVARIANCE_NAMES, CROSSING_NAMES, crossing_features_batch
from .vector import HRCrossingVectorEnv

ROBOT_NAMES = BASE_NAMES[:5]
PEDESTRIAN_NAMES = BASE_NAMES[5:]


def _head_and_slot_names(observe_crossing: bool, crossing_covariance: bool):
    """The robot block's entry names and one pedestrian slot's (module docstring)."""
    slot = ("mask", *PEDESTRIAN_NAMES)
    head = ROBOT_NAMES
    if observe_crossing:
        slot += CROSSING_NAMES
        if crossing_covariance:
            slot += COVARIANCE_NAMES
            head += ("risk",)
    return head, slot


def crowd_observation_names(n_slots: int, observe_crossing: bool,
                            crossing_covariance: bool) -> tuple[str, ...]:
    """Names of the HRCrowd-v0 observation entries, in order (module docstring)."""
    head, slot = _head_and_slot_names(observe_crossing, crossing_covariance)
    return head + tuple(f"slot{j}_{name}" for j in range(n_slots) for name in slot)


def at_least_one(risk: np.ndarray) -> np.ndarray:
    """``1 - prod_k (1 - p_k)`` over the last axis: the probability that at least one of
    independent events of probabilities ``p_k`` happens (computed as ``-expm1(sum
    log1p(-p))``, accurate for small ``p``; ``p_k = 1`` gives 1)."""
    with np.errstate(divide="ignore"):
        # 0 - x, not -x: no risk gives +0.0
        return 0.0 - np.expm1(np.log1p(-np.asarray(risk, dtype=np.float64)).sum(axis=-1))


class HRCrowdVectorEnv(HRCrossingVectorEnv):
    """``num_envs`` HRCrowd-v0 envs stepped together (module docstring).

    Everything else -- actions, autoreset, seeding, reset options, ``predicted_risk``
    (now of the combined cost) -- is :class:`HRCrossingVectorEnv`'s.
    """

    config_class = HRCrowdConfig

    def __init__(self, num_envs: int = 1, config: HRCrowdConfig | None = None,
                 max_episode_steps: int | None = MAX_EPISODE_STEPS,
                 render_mode: str | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.SAME_STEP, **kwargs: Any):
        super().__init__(num_envs, config, max_episode_steps, render_mode, autoreset_mode,
                         **kwargs)
        oc = self.config.observation
        self.n_slots = self.config.slots
        self.observation_names = crowd_observation_names(self.n_slots, oc.observe_crossing,
                                                         oc.crossing_covariance)
        # entries per pedestrian slot (also the width of the per-pedestrian rows)
        self._slot_width = len(_head_and_slot_names(oc.observe_crossing,
                                                    oc.crossing_covariance)[1])
        self.single_observation_space = spaces.Box(-1.0, 1.0, (len(self.observation_names),),
                                                   dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._slots = np.full((self.num_envs, self.n_slots), -1, dtype=np.int64)

    @staticmethod
    def _combined_risk(risk: np.ndarray) -> np.ndarray:
        return at_least_one(risk)

    def _order(self) -> np.ndarray:
        """Pedestrian indices by decreasing risk, ties by increasing gap: (N, K)."""
        n, k = self.num_envs, self.n_peds
        risk = self._s["risk"].reshape(n, k)
        return np.lexsort((self.world.separation, -risk), axis=-1)

    def _observe(self) -> np.ndarray:
        s = self._s
        n, k, n_slots = self.num_envs, self.n_peds, self.n_slots
        oc = self.config.observation
        c, sn, head = self._robot_block()
        if oc.observe_crossing and oc.crossing_covariance:
            head.append(self._env_risk())
        n_head, n_row = len(head), self._slot_width
        width = len(self.observation_names)

        # per-pedestrian rows (M = N K) in each robot's frame, written into one matrix
        rows = np.empty((n * k, n_row))
        rows[:, 0] = 1.0  # the slot's mask
        cr, sr = np.repeat(c, k), np.repeat(sn, k)
        for j, col in enumerate(
                self._pedestrian_block(cr, sr, np.repeat(self.world.robots.v, k)), start=1):
            rows[:, j] = col
        if oc.observe_crossing:
            crossing_features_batch(
                s["valid"], s["xc"], s["yc"], s["pxx"], s["pxy"], s["pyy"], s["s_r"],
                s["s_h"], s["t_r"], s["t_h"], s["risk"], s["xr"], s["yr"], cr, sr,
                self._k.inv_d, self._k.inv_t, oc.std_scale, oc.crossing_covariance,
                out=rows[:, 1 + len(PEDESTRIAN_NAMES):])

        # the slots: each env's rows in risk order (one gather of whole rows); empty
        # slots stay zero
        order = self._order()
        used = min(k, n_slots)
        obs = np.zeros((n, width))
        for j, col in enumerate(head):
            obs[:, j] = col
        pick = (np.arange(n)[:, None] * k + order[:, :used]).reshape(-1)
        obs[:, n_head:n_head + used * n_row] = rows[pick].reshape(n, used * n_row)
        self._slots[:] = -1
        self._slots[:, :used] = order[:, :used]
        obs = obs.astype(np.float32)
        return obs.clip(-1.0, 1.0, out=obs)

    def _info(self, terms: dict, mask: np.ndarray, reset: bool = False) -> dict:
        s, w = self._s, self.world
        n, k = self.num_envs, self.n_peds
        R, P = w.robots, w.peds
        risk_k = np.zeros((n, k)) if reset else s["risk"].reshape(n, k).copy()
        risk = at_least_one(risk_k)
        collided = R.collided.copy()
        sep_k = w.separation
        sep = sep_k.min(axis=1)
        np.minimum(self._min_sep, sep, out=self._min_sep)

        def per(name):
            # a view: stack and fancy indexing copy; arrays handed out as they are are
            # copied below
            return s[name].reshape(n, k)

        pxy = per("pxy")
        cov = np.stack((per("pxx"), pxy, pxy, per("pyy")), axis=-1).reshape(n, k, 2, 2)
        mean = np.stack((per("xc"), per("yc")), axis=-1)
        top = self._slots[:, 0] if self.n_slots else np.zeros(n, np.int64)
        top = np.where(top < 0, 0, top)
        pick = np.arange(n)
        info = {
            "cost": risk,
            "costs": {
                "risk": risk.copy(),
                "collision": collided.astype(np.float64),
                "discomfort": np.where(
                    (sep_k + self._k.radius_sum < self.config.discomfort_distance).any(axis=1),
                    1.0, 0.0),
            },
            "rewards": terms,
            "is_success": self._success.copy(),
            "collision": collided,
            "crossing": {
                "mean": mean[pick, top], "cov": cov[pick, top],
                "valid": per("valid")[pick, top],
                "s_robot": per("s_r")[pick, top], "s_human": per("s_h")[pick, top],
                "t_robot": per("t_r")[pick, top], "t_human": per("t_h")[pick, top],
            },
            "pedestrians": {
                "true": np.stack((P.x, P.y, w.ped_heading, np.hypot(P.vx, P.vy)), axis=-1),
                "estimate": np.stack((per("xh"), per("yh"), per("phh"), per("vh")), axis=-1),
                "speed_var": per("var_v").copy(),
                "risk": risk_k,
                "separation": sep_k.copy(),
                "crossing_mean": mean,
                "crossing_cov": cov,
                "crossing_valid": per("valid").copy(),
                "t_robot": per("t_r").copy(),
                "t_human": per("t_h").copy(),
                "slots": self._slots.copy(),
            },
            "robot": np.stack((R.x, R.y, w.robot_theta, R.v), axis=-1),
            "separation": sep.copy(),
            "min_separation": self._min_sep.copy(),
        }
        return masked_info(info, mask)


def riskiest_pedestrian_columns(observe_crossing: bool, crossing_covariance: bool) -> list[int]:
    """Indices of an HRCrowd-v0 observation that form HRCrossing-v0's observation (same
    options) of the riskiest pedestrian (slot 0), its ``risk`` entry being the crowd's
    combined cost: robot block 0-4, then slot 0's pedestrian and crossing entries."""
    head, n_slot = (len(names) for names in _head_and_slot_names(observe_crossing,
                                                                  crossing_covariance))
    cols = list(range(5)) + list(range(head + 1, head + n_slot))  # slot 0 without its mask
    if observe_crossing and crossing_covariance:
        cols[-1] = 5  # the crowd's cost in HRCrossing-v0's risk entry
    return cols


class RiskiestPedestrianView(gym.ObservationWrapper):
    """HRCrowd-v0 seen as HRCrossing-v0: the observation of the riskiest pedestrian only
    (:func:`riskiest_pedestrian_columns`), so that policies written for one pedestrian --
    the rule-based baselines of ``agents`` -- read every entry with its documented meaning.
    The env's cost, info and dynamics are untouched."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        oc = env.unwrapped.config.observation
        self._cols = riskiest_pedestrian_columns(oc.observe_crossing, oc.crossing_covariance)
        self.observation_space = spaces.Box(-1.0, 1.0, (len(self._cols),), dtype=np.float32)

    def observation(self, observation):
        return np.asarray(observation)[..., self._cols]


class HRCrowdEnv(gym.Env):
    """``HRCrowd-v0`` as a single Gymnasium env: :class:`HRCrowdVectorEnv` at N = 1.

    ``reset(seed=s)`` plays the episode env ``i`` of the vector env plays after
    ``reset(seed=s - i)`` (Gymnasium's vector seeding rule), and ``reset()`` continues its
    generator, so single and vector runs of the same seeds agree step for step. The time
    limit is Gymnasium's ``TimeLimit`` (the registration's ``max_episode_steps``). Actions
    and their checks are HRCrossing-v0's; the info is the vector env's row for this env.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 8.333}  # noqa: RUF012

    def __init__(self, config: HRCrowdConfig | None = None, render_mode: str | None = None,
                 **kwargs: Any):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or "
                             f"None; got {render_mode!r}")
        self.render_mode = render_mode
        self.engine = HRCrowdVectorEnv(1, config, max_episode_steps=None,
                                       autoreset_mode=AutoresetMode.DISABLED, **kwargs)
        self.config = self.engine.config
        self.control_dt = self.engine.control_dt
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.control_dt, 3)}
        self.observation_names = self.engine.observation_names
        self.observation_space = self.engine.single_observation_space
        self.action_space = self.engine.single_action_space
        self._renderer = None
        self._trails: list[list[tuple[float, float]]] = []
        self._last_info: dict | None = None
        self._shield_info = None  # set by SafetyShield, drawn by the renderer

    @property
    def n_peds(self) -> int:
        return self.engine.n_peds

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, info = self.engine.reset(seed=seed, options=options)
        self._trails = [[] for _ in range(self.n_peds + 1)]
        info = info_row(info)
        self._last_info = info
        if self.render_mode == "human":
            self.render()
        return obs[0], info

    def step(self, action):
        a0, a1 = check_action(action)
        obs, reward, terminated, truncated, info = self.engine.step(np.array([[a0, a1]]))
        info = info_row(info)
        self._last_info = info
        if self.render_mode == "human":
            self.render()
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), info

    def predicted_risk(self, v_robot: float) -> float:
        """The cost of the current estimates if the robot were commanded ``v_robot`` (m/s)."""
        return float(self.engine.predicted_risk(np.array([v_robot], dtype=np.float64))[0])

    # -- rendering --------------------------------------------------------------------
    def render_state(self) -> dict:
        """Plain-float snapshot of what the renderer draws: every pedestrian with its
        estimate, crossing ellipses and risk."""
        e, w, cfg = self.engine, self.engine.world, self.config
        info = self._last_info or {}
        peds_info = info.get("pedestrians", {})
        k = self.n_peds
        s = e._s
        peds = []
        for j in range(k):
            spec = w.specs[0][j] if w.specs[0] else None
            pxy = float(s["pxy"][j])
            peds.append({
                "pedestrian": {"x": float(w.peds.x[0, j]), "y": float(w.peds.y[0, j]),
                               "heading": float(w.ped_heading[0, j]),
                               "radius": cfg.pedestrian.radius,
                               "speed": float(np.hypot(w.peds.vx[0, j], w.peds.vy[0, j]))},
                "goal": None if spec is None else tuple(spec.ped_goal),
                "estimate": {"x": float(s["xh"][j]), "y": float(s["yh"][j]),
                             "heading": float(s["phh"][j])},
                "crossing": {"valid": bool(s["valid"][j]),
                             "mean": (float(s["xc"][j]), float(s["yc"][j])),
                             "cov": ((float(s["pxx"][j]), pxy), (pxy, float(s["pyy"][j])))},
                "risk": float(peds_info["risk"][j]) if "risk" in peds_info else 0.0,
                "trail": list(self._trails[j + 1]) if self._trails else [],
            })
        R = w.robots
        return {
            "robot": {"x": float(R.x[0]), "y": float(R.y[0]), "theta": float(w.robot_theta[0]),
                      "radius": cfg.robot.radius, "v": float(R.v[0])},
            "robot_goal": (float(R.goal_x[0]), float(R.goal_y[0])),
            "goal_tolerance": cfg.robot.goal_tolerance,
            "robot_estimate": {"x": float(s["xr"][0]), "y": float(s["yr"][0]),
                               "theta": float(s["phr"][0])},
            "pedestrians": peds,
            "risk": float(info.get("cost", 0.0)),
            "shield": self._shield_info,
            "time": float(e._steps[0] * self.control_dt),
            "step": int(e._steps[0]),
            "collision": bool(R.collided[0]),
            "discomfort_radius": cfg.discomfort_distance,
            "trail_robot": list(self._trails[0]) if self._trails else [],
        }

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode="
                            "'rgb_array' or 'human' to gym.make")
            return None
        w = self.engine.world
        if self._renderer is None:
            from .rendering import Renderer

            self._renderer = Renderer(self.render_mode, self.config.world.bounds,
                                      w.floor.walls, self.metadata["render_fps"])
        if not self._trails:
            self._trails = [[] for _ in range(self.n_peds + 1)]
        self._trails[0].append((float(w.robots.x[0]), float(w.robots.y[0])))
        for j in range(self.n_peds):
            self._trails[j + 1].append((float(w.peds.x[0, j]), float(w.peds.y[0, j])))
        for t in self._trails:
            del t[:-60]
        return self._renderer.render(self.render_state())

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.engine.close()

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state
