"""Rule-based baselines for ``HRCrossing-v0`` with Stable-Baselines3's ``predict`` interface.

Every baseline is a plain object with

* ``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)``,
  the signature of :meth:`stable_baselines3.common.base_class.BaseAlgorithm.predict`, so
  the evaluator (:mod:`agents.evaluate`) treats it exactly like a trained PPO model. It is
  vectorised: ``obs`` of shape ``(n_obs,)`` gives an action of shape ``(2,)``, a batch
  ``(n_envs, n_obs)`` gives ``(n_envs, 2)``; row ``i`` of a batch equals the action for
  ``obs[i]`` alone. The policies are stateless and deterministic (``state`` is returned
  unchanged, ``deterministic`` is ignored).
* ``name``: a short label for tables and plots.
* ``required_obs``: the smallest observation mode it needs, ``"naive"`` (9 entries),
  ``"mean_only"`` (16) or ``"full"`` (20); :data:`OBSERVATION_ENV_KWARGS` maps a mode to
  the ``gym.make`` overrides that produce it, and :meth:`Baseline.env_kwargs` returns them.
  A larger observation also works (the layout is nested: entries 0-8, 9-15, 16-19; see
  :mod:`hrnav_env.envs.observation`); a smaller one raises ``ValueError``.

They read only the observation (public layout of :mod:`hrnav_env.envs.observation`), and
produce ``"unicycle"`` actions ``(a_v, a_w)`` in [-1, 1]: ``a_v = -1`` stops, ``+1`` is full
speed (``v = max_v (a_v + 1) / 2``), ``a_w`` is the turn rate in units of ``max_omega``.

Baselines
---------
:class:`GoToGoal`
    Full speed, proportional heading control toward the goal; ignores the pedestrian.
:class:`TTCYield`
    The classic deterministic time-to-collision rule on the crossing *mean* only: stop when
    both agents would reach the (mean) crossing point within ``window`` seconds of each
    other and the robot is within ``horizon`` seconds of it.
:class:`RiskYield`
    Uses mean *and* covariance through the risk entry (``obs[19]``, the probability that
    the bodies come within the risk margin, :mod:`hrnav_env.safety.risk`): full speed
    below ``risk_low``, stop above ``risk_high``, linear in between; optionally turns to
    pass behind the pedestrian.

Tuning
------
The defaults of :class:`TTCYield` and :class:`RiskYield` were tuned on *training* seeds
0-999 of the default ``"crossing"`` scenario, at the default pedestrian heading noise (0.1
rad) and at 0.2 rad, never on the evaluation seeds (:data:`agents.evaluate.EVAL_SEED_START`
and up). Criterion: the fastest setting (mean time to goal on successes) that collided in
no more than ~0.5 % of the episodes. Collisions / 1000 and time to goal (s) at heading std
0.1 | 0.2 rad (environment of this revision; the numbers move a little as it evolves):

=============================================  ==============  ==============
setting                                        std 0.1 rad     std 0.2 rad
=============================================  ==============  ==============
TTCYield window 1.5 s                          7, 9.08         10, 9.14
TTCYield window 1.75 s                         4, 9.34         7, 9.36
**TTCYield window 2.0 s** (default)            0, 9.54         6, 9.57
TTCYield window 2.0 s, ``guard=False``         0, 9.54         6, 9.56
TTCYield window 2.5 s                          0, 9.94         2, 9.97
RiskYield 0.02 / 0.1                           0, 8.87         0, 8.95
**RiskYield 0.05 / 0.2** (default)             0, 8.86         0, 8.93
RiskYield 0.05 / 0.2, ``guard=False``          15, 8.67        20, 8.72
RiskYield 0.05 / 0.2, ``detour_gain=0.3``      0, 8.83         0, 8.90
RiskYield 0.05 / 0.2, ``detour_gain=0.6``      0, 8.81         3, 8.88
RiskYield 0.1 / 0.3                            0, 8.85         1, 8.91
RiskYield 0.2 / 0.5                            0, 8.84         2, 8.90
close-range guard alone (GoToGoal + guard)     7, 8.77         12, 8.76
GoToGoal                                       386, 7.45       383, 7.45
=============================================  ==============  ==============

The close-range guard (:meth:`_Yielding._guard`, on by default in both yielding
baselines) matters for RiskYield: the crossing risk drops to 0 as soon as the pedestrian's
mean path no longer crosses ahead of both (``valid = 0``), while its body can still be in
the robot's way for ~0.5 s; a risk-only policy then accelerates into it. TTCYield, which
stops earlier and further from the crossing, does not need it (identical results without).
"""

