"""``HRCrossingVectorEnv``: N ``HRCrossing-v0`` episodes in one batched world (issue 10).

``gym.make_vec("HRCrossing-v0", num_envs=N, vectorization_mode="vector_entry_point")``
builds it. It computes what :class:`~hrnav_env.envs.HRCrossingEnv` computes -- tracker,
look-ahead growth, crossing estimate, risk, observation, reward, cost -- as arrays over
the envs, on :class:`hrnav_env.world.batch.BatchWorld` (one pymunk space):

* the tracker is one batched :class:`~hrnav_env.core.kalman.AgentTracker` (numpy filter);
* the crossing estimate is one call of the configured method's batch kernel
  (:class:`hrnav_env.core.CrossingEstimator`, from the core's registry) on ``(M, 6)``
  means and ``(M, 6, 6)`` covariances for ``"linearization"`` and ``"sigma_point"``; the
  other methods (fuzzy, Monte Carlo) have no batch kernel and loop over the problems
  with the single env's call, so they give its numbers;
* risk, look-ahead and observation use the ``*_batch`` kernels of
  :mod:`hrnav_env.safety.risk`, :mod:`hrnav_env.perception.arrival` and
  :mod:`hrnav_env.envs.observation`, tied by tests to the single env's scalar code.

Per-pedestrian quantities are kept as flat arrays of ``M = N * K`` rows (row ``i K + k``
is pedestrian ``k`` of env ``i``); HRCrossing-v0 has ``K = 1``.

**Spaces** ``single_observation_space`` / ``single_action_space`` are the single env's;
``observation_space`` ``(N, n)`` and ``action_space`` ``(N, 2)`` their batches.

**Actions** an array of shape ``(N, 2)`` of real numbers, row ``i`` for env ``i`` (the
single env's rule: finite values outside [-1, 1] are clipped). Any other shape, a row
that is not two real numbers, bool/str/complex/object entries, NaN or inf raise
``ValueError`` naming the env index where there is one.

**Autoreset** ``AutoresetMode.SAME_STEP`` (``metadata["autoreset_mode"]``): an env whose
episode ends (``terminated`` or ``truncated``) is reset inside the same ``step``; the
returned observation and info rows are those of the new episode, and the ending ones are
in ``info["final_obs"]`` (object array, the observation where ``info["_final_obs"]``) and
``info["final_info"]`` (the step's info, with masks ``_key`` True for the ended envs).
``truncated`` is the time limit (``max_episode_steps``, the registration's 250 by
default; None disables it), as Gymnasium's ``TimeLimit`` sets it on the single env.
``autoreset_mode=AutoresetMode.DISABLED`` (or ``"Disabled"``) leaves ended envs as they
ended (their rows are the ending step's); ``step`` then raises ``ResetNeeded`` until they
are reset with ``reset(options={"reset_mask": mask})``. The single ``HRCrowd-v0`` env is
this mode at N = 1.

**Info** a dict of arrays of length N (Gymnasium's vector convention, every key ``key``
with a boolean mask ``_key``): ``cost``, ``costs`` (``risk``, ``collision``,
``discomfort``), ``rewards`` (the terms), ``is_success``, ``collision``, ``crossing``
(``mean`` (N, 2), ``cov`` (N, 2, 2), ``valid``, ``s_robot``, ``s_human``, ``t_robot``,
``t_human``), ``pedestrian`` (``true`` and ``estimate``, (N, 4): x, y, heading, speed),
``robot`` (N, 4), ``separation``, ``min_separation``; after a reset ``scenario`` (object
array of :class:`~hrnav_env.world.ScenarioSpec`, masked to the envs that were reset).

**Seeding** ``reset(seed=s)`` starts env ``i`` from ``np.random.default_rng(s + i)``, the
generator the single env's ``reset(seed=s + i)`` gets (Gymnasium's rule for vector envs),
so the same seed gives the same streams. Later episodes (autoresets, and ``reset``
without a seed) continue each env's generator, as the single env's ``reset()`` continues
its ``np_random``, and a reset senses only the envs being reset (per-env draws of
:class:`BatchWorld`), so every episode of env ``i`` is the one the single env plays after
``reset(seed=s + i)`` and then ``reset()`` at each episode end, to rounding, however the
envs' episode ends interleave. ``options={"reset_mask": mask}`` resets only the envs
where the (N,) boolean ``mask`` is True; ``options={"scenario": name}`` draws that
scenario.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .._gym import MAX_EPISODE_STEPS, masked_info
from .._validate import check_integer, show
from ..core import crossing_estimator
from ..perception.arrival import (
    goal_chord_lookahead_batch,
    grown_heading_variances_batch,
    heading_quadrature,
    time_to_crossing_batch,
)
from ..perception.intent import GoalDirectionBatch
from ..perception.tracking import tracker_from_config
from ..safety.risk import (
    ConflictRisk,
    conflict_risk_batch,
    robot_arrival_batch,
    robot_path_end_batch,
)
from ..world.batch import MAX_ENVS, BatchWorld, reset_seeds
from .config import HRCrossingConfig
from .observation import crossing_features_batch, observation_names
from .reward import step_reward, zero_terms


def _copy_info(info: dict) -> dict:
    return {k: _copy_info(v) if isinstance(v, dict) else np.copy(v) for k, v in info.items()}


class HRCrossingVectorEnv(VectorEnv):
    """``num_envs`` HRCrossing-v0 envs stepped together (module docstring)."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}  # noqa: RUF012

    #: The configuration class; HRCrowdVectorEnv's is HRCrowdConfig.
    config_class = HRCrossingConfig

    def __init__(self, num_envs: int = 1, config: HRCrossingConfig | None = None,
                 max_episode_steps: int | None = MAX_EPISODE_STEPS,
                 render_mode: str | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.SAME_STEP, **kwargs: Any):
        n = check_integer(num_envs, "num_envs", 1, MAX_ENVS)
        if render_mode is not None:
            raise ValueError(f"render_mode must be None (the vector env does not render; "
                             f"render a single env); got {render_mode!r}")
        self.max_episode_steps = (None if max_episode_steps is None else
                                  check_integer(max_episode_steps, "max_episode_steps", 1))
        modes = (AutoresetMode.SAME_STEP, AutoresetMode.DISABLED)
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            mode = None
        if mode not in modes:
            raise ValueError(f"autoreset_mode must be one of {[m.value for m in modes]}; got "
                             f"{show(autoreset_mode)}")
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.config = cfg = self.config_class.from_kwargs(config, **kwargs)
        self.render_mode = None
        self.num_envs = n
        self.n_peds = k = getattr(cfg, "n_peds", 1)
        self.world = BatchWorld(n, k, cfg.world, cfg.robot, cfg.pedestrian, cfg.sensor,
                                cfg.scenario)
        self.control_dt = self.world.control_dt

        obs_cfg = cfg.observation
        self.observation_names = observation_names(obs_cfg.observe_crossing,
                                                   obs_cfg.crossing_covariance)
        self.single_observation_space = spaces.Box(-1.0, 1.0, (len(self.observation_names),),
                                                   dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)

        est = cfg.estimator
        self._estimator = crossing_estimator(est.uncertainty, **est.method_params)
        self._tracker = tracker_from_config(cfg)
        self._k = cfg.step_scalars()
        self._sensor_cov = np.diag(self._k.sensor_var)

        m = n * k
        # every pedestrian's goal direction from its track (risk.goal_direction), or None
        self._goal_dir = (GoalDirectionBatch(m, *self._k.walk, self.control_dt)
                          if cfg.risk.goal_direction else None)
        # quadrature over the chord heading (risk.heading_nodes): standard-normal nodes
        # and weights, and each row's node headings and node crossings (m, J)
        self._quadrature = None
        if cfg.risk.heading_nodes:
            z, w = heading_quadrature(cfg.risk.heading_nodes)
            self._quadrature = (np.array(z), np.array(w))
            j = len(z)
            self._nodes = {name: np.zeros((m, j)) for name in
                           ("psi", "xc", "yc", "pxx", "pxy", "pyy")}
        self._steps = np.full(n, -1, dtype=np.int64)  # -1: never reset
        self._ended = np.zeros(n, bool)  # ended and not reset (AutoresetMode.DISABLED)
        self._v_cmd = np.zeros(n)
        self._prev_goal_dist = np.zeros(n)
        self._min_sep = np.zeros(n)
        self._success = np.zeros(n, bool)
        self._specs = np.full(n, None, dtype=object)
        # this step's estimate, per pedestrian row (M = N K)
        self._s = {name: np.zeros(m) for name in (
            "phr", "xr", "yr", "phh", "xh", "yh", "vh", "var_v", "vr", "xc", "yc", "pxx",
            "pxy", "pyy", "s_r", "s_h", "t_r", "t_h", "risk", "lookahead", "path_end")}
        self._s["valid"] = np.zeros(m, bool)
        self._ped_cov = np.zeros((m, 3, 3))

    # -- Gymnasium API ----------------------------------------------------------------
    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict | None = None):
        """Start new episodes in every env, or in those of ``options["reset_mask"]``.

        ``seed``: None, one integer ``s`` (the reset envs get ``s, s + 1, ...``) or a list
        with one seed (int >= 0 or None) per reset env, as ``SyncVectorEnv`` takes; env
        ``j`` seeded with ``s_j`` runs the episode a single env reset with ``s_j`` runs.
        """
        scenario, mask = self._options(options)
        ids = np.arange(self.num_envs) if mask is None else np.flatnonzero(mask)
        seeds = reset_seeds(seed, len(ids), "seed")
        # the base class seeds its own generator from one integer only
        super().reset(seed=seed if seed is None or isinstance(seed, (int, np.integer))
                      else next((s for s in seeds if s is not None), None))
        specs = self.world.reset(ids, seeds=seeds, scenario=scenario)
        self._start(ids, specs)
        obs = self._observe()
        info = self._info(self._zero_terms(), np.ones(self.num_envs, bool), reset=True)
        if mask is not None:
            info = masked_info(_unmasked(info), mask)
        info["scenario"] = self._specs.copy()
        info["_scenario"] = np.zeros(self.num_envs, bool)
        info["_scenario"][ids] = True
        return obs, info

    def step(self, actions):
        if np.any(self._steps < 0):
            raise ResetNeeded("call reset() before step(): the episodes have not started")
        if self._ended.any():
            i = int(np.flatnonzero(self._ended)[0])
            raise ResetNeeded(f"env {i}'s episode has ended (autoreset_mode DISABLED): reset "
                              "it with reset(options={'reset_mask': mask}) before step()")
        a = self.check_actions(actions)
        w, rc = self.world, self.config.robot
        if self._k.unicycle:
            self._v_cmd = rc.max_v * 0.5 * (a[:, 0] + 1.0)
            w.step(self._v_cmd, rc.max_omega * a[:, 1])
        else:
            self._v_cmd = np.minimum(np.abs(0.5 * rc.max_wheel_speed * (a[:, 0] + a[:, 1])),
                                     rc.max_v)
            w.step_wheels(rc.max_wheel_speed * a[:, 0], rc.max_wheel_speed * a[:, 1])
        self._steps += 1
        if self._tracker is not None:
            self._tracker.step(w.measure_pedestrians().reshape(-1, 3), self.control_dt)
        # the step's outcome is the world's alone, known before sensing: the autoreset can
        # then sense the ending and the new episodes in one pass of the kernels
        goal_dist = w.robot_goal_distance
        collided = w.robots.collided.copy()
        success = (goal_dist <= rc.goal_tolerance) & ~collided
        terminated = success | collided
        n = self.num_envs
        if self.max_episode_steps is None:
            truncated = np.zeros(n, bool)
        else:
            truncated = self._steps >= self.max_episode_steps
        done = terminated | truncated
        ids = None
        if self.autoreset_mode is AutoresetMode.SAME_STEP and done.any():
            ids = np.flatnonzero(done)
            ending = self._gather(None)
            # the ending step's observation and info read the world as it ends
            w = w.frozen()
            specs = self.world.reset(ids)
            self._restart(ids)
            res_end, res_new = self._kernels_pair(ending, self._gather(ids))
            self._store(None, res_end)
        else:
            self._sense(None)

        risk = self._env_risk()
        terms, reward = step_reward(
            self.config.reward, progress=self._prev_goal_dist - goal_dist, success=success,
            collision=collided, risk=risk, wall=w.robots.hit_wall)
        self._prev_goal_dist = goal_dist
        self._success = success
        everyone = np.ones(n, bool)
        live, self.world = self.world, w
        try:
            obs = self._observe()
            info = self._info(terms, everyone)
        finally:
            self.world = live
        if self.autoreset_mode is AutoresetMode.DISABLED:
            self._ended |= done
        elif ids is not None:
            final_obs = np.full(n, None, dtype=object)
            for i in ids.tolist():
                final_obs[i] = obs[i].copy()
            final_info = masked_info(_unmasked(_copy_info(info)), done)
            info["final_obs"], info["_final_obs"] = final_obs, done.copy()
            info["final_info"], info["_final_info"] = final_info, done.copy()
            self._store(ids, res_new)
            self._settle(ids, specs)
            fresh_obs = self._observe()
            obs[ids] = fresh_obs[ids]
            fresh = self._info(self._zero_terms(), everyone, reset=True)
            _overwrite_rows(info, fresh, ids)
            info["scenario"] = self._specs.copy()
            info["_scenario"] = done.copy()
        return obs, reward, terminated, truncated, info

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release: the pymunk space goes with the object."""

    # -- pieces -----------------------------------------------------------------------
    def _options(self, options):
        if options is None:
            return None, None
        if not isinstance(options, Mapping):
            raise ValueError(f"options must be a dict (allowed keys: 'reset_mask', "
                             f"'scenario') or None; got {show(options)}")
        unknown = set(options) - {"scenario", "reset_mask"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown, key=repr)}; "
                             "allowed: ['reset_mask', 'scenario']")
        mask = options.get("reset_mask")
        if mask is not None:
            arr = np.asarray(mask)
            if arr.shape != (self.num_envs,) or arr.dtype != np.bool_:
                raise ValueError(f"options['reset_mask'] must be a boolean array of shape "
                                 f"({self.num_envs},); got {show(mask)}")
            if np.any(self._steps[~arr] < 0):
                raise ValueError("options['reset_mask'] must include every env that was "
                                 "never reset (the first reset starts all envs)")
            mask = arr.copy()
        return options.get("scenario"), mask

    def check_actions(self, actions) -> np.ndarray:
        """The (N, 2) action rows as float64 clipped to [-1, 1] (:func:`check_action_rows`).
        Shared with :class:`~hrnav_env.safety.VectorSafetyShield`, which checks before it
        scores."""
        return check_action_rows(actions, self.num_envs)

    def _zero_terms(self) -> dict:
        return zero_terms(self.num_envs)

    def _start(self, ids: np.ndarray, specs) -> None:
        """Episode state of the envs ``ids`` just reset in the world (HRCrossingEnv.reset)."""
        self._settle(ids, specs)
        self._restart(ids)
        self._sense(ids)

    def _settle(self, ids: np.ndarray, specs) -> None:
        """The episode bookkeeping of the envs ``ids`` just reset in the world."""
        w, k = self.world, self.n_peds
        for i, sp in zip(ids.tolist(), specs, strict=True):
            self._specs[i] = sp[0] if k == 1 else sp
        self._steps[ids] = 0
        self._ended[ids] = False
        self._success[ids] = False
        self._prev_goal_dist[ids] = w.robot_goal_distance[ids]
        self._min_sep[ids] = w.separation.min(axis=1)[ids]

    def _restart(self, ids: np.ndarray) -> None:
        """What the envs ``ids`` just reset in the world need before they are sensed: a
        standing robot, the tracker's first measurement, a fresh goal-direction track."""
        w, k = self.world, self.n_peds
        self._v_cmd[ids] = 0.0  # a standing robot's risk at reset
        rows = (ids[:, None] * k + np.arange(k)).reshape(-1)
        # sensing draws from the reset envs' noise streams only (World's order per env:
        # the tracker's first measurement, then _sense's), never from the running envs'
        if self._tracker is not None:
            z = w.measure_pedestrians(env_ids=ids).reshape(-1, 3)
            self._init_tracker(rows, z)
        if self._goal_dir is not None:
            self._goal_dir.restart(rows)

    def _init_tracker(self, rows: np.ndarray, z: np.ndarray) -> None:
        t, m = self._tracker, self.num_envs * self.n_peds
        if len(rows) == m:
            t.initialize(z, v0=self._k.v0_prior)
        else:  # restart only ``rows``; the running envs' estimates keep every bit
            t.reinitialize(rows, z, v0=self._k.v0_prior)

    def _sense(self, ids: np.ndarray | None) -> None:
        """HRCrossingEnv._sense for the envs ``ids`` (None: all), drawing sensor noise
        from those envs' streams only."""
        self._store(ids, self._kernels(self._gather(ids)))

    def _gather(self, ids: np.ndarray | None) -> dict:
        """The first half of :meth:`_sense`: its draws (odometry, and the sensor without a
        tracker), its reads of the tracker, world and commands, and the goal-direction
        update; every input of :meth:`_kernels` for the envs ``ids`` (None: all), as
        arrays of their own (a reset of the world afterwards leaves them as they are)."""
        w, cfg, k = self.world, self.config, self.n_peds
        pick = slice(None) if ids is None else (ids[:, None] * k + np.arange(k)).reshape(-1)
        est_r = _per_ped(w.robot_estimate(env_ids=ids), k)
        if self._tracker is not None:
            hp, ph = self._tracker.heading_position_cov()
            hp, ph = hp[pick], ph[pick]
            vh, var_v = self._tracker.speed_and_variance()
            vh, var_v = vh[pick], var_v[pick]
        else:
            hp = w.measure_pedestrians(env_ids=ids).reshape(-1, 3)
            ph = np.broadcast_to(self._sensor_cov, (len(hp), 3, 3)).copy()
            vh = np.hypot(w.peds.vx, w.peds.vy).reshape(-1)[pick]
            var_v = np.zeros(len(hp))
        phh = hp[:, 0].copy()
        back = vh < 0.0  # walking backwards along phi is walking forwards along phi + pi
        if back.any():
            vh = np.abs(vh)
            phh[back] = np.where(phh[back] <= 0.0, phh[back] + math.pi, phh[back] - math.pi)
        rk = cfg.risk
        vh_f = np.where(vh > rk.v_min, vh, rk.v_min)
        g_hat = goal_var = None
        if self._goal_dir is not None:  # HRCrossingEnv._sense: the chord heading
            g_hat, goal_var = self._goal_dir.update(
                phh, vh >= cfg.estimator.min_speed, None if ids is None else pick)
        R = w.robots
        env_rows = slice(None) if ids is None else ids
        return {"phr": est_r[:, 0], "xr": est_r[:, 1], "yr": est_r[:, 2], "phh": phh,
                "xh": hp[:, 1], "yh": hp[:, 2], "vh": vh, "var_v": var_v, "vh_f": vh_f,
                "ph": ph, "vr": np.abs(_per_ped(R.v, k))[pick], "g_hat": g_hat,
                "goal_var": goal_var, "goal_x": R.goal_x[env_rows].copy(),
                "goal_y": R.goal_y[env_rows].copy(),
                "v_cmd": _per_ped(self._v_cmd, k)[pick].copy()}

    def _kernels_pair(self, first: dict, second: dict) -> tuple[dict, dict]:
        """:meth:`_kernels` of two :meth:`_gather` results in one pass: the rows of both
        stacked, the results split again. Every kernel works row by row, so each row's
        numbers are those of its own pass (the crossing estimate guards the one choice
        made for a whole batch, :meth:`_estimate`)."""
        both = {key: None if a is None else np.concatenate((a, second[key]))
                for key, a in first.items()}
        m = len(first["phr"])
        res = self._kernels(both, split=m)
        return ({key: a[:m] for key, a in res.items()},
                {key: a[m:] for key, a in res.items()})

    def _kernels(self, g: dict, split: int | None = None) -> dict:
        """The second half of :meth:`_sense`: look-ahead, grown covariance, crossing
        estimate, risk and arrival times of the rows of ``g`` (:meth:`_gather`), as
        arrays (the names of ``self._s``, ``ped_cov`` and the quadrature's ``node_*``).
        ``split``: ``g`` stacks two gathers, the first ``split`` rows the first's."""
        cfg, k, rk = self.config, self.n_peds, self.config.risk
        phr, xr, yr, phh, xh, yh = (g[n] for n in ("phr", "xr", "yr", "phh", "xh", "yh"))
        vh, vh_f, ph = g["vh"], g["vh_f"], g["ph"]
        if self._goal_dir is not None:  # HRCrossingEnv._sense: the chord heading
            phh, t_look = goal_chord_lookahead_batch(phr, xr, yr, phh, xh, yh, vh_f,
                                                     g["g_hat"], self._k.walk[1],
                                                     rk.parallel_sin, rk.horizon)
        elif rk.grow_to_arrival:
            t_look = np.minimum(time_to_crossing_batch(phr, xr, yr, phh, xh, yh, vh_f,
                                                       rk.parallel_sin), rk.horizon)
        else:
            t_look = np.zeros(len(phr))
        hv0, pv = self._k.odom_var
        hv, phh_var = grown_heading_variances_batch(t_look, hv0, ph[:, 0, 0], self._k.walk[0],
                                                    self._k.walk[1], rk.robot_heading_rate,
                                                    g["goal_var"])
        # 6-input covariance (phi_R, phi_H, x_R, y_R, x_H, y_H): robot odometry and the
        # pedestrian's (phi, x, y) block at (1, 4, 5), its heading variance grown
        grown = ph.copy()
        grown[:, 0, 0] = phh_var
        xc, yc, pxx, pxy, pyy, s_r, s_h, valid = self._estimate(
            (phr, phh, xr, yr, xh, yh), hv, pv, grown, split)
        valid = valid & (vh >= cfg.estimator.min_speed)
        out = {"phr": phr, "xr": xr, "yr": yr, "phh": phh, "xh": xh, "yh": yh, "vh": vh,
               "var_v": g["var_v"], "vr": g["vr"], "xc": xc, "yc": yc, "pxx": pxx,
               "pxy": pxy, "pyy": pyy, "s_r": s_r, "s_h": s_h, "valid": valid,
               "lookahead": t_look, "ped_cov": ph}
        # one robot per env: its path's end once per env, shared by the env's K rows
        out["path_end"] = _per_ped(robot_path_end_batch(
            phr[::k], xr[::k], yr[::k], g["goal_x"], g["goal_y"], cfg.robot.goal_tolerance), k)
        nodes = None
        if self._quadrature is not None:  # HRCrossingEnv._sense: each node's crossing
            z = self._quadrature[0]
            rows, j = len(phh), len(z)
            psi = phh[:, None] + np.sqrt(np.maximum(phh_var - ph[:, 0, 0], 0.0))[:, None] * z
            rep = [np.repeat(a, j) for a in (phr, xr, yr)]
            xc_j, yc_j, pxx_j, pxy_j, pyy_j, *_ = self._estimate(
                (rep[0], psi.reshape(-1), rep[1], rep[2], np.repeat(xh, j), np.repeat(yh, j)),
                np.repeat(hv, j) if np.ndim(hv) else hv, pv, np.repeat(ph, j, axis=0),
                None if split is None else split * j)
            nodes = {name: np.reshape(value, (rows, j)) for name, value in (
                ("psi", psi), ("xc", xc_j), ("yc", yc_j), ("pxx", pxx_j), ("pxy", pxy_j),
                ("pyy", pyy_j))}
            out.update({f"node_{name}": a for name, a in nodes.items()})
        v_cmd = g["v_cmd"]
        c = self._risk_rows(out, ph, nodes, v_cmd, split)
        out["risk"] = c.risk
        t_r = robot_arrival_batch(s_r, g["vr"], v_cmd, cfg.robot.max_wheel_accel, rk.v_min)[0]
        arrival = c.applies & ~c.passing  # as HRCrossingEnv: the arrival model's times
        out["t_r"] = np.where(arrival, c.t_robot, t_r)
        out["t_h"] = np.where(arrival, c.t_human, s_h / vh_f)
        return out

    def _store(self, ids: np.ndarray | None, res: dict) -> None:
        """:meth:`_kernels`' results ``res`` into the rows of the envs ``ids`` (None:
        all) of ``self._s``, the pedestrian covariances and the quadrature nodes."""
        k = self.n_peds
        pick = slice(None) if ids is None else (ids[:, None] * k + np.arange(k)).reshape(-1)
        s = self._s
        for name, value in res.items():
            if name == "ped_cov":
                self._ped_cov[pick] = value
            elif name.startswith("node_"):
                self._nodes[name[5:]][pick] = value
            else:
                s[name][pick] = value

    def _estimate(self, m, hv, pv: float, ph: np.ndarray, split: int | None = None):
        """The crossing estimates of the ``M`` problems of input means ``m`` (six arrays
        (M,)) and the block covariance of ``hv``, ``pv`` and ``ph (M, 3, 3)``: the
        configured method's batch kernel (the core's registry, ``batch_blocks``).
        ``split``: the rows are two batches stacked (:meth:`_kernels_pair`), each
        estimated as on its own."""
        xc, yc, pxx, pxy, pyy, s_r, s_h, _, valid = self._estimator.batch_blocks(
            m, hv, pv, ph, split)
        return xc, yc, pxx, pxy, pyy, s_r, s_h, valid

    def _risk_terms(self, v_cmd: np.ndarray, pick=slice(None)) -> ConflictRisk:
        """HRCrossingEnv._risk_terms for the rows ``pick``, commanded speeds ``v_cmd``."""
        s = self._s
        rows = {name: s[name][pick] for name in (
            "phr", "xr", "yr", "phh", "xh", "yh", "vh", "xc", "yc", "pxx", "pxy", "pyy", "vr",
            "var_v", "path_end")}
        nodes = (None if self._quadrature is None else
                 {name: a[pick] for name, a in self._nodes.items()})
        return self._risk_rows(rows, self._ped_cov[pick], nodes, v_cmd)

    def _risk_rows(self, r: Mapping, ped_cov: np.ndarray, nodes: dict | None,
                   v_cmd: np.ndarray, split: int | None = None) -> ConflictRisk:
        """HRCrossingEnv._risk_terms of the rows given as arrays: ``r`` the estimate's
        (names of ``self._s``), ``ped_cov`` their pedestrian covariances, ``nodes`` their
        quadrature nodes (``(rows, J)`` arrays; None without quadrature). ``split``: the
        rows are two batches (:meth:`_kernels`), whose node weighting is made per batch
        (a matrix product need not give a row the same bits in a taller matrix)."""
        cfg = self.config
        phr, xr, yr = r["phr"], r["xr"], r["yr"]
        phh, xh, yh, vh = r["phh"], r["xh"], r["yh"], r["vh"]
        hv0, pv = self._k.odom_var
        terms = conflict_risk_batch(r["xc"], r["yc"], r["pxx"], r["pxy"], r["pyy"], phr, xr,
                                    yr, hv0, pv, phh, xh, yh, ped_cov, r["vr"], v_cmd, vh,
                                    r["var_v"], self._k.radius_sum,
                                    cfg.robot.max_wheel_accel, cfg.estimator.min_speed,
                                    self._k.walk[0], self._k.walk[1], cfg.risk,
                                    path_end=r["path_end"])
        if self._quadrature is None:
            return terms
        # HRCrossingEnv._risk_terms: the expectation over the nodes, each without growth
        w = self._quadrature[1]
        j = len(w)
        nd = {name: a.reshape(-1) for name, a in nodes.items()}
        rep = [np.repeat(np.broadcast_to(a, phr.shape), j) for a in
               (phr, xr, yr, xh, yh, r["vr"], v_cmd, vh, r["var_v"], r["path_end"])]
        node = conflict_risk_batch(nd["xc"], nd["yc"], nd["pxx"], nd["pxy"], nd["pyy"],
                                   rep[0], rep[1], rep[2], hv0, pv, nd["psi"], rep[3], rep[4],
                                   np.repeat(ped_cov, j, axis=0), rep[5], rep[6],
                                   rep[7], rep[8], self._k.radius_sum,
                                   cfg.robot.max_wheel_accel, cfg.estimator.min_speed, 0.0,
                                   self._k.walk[1], cfg.risk, path_end=rep[9])
        per_node = node.risk.reshape(-1, j)
        if split is None:
            risk = np.clip(per_node @ w, 0.0, 1.0)
        else:
            risk = np.concatenate([np.clip(part @ w, 0.0, 1.0)
                                   for part in (per_node[:split], per_node[split:])])
        return terms._replace(risk=risk)

    def predicted_risk(self, v_robot, env_ids=None) -> np.ndarray:
        """Each env's risk of its current crossing estimate if the robot were commanded
        ``v_robot`` (m/s, shape (N,)); :meth:`HRCrossingEnv.predicted_risk` per env.

        ``env_ids`` (integers in [0, N - 1], repeats allowed) scores only those envs,
        ``v_robot[j]`` for env ``env_ids[j]`` (shape ``(len(env_ids),)``): one call scores
        several candidate speeds of an env (:class:`~hrnav_env.safety.VectorSafetyShield`).
        """
        n, k = self.num_envs, self.n_peds
        ids = None
        if env_ids is not None:
            try:
                ids = np.asarray(env_ids)
            except (TypeError, ValueError):
                ids = None
            if (ids is None or ids.ndim != 1 or (ids.size and ids.dtype.kind not in "iu")
                    or (ids.size and (ids.min() < 0 or ids.max() >= n))):
                raise ValueError(f"env_ids must be None or a sequence of integers in [0, "
                                 f"{n - 1}]; got {show(env_ids)}")
            ids = ids.astype(np.int64)
        size = n if ids is None else len(ids)
        try:
            v = np.asarray(v_robot, dtype=np.float64)
        except (TypeError, ValueError):
            v = None
        if v is None or v.shape != (size,) or not np.isfinite(v).all():
            what = "?" if v is None else f"shape {v.shape}"
            raise ValueError(f"v_robot must be {size} finite speeds in m/s (shape ({size},), "
                             f"one per {'env' if ids is None else 'entry of env_ids'}); got "
                             f"{show(v_robot)} ({what})")
        pick = slice(None) if ids is None else (ids[:, None] * k + np.arange(k)).reshape(-1)
        risk = self._risk_terms(_per_ped(np.abs(v), k), pick).risk
        return self._combined_risk(risk.reshape(size, k))

    @staticmethod
    def _combined_risk(risk: np.ndarray) -> np.ndarray:
        """The env's cost from its pedestrians' risks ``(size, K)``; K = 1: the one risk
        (HRCrowdVectorEnv: the probability of at least one conflict)."""
        return risk[:, 0].copy()

    def _env_risk(self) -> np.ndarray:
        return self._combined_risk(self._s["risk"].reshape(self.num_envs, self.n_peds))

    def _robot_block(self) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
        """Each env's estimated heading as ``(cos, sin)`` and observation entries 0-4 (goal
        distance and bearing in the robot frame, own speeds), arrays of shape (N,)."""
        s, w, k = self._s, self.world, self.n_peds
        first = slice(0, None, k)
        phr, xr, yr = s["phr"][first], s["xr"][first], s["yr"][first]
        R, rc = w.robots, self.config.robot
        c, sn = np.cos(phr), np.sin(phr)
        gx, gy = R.goal_x - xr, R.goal_y - yr
        gd = np.hypot(gx, gy)
        far = gd > 1e-9
        with np.errstate(divide="ignore", invalid="ignore"):
            gc = np.where(far, (c * gx + sn * gy) / gd, 1.0)
            gs = np.where(far, (-sn * gx + c * gy) / gd, 0.0)
        return c, sn, [gd * self._k.inv_d, gc, gs, R.v / rc.max_v, R.omega / rc.max_omega]

    def _pedestrian_block(self, c, sn, v, pick=slice(None)) -> list[np.ndarray]:
        """Observation entries 5-8 of the pedestrian rows ``pick``: tracked position and
        velocity relative to the robot, in the robot frame (``c, sn``: its heading's cos
        and sin, ``v`` its speed, one per row)."""
        s, inv_d, inv_v = self._s, self._k.inv_d, self._k.inv_v
        xr, yr = s["xr"][pick], s["yr"][pick]
        phh, vh = s["phh"][pick], s["vh"][pick]
        dx, dy = s["xh"][pick] - xr, s["yh"][pick] - yr
        rvx = vh * np.cos(phh) - v * c
        rvy = vh * np.sin(phh) - v * sn
        return [(c * dx + sn * dy) * inv_d, (-sn * dx + c * dy) * inv_d,
                (c * rvx + sn * rvy) * inv_v, (-sn * rvx + c * rvy) * inv_v]

    def _observe(self) -> np.ndarray:
        """HRCrossingEnv._observe for every env (pedestrian 0 of each env)."""
        s, k, oc = self._s, self.n_peds, self.config.observation
        first = slice(0, None, k)
        c, sn, cols = self._robot_block()
        cols += self._pedestrian_block(c, sn, self.world.robots.v, first)
        # the columns written into one float64 array (no stack, no concatenate)
        obs = np.empty((self.num_envs, len(self.observation_names)))
        for j, col in enumerate(cols):
            obs[:, j] = col
        if oc.observe_crossing:
            crossing_features_batch(
                s["valid"][first], s["xc"][first], s["yc"][first], s["pxx"][first],
                s["pxy"][first], s["pyy"][first], s["s_r"][first], s["s_h"][first],
                s["t_r"][first], s["t_h"][first], self._env_risk(), s["xr"][first],
                s["yr"][first], c, sn, self._k.inv_d, self._k.inv_t, oc.std_scale,
                oc.crossing_covariance, out=obs[:, len(cols):])
        obs = obs.astype(np.float32)
        return obs.clip(-1.0, 1.0, out=obs)

    def _info(self, terms: dict, mask: np.ndarray, reset: bool = False) -> dict:
        """HRCrossingEnv._info for every env, as arrays with Gymnasium's ``_key`` masks.

        ``reset``: the info of a reset, whose cost is 0 as the single env's (no step has
        been taken; the observation's ``risk`` entry still shows the standing robot's).
        """
        s, w, k = self._s, self.world, self.n_peds
        first = slice(0, None, k)
        R, P = w.robots, w.peds
        risk = np.zeros(self.num_envs) if reset else self._env_risk()
        collided = R.collided.copy()
        sep = w.separation[:, 0]
        np.minimum(self._min_sep, sep, out=self._min_sep)
        pxy = s["pxy"][first]
        info = {
            "cost": risk,
            "costs": {
                "risk": risk.copy(),
                "collision": collided.astype(np.float64),
                "discomfort": np.where(sep + self._k.radius_sum < self.config.discomfort_distance,
                                       1.0, 0.0),
            },
            "rewards": terms,
            "is_success": self._success.copy(),
            "collision": collided,
            "crossing": {
                "mean": _columns(s["xc"][first], s["yc"][first]),
                "cov": _columns(s["pxx"][first], pxy, pxy, s["pyy"][first]).reshape(-1, 2, 2),
                "valid": s["valid"][first].copy(),
                "s_robot": s["s_r"][first].copy(), "s_human": s["s_h"][first].copy(),
                "t_robot": s["t_r"][first].copy(), "t_human": s["t_h"][first].copy(),
            },
            "pedestrian": {
                "true": _columns(P.x[:, 0], P.y[:, 0], w.ped_heading[:, 0],
                                 np.hypot(P.vx[:, 0], P.vy[:, 0])),
                "estimate": _columns(s["xh"][first], s["yh"][first], s["phh"][first],
                                     s["vh"][first]),
            },
            "robot": _columns(R.x, R.y, w.robot_theta, R.v),
            "separation": sep.copy(),
            "min_separation": self._min_sep.copy(),
        }
        return masked_info(info, mask)


