"""Typed, validated configuration of the simulated world (layer 2).

Five frozen dataclasses describe the world; the environment nests them in its own config.
Every field has a documented default and unit. Construction validates (``__post_init__``
calls :meth:`validate`), so a bad value fails immediately with a ``ValueError`` that names
the field (``"RobotConfig.radius must be > 0 (m); got -1.0"``). ``dataclasses.replace``
re-validates too.

Checks that involve two configs at once (the scenario's nominal robot speed against the
robot's limits, a walking speed of 0 with a scenario that needs the pedestrian to arrive,
the paper scenario on the corridor map, ...) live in :func:`check_compatible`, which
:class:`~hrnav_env.world.World` calls on construction.

Angles are in rad, counter-clockwise from the x axis; lengths in m; times in s.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

#: Map layouts: a walled square floor, two corridors crossing in a plus, no walls at all.
MAPS = ("open", "corridor", "none")
#: Pedestrian behaviours.
BEHAVIOURS = ("ou_walker", "social_force")
#: Scenario generators (see :mod:`hrnav_env.world.scenarios`).
SCENARIOS = ("crossing", "paper", "head_on", "random")


# --------------------------------------------------------------------------------------
# small validators: each raises ValueError("<Class>.<field> must ...; got ...")
# --------------------------------------------------------------------------------------


def _num(owner: str, name: str, value, unit: str = "") -> float:
    # bool is an int subclass, but a True where a length is expected is a bug, not 1.0
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{owner}.{name} must be a real number{_u(unit)}; got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{owner}.{name} must be finite{_u(unit)}; got {value!r}")
    return value


def _u(unit: str) -> str:
    return f" ({unit})" if unit else ""


def _positive(owner: str, name: str, value, unit: str = "") -> None:
    v = _num(owner, name, value, unit)
    if not v > 0.0:
        raise ValueError(f"{owner}.{name} must be > 0{_u(unit)}; got {value!r}")


def _nonneg(owner: str, name: str, value, unit: str = "") -> None:
    v = _num(owner, name, value, unit)
    if v < 0.0:
        raise ValueError(f"{owner}.{name} must be >= 0{_u(unit)}; got {value!r}")


def _interval(owner: str, name: str, value, lo: float, hi: float, unit: str = "") -> None:
    v = _num(owner, name, value, unit)
    if not lo <= v <= hi:
        raise ValueError(f"{owner}.{name} must be in [{lo}, {hi}]{_u(unit)}; got {value!r}")


def _range(owner: str, name: str, value, unit: str = "", lo_min: float = 0.0,
           strict_lo: bool = False) -> None:
    """A ``(low, high)`` pair with ``lo_min <= low <= high`` (``<`` if ``strict_lo``)."""
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise ValueError(f"{owner}.{name} must be a (low, high) pair{_u(unit)}; got {value!r}")
    lo = _num(owner, f"{name}[0]", value[0], unit)
    hi = _num(owner, f"{name}[1]", value[1], unit)
    if (lo <= lo_min) if strict_lo else (lo < lo_min):
        op = ">" if strict_lo else ">="
        raise ValueError(f"{owner}.{name} low end must be {op} {lo_min}{_u(unit)}; got {value!r}")
    if hi < lo:
        raise ValueError(f"{owner}.{name} must have low <= high{_u(unit)}; got {value!r}")


def _choice(owner: str, name: str, value, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ValueError(f"{owner}.{name} must be one of {allowed}; got {value!r}")


def _integer(owner: str, name: str, value, lo: int) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < lo:
        raise ValueError(f"{owner}.{name} must be an integer >= {lo}; got {value!r}")


# --------------------------------------------------------------------------------------
# configs
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WorldConfig:
    """Physics and floor layout.

    Attributes
    ----------
    dt : float
        Physics time step (s); 0.04 s is the paper's time step.
    substeps : int
        Physics steps per control period (per :meth:`World.step`). Default 3, i.e. a
        control period of 0.12 s: a walking pedestrian moves 12-18 cm and the robot at
        most 12 cm per decision (fine enough to steer around a 0.6 m body, and about a
        human reaction time), while a 15 s encounter stays ~125 decisions long, short
        enough for RL credit assignment. It also keeps three pymunk steps per env step
        inside the env's time budget.
    map : str
        ``"open"`` (square floor with walls at its border), ``"corridor"`` (two corridors
        of width ``corridor_width`` crossing in a plus at the floor centre, the arms
        running to the floor border) or ``"none"`` (no walls; the floor square only bounds
        where scenarios place agents).
    floor_size : float
        Side of the square floor (m). Default 14 m.
    floor_center : (float, float)
        Centre of the floor (m). Default (1, 5) so that the paper's geometry (robot at
        (2, 0), human at (4, 10), crossing at (0.35, 7.77)) lies inside the default floor
        with >= 2 m to every wall; all other scenarios are placed around this centre.
    corridor_width : float
        Free width of each corridor of the ``"corridor"`` map (m).
    wall_radius : float
        Half-thickness of the wall segments (m).
    contact_slop : float
        Overlap left in place while two shapes are pressed together (m); deeper overlap is
        pushed out within one physics step. Keeping a few mm keeps a pressed contact
        continuously detected instead of flickering.
    """

    dt: float = 0.04
    substeps: int = 3
    map: str = "open"
    floor_size: float = 14.0
    floor_center: tuple[float, float] = (1.0, 5.0)
    corridor_width: float = 3.0
    wall_radius: float = 0.05
    contact_slop: float = 0.005

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        o = "WorldConfig"
        _positive(o, "dt", self.dt, "s")
        _integer(o, "substeps", self.substeps, 1)
        _choice(o, "map", self.map, MAPS)
        _positive(o, "floor_size", self.floor_size, "m")
        c = self.floor_center
        if not isinstance(c, (tuple, list)) or len(c) != 2:
            raise ValueError(f"{o}.floor_center must be an (x, y) pair (m); got {c!r}")
        _num(o, "floor_center[0]", c[0], "m")
        _num(o, "floor_center[1]", c[1], "m")
        _positive(o, "corridor_width", self.corridor_width, "m")
        if self.corridor_width >= self.floor_size:
            raise ValueError(
                f"{o}.corridor_width must be < floor_size ({self.floor_size} m); "
                f"got {self.corridor_width!r}"
            )
        _positive(o, "wall_radius", self.wall_radius, "m")
        _nonneg(o, "contact_slop", self.contact_slop, "m")

    @property
    def control_dt(self) -> float:
        """Control period ``dt * substeps`` (s)."""
        return self.dt * self.substeps

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """Floor rectangle ``(x_min, y_min, x_max, y_max)`` (m), inner faces of the walls."""
        h = 0.5 * self.floor_size
        cx, cy = self.floor_center
        return (cx - h, cy - h, cx + h, cy + h)


@dataclass(frozen=True)
class RobotConfig:
    """Differential-drive robot: a disc with two wheels ``wheel_base`` apart.

    A command ``(v, omega)`` is first clipped to ``|v| <= max_v``, ``|omega| <= max_omega``,
    turned into rim speeds ``v -+ omega * wheel_base / 2`` (left, right), each clipped to
    ``+-max_wheel_speed``, and every physics step each wheel moves towards its target by
    at most ``max_wheel_accel * dt``.

    Attributes
    ----------
    radius : float
        Body radius (m).
    wheel_base : float
        Distance between the wheels (m).
    max_wheel_speed : float
        Rim-speed limit of each wheel (m/s).
    max_wheel_accel : float
        Rim-acceleration limit of each wheel (m/s^2); also the robot's linear
        acceleration limit when both wheels accelerate together.
    max_v : float
        Forward-speed command limit (m/s), applied symmetrically (reverse too);
        must be <= ``max_wheel_speed``.
    max_omega : float
        Turn-rate command limit (rad/s).
    mass : float
        Body mass (kg); sets how hard the robot shoves the pedestrian in a contact.
    odom_heading_std : float
        Std of the Gaussian noise on the odometry heading ``phi_R`` (rad); the paper's
        0.02 rad.
    odom_position_std : float
        Std of the Gaussian noise on each odometry position coordinate (m); the paper's
        0.02 m.
    goal_tolerance : float
        Distance from the goal within which the robot counts as arrived (m).
    """

    radius: float = 0.3
    wheel_base: float = 0.45
    max_wheel_speed: float = 1.2
    max_wheel_accel: float = 1.0
    max_v: float = 1.0
    max_omega: float = 2.0
    mass: float = 40.0
    odom_heading_std: float = 0.02
    odom_position_std: float = 0.02
    goal_tolerance: float = 0.3

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        o = "RobotConfig"
        _positive(o, "radius", self.radius, "m")
        _positive(o, "wheel_base", self.wheel_base, "m")
        _positive(o, "max_wheel_speed", self.max_wheel_speed, "m/s")
        _positive(o, "max_wheel_accel", self.max_wheel_accel, "m/s^2")
        _positive(o, "max_v", self.max_v, "m/s")
        if self.max_v > self.max_wheel_speed:
            raise ValueError(
                f"{o}.max_v must be <= max_wheel_speed ({self.max_wheel_speed} m/s); "
                f"got {self.max_v!r}"
            )
        _positive(o, "max_omega", self.max_omega, "rad/s")
        _positive(o, "mass", self.mass, "kg")
        _nonneg(o, "odom_heading_std", self.odom_heading_std, "rad")
        _nonneg(o, "odom_position_std", self.odom_position_std, "m")
        _positive(o, "goal_tolerance", self.goal_tolerance, "m")


@dataclass(frozen=True)
class PedestrianConfig:
    """The pedestrian: a disc walking to its goal with an Ornstein-Uhlenbeck heading.

    Attributes
    ----------
    radius : float
        Body radius (m).
    mass : float
        Body mass (kg).
    speed_range : (float, float)
        Preferred walking speed, drawn uniformly per episode (m/s).
    heading_std : float
        Stationary std of the heading's deviation from the goal direction (rad).
    heading_tau : float
        Correlation time of that deviation (s): its autocorrelation at lag ``t`` is
        ``exp(-t / heading_tau)``.
    behaviour : str
        ``"ou_walker"``: ignores the robot. ``"social_force"``: the same walker plus a
        repulsive velocity from the robot when it is close, in front and approaching,
        which slows the pedestrian and makes it sidestep (see :mod:`hrnav_env.world.world`).
    social_strength : float
        Peak repulsive speed at contact (m/s); 0 reproduces the ``ou_walker`` exactly.
    social_range : float
        Decay length of the repulsion with the body-to-body gap (m).
    social_sidestep : float
        Lateral (sidestep) share of the repulsion relative to its push-back part (-).
    goal_tolerance : float
        Distance from the goal at which the pedestrian stops (m).
    """

    radius: float = 0.3
    mass: float = 70.0
    speed_range: tuple[float, float] = (1.0, 1.5)
    heading_std: float = 0.1
    heading_tau: float = 1.0
    behaviour: str = "ou_walker"
    social_strength: float = 1.5
    social_range: float = 0.8
    social_sidestep: float = 0.6
    goal_tolerance: float = 0.3

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        o = "PedestrianConfig"
        _positive(o, "radius", self.radius, "m")
        _positive(o, "mass", self.mass, "kg")
        _range(o, "speed_range", self.speed_range, "m/s", lo_min=0.0)
        _nonneg(o, "heading_std", self.heading_std, "rad")
        _positive(o, "heading_tau", self.heading_tau, "s")
        _choice(o, "behaviour", self.behaviour, BEHAVIOURS)
        _nonneg(o, "social_strength", self.social_strength, "m/s")
        _positive(o, "social_range", self.social_range, "m")
        _nonneg(o, "social_sidestep", self.social_sidestep)
        _positive(o, "goal_tolerance", self.goal_tolerance, "m")


@dataclass(frozen=True)
class SensorConfig:
    """Noise of the robot's measurement of the pedestrian, ``(phi_H, x_H, y_H)``.

    Attributes
    ----------
    heading_std : float
        Std of the Gaussian noise on the measured walking direction (rad); the paper's
        0.02 rad.
    position_std : float
        Std of the Gaussian noise on each measured position coordinate (m).
    """

    heading_std: float = 0.02
    position_std: float = 0.02

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        _nonneg("SensorConfig", "heading_std", self.heading_std, "rad")
        _nonneg("SensorConfig", "position_std", self.position_std, "m")


@dataclass(frozen=True)
class ScenarioConfig:
    """How episodes are drawn (see :mod:`hrnav_env.world.scenarios`).

    Attributes
    ----------
    name : str
        Default scenario of :meth:`World.reset`: ``"crossing"``, ``"paper"``,
        ``"head_on"`` or ``"random"``.
    no_conflict_share : float
        Share of ``"crossing"`` episodes drawn without a conflict (-), so that always
        yielding is not optimal.
    max_gap : float
        Conflict episodes have an arrival-time gap uniform in ``[-max_gap, max_gap]`` (s);
        also the threshold of the ``conflict`` flag of the other scenarios.
    no_conflict_min_gap : float
        No-conflict episodes have ``|gap| >= no_conflict_min_gap`` (s) or paths that do
        not cross ahead of both agents; must be > ``max_gap``.
    no_conflict_gap_spread : float
        No-conflict gaps are drawn from ``[min_gap, min_gap + spread]`` in magnitude (s).
    crossing_angle_range : (float, float)
        Range of ``|phi_H - phi_R|`` at the crossing (rad), within (0, pi); the sign is
        random (mirrored encounters). Default 45-135 deg. The corridor map always uses 90
        deg.
    robot_speed : float
        Nominal cruise speed of the robot used to time encounters (m/s); the robot is
        assumed to start from rest and accelerate at ``RobotConfig.max_wheel_accel``.
        Must not exceed ``RobotConfig.max_v``.
    robot_distance_range : (float, float)
        Robot's start distance to the crossing (m).
    ped_distance_range : (float, float)
        Pedestrian's start distance to the crossing in conflict episodes (m).
    goal_beyond_range : (float, float)
        How far past the crossing each agent's goal lies (m).
    crossing_offset : float
        Crossing point drawn uniformly within +-crossing_offset of the floor centre in x
        and y (m); on the corridor map, the lateral lane offsets instead.
    head_on_distance_range : (float, float)
        Start distance between the agents in ``"head_on"`` (m).
    random_min_distance : float
        ``"random"``: minimum start-to-goal distance of each agent (m).
    wall_clearance : float
        Extra gap between a placed body and any wall, beyond its radius (m).
    max_attempts : int
        Rejection-sampling attempts before giving up with an error.
    """

    name: str = "crossing"
    no_conflict_share: float = 0.2
    max_gap: float = 2.0
    no_conflict_min_gap: float = 4.0
    no_conflict_gap_spread: float = 3.0
    crossing_angle_range: tuple[float, float] = (math.pi / 4, 3 * math.pi / 4)
    robot_speed: float = 1.0
    robot_distance_range: tuple[float, float] = (3.0, 6.0)
    ped_distance_range: tuple[float, float] = (2.0, 8.0)
    goal_beyond_range: tuple[float, float] = (2.0, 4.0)
    crossing_offset: float = 1.0
    head_on_distance_range: tuple[float, float] = (7.0, 10.0)
    random_min_distance: float = 3.0
    wall_clearance: float = 0.3
    max_attempts: int = 500

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        o = "ScenarioConfig"
        _choice(o, "name", self.name, SCENARIOS)
        _interval(o, "no_conflict_share", self.no_conflict_share, 0.0, 1.0)
        _positive(o, "max_gap", self.max_gap, "s")
        _positive(o, "no_conflict_min_gap", self.no_conflict_min_gap, "s")
        if self.no_conflict_min_gap <= self.max_gap:
            raise ValueError(
                f"{o}.no_conflict_min_gap must be > max_gap ({self.max_gap} s); "
                f"got {self.no_conflict_min_gap!r}"
            )
        _nonneg(o, "no_conflict_gap_spread", self.no_conflict_gap_spread, "s")
        _range(o, "crossing_angle_range", self.crossing_angle_range, "rad", 0.0, strict_lo=True)
        if self.crossing_angle_range[1] >= math.pi:
            raise ValueError(
                f"{o}.crossing_angle_range must lie within (0, pi) rad; "
                f"got {self.crossing_angle_range!r}"
            )
        _positive(o, "robot_speed", self.robot_speed, "m/s")
        _range(o, "robot_distance_range", self.robot_distance_range, "m", 0.0, strict_lo=True)
        _range(o, "ped_distance_range", self.ped_distance_range, "m", 0.0, strict_lo=True)
        _range(o, "goal_beyond_range", self.goal_beyond_range, "m", 0.0)
        _nonneg(o, "crossing_offset", self.crossing_offset, "m")
        _range(o, "head_on_distance_range", self.head_on_distance_range, "m", 0.0,
               strict_lo=True)
        _positive(o, "random_min_distance", self.random_min_distance, "m")
        _nonneg(o, "wall_clearance", self.wall_clearance, "m")
        _integer(o, "max_attempts", self.max_attempts, 1)


def check_compatible(world: WorldConfig, robot: RobotConfig, pedestrian: PedestrianConfig,
                     sensor: SensorConfig, scenario: ScenarioConfig) -> None:
    """Cross-config checks; raises ``ValueError`` naming the offending field.

    Feasibility of the scenario on the floor (e.g. a floor too small for the distance
    ranges) is checked separately by :class:`World` with a dry-run draw.
    """
    for cfg, cls in ((world, WorldConfig), (robot, RobotConfig), (pedestrian, PedestrianConfig),
                     (sensor, SensorConfig), (scenario, ScenarioConfig)):
        if not isinstance(cfg, cls):
            raise ValueError(f"expected a {cls.__name__}; got {type(cfg).__name__}")
    if scenario.robot_speed > robot.max_v:
        raise ValueError(
            f"ScenarioConfig.robot_speed must be <= RobotConfig.max_v ({robot.max_v} m/s); "
            f"got {scenario.robot_speed!r}"
        )
    check_scenario_name(scenario.name, world, pedestrian)


def check_scenario_name(name: str, world: WorldConfig, pedestrian: PedestrianConfig) -> None:
    """Is scenario ``name`` known and usable with this map and pedestrian?"""
    if name not in SCENARIOS:
        raise ValueError(f"scenario must be one of {SCENARIOS}; got {name!r}")
    if name in ("crossing", "head_on", "paper") and pedestrian.speed_range[0] <= 0.0:
        raise ValueError(
            f"PedestrianConfig.speed_range must have a low end > 0 m/s for the {name!r} "
            f"scenario (the pedestrian has to reach the crossing); "
            f"got {pedestrian.speed_range!r}"
        )
    if name == "paper" and world.map == "corridor":
        raise ValueError(
            "scenario 'paper' needs WorldConfig.map 'open' or 'none': the paper's "
            "human start (4, 10) lies inside the corridor map's walls"
        )