from __future__ import annotations

import math

import numpy as np

#: Observation modes and the number of entries each has.
OBSERVATION_SIZES = {"naive": 9, "mean_only": 16, "full": 20}

#: ``gym.make("HRCrossing-v0", **kwargs)`` overrides that produce each observation mode.
OBSERVATION_ENV_KWARGS = {
    "naive": {"observe_crossing": False},
    "mean_only": {"crossing_covariance": False},
    "full": {},
}

# observation indices (hrnav_env.envs.observation)
GOAL_DIST, GOAL_COS, GOAL_SIN, V, OMEGA, PED_X, PED_Y, PED_VX, PED_VY = range(9)
CROSS_X, CROSS_Y, S_ROBOT, S_HUMAN, T_ROBOT, T_HUMAN, VALID = range(9, 16)
STD_X, STD_Y, RHO, RISK = range(16, 20)

#: Default observation scales of ``HRCrossing-v0`` (``ObservationConfig``): distances are
#: divided by 15 m, times by 10 s.
DISTANCE_SCALE = 15.0
TIME_SCALE = 10.0
#: Default robot limits (``RobotConfig``): max forward speed (m/s) and turn rate (rad/s).
MAX_V = 1.0
MAX_OMEGA = 2.0
#: Default velocity scale of the observation: ``max_v`` + the pedestrian's top walking
#: speed (``PedestrianConfig.speed_range[1]`` = 1.5 m/s).
VELOCITY_SCALE = 2.5