def check_action_rows(actions, num_envs: int) -> np.ndarray:
    """``actions``, one row ``(a0, a1)`` per env of ``num_envs``, as float64 clipped to
    [-1, 1] (module docstring's rule); ``ValueError`` naming the env for anything else (a
    wrong shape, a row that is not 2 real numbers, NaN or inf). Also the SB3 sharded env's
    check, which names the env by its index in the whole before any shard steps."""
    n = num_envs
    arr = None
    if not isinstance(actions, (str, bytes)):
        try:
            arr = np.asarray(actions)
        except (TypeError, ValueError):  # ragged rows
            arr = None
    if arr is None or arr.shape != (n, 2) or arr.dtype.kind not in "iuf":
        _bad_action_row(actions, arr, n)
    a = arr.astype(np.float64)
    finite = np.isfinite(a).all(axis=1)
    if not finite.all():
        i = int(np.flatnonzero(~finite)[0])
        raise ValueError(f"actions[{i}] (env {i}) must be finite (NaN and inf are "
                         f"rejected); got {show(actions[i])}")
    return np.clip(a, -1.0, 1.0)


def _bad_action_row(actions, arr, n: int) -> None:
    rows = None
    if isinstance(actions, (list, tuple)) and len(actions) == n:
        rows = actions
    elif arr is not None and arr.ndim >= 1 and len(arr) == n:
        rows = arr
    if rows is not None:
        for i in range(n):
            try:
                row = np.asarray(rows[i])
            except (TypeError, ValueError):
                row = None
            if row is None or row.shape != (2,) or row.dtype.kind not in "iuf":
                what = "?" if row is None else f"dtype {row.dtype}, shape {row.shape}"
                raise ValueError(f"actions[{i}] (env {i}) must be 2 real numbers (bool, "
                                 f"str, complex and object entries are rejected); got "
                                 f"{show(rows[i])} ({what})")
    what = "?" if arr is None else f"dtype {arr.dtype}, shape {arr.shape}"
    raise ValueError(f"actions must be an array of shape ({n}, 2) of real numbers, one "
                     f"row (a0, a1) per env; got {show(actions)} ({what})")


