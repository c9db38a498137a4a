"""Configuration of ``HRCrossing-v0``: one typed, validated object with documented defaults.

:class:`HRCrossingConfig` nests one section per concern: ``world``, ``robot``,
``pedestrian``, ``sensor``, ``scenario`` (from :mod:`hrnav_env.world.config`), and
``estimator``, ``risk``, ``reward``, ``observation`` defined here. Every section validates
itself on construction and raises ``ValueError`` naming the field. Numbers must be real
(bools and strings are not) and lie in the range documented with each field; flags must be
``True`` or ``False`` (the rule of :mod:`hrnav_env._validate`).

It is accepted by ``gym.make("HRCrossing-v0", config=...)``; keyword overrides go on top
(:meth:`HRCrossingConfig.from_kwargs`):

* a top-level field or shortcut: ``uncertainty="linearization"``,
  ``observe_crossing=False``, ``scenario="paper"``, ``action_mode="wheels"``, ...;
* a section as a dict or object: ``pedestrian={"heading_std": 0.2}``;
* a dotted name: ``**{"sensor.heading_std": 0.05}`` or ``overrides={...}``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field

from .._validate import check_flag, check_integer, check_real, show
from ..core.estimate import METHOD_PARAMS, METHODS
from ..core.registry import check_method_params
from ..safety.risk import RiskConfig
from ..world.batch import MAX_PEDS
from ..world.config import (
    PedestrianConfig,
    RobotConfig,
    ScenarioConfig,
    SensorConfig,
    WorldConfig,
    check_compatible,
)

ACTION_MODES = ("unicycle", "wheels")
TRACKERS = ("ukf", "none")
#: Largest magnitude of a reward weight: far beyond any useful scale, and small enough
#: that a sum of weighted terms can never overflow.
MAX_REWARD_WEIGHT = 1e6


@dataclass(frozen=True)
class EstimatorConfig:
    """How the crossing estimate is computed each step.

    Attributes
    ----------
    uncertainty : str
        Method of :func:`hrnav_env.core.estimate_crossing`: ``"linearization"``,
        ``"sigma_point"`` (default), ``"fuzzy_linearization"``, ``"fuzzy_sigma_point"``
        or ``"monte_carlo"`` (slow; for reference runs).
    method_params : dict
        Extra parameters of that method (e.g. ``{"alpha": 0.5}`` or
        ``{"sector_deg": 15}``); names are checked against the method.
    tracker : str
        ``"ukf"`` (default): the pedestrian's ``(phi_H, x_H, y_H)`` mean and covariance come
        from the core's sigma-point Kalman filter fed by the noisy sensor. ``"none"``: the
        raw measurement is used with the sensor's nominal noise as its covariance.
    tracker_heading_rate_std : float
        Process noise of the tracker's heading random walk (rad/sqrt(s)), in (0, 10]
        (10 rad/sqrt(s) already means the heading is unknown after a control period).
    tracker_speed_rate_std : float
        Process noise of the tracker's speed random walk (m/s/sqrt(s)), in (0, 10].
        Default 0.03, fitted on the calibration-fit seeds by the Gaussian NLL of the tracked
        speed on the steps where the risk uses it (z-score std 0.86 there, 0.94 over all
        walking steps; the earlier 0.1 overstated the speed error, z std 0.52, and so
        made the covariance-free baseline look better than it is): HRCrossing-v0's
        pedestrians keep their speed. Once one stands at its goal the walk is too tight
        (z std 8.6), where the risk is near zero. ``python -m hrnav_env.calibration --fit``
        gives the table. HRCrowd-v0's default is 0.2 (:data:`CROWD_TRACKER_SPEED_RATE_STD`).
    min_speed : float
        Below this pedestrian speed (m/s, as tracked), in (0, 10], the walking direction
        is meaningless and the crossing is reported invalid.
    """

    uncertainty: str = "sigma_point"
    method_params: dict = field(default_factory=dict)
    tracker: str = "ukf"
    tracker_heading_rate_std: float = 0.3
    tracker_speed_rate_std: float = 0.03
    min_speed: float = 0.1

    def __post_init__(self):
        if not isinstance(self.uncertainty, str) or self.uncertainty not in METHODS:
            raise ValueError(f"uncertainty must be one of {METHODS}; got "
                             f"{show(self.uncertainty)}")
        if not isinstance(self.method_params, dict):
            raise ValueError(f"estimator.method_params must be a dict; got "
                             f"{show(self.method_params)}")
        unknown = set(self.method_params) - METHOD_PARAMS[self.uncertainty]
        if unknown:
            raise ValueError(
                f"estimator.method_params has unknown parameter(s) "
                f"{sorted(unknown, key=repr)} for "
                f"uncertainty={self.uncertainty!r}; allowed: "
                f"{sorted(METHOD_PARAMS[self.uncertainty])}"
            )
        self._check_method_params()
        if not isinstance(self.tracker, str) or self.tracker not in TRACKERS:
            raise ValueError(f"estimator.tracker must be one of {TRACKERS}; got "
                             f"{show(self.tracker)}")
        for name, unit in (("tracker_heading_rate_std", "rad/sqrt(s)"),
                           ("tracker_speed_rate_std", "m/s/sqrt(s)"), ("min_speed", "m/s")):
            check_real(getattr(self, name), f"estimator.{name}", 0.0, 10.0, lo_open=True,
                       unit=unit)

    def _check_method_params(self) -> None:
        """The method's parameters by the core registry's rules
        (:func:`hrnav_env.core.registry.check_method_params`), here at construction: the
        env's fast paths read them unchecked, and the fuzzy model is built on the first
        step."""
        try:
            check_method_params(self.uncertainty, self.method_params)
        except ValueError as exc:
            raise ValueError(f"estimator.method_params: {exc}") from None


@dataclass(frozen=True)
class RewardConfig:
    """Reward terms, summed with these weights; each term is reported in ``info["rewards"]``.

    The defaults are the pure task reward: the risk penalty is off (``risk = 0``) so that
    penalising risk is the agent's choice (see the ``CostPenaltyReward`` wrapper and the
    Lagrangian baseline), not baked into the environment. Every weight is a real number in
    [-1e6, 1e6] (:data:`MAX_REWARD_WEIGHT`), which keeps every reward finite.

    Attributes
    ----------
    progress : float
        Per metre of distance to the goal gained this step.
    success : float
        Once, on reaching the goal.
    collision : float
        Once, on a robot-pedestrian contact (negative).
    time : float
        Every step (negative): a pressure to finish.
    risk : float
        Times the step's collision-risk cost (negative or 0).
    wall : float
        Every step the robot touches a wall (negative or 0).
    """

    progress: float = 1.0
    success: float = 10.0
    collision: float = -10.0
    time: float = -0.01
    risk: float = 0.0
    wall: float = -0.1

    def __post_init__(self):
        for f in dataclasses.fields(self):
            check_real(getattr(self, f.name), f"reward.{f.name}", -MAX_REWARD_WEIGHT,
                       MAX_REWARD_WEIGHT)


@dataclass(frozen=True)
class ObservationConfig:
    """What the observation vector contains (layout in :mod:`hrnav_env.envs.observation`).

    Attributes
    ----------
    observe_crossing : bool
        Include the crossing features (default). ``False`` is the *naive* observation:
        goal, own motion and the tracked pedestrian only. Only ``True``/``False``.
    crossing_covariance : bool
        With the crossing features, include its uncertainty (stds, correlation, risk).
        ``False`` is the ablation "crossing mean without covariance". Only
        ``True``/``False``.
    distance_scale : float
        Distances are divided by this (m), in [0.01, 1e4], and clipped to [-1, 1].
    time_scale : float
        Times to the crossing are divided by this (s), in [0.01, 1e4], and clipped to
        [-1, 1].
    std_scale : float
        Crossing stds ``s`` are squashed to ``s / (s + std_scale)`` in [0, 1); std_scale
        (m) in [1e-3, 1e3].
    """

    observe_crossing: bool = True
    crossing_covariance: bool = True
    distance_scale: float = 15.0
    time_scale: float = 10.0
    std_scale: float = 0.5

    def __post_init__(self):
        for name in ("observe_crossing", "crossing_covariance"):
            # a numpy bool is accepted and stored as a plain bool (JSON-able run configs)
            object.__setattr__(self, name, check_flag(getattr(self, name),
                                                      f"observation.{name}"))
        for name, lo, hi, unit in (("distance_scale", 0.01, 1e4, "m"),
                                   ("time_scale", 0.01, 1e4, "s"),
                                   ("std_scale", 1e-3, 1e3, "m")):
            check_real(getattr(self, name), f"observation.{name}", lo, hi, unit=unit)


@dataclass(frozen=True)
class HRCrossingConfig:
    """All settings of ``HRCrossing-v0``; see each section's class for fields and units.

    The time limit is not part of this object: it is Gymnasium's ``TimeLimit``, set by the
    registration (``max_episode_steps=250``, i.e. 30 s at the default 0.12 s control
    period) and overridable with ``gym.make(..., max_episode_steps=N)``.

    Attributes
    ----------
    action_mode : str
        ``"unicycle"`` (default): action ``(a_v, a_w)`` in [-1, 1]^2 maps to
        ``v = max_v (a_v + 1) / 2`` in [0, max_v] and ``omega = max_omega a_w``.
        ``"wheels"``: action ``(a_l, a_r)`` maps to rim speeds ``max_wheel_speed * a``.
    discomfort_distance : float
        Centre distance below which the pedestrian is uncomfortable (m), in (0, 100]: a
        personal space of the sum of the radii plus 0.5 m by default.
    """

    world: WorldConfig = field(default_factory=WorldConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    pedestrian: PedestrianConfig = field(default_factory=PedestrianConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    risk: RiskConfig = field(default_factory=RiskConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    action_mode: str = "unicycle"
    discomfort_distance: float = 1.1

    def __post_init__(self):
        for name, cls in _SECTIONS.items():
            value = getattr(self, name)
            if not isinstance(value, cls):
                raise ValueError(f"{name} must be a {cls.__name__}; got {type(value).__name__}")
        if not isinstance(self.action_mode, str) or self.action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {ACTION_MODES}; got "
                             f"{show(self.action_mode)}")
        check_real(self.discomfort_distance, "discomfort_distance", 0.0, 100.0, lo_open=True,
                   unit="m")
        check_compatible(self.world, self.robot, self.pedestrian, self.sensor, self.scenario)

    # -- construction from keyword overrides ------------------------------------------
    @classmethod
    def from_kwargs(cls, config: HRCrossingConfig | None = None, **kwargs) -> HRCrossingConfig:
        """``config`` (or the defaults) with keyword overrides applied (module docstring)."""
        base = config if config is not None else cls()
        if not isinstance(base, cls):
            raise ValueError(f"config must be an {cls.__name__}; got {type(base).__name__}")
        extra = kwargs.pop("overrides", None)
        if extra is None:
            extra = {}
        elif not isinstance(extra, Mapping):
            raise ValueError(f"overrides must be a dict of {{key: value}} (keys like "
                             f"'pedestrian.heading_std'); got {show(extra)}")
        overrides = dict(extra)
        overrides.update(kwargs)
        if not overrides:
            return base
        sections: dict[str, dict] = {}
        top: dict = {}
        top_fields = {f.name for f in dataclasses.fields(cls)} - set(_SECTIONS)
        for key, value in overrides.items():
            if not isinstance(key, str):
                raise ValueError(f"configuration keys must be strings; got {show(key)}")
            if "." in key:
                sec, name = key.split(".", 1)
                _check_field(sec, name)
                sections.setdefault(sec, {})[name] = value
            elif key == "scenario" and isinstance(value, str):
                sections.setdefault("scenario", {})["name"] = value
            elif key in _SECTIONS:
                if isinstance(value, Mapping):
                    for name in value:
                        _check_field(key, name)
                    sections.setdefault(key, {}).update(value)
                else:
                    top[key] = value
            elif key in _SHORTCUTS:
                sec, name = _SHORTCUTS[key]
                sections.setdefault(sec, {})[name] = value
            elif key in top_fields:
                top[key] = value
            else:
                raise ValueError(
                    f"unknown configuration key {key!r}; use a field of {cls.__name__} "
                    f"({sorted(top_fields | set(_SHORTCUTS))}), a section dict "
                    f"({sorted(_SECTIONS)}) or a dotted name like 'pedestrian.heading_std'"
                )
        for sec, values in sections.items():
            current = top.get(sec, getattr(base, sec))
            if not isinstance(current, _SECTIONS[sec]):
                raise ValueError(f"{sec} must be a {_SECTIONS[sec].__name__} or a dict; got "
                                 f"{show(current)}")
            top[sec] = dataclasses.replace(current, **values)
        return dataclasses.replace(base, **top)

    def to_dict(self) -> dict:
        """Plain nested dict (for saving the resolved config with a run)."""
        return dataclasses.asdict(self)

    def step_scalars(self) -> StepScalars:
        """The scalars both envs' steps use, derived from this config once."""
        r, ped, obs = self.robot, self.pedestrian, self.observation
        sh, sp = self.sensor.heading_std, self.sensor.position_std
        return StepScalars(
            odom_var=(r.odom_heading_std ** 2, r.odom_position_std ** 2),
            radius_sum=r.radius + ped.radius,
            inv_d=1.0 / obs.distance_scale,
            inv_t=1.0 / obs.time_scale,
            inv_v=1.0 / (r.max_v + ped.speed_range[1]),
            unicycle=self.action_mode == "unicycle",
            walk=(ped.heading_std, ped.heading_tau),
            sensor_var=(sh * sh, sp * sp, sp * sp),
            v0_prior=0.5 * sum(ped.speed_range),
        )