def _check_positive(name: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not (
            math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0; got {value!r}")


def observation_mode(n_obs: int) -> str:
    """The observation mode (``"naive"``, ``"mean_only"``, ``"full"``) of ``n_obs`` entries."""
    for mode, size in OBSERVATION_SIZES.items():
        if size == n_obs:
            return mode
    raise ValueError(f"an HRCrossing-v0 observation has 9, 16 or 20 entries; got {n_obs}")


class Baseline:
    """Common part: observation checks, batching and the SB3 ``predict`` signature.

    Subclasses set ``name`` and ``required_obs`` and implement :meth:`_act` on a 2-D
    float64 batch, returning ``(a_v, a_w)`` arrays of shape ``(n,)``.
    """

    name: str = "baseline"
    required_obs: str = "naive"

    def __init__(self, *, k_heading: float = 3.0, max_v: float = MAX_V,
                 max_omega: float = MAX_OMEGA, distance_scale: float = DISTANCE_SCALE,
                 time_scale: float = TIME_SCALE, velocity_scale: float = VELOCITY_SCALE):
        for n, v in (("k_heading", k_heading), ("max_v", max_v), ("max_omega", max_omega),
                     ("distance_scale", distance_scale), ("time_scale", time_scale),
                     ("velocity_scale", velocity_scale)):
            _check_positive(n, v)
        self.k_heading = float(k_heading)
        self.max_v = float(max_v)
        self.max_omega = float(max_omega)
        self.distance_scale = float(distance_scale)
        self.time_scale = float(time_scale)
        self.velocity_scale = float(velocity_scale)

    # -- public ---------------------------------------------------------------------
    @property
    def n_obs_required(self) -> int:
        """Minimum number of observation entries."""
        return OBSERVATION_SIZES[self.required_obs]

    def env_kwargs(self) -> dict:
        """``gym.make`` overrides giving the smallest observation this baseline accepts."""
        return dict(OBSERVATION_ENV_KWARGS[self.required_obs])

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """SB3-style ``(action, state)`` for one observation ``(n_obs,)`` or a batch."""
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim not in (1, 2):
            raise ValueError(f"{self.name}: observation must have shape (n_obs,) or "
                             f"(n_envs, n_obs); got shape {obs.shape}")
        if obs.shape[-1] not in OBSERVATION_SIZES.values():
            raise ValueError(
                f"{self.name} reads HRCrossing-v0 observations (9, 16 or 20 entries); got "
                f"{obs.shape[-1]} entries (for HRCrowd-v0 wrap the env in "
                "hrnav_env.envs.crowd.RiskiestPedestrianView)")
        if obs.shape[-1] < self.n_obs_required:
            raise ValueError(
                f"{self.name} needs the {self.required_obs!r} observation (>= "
                f"{self.n_obs_required} entries: make the env with "
                f"{OBSERVATION_ENV_KWARGS[self.required_obs] or 'the default options'}); "
                f"got {obs.shape[-1]} entries"
            )
        if not np.all(np.isfinite(obs)):
            raise ValueError(f"{self.name}: observation contains NaN or inf")
        batch = obs.reshape(-1, obs.shape[-1])
        a_v, a_w = self._act(batch)
        action = np.stack([a_v, a_w], axis=-1).clip(-1.0, 1.0).astype(np.float32)
        if obs.ndim == 1:
            action = action[0]
        return action, state

    def __call__(self, observation):
        return self.predict(observation)[0]

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in vars(self).items())
        return f"{type(self).__name__}({params})"

    # -- pieces ---------------------------------------------------------------------
    def _steer(self, obs: np.ndarray) -> np.ndarray:
        """Proportional heading control toward the goal: ``a_w`` in [-1, 1]."""
        err = np.arctan2(obs[:, GOAL_SIN], obs[:, GOAL_COS])
        return np.clip(self.k_heading * err / self.max_omega, -1.0, 1.0)

    def _act(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
        raise NotImplementedError


class GoToGoal(Baseline):
    """Full speed toward the goal, ignoring the pedestrian (works on any observation).

    ``a_v = +1`` always; ``a_w = clip(k_heading e / max_omega, -1, 1)`` with ``e`` the
    goal bearing in the robot frame (``atan2(goal_sin, goal_cos)``, rad), i.e. a commanded
    turn rate of ``k_heading e`` rad/s up to the limit ``max_omega`` (2 rad/s by default).
    With ``k_heading = 3`` a heading error shrinks by ~36 % per 0.12 s control step.
    """

    name = "GoToGoal"
    required_obs = "naive"

    def _act(self, obs):
        return np.ones(len(obs)), self._steer(obs)


class _Yielding(Baseline):
    """Shared parameters of the yielding baselines: reference speed and close-range guard."""

    def __init__(self, *, v_ref: float = MAX_V, guard: bool = True,
                 guard_horizon: float = 1.5, guard_clearance: float = 0.8, **kwargs):
        super().__init__(**kwargs)
        _check_positive("v_ref", v_ref)
        _check_positive("guard_horizon", guard_horizon)
        _check_positive("guard_clearance", guard_clearance)
        self.v_ref = float(v_ref)
        self.guard = bool(guard)
        self.guard_horizon = float(guard_horizon)
        self.guard_clearance = float(guard_clearance)

    def _guard(self, obs: np.ndarray) -> np.ndarray:
        """Close-range check from the base entries: would driving on at ``v_ref`` bring the
        pedestrian within ``guard_clearance`` (centre distance, m) in the next
        ``guard_horizon`` seconds? (Constant velocities; boolean per row.)

        The crossing features cover the approach to the crossing only: once the
        pedestrian's mean path no longer crosses ahead (``valid = 0``, e.g. it has just
        walked over the robot's path) the crossing risk is 0 while its body may still be
        in the robot's way; this guard covers that phase.
        """
        px = obs[:, PED_X] * self.distance_scale
        py = obs[:, PED_Y] * self.distance_scale
        # relative velocity if the robot drove straight on at v_ref instead of its speed
        vx = obs[:, PED_VX] * self.velocity_scale + obs[:, V] * self.max_v - self.v_ref
        vy = obs[:, PED_VY] * self.velocity_scale
        vv = vx * vx + vy * vy
        t_star = np.where(vv > 1e-9, -(px * vx + py * vy) / np.maximum(vv, 1e-9), 0.0)
        t_star = np.clip(t_star, 0.0, self.guard_horizon)
        dx, dy = px + vx * t_star, py + vy * t_star
        return dx * dx + dy * dy < self.guard_clearance ** 2

    def _guarded(self, obs: np.ndarray, a_v: np.ndarray) -> np.ndarray:
        if not self.guard:
            return a_v
        return np.where(self._guard(obs), -1.0, a_v)


class TTCYield(_Yielding):
    """Deterministic time-to-collision yielding on the crossing *mean* (needs >= 16 entries).

    With ``t_h`` the pedestrian's time to the mean crossing (``obs[14]`` x 10 s) and ``t_r``
    the robot's time to it *if it drives on at* ``v_ref`` (``obs[11]`` x 15 m / ``v_ref``):
    when the crossing is valid (``obs[15]``), ``|t_r - t_h| < window`` and ``t_r <
    horizon``, the robot stops (``a_v = -1``); otherwise it goes to the goal at full speed.
    ``t_r`` is taken at the reference speed rather than from ``obs[13]`` (time at the
    *current* speed): a stopped robot's current-speed time is huge (speed floored at 0.1
    m/s), which would release it at once and make it chatter. While stopped, ``t_r``
    stays fixed and ``t_h`` shrinks until the pedestrian has passed (``t_r - t_h >
    window``) or the crossing becomes invalid (the pedestrian is past it). The uncertainty
    of the crossing is ignored: that is the point of this baseline.

    Parameters (defaults tuned on training seeds, see the module docstring)
    ----------
    window : float
        Conflict window on the arrival-time gap (s). Default 2.0 s: the fastest window
        without collisions on the training seeds at the default heading noise (the classic
        1.5 s collided in 0.7 %; the risk model's own overlap window ``w = d (1/v_R +
        1/v_H)`` is ~1.3-1.6 s at full speeds with d = 0.8 m).
    horizon : float
        Ignore conflicts more than this far ahead of the robot (s). Default 6 s.
    v_ref : float
        Reference speed of the robot for ``t_r`` and the guard (m/s). Default ``max_v``.
    guard, guard_horizon, guard_clearance
        Close-range guard (:meth:`_Yielding._guard`, base entries only): also stop when
        driving on at ``v_ref`` would bring the pedestrian's centre within
        ``guard_clearance`` (0.8 m: the radii plus 0.2 m) of the robot's within
        ``guard_horizon`` (1.5 s). Covers the moment after the pedestrian's mean path has
        crossed the robot's (``valid`` turns 0 while its body is still in the way).
    """

    name = "TTCYield"
    required_obs = "mean_only"

    def __init__(self, window: float = 2.0, horizon: float = 6.0, **kwargs):
        super().__init__(**kwargs)
        _check_positive("window", window)
        _check_positive("horizon", horizon)
        self.window = float(window)
        self.horizon = float(horizon)

    def _act(self, obs):
        valid = obs[:, VALID] > 0.5
        t_r = obs[:, S_ROBOT] * self.distance_scale / self.v_ref
        t_h = obs[:, T_HUMAN] * self.time_scale
        conflict = valid & (np.abs(t_r - t_h) < self.window) & (t_r < self.horizon)
        return self._guarded(obs, np.where(conflict, -1.0, 1.0)), self._steer(obs)


class RiskYield(_Yielding):
    """Yield on the collision risk of the crossing *distribution* (needs the full 20 entries).

    The risk ``r = obs[19]`` (probability that the bodies come within the risk margin,
    from its mean *and* covariance, at the robot's current command) sets the speed fraction
    ``f = 1`` for ``r <= risk_low``, ``0`` (stop) for ``r >= risk_high``, linear in between;
    ``a_v = 2 f - 1``. Since the risk is evaluated at the current speed, this is a feedback
    on speed: the robot slows until the predicted overlap is unlikely and speeds up again
    when the pedestrian has gone by.

    Optional detour (``detour_gain > 0``): while the risk is above ``risk_low`` the turn
    command gets ``detour_gain * min(1, (r - risk_low) / (risk_high - risk_low))`` toward
    the pedestrian's current side (sign of ``obs[6]``) when the robot is the later of the two
    to arrive (``t_r > t_h``): that moves the crossing toward the pedestrian, so it clears
    it sooner and the robot passes behind it; away from that side when the robot is first.

    Parameters (defaults tuned on training seeds, see the module docstring)
    ----------
    risk_low : float
        Full speed up to this risk. Default 0.05.
    risk_high : float
        Stop at or above this risk. Default 0.2. (Tuning table in the module docstring:
        above ~0.1 / 0.3 collisions appear at the higher heading noise; lower thresholds
        mainly cost time.)
    detour_gain : float
        Turn-rate share (of ``max_omega``) of the detour, in [0, 1]; 0 disables it.
        Default 0: on training seeds a gain of 0.3-0.6 saved only 0.03-0.05 s and 0.6
        added collisions at the higher heading noise, so the simpler policy is the
        default.
    guard, guard_horizon, guard_clearance, v_ref
        The close-range guard, as in :class:`TTCYield` (default on).
    """

    name = "RiskYield"
    required_obs = "full"

    def __init__(self, risk_low: float = 0.05, risk_high: float = 0.2,
                 detour_gain: float = 0.0, **kwargs):
        super().__init__(**kwargs)
        if not (0.0 <= risk_low < risk_high <= 1.0):
            raise ValueError("need 0 <= risk_low < risk_high <= 1; got "
                             f"risk_low={risk_low!r}, risk_high={risk_high!r}")
        if not (math.isfinite(detour_gain) and 0.0 <= detour_gain <= 1.0):
            raise ValueError(f"detour_gain must be in [0, 1]; got {detour_gain!r}")
        self.risk_low = float(risk_low)
        self.risk_high = float(risk_high)
        self.detour_gain = float(detour_gain)

    def _act(self, obs):
        risk = obs[:, RISK]
        excess = np.clip((risk - self.risk_low) / (self.risk_high - self.risk_low), 0.0, 1.0)
        a_v = self._guarded(obs, 1.0 - 2.0 * excess)
        a_w = self._steer(obs)
        if self.detour_gain > 0.0:
            later = obs[:, T_ROBOT] > obs[:, T_HUMAN]
            side = np.sign(obs[:, PED_Y])
            side = np.where(later, side, -side)
            a_w = a_w + self.detour_gain * excess * side
        return a_v, np.clip(a_w, -1.0, 1.0)


#: Baselines by the short names used on the command line of :mod:`agents.evaluate`.
BASELINES = {"goto": GoToGoal, "ttc": TTCYield, "risk_yield": RiskYield}

__all__ = [
    "BASELINES",
    "OBSERVATION_ENV_KWARGS",
    "OBSERVATION_SIZES",
    "Baseline",
    "GoToGoal",
    "RiskYield",
    "TTCYield",
    "observation_mode",
]
