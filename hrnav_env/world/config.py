"""Typed, validated configuration of the simulated world (layer 2).

Five frozen dataclasses describe the world; the environment nests them in its own config.
Every field has a documented default, unit and range (physically meaningful bounds, so
that no accepted value overflows or degenerates deep inside the simulation). Construction
validates (``__post_init__`` calls :meth:`validate`), so a bad value fails immediately
with a ``ValueError`` that names the field and the range (``"RobotConfig.radius must be a
finite real number in [0.01, 5] (m); got -1.0"``); numbers follow the rule of
:mod:`hrnav_env._validate` (bools and strings are not numbers). ``dataclasses.replace``
re-validates too.

Checks that involve two configs at once (the scenario's nominal robot speed against the
robot's limits, a physics step short enough for the bodies' speeds, a walking speed of 0
with a scenario that needs the pedestrian to arrive, the paper scenario on the corridor
map, ...) live in :func:`check_compatible`, which
:class:`~hrnav_env.world.World` calls on construction.

Angles are in rad, counter-clockwise from the x axis; lengths in m; times in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._validate import check_integer, check_real, show

#: Map layouts: a walled square floor, two corridors crossing in a plus, no walls at all.
MAPS = ("open", "corridor", "none")
#: Pedestrian behaviours.
BEHAVIOURS = ("ou_walker", "social_force", "orca")
#: Scenario generators (see :mod:`hrnav_env.world.scenarios`).
SCENARIOS = ("crossing", "paper", "head_on", "random", "circle_crossing", "square_crossing")
#: The scenarios that place a whole crowd themselves (CrowdNav layouts); the others draw
#: one pedestrian and :func:`hrnav_env.world.batch.sample_crowd` adds more around it.
CROWD_SCENARIOS = ("circle_crossing", "square_crossing")


# --------------------------------------------------------------------------------------
# small validators: each raises ValueError("<Class>.<field> must ...; got ...") with the
# rule of hrnav_env._validate (one rule for every config section and wrapper)
# --------------------------------------------------------------------------------------

#: Upper end of every heading-noise std (rad): beyond pi a wrapped Gaussian angle is
#: indistinguishable from a uniform one, so larger values say nothing more.
MAX_ANGLE_STD = math.pi
#: Upper end of every speed (m/s): a fast runner; also keeps one physics step short.
MAX_SPEED = 10.0
#: Upper end of every length on the floor (m): floor sides, distances, offsets.
MAX_LENGTH = 1000.0
#: Largest coordinate of the floor centre (m): pymunk's doubles keep sub-micron
#: resolution there.
MAX_COORD = 1.0e4
#: Largest share of the contact distance (sum of the radii, or body radius plus wall
#: half-thickness) that a body may move in one physics step; see :func:`check_step_motion`.
MAX_STEP_FRACTION = 0.5


def _real(owner: str, name: str, value, lo: float, hi: float, unit: str = "", *,
          lo_open: bool = False, hi_open: bool = False) -> float:
    return check_real(value, f"{owner}.{name}", lo, hi, lo_open=lo_open, hi_open=hi_open,
                      unit=unit)


def _positive(owner: str, name: str, value, hi: float, unit: str = "") -> float:
    """A real number in ``(0, hi]``."""
    return _real(owner, name, value, 0.0, hi, unit, lo_open=True)


def _nonneg(owner: str, name: str, value, hi: float, unit: str = "") -> float:
    """A real number in ``[0, hi]``."""
    return _real(owner, name, value, 0.0, hi, unit)


def _range(owner: str, name: str, value, hi: float, unit: str = "", lo_min: float = 0.0,
           strict_lo: bool = False, strict_hi: bool = False) -> None:
    """A ``(low, high)`` pair with ``lo_min <= low <= high <= hi`` (``<`` at the outer ends
    if ``strict_lo`` / ``strict_hi``)."""
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise ValueError(f"{owner}.{name} must be a (low, high) pair{_u(unit)}; "
                         f"got {show(value)}")
    lo = _real(owner, f"{name}[0]", value[0], lo_min, hi, unit, lo_open=strict_lo,
               hi_open=strict_hi)
    hi_v = _real(owner, f"{name}[1]", value[1], lo_min, hi, unit, lo_open=strict_lo,
                 hi_open=strict_hi)
    if hi_v < lo:
        raise ValueError(f"{owner}.{name} must have low <= high{_u(unit)}; got {value!r}")


def _u(unit: str) -> str:
    return f" ({unit})" if unit else ""


def _choice(owner: str, name: str, value, allowed: tuple[str, ...]) -> None:
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{owner}.{name} must be one of {allowed}; got {show(value)}")


def _integer(owner: str, name: str, value, lo: int, hi: int) -> None:
    check_integer(value, f"{owner}.{name}", lo, hi)


# --------------------------------------------------------------------------------------
# configs
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WorldConfig:
    """Physics and floor layout.

    Every numeric field states its range ("in [a, b]"; a round bracket excludes that end);
    a value outside it, a non-number or a bool raises ``ValueError`` naming the field and
    the range.

    Attributes
    ----------
    dt : float
        Physics time step (s), in [1e-4, 1]; 0.04 s is the paper's time step. With the
        bodies' speeds it must also keep every contact resolvable: no body may move more
        than :data:`MAX_STEP_FRACTION` of a contact distance in one step (see
        :func:`check_step_motion`; with the default bodies dt <= 0.111 s).
    substeps : int
        Physics steps per control period (per :meth:`World.step`), in [1, 100]. Default 3,
        i.e. a control period of 0.12 s: a walking pedestrian moves 12-18 cm and the robot at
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
        Side of the square floor (m), in [1, 1000]. Default 14 m.
    floor_center : (float, float)
        Centre of the floor (m), each coordinate in [-1e4, 1e4]. Default (1, 5) so that
        the paper's geometry (robot at (2, 0), human at (4, 10), crossing at (0.35, 7.77))
        lies inside the default floor with >= 2 m to every wall; all other scenarios are
        placed around this centre.
    corridor_width : float
        Free width of each corridor of the ``"corridor"`` map (m), in [0.1, 1000] and
        < ``floor_size``.
    wall_radius : float
        Half-thickness of the wall segments (m), in [0.001, 1].
    contact_slop : float
        Overlap left in place while two shapes are pressed together (m), in [0, 0.05]
        (small against any body); deeper overlap is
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
        _real(o, "dt", self.dt, 1e-4, 1.0, "s")
        _integer(o, "substeps", self.substeps, 1, 100)
        _choice(o, "map", self.map, MAPS)
        _real(o, "floor_size", self.floor_size, 1.0, MAX_LENGTH, "m")
        c = self.floor_center
        if not isinstance(c, (tuple, list)) or len(c) != 2:
            raise ValueError(f"{o}.floor_center must be an (x, y) pair (m); got {show(c)}")
        _real(o, "floor_center[0]", c[0], -MAX_COORD, MAX_COORD, "m")
        _real(o, "floor_center[1]", c[1], -MAX_COORD, MAX_COORD, "m")
        _real(o, "corridor_width", self.corridor_width, 0.1, MAX_LENGTH, "m")
        if self.corridor_width >= self.floor_size:
            raise ValueError(
                f"{o}.corridor_width must be < floor_size ({self.floor_size} m); "
                f"got {self.corridor_width!r}"
            )
        _real(o, "wall_radius", self.wall_radius, 1e-3, 1.0, "m")
        _nonneg(o, "contact_slop", self.contact_slop, 0.05, "m")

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

    Each numeric field states its range; a value outside raises ``ValueError`` naming
    the field.

    Attributes
    ----------
    radius : float
        Body radius (m), in [0.01, 5].
    wheel_base : float
        Distance between the wheels (m), in [0.01, 10].
    max_wheel_speed : float
        Rim-speed limit of each wheel (m/s), in (0, 10].
    max_wheel_accel : float
        Rim-acceleration limit of each wheel (m/s^2), in [0.01, 100]; also the robot's linear
        acceleration limit when both wheels accelerate together.
    max_v : float
        Forward-speed command limit (m/s), in (0, max_wheel_speed], applied
        symmetrically (reverse too).
    max_omega : float
        Turn-rate command limit (rad/s), in (0, 50].
    mass : float
        Body mass (kg), in [0.1, 1e4]; sets how hard the robot shoves the pedestrian in a
        contact.
    odom_heading_std : float
        Std of the Gaussian noise on the odometry heading ``phi_R`` (rad), in [0, pi]; the
        paper's 0.02 rad.
    odom_position_std : float
        Std of the Gaussian noise on each odometry position coordinate (m), in [0, 10];
        the paper's 0.02 m.
    goal_tolerance : float
        Distance from the goal within which the robot counts as arrived (m), in (0, 10].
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
        _real(o, "radius", self.radius, 0.01, 5.0, "m")
        _real(o, "wheel_base", self.wheel_base, 0.01, 10.0, "m")
        _positive(o, "max_wheel_speed", self.max_wheel_speed, MAX_SPEED, "m/s")
        _real(o, "max_wheel_accel", self.max_wheel_accel, 0.01, 100.0, "m/s^2")
        _positive(o, "max_v", self.max_v, MAX_SPEED, "m/s")
        if self.max_v > self.max_wheel_speed:
            raise ValueError(
                f"{o}.max_v must be <= max_wheel_speed ({self.max_wheel_speed} m/s); "
                f"got {self.max_v!r}"
            )
        _positive(o, "max_omega", self.max_omega, 50.0, "rad/s")
        _real(o, "mass", self.mass, 0.1, 1e4, "kg")
        _nonneg(o, "odom_heading_std", self.odom_heading_std, MAX_ANGLE_STD, "rad")
        _nonneg(o, "odom_position_std", self.odom_position_std, 10.0, "m")
        _positive(o, "goal_tolerance", self.goal_tolerance, 10.0, "m")


