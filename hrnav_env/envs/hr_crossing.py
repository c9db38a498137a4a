"""``HRCrossing-v0``: a robot crossing a noisy-heading pedestrian's path, with a risk cost.

Layers used: the world (:mod:`hrnav_env.world`: pymunk bodies, robot kinematics,
pedestrian behaviour, sensors), the core (the configured method's estimator from
:func:`hrnav_env.core.crossing_estimator` and the sigma-point Kalman tracker), the risk
model (:mod:`hrnav_env.safety.risk`) and the reward terms (:mod:`hrnav_env.envs.reward`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from .._validate import check_action, show
from ..core import crossing_estimator
from ..core.fastpath import heading_trig
from ..perception.arrival import (
    goal_chord_lookahead,
    grown_heading_variances,
    heading_quadrature,
    time_to_crossing,
)
from ..perception.intent import GoalDirection
from ..perception.tracking import tracker_from_config
from ..safety.risk import ConflictRisk, conflict_risk, robot_arrival, robot_path_end
from ..world.world import World
from . import observation as _observation_module
from .config import HRCrossingConfig
from .observation import crossing_features, observation_names, unit_float32
from .reward import step_reward, zero_terms


class HRCrossingEnv(gym.Env):
    """A differential-drive robot must reach its goal across a pedestrian's path.

    The pedestrian walks to its own goal with a noisy (Ornstein-Uhlenbeck) heading. The
    robot sees it only through a noisy sensor and a sigma-point Kalman tracker. Every step
    the environment estimates where the two intended straight paths cross and how surely
    (Palm & Lilienthal 2024: mean and covariance of the crossing by statistical
    linearization, sigma points, their fuzzy versions or Monte Carlo), exposes that in the
    observation, and turns it into a collision-risk cost.

    **Action space** ``Box(-1, 1, (2,), float32)``. In the default ``"unicycle"`` mode
    ``a = (a_v, a_w)`` gives ``v = max_v (a_v + 1) / 2`` in ``[0, max_v]`` (m/s; -1 is a
    stop, 0 half speed) and ``omega = max_omega a_w`` (rad/s); the wheel-speed and
    acceleration limits of :class:`hrnav_env.world.config.RobotConfig` then apply. In
    ``"wheels"`` mode ``a = (a_left, a_right)`` are rim speeds in units of
    ``max_wheel_speed``. An action is an array-like of two real numbers, shape (2,); any
    other shape, bool/str/complex/object entries, NaN or inf raise ``ValueError``; finite
    values outside [-1, 1] are clipped (documented Gymnasium practice for Box actions).
    See :func:`hrnav_env._validate.check_action`.

    **Observation space** ``Box(-1, 1, (n,), float32)`` in the robot's frame, ``n = 20``
    (full), 16 (``crossing_covariance=False``, the mean-only ablation) or 9
    (``observe_crossing=False``, naive); the table of entries is at the end of this
    docstring (from :mod:`hrnav_env.envs.observation`).

    **Reward** the sum of ``info["rewards"]``: ``progress`` (weight x metres gained toward
    the goal), ``success`` (once), ``collision`` (once), ``time`` (every step), ``risk``
    (weight x cost; weight 0 by default) and ``wall`` (touching a wall); weights in
    :class:`hrnav_env.envs.config.RewardConfig`, the terms in
    :mod:`hrnav_env.envs.reward`.

    **Cost** ``info["cost"]`` is the collision risk in [0, 1] (the Safety-Gymnasium
    convention): the probability, calibrated against the event of
    :func:`hrnav_env.safety.risk.conflict_event`, that the bodies come within
    ``risk.margin`` if the robot holds its command (:mod:`hrnav_env.safety.risk`; the
    calibration study is ``python -m hrnav_env.calibration``). ``info["costs"]`` has
    ``risk``, ``collision`` (0/1, from pymunk's contact handler) and ``discomfort`` (0/1:
    centre distance below ``discomfort_distance``).

    **Episode end** ``terminated`` on reaching the goal (``info["is_success"]``) or on a
    collision; ``truncated`` by the time limit (``max_episode_steps`` steps of
    ``world.dt * world.substeps`` = 0.12 s by default).

    **Info** also ``crossing`` (mean, cov, std, rho, valid, s/t for both agents, method),
    ``collision``, ``pedestrian`` (``true`` and ``estimate``: x, y, heading, speed),
    ``robot`` (true x, y, heading, speed), ``separation`` and ``min_separation`` (m, gap
    between the bodies), and after ``reset`` the drawn ``scenario``.
    """

    # render_fps of the default control period (0.04 s x 3); instances set their own
    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 8.333}  # noqa: RUF012

    def __init__(self, config: HRCrossingConfig | None = None, render_mode: str | None = None,
                 **kwargs: Any):
        self.config = cfg = HRCrossingConfig.from_kwargs(config, **kwargs)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or "
                             f"None; got {render_mode!r}")
        self.render_mode = render_mode
        self.world = World(cfg.world, cfg.robot, cfg.pedestrian, cfg.sensor, cfg.scenario)
        self.control_dt = self.world.control_dt
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.control_dt, 3)}

        obs_cfg = cfg.observation
        self.observation_names = observation_names(obs_cfg.observe_crossing,
                                                   obs_cfg.crossing_covariance)
        n = len(self.observation_names)
        self.observation_space = spaces.Box(-1.0, 1.0, (n,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)

        est = cfg.estimator
        self._method = est.uncertainty
        # the core's registry picks the kernel for this method once (its scalar path)
        self._estimator = crossing_estimator(est.uncertainty, **est.method_params)
        self._tracker = tracker_from_config(cfg)
        r = cfg.robot
        self._k = cfg.step_scalars()
        self._max_v, self._max_omega = r.max_v, r.max_omega
        self._max_wheel, self._goal_tol = r.max_wheel_speed, r.goal_tolerance
        self._v_min = cfg.risk.v_min
        self._accel = r.max_wheel_accel
        self._discomfort = cfg.discomfort_distance
        self._min_ped_speed = est.min_speed
        # the pedestrian's goal direction from its track (risk.goal_direction), or None
        self._goal_dir = (GoalDirection(*self._k.walk, self.control_dt)
                          if cfg.risk.goal_direction else None)
        # quadrature over the chord heading (risk.heading_nodes), or None
        self._quadrature = (heading_quadrature(cfg.risk.heading_nodes)
                            if cfg.risk.heading_nodes else None)
        self._nodes: list = []
        self._renderer = None
        self._shield_info = None
        self._trail_r: list = []
        self._trail_h: list = []
        # -1 until the first reset(): step() refuses to run on a never-reset episode
        self._steps = -1
        sh2, sp2, _ = self._k.sensor_var
        # the untracked pedestrian's (phi, x, y) covariance: the sensor's, every step
        self._sensor_cov = ((sh2, 0.0, 0.0), (0.0, sp2, 0.0), (0.0, 0.0, sp2))

    # -- Gymnasium API ----------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if options is not None and not isinstance(options, Mapping):
            raise ValueError(f"options must be a dict (allowed key: 'scenario') or None; got "
                             f"{show(options)}")
        super().reset(seed=seed)
        scenario = None
        if options:
            unknown = set(options) - {"scenario"}
            if unknown:
                raise ValueError(f"unknown reset option(s) {sorted(unknown, key=repr)}; "
                                 "allowed: ['scenario']")
            scenario = options.get("scenario")  # World.reset checks it
        self.scenario_spec = self.world.reset(self.np_random, scenario)
        self._steps = 0
        self._success = False
        self._v_cmd = 0.0  # no command yet: the risk at reset is that of a standing robot
        w = self.world
        self._goal = w.robot_goal
        self._prev_goal_dist = w.robot_goal_distance
        self._min_sep = w.separation
        if self._tracker is not None:
            z = w.measure_pedestrian(self.np_random)
            # prior: a typical walking speed (the robot does not know this pedestrian's)
            self._tracker.initialize(z, v0=0.5 * sum(self.config.pedestrian.speed_range))
        self._trail_r.clear()
        self._trail_h.clear()
        self._shield_info = None
        if self._goal_dir is not None:
            self._goal_dir.restart()
        self._sense()
        obs = self._observe()
        info = self._info(zero_terms(), 0.0)
        info["scenario"] = self.scenario_spec
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        if self._steps < 0:
            raise ResetNeeded("call reset() before step(): the episode has not started")
        a0, a1 = self._action(action)
        w = self.world
        if self._k.unicycle:
            self._v_cmd = self._max_v * 0.5 * (a0 + 1.0)
            w.step(self._v_cmd, self._max_omega * a1)
        else:
            # the forward speed the rim-speed targets amount to (the risk model's command)
            self._v_cmd = min(abs(0.5 * self._max_wheel * (a0 + a1)), self._max_v)
            w.step_wheels(self._max_wheel * a0, self._max_wheel * a1)
        self._steps += 1
        if self._tracker is not None:
            self._tracker.step(w.measure_pedestrian(self.np_random), self.control_dt)
        self._sense()

        goal_dist = w.robot_goal_distance
        collided = w.collided
        success = goal_dist <= self._goal_tol and not collided
        risk = self._risk
        terms, reward = step_reward(
            self.config.reward, progress=self._prev_goal_dist - goal_dist, success=success,
            collision=collided, risk=risk, wall=w.hit_wall)
        self._prev_goal_dist = goal_dist
        self._success = success
        obs = self._observe()
        info = self._info(terms, risk)
        if self.render_mode == "human":
            self.render()
        return obs, reward, success or collided, False, info

    # -- pieces -----------------------------------------------------------------------
    # the action rule, shared with SafetyShield (class docstring): ``(a0, a1)`` clipped
    _action = staticmethod(check_action)

    def _sense(self) -> None:
        """Robot odometry, tracked pedestrian, crossing estimate and risk for this step.

        The input covariance (:func:`hrnav_env.core.fastpath.block_cov` of the odometry
        variances and the pedestrian block) is grown to the pedestrian's time to the
        crossing (:mod:`hrnav_env.perception.arrival`) before the chosen method's scalar
        kernel (:class:`hrnav_env.core.CrossingEstimator`) turns it into the crossing
        covariance; the risk (:func:`hrnav_env.safety.risk.arrival_risk`) is that
        of the robot holding its current command.
        """
        w = self.world
        rng = self.np_random
        phr, xr, yr = w.robot_estimate(rng)
        if self._tracker is not None:
            (phh, xh, yh), ph = self._tracker.heading_position_cov_tuple()
            vh, var_v = self._tracker.speed_and_variance()
        else:
            phh, xh, yh = w.measure_pedestrian(rng)
            ph = self._sensor_cov
            vh, var_v = w.ped_speed, 0.0
        if vh < 0.0:
            # the tracker may let the speed dip below zero: walking backwards along phi is
            # walking forwards along phi + pi
            vh = -vh
            phh = phh + math.pi if phh <= 0.0 else phh - math.pi
        risk_cfg = self.config.risk
        v_min = self._v_min
        vh_f = vh if vh > v_min else v_min
        goal_var = None
        t_look = 0.0
        if self._goal_dir is not None:
            # the straight line the pedestrian keeps: its chord heading toward the goal
            # direction estimated from its track (perception.intent, perception.arrival)
            g_hat, goal_var = self._goal_dir.update(phh, vh >= self._min_ped_speed)
            phh, t_look = goal_chord_lookahead(phr, xr, yr, phh, xh, yh, vh_f, g_hat,
                                               self._k.walk[1], risk_cfg.parallel_sin,
                                               risk_cfg.horizon)
        self._est_robot = (phr, xr, yr)
        self._est_ped = (phh, xh, yh, vh)
        self._var_v_ped = var_v
        self._v_robot = vr = abs(w.robot_v)
        # look-ahead: the pedestrian's time to the mean crossing, capped at the horizon
        m = (phr, phh, xr, yr, xh, yh)
        # the mean headings' cosines and sines, once for the look-ahead, the estimate and
        # the observation
        trig = self._trig = heading_trig(m)
        if risk_cfg.grow_to_arrival and goal_var is None:
            t_look = min(time_to_crossing(phr, xr, yr, phh, xh, yh, vh_f,
                                          risk_cfg.parallel_sin, trig), risk_cfg.horizon)
        self._ped_cov = ph
        hv0, pv = self._k.odom_var
        hv, phh_var = grown_heading_variances(t_look, hv0, ph[0][0], self._k.walk[0],
                                              self._k.walk[1], risk_cfg.robot_heading_rate,
                                              goal_var)
        ph = ((phh_var, ph[0][1], ph[0][2]), ph[1], ph[2])
        self._lookahead = t_look
        xc, yc, pxx, pxy, pyy, s_r, s_h, sin_a, valid = self._estimator.scalar(m, hv, pv, ph,
                                                                              trig)
        # a standing pedestrian has no path to cross (built directly: namedtuple's _make
        # and _replace cost more than the estimate's arithmetic)
        res = self._crossing = CrossingState(xc, yc, pxx, pxy, pyy, s_r, s_h, sin_a,
                                             valid and vh >= self._min_ped_speed)
        self._path_end = robot_path_end(phr, xr, yr, self._goal[0], self._goal[1],
                                        self._goal_tol, trig[:2])
        if self._quadrature is not None:
            # the crossing at each quadrature node of the chord heading, from the tracker's
            # present covariance (the nodes carry the growth)
            spread = math.sqrt(max(phh_var - self._ped_cov[0][0], 0.0))
            self._nodes = []
            for z, weight in zip(*self._quadrature, strict=True):
                m_j = (phr, phh + spread * z, xr, yr, xh, yh)
                self._nodes.append((m_j[1], weight, self._estimator.scalar(
                    m_j, hv, pv, self._ped_cov, heading_trig(m_j))[:5]))
        self._conflict = self._risk_terms(self._v_cmd)
        self._risk = self._conflict.risk
        # the observation's times to the crossing: the arrival model's, where it scored the
        # step (a closest approach's t_robot is the time of that approach, not of arrival)
        if self._conflict.applies and not self._conflict.passing:
            self._t_cross = (self._conflict.t_robot, self._conflict.t_human)
        else:
            t_r = robot_arrival(res.s_robot, vr, self._v_cmd, self._accel, v_min)[0]
            self._t_cross = (t_r, res.s_human / vh_f)

    def predicted_risk(self, v_robot: float) -> float:
        """Risk of the current crossing estimate if the robot were commanded ``v_robot`` (m/s).

        Used by :class:`hrnav_env.safety.SafetyShield` to score candidate speeds; the
        crossing estimate itself (grown over the pedestrian's look-ahead) does not depend
        on the robot's speed.
        """
        return self._risk_terms(abs(v_robot)).risk

    def _risk_terms(self, v_cmd: float) -> ConflictRisk:
        phr, xr, yr = self._est_robot
        phh, xh, yh, vh = self._est_ped
        c = self._crossing
        hv, pv = self._k.odom_var
        terms = conflict_risk(c.xc, c.yc, c.pxx, c.pxy, c.pyy, phr, xr, yr, hv, pv, phh, xh,
                              yh, self._ped_cov, self._v_robot, v_cmd, vh, self._var_v_ped,
                              self._k.radius_sum, self._accel, self._min_ped_speed,
                              self._k.walk[0], self._k.walk[1], self.config.risk,
                              path_end=self._path_end)
        if self._quadrature is None:
            return terms
        # risk.heading_nodes: the risk's expectation over the chord heading, each node
        # scored without growth (its spread is the nodes'); the other terms stay the mean's
        risk = 0.0
        for psi, weight, (xc, yc, pxx, pxy, pyy) in self._nodes:
            risk += weight * conflict_risk(
                xc, yc, pxx, pxy, pyy, phr, xr, yr, hv, pv, psi, xh, yh, self._ped_cov,
                self._v_robot, v_cmd, vh, self._var_v_ped, self._k.radius_sum, self._accel,
                self._min_ped_speed, 0.0, self._k.walk[1], self.config.risk,
                path_end=self._path_end).risk
        return terms._replace(risk=min(max(risk, 0.0), 1.0))

    def estimate(self) -> StepEstimate:
        """What the robot knows this step, named (:class:`StepEstimate`)."""
        phh, xh, yh, vh = self._est_ped
        return StepEstimate(self._est_robot, self._v_robot, self._v_cmd, self._k.odom_var,
                            (phh, xh, yh), vh, self._var_v_ped, self._ped_cov,
                            self._lookahead, self._crossing, self._conflict, self._path_end)

    def _observe(self) -> np.ndarray:
        w = self.world
        _, xr, yr = self._est_robot
        _, xh, yh, vh = self._est_ped
        # cos and sin of the estimated headings (robot's, pedestrian's), from _sense
        c, s, ch, sh = self._trig
        inv_d = self._k.inv_d
        gx, gy = self._goal[0] - xr, self._goal[1] - yr
        gd = math.hypot(gx, gy)
        if gd > 1e-9:
            gc, gs = (c * gx + s * gy) / gd, (-s * gx + c * gy) / gd
        else:
            gc, gs = 1.0, 0.0
        dx, dy = xh - xr, yh - yr
        v = w.robot_v
        rvx = vh * ch - v * c
        rvy = vh * sh - v * s
        inv_v = self._k.inv_v
        vals = [
            gd * inv_d, gc, gs, v / self._max_v, w.robot_omega / self._max_omega,
            (c * dx + s * dy) * inv_d, (-s * dx + c * dy) * inv_d,
            (c * rvx + s * rvy) * inv_v, (-s * rvx + c * rvy) * inv_v,
        ]
        oc = self.config.observation
        if oc.observe_crossing:
            xc, yc, pxx, pxy, pyy, s_r, s_h, _, valid = self._crossing
            t_r, t_h = self._t_cross
            vals += crossing_features(valid, xc, yc, pxx, pxy, pyy, s_r, s_h, t_r, t_h,
                                      self._risk, xr, yr, c, s, inv_d, self._k.inv_t,
                                      oc.std_scale, oc.crossing_covariance)
        return unit_float32(vals)

    def _info(self, terms: dict, risk: float) -> dict:
        w = self.world
        xc, yc, pxx, pxy, pyy, s_r, s_h, _, valid = self._crossing
        phh, xh, yh, vh = self._est_ped
        t_r, t_h = self._t_cross
        collided = w.collided
        sep = w.separation
        if sep < self._min_sep:
            self._min_sep = sep
        return {
            "cost": risk,
            "costs": {
                "risk": risk,
                "collision": 1.0 if collided else 0.0,
                "discomfort": 1.0 if sep + self._k.radius_sum < self._discomfort else 0.0,
            },
            "rewards": terms,
            "is_success": self._success,
            "collision": collided,
            "crossing": {
                "mean": (xc, yc), "cov": ((pxx, pxy), (pxy, pyy)), "valid": valid,
                "s_robot": s_r, "s_human": s_h, "t_robot": t_r, "t_human": t_h,
                "method": self._method,
            },
            "pedestrian": {
                "true": (w.ped_x, w.ped_y, w.ped_heading, w.ped_speed),
                "estimate": (xh, yh, phh, vh),
            },
            "robot": (w.robot_x, w.robot_y, w.robot_theta, w.robot_v),
            "separation": sep,
            "min_separation": self._min_sep,
        }

    # -- rendering --------------------------------------------------------------------
    def render_state(self) -> dict:
        """Plain-float snapshot of what the renderer draws."""
        w = self.world
        cfg = self.config
        xc, yc, pxx, pxy, pyy, _, _, _, valid = self._crossing
        phh, xh, yh, _ = self._est_ped
        return {
            "robot": {"x": w.robot_x, "y": w.robot_y, "theta": w.robot_theta,
                      "radius": cfg.robot.radius, "v": w.robot_v},
            "robot_goal": tuple(w.robot_goal),
            "goal_tolerance": cfg.robot.goal_tolerance,
            "pedestrian": {"x": w.ped_x, "y": w.ped_y, "heading": w.ped_heading,
                           "radius": cfg.pedestrian.radius, "speed": w.ped_speed},
            "pedestrian_goal": tuple(w.ped_goal),
            "pedestrian_estimate": {"x": xh, "y": yh, "heading": phh},
            "robot_estimate": {"x": self._est_robot[1], "y": self._est_robot[2],
                               "theta": self._est_robot[0]},
            "crossing": {"valid": bool(valid), "mean": (xc, yc),
                         "cov": ((pxx, pxy), (pxy, pyy))},
            "risk": self._risk,
            "shield": self._shield_info,
            "time": self._steps * self.control_dt,
            "step": self._steps,
            "collision": bool(w.collided),
            "discomfort_radius": cfg.discomfort_distance,
            "trail_robot": list(self._trail_r),
            "trail_pedestrian": list(self._trail_h),
        }

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode="
                            "'rgb_array' or 'human' to gym.make")
            return None
        if self._renderer is None:
            from .rendering import Renderer

            self._renderer = Renderer(self.render_mode, self.config.world.bounds,
                                      self.world.floor.walls,
                                      self.metadata["render_fps"])
        # one trail point per rendered frame (render_state itself has no side effects)
        w = self.world
        self._trail_r.append((w.robot_x, w.robot_y))
        self._trail_h.append((w.ped_x, w.ped_y))
        del self._trail_r[:-60], self._trail_h[:-60]
        return self._renderer.render(self.render_state())

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state


# one table, two places: the observation layout is defined next to the code that builds it
HRCrossingEnv.__doc__ = (HRCrossingEnv.__doc__ or "") + "\n    **Observation layout**\n\n" + \
    "\n".join("    " + line for line in (_observation_module.__doc__ or "").splitlines())


class StepEstimate(NamedTuple):
    """What the robot knows at one step (rad, m, m/s; variances in squared units).

    ``robot_pose`` and ``pedestrian_pose`` are ``(phi, x, y)`` estimates (odometry; tracker);
    ``robot_var`` the odometry's ``(heading, position)`` variances and ``pedestrian_cov`` the
    tracker's present ``(phi, x, y)`` covariance, before the growth to the arrival time
    over ``lookahead`` seconds; ``crossing`` the estimate from the grown inputs,
    ``conflict`` the risk with its terms and ``path_end`` how far the robot drives along
    its heading before its episode ends at the goal
    (:func:`hrnav_env.safety.risk.robot_path_end`, m; inf if it never does).
    """

    robot_pose: tuple
    robot_speed: float
    commanded_speed: float
    robot_var: tuple
    pedestrian_pose: tuple
    pedestrian_speed: float
    pedestrian_speed_var: float
    pedestrian_cov: tuple
    lookahead: float
    crossing: CrossingState
    conflict: ConflictRisk
    path_end: float = math.inf


class CrossingState(NamedTuple):
    """One step's crossing estimate (m, m^2; ``s_*`` signed distances along the mean paths)."""

    xc: float
    yc: float
    pxx: float
    pxy: float
    pyy: float
    s_robot: float
    s_human: float
    sin_angle: float
    valid: bool