@dataclass(frozen=True)
class StepScalars:
    """Scalars derived from an :class:`HRCrossingConfig`, shared by the single and the
    vector env so that each is computed in one place.

    Attributes
    ----------
    odom_var : (float, float)
        The robot's odometry variances: heading (rad^2) and position (m^2) per step.
    radius_sum : float
        Robot plus pedestrian radius (m): the centre distance of touching bodies.
    inv_d, inv_t, inv_v : float
        The observation's scales inverted: 1 / distance_scale, 1 / time_scale and
        1 / (robot max_v + the pedestrian's top speed).
    unicycle : bool
        ``action_mode == "unicycle"`` (else wheel speeds).
    walk : (float, float)
        The pedestrian's heading walk: std (rad) and correlation time (s).
    sensor_var : (float, float, float)
        The pedestrian sensor's variances of heading, x and y.
    v0_prior : float
        The tracker's prior speed (m/s): the middle of the pedestrian speed range.
    """

    odom_var: tuple[float, float]
    radius_sum: float
    inv_d: float
    inv_t: float
    inv_v: float
    unicycle: bool
    walk: tuple[float, float]
    sensor_var: tuple[float, float, float]
    v0_prior: float


#: Default scenario of HRCrowd-v0: CrowdNav's circle crossing.
CROWD_SCENARIO = "circle_crossing"
#: Default pedestrian-pedestrian repulsion of HRCrowd-v0 (m/s; HRCrossing-v0 has none).
CROWD_STRENGTH = 1.5
#: Default ``estimator.tracker_speed_rate_std`` of HRCrowd-v0 (m/s/sqrt(s)): the crowd's
#: pedestrians slow down and speed up as they repel each other, and this value minimises
#: the tracked speed's NLL on the circle-crossing fit seeds (z-score std 0.87 walking;
#: ``python -m hrnav_env.calibration.crowd --fit``, docs/calibration/crowd/report.md).
CROWD_TRACKER_SPEED_RATE_STD = 0.2