@dataclass(frozen=True)
class PedestrianConfig:
    """The pedestrian: a disc walking to its goal with an Ornstein-Uhlenbeck heading.

    Each numeric field states its range; a value outside raises ``ValueError`` naming
    the field.

    Attributes
    ----------
    radius : float
        Body radius (m), in [0.01, 5].
    mass : float
        Body mass (kg), in [0.1, 1e4].
    speed_range : (float, float)
        Preferred walking speed, drawn uniformly per episode (m/s), both ends in [0, 10].
    heading_std : float
        Stationary std of the heading's deviation from the goal direction (rad), in
        [0, pi].
    heading_tau : float
        Correlation time of that deviation (s), in [1e-3, 1e4]: its autocorrelation at lag ``t`` is
        ``exp(-t / heading_tau)``.
    behaviour : str
        ``"ou_walker"``: ignores the robot. ``"social_force"``: the same walker plus a
        repulsive velocity from the robot when it is close, in front and approaching,
        which slows the pedestrian and makes it sidestep (see :mod:`hrnav_env.world.world`).
        Either behaviour also feels the other pedestrians when ``crowd_strength > 0``.
        ``"orca"``: Optimal Reciprocal Collision Avoidance (van den Berg, Guy, Lin &
        Manocha, "Reciprocal n-body collision avoidance", ISRR 2009; the RVO2 library
        through ``pyrvo``, ``pip install 'hrnav[orca]'``), CrowdNav's pedestrian model:
        the walker's velocity is the preferred one, and ORCA picks the nearest velocity
        that keeps clear of the other pedestrians of the env, the robot and the walls for
        ``orca_time_horizon``; ``crowd_strength`` and the social parameters do not
        apply to it.
    social_strength : float
        Peak repulsive speed at contact (m/s), in [0, 10]; 0 reproduces the ``ou_walker``
        exactly.
    social_range : float
        Decay length of the repulsion with the body-to-body gap (m), in [0.01, 10].
    social_sidestep : float
        Lateral (sidestep) share of the repulsion relative to its push-back part (-), in
        [0, 10].
    goal_tolerance : float
        Distance from the goal at which the pedestrian stops (m), in (0, 10].
    crowd_strength : float
        Repulsive speed between two pedestrians of one env at contact, dead ahead (m/s),
        in [0, 10]; 0 (default) switches the pedestrian-pedestrian force off. Only a world
        with several pedestrians per env uses it (:mod:`hrnav_env.world.batch.pedestrians`);
        the single :class:`~hrnav_env.world.World` has one pedestrian and ignores it.
    crowd_range : float
        Decay length of that repulsion with the body-to-body gap (m), in [0.01, 10].
    crowd_anisotropy : float
        Weight of a neighbour right behind relative to one dead ahead (-), in [0, 1]: 1
        is isotropic, 0 ignores everything behind.
    orca_time_horizon : float
        ``"orca"``: how far ahead a velocity must stay clear of the other agents (s), in
        [0.01, 100] (CrowdNav's 5).
    orca_time_horizon_obst : float
        The same for the walls (s), in [0.01, 100] (CrowdNav's 5).
    orca_neighbor_dist : float
        Agents farther than this are not considered (m, centre to centre), in [0.1, 100]
        (CrowdNav's 10).
    orca_safety : float
        Margin added to every agent's radius in ORCA's computation (m), in [0, 1]
        (CrowdNav's 0.01).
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
    crowd_strength: float = 0.0
    crowd_range: float = 0.5
    crowd_anisotropy: float = 0.5
    orca_time_horizon: float = 5.0
    orca_time_horizon_obst: float = 5.0
    orca_neighbor_dist: float = 10.0
    orca_safety: float = 0.01

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        o = "PedestrianConfig"
        _real(o, "radius", self.radius, 0.01, 5.0, "m")
        _real(o, "mass", self.mass, 0.1, 1e4, "kg")
        _range(o, "speed_range", self.speed_range, MAX_SPEED, "m/s", lo_min=0.0)
        _nonneg(o, "heading_std", self.heading_std, MAX_ANGLE_STD, "rad")
        _real(o, "heading_tau", self.heading_tau, 1e-3, 1e4, "s")
        _choice(o, "behaviour", self.behaviour, BEHAVIOURS)
        _nonneg(o, "social_strength", self.social_strength, MAX_SPEED, "m/s")
        _real(o, "social_range", self.social_range, 0.01, 10.0, "m")
        _nonneg(o, "social_sidestep", self.social_sidestep, 10.0)
        _positive(o, "goal_tolerance", self.goal_tolerance, 10.0, "m")
        _nonneg(o, "crowd_strength", self.crowd_strength, MAX_SPEED, "m/s")
        _real(o, "crowd_range", self.crowd_range, 0.01, 10.0, "m")
        _real(o, "crowd_anisotropy", self.crowd_anisotropy, 0.0, 1.0)
        _real(o, "orca_time_horizon", self.orca_time_horizon, 0.01, 100.0, "s")
        _real(o, "orca_time_horizon_obst", self.orca_time_horizon_obst, 0.01, 100.0, "s")
        _real(o, "orca_neighbor_dist", self.orca_neighbor_dist, 0.1, 100.0, "m")
        _real(o, "orca_safety", self.orca_safety, 0.0, 1.0, "m")


@dataclass(frozen=True)
class SensorConfig:
    """Noise of the robot's measurement of the pedestrian, ``(phi_H, x_H, y_H)``.

    Attributes
    ----------
    heading_std : float
        Std of the Gaussian noise on the measured walking direction (rad), in [0, pi];
        the paper's 0.02 rad.
    position_std : float
        Std of the Gaussian noise on each measured position coordinate (m), in [0, 10].
    """

    heading_std: float = 0.02
    position_std: float = 0.02

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        _nonneg("SensorConfig", "heading_std", self.heading_std, MAX_ANGLE_STD, "rad")
        _nonneg("SensorConfig", "position_std", self.position_std, 10.0, "m")


@dataclass(frozen=True)
class ScenarioConfig:
    """How episodes are drawn (see :mod:`hrnav_env.world.scenarios`).

    Each numeric field states its range; a value outside raises ``ValueError`` naming
    the field. Lengths are capped at 1000 m (the largest floor); whether they fit the
    actual floor is checked by :class:`~hrnav_env.world.World` with a dry-run draw.

    Attributes
    ----------
    name : str
        Default scenario of :meth:`World.reset`: ``"crossing"``, ``"paper"``,
        ``"head_on"``, ``"random"``, ``"circle_crossing"`` or ``"square_crossing"``.
    no_conflict_share : float
        Share of ``"crossing"`` episodes drawn without a conflict (-), in [0, 1], so that
        always yielding is not optimal.
    max_gap : float
        Conflict episodes have an arrival-time gap uniform in ``[-max_gap, max_gap]`` (s),
        in (0, 100]; also the threshold of the ``conflict`` flag of the other scenarios.
    no_conflict_min_gap : float
        No-conflict episodes have ``|gap| >= no_conflict_min_gap`` (s), in (max_gap, 1000],
        or paths that do not cross ahead of both agents.
    no_conflict_gap_spread : float
        No-conflict gaps are drawn from ``[min_gap, min_gap + spread]`` in magnitude (s);
        spread in [0, 1000].
    crossing_angle_range : (float, float)
        Range of ``|phi_H - phi_R|`` at the crossing (rad), within (0, pi); the sign is
        random (mirrored encounters). Default 45-135 deg. The corridor map always uses 90
        deg.
    robot_speed : float
        Nominal cruise speed of the robot used to time encounters (m/s), in
        (0, RobotConfig.max_v]; the robot is assumed to start from rest and accelerate at
        ``RobotConfig.max_wheel_accel``.
    robot_distance_range : (float, float)
        Robot's start distance to the crossing (m), both ends in (0, 1000].
    ped_distance_range : (float, float)
        Pedestrian's start distance to the crossing in conflict episodes (m), both ends in
        (0, 1000].
    goal_beyond_range : (float, float)
        How far past the crossing each agent's goal lies (m), both ends in [0, 1000].
    crossing_offset : float
        Crossing point drawn uniformly within +-crossing_offset of the floor centre in x
        and y (m), in [0, 1000]; on the corridor map, the lateral lane offsets instead.
    head_on_distance_range : (float, float)
        Start distance between the agents in ``"head_on"`` (m), both ends in (0, 1000].
    random_min_distance : float
        ``"random"``: minimum start-to-goal distance of each agent (m), in (0, 1000].
    wall_clearance : float
        Extra gap between a placed body and any wall, beyond its radius (m), in [0, 100].
    circle_radius : float
        Radius of the circle of ``"circle_crossing"`` around the floor centre (m), in
        (0, 1000]; the robot drives from its bottom to its top in both CrowdNav scenarios.
        Default 4 m (CrowdNav's); with the jitter, every start and goal must lie on the
        free floor (the default 14 m floor leaves 1.85 m to spare).
    circle_jitter : float
        Each coordinate of a ``"circle_crossing"`` start is moved by up to
        +-``circle_jitter`` from the circle (m), uniformly, in [0, 1000].
    square_side : float
        Side of the square of ``"square_crossing"`` around the floor centre (m), in
        (0, 1000]. Default 10 m (CrowdNav's); it must lie on the free floor.
    crowd_spacing : float
        In both CrowdNav scenarios, the smallest gap between two pedestrians' start
        bodies, and between their goals (m), in [0, 100]. Default 0.3 m: ten pedestrians
        fit on the default circle (CrowdNav keeps 0.2 m, its discomfort distance).
    max_attempts : int
        Rejection-sampling attempts before giving up with an error, in [1, 100000].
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
    circle_radius: float = 4.0
    circle_jitter: float = 0.5
    square_side: float = 10.0
    crowd_spacing: float = 0.3
    max_attempts: int = 500

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        o = "ScenarioConfig"
        _choice(o, "name", self.name, SCENARIOS)
        _real(o, "no_conflict_share", self.no_conflict_share, 0.0, 1.0)
        _positive(o, "max_gap", self.max_gap, 100.0, "s")
        _positive(o, "no_conflict_min_gap", self.no_conflict_min_gap, 1000.0, "s")
        if self.no_conflict_min_gap <= self.max_gap:
            raise ValueError(
                f"{o}.no_conflict_min_gap must be > max_gap ({self.max_gap} s); "
                f"got {self.no_conflict_min_gap!r}"
            )
        _nonneg(o, "no_conflict_gap_spread", self.no_conflict_gap_spread, 1000.0, "s")
        _range(o, "crossing_angle_range", self.crossing_angle_range, math.pi, "rad", 0.0,
               strict_lo=True, strict_hi=True)
        _positive(o, "robot_speed", self.robot_speed, MAX_SPEED, "m/s")
        _range(o, "robot_distance_range", self.robot_distance_range, MAX_LENGTH, "m", 0.0,
               strict_lo=True)
        _range(o, "ped_distance_range", self.ped_distance_range, MAX_LENGTH, "m", 0.0,
               strict_lo=True)
        _range(o, "goal_beyond_range", self.goal_beyond_range, MAX_LENGTH, "m", 0.0)
        _nonneg(o, "crossing_offset", self.crossing_offset, MAX_LENGTH, "m")
        _range(o, "head_on_distance_range", self.head_on_distance_range, MAX_LENGTH, "m", 0.0,
               strict_lo=True)
        _positive(o, "random_min_distance", self.random_min_distance, MAX_LENGTH, "m")
        _nonneg(o, "wall_clearance", self.wall_clearance, 100.0, "m")
        _positive(o, "circle_radius", self.circle_radius, MAX_LENGTH, "m")
        _nonneg(o, "circle_jitter", self.circle_jitter, MAX_LENGTH, "m")
        _positive(o, "square_side", self.square_side, MAX_LENGTH, "m")
        _nonneg(o, "crowd_spacing", self.crowd_spacing, 100.0, "m")
        _integer(o, "max_attempts", self.max_attempts, 1, 100_000)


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
    check_step_motion(world, robot, pedestrian)
    check_scenario_name(scenario.name, world, pedestrian)


def check_step_motion(world: WorldConfig, robot: RobotConfig,
                      pedestrian: PedestrianConfig) -> None:
    """Is ``world.dt`` short enough for the contact response to hold?

    The world resolves a contact in the physics step after pymunk reports it (see
    :mod:`hrnav_env.world.world`), so the first overlap is up to one step of closing
    motion. Once that overlap reaches the contact distance (body radius plus wall
    half-thickness, or the sum of both radii) a body's centre is past the other shape's
    centre line, the contact normal flips and the body is pushed *through* (with
    ``dt = 0.5`` s the robot drives out of the walled floor). So at the fastest speeds the
    bodies can have (robot: ``max_wheel_speed``; pedestrian: the top of ``speed_range``;
    closing: their sum) one step may cover at most :data:`MAX_STEP_FRACTION` of each
    contact distance. Raises ``ValueError`` naming ``WorldConfig.dt`` and its largest
    allowed value.
    """
    v_r, v_h = robot.max_wheel_speed, pedestrian.speed_range[1]
    cases = [("robot and pedestrian closing in", v_r + v_h, robot.radius + pedestrian.radius)]
    if world.map != "none":
        cases += [("the robot driving into a wall", v_r, robot.radius + world.wall_radius),
                  ("the pedestrian walking into a wall", v_h,
                   pedestrian.radius + world.wall_radius)]
    for what, speed, dist in cases:
        dt_max = MAX_STEP_FRACTION * dist / speed if speed > 0.0 else math.inf
        if world.dt > dt_max:
            raise ValueError(
                f"WorldConfig.dt must be <= {dt_max:.4g} s for these bodies and speeds: "
                f"{what} at {speed:g} m/s would move {speed * world.dt:.3g} m per physics "
                f"step, more than {MAX_STEP_FRACTION:g} x their contact distance "
                f"{dist:g} m, and could pass through; got {world.dt!r} (lower dt or the "
                f"speeds)"
            )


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