def _columns(*cols: np.ndarray) -> np.ndarray:
    """``np.stack(cols, axis=-1)`` for float64 columns of one length ``n``: an (n, len(cols))
    array, written column by column (about half of ``stack``'s cost at 64 envs)."""
    out = np.empty((len(cols[0]), len(cols)))
    for j, col in enumerate(cols):
        out[:, j] = col
    return out


def _per_ped(a: np.ndarray, k: int) -> np.ndarray:
    """Each env's row of ``a`` repeated for its ``k`` pedestrians (``np.repeat`` along
    axis 0). For ``k = 1`` the rows already are the pedestrians' and ``a`` itself comes
    back (no copy: the callers read it or pass it to kernels that do not write)."""
    return a if k == 1 else np.repeat(a, k, axis=0)


def _unmasked(info: dict) -> dict:
    return {k: _unmasked(v) if isinstance(v, dict) else v for k, v in info.items()
            if not k.startswith("_")}


def _overwrite_rows(info: dict, fresh: dict, ids: np.ndarray) -> None:
    """Rows ``ids`` of every array of ``info`` from ``fresh`` (same keys, nested)."""
    for key, value in fresh.items():
        if key.startswith("_"):
            continue
        if isinstance(value, dict):
            _overwrite_rows(info[key], value, ids)
        else:
            info[key][ids] = value[ids]