@dataclass(frozen=True)
class HRCrowdConfig(HRCrossingConfig):
    """All settings of ``HRCrowd-v0``: :class:`HRCrossingConfig`'s sections (one robot, its
    estimator, risk, reward, observation scales) for a crowd of ``n_peds`` pedestrians.

    Three defaults differ from HRCrossing-v0's: the scenario is ``"circle_crossing"``
    (CrowdNav's: the pedestrians start on a 4 m circle and walk to the opposite point, the
    robot crosses it from bottom to top), the pedestrians repel each other
    (``pedestrian.crowd_strength`` 1.5 m/s; they do not see the robot, as CrowdNav's
    default "invisible robot": avoiding them is the robot's task), and so their speeds
    change, which the tracker's speed walk follows
    (``estimator.tracker_speed_rate_std`` :data:`CROWD_TRACKER_SPEED_RATE_STD`).

    Attributes
    ----------
    n_peds : int
        Pedestrians per episode, in [1, 64] (default 5, CrowdNav's crowd size). Each has
        its own tracker, crossing estimate and risk; the cost is the probability of at
        least one conflict.
    n_slots : int or None
        Pedestrian slots of the observation, in [1, 64]; ``None`` (default) means
        ``n_peds``. Slots hold the pedestrians in order of decreasing risk (ties: nearest
        first); with fewer pedestrians than slots the rest are masked (mask entry 0),
        with more, the least risky ones are left out of the observation (never of the
        cost or the info).
    """

    pedestrian: PedestrianConfig = field(default_factory=lambda: PedestrianConfig(
        crowd_strength=CROWD_STRENGTH))
    estimator: EstimatorConfig = field(default_factory=lambda: EstimatorConfig(
        tracker_speed_rate_std=CROWD_TRACKER_SPEED_RATE_STD))
    scenario: ScenarioConfig = field(default_factory=lambda: ScenarioConfig(
        name=CROWD_SCENARIO))
    n_peds: int = 5
    n_slots: int | None = None

    def __post_init__(self):
        super().__post_init__()
        check_integer(self.n_peds, "n_peds", 1, MAX_PEDS)
        if self.n_slots is not None:
            check_integer(self.n_slots, "n_slots", 1, MAX_PEDS)
        if self.scenario.name == "paper" and self.n_peds > 1:
            raise ValueError("scenario 'paper' has one fixed pedestrian: it needs n_peds = 1; "
                             f"got n_peds = {self.n_peds}")

    @property
    def slots(self) -> int:
        """The number of observation slots (``n_slots``, or ``n_peds`` when None)."""
        return self.n_peds if self.n_slots is None else self.n_slots


_SECTIONS = {
    "world": WorldConfig,
    "robot": RobotConfig,
    "pedestrian": PedestrianConfig,
    "sensor": SensorConfig,
    "scenario": ScenarioConfig,
    "estimator": EstimatorConfig,
    "risk": RiskConfig,
    "reward": RewardConfig,
    "observation": ObservationConfig,
}
_SHORTCUTS = {
    "uncertainty": ("estimator", "uncertainty"),
    "method_params": ("estimator", "method_params"),
    "tracker": ("estimator", "tracker"),
    "observe_crossing": ("observation", "observe_crossing"),
    "crossing_covariance": ("observation", "crossing_covariance"),
    "map": ("world", "map"),
    "substeps": ("world", "substeps"),
    "behaviour": ("pedestrian", "behaviour"),
    "heading_std": ("pedestrian", "heading_std"),
}


def _check_field(section: str, name: str) -> None:
    if section not in _SECTIONS:
        raise ValueError(f"unknown configuration section {section!r}; allowed: "
                         f"{sorted(_SECTIONS)}")
    names = {f.name for f in dataclasses.fields(_SECTIONS[section])}
    if name not in names:
        raise ValueError(f"{section} has no field {name!r}; allowed: {sorted(names)}")
