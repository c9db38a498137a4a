"""Episode generators: where the robot and the pedestrian start, where they go, how fast.

Pure Python (``math``) plus the ``np.random.Generator`` passed in; no physics, no global
RNG. Every generator returns a :class:`ScenarioSpec`. Timing convention: the pedestrian
walks at its constant preferred speed from the start; the robot starts at rest, speeds up
at ``RobotConfig.max_wheel_accel`` to the nominal ``ScenarioConfig.robot_speed`` and
cruises (:func:`robot_arrival_time`). The *arrival-time gap* at the crossing is
``t_R - t_H`` (s): positive means the pedestrian gets there first.

Scenarios
---------
``"crossing"`` (default)
    A crossing point near the floor centre (+-``crossing_offset``), a random robot
    heading, a crossing angle ``|phi_H - phi_R|`` uniform in ``crossing_angle_range``
    (45-135 deg) with a random sign (mirrored encounters), the robot
    ``robot_distance_range`` before the crossing and each goal ``goal_beyond_range``
    past it. With probability ``1 - no_conflict_share`` the episode is a *conflict*: the
    arrival gap is uniform in ``[-max_gap, max_gap]`` and the pedestrian's start distance
    follows from it (``d_H = v_H t_H``, within ``ped_distance_range``). Otherwise the gap
    magnitude is drawn from ``[no_conflict_min_gap, + no_conflict_gap_spread]``; a
    pedestrian whose ``t_H`` comes out negative starts already past the crossing and walks
    away from it (paths that no longer cross ahead). The class (conflict or not) is drawn
    once per episode, before rejection sampling, so the no-conflict share is exact in
    expectation; likewise a conflict's gap is kept while the rest is redrawn, so it is
    uniform (the geometry adapts: robot-first gaps come with slower pedestrians and a
    robot starting nearer the crossing).
    On the default floor, no-conflict episodes are a pedestrian passing >= 4 s ahead or
    one already past the crossing; "robot first by >= 4 s" would need the pedestrian
    >= 7.5 m out and rarely fits. On the ``"corridor"`` map the agents walk along the axes
    (crossing angle +-90 deg) with lateral lane offsets up to ``crossing_offset``.
``"paper"``
    The paper's geometry (Sec. 6): robot at (2, 0) heading 1.78 rad, human at (4, 10)
    heading 3.69 rad; the paths cross at (0.350, 7.770), 7.94 m ahead of the robot and
    4.28 m ahead of the human. Goals are 3 m past the crossing along each heading; only
    the walking speed is random. With the default speeds the human arrives 4.2-5.6 s
    before the robot (which needs 8.4 s from rest at 1 m/s), so ``conflict`` is False
    with the default ``max_gap``: computed honestly, not forced.
``"head_on"``
    Facing each other on one line (random direction; along a corridor axis on the
    corridor map), ``head_on_distance_range`` apart; each agent's goal is the other's
    start. ``crossing`` is where they would meet, the gap is 0 and ``conflict`` True.
``"random"``
    Starts and goals uniform on the free floor (starts >= 1 m apart, each goal
    >= ``random_min_distance`` from its start, straight paths clear of walls), robot
    heading uniform. Crossing/gap are those of the straight start-to-goal segments.
``"circle_crossing"`` and ``"square_crossing"``
    The two crowd layouts of CrowdNav (Chen et al., "Crowd-robot interaction:
    crowd-aware robot navigation with attention-based deep reinforcement learning",
    ICRA 2019), for any number of pedestrians (:func:`sample_crowd_layout`; a lone
    ``World`` gets the first pedestrian). In both the robot starts at rest at the bottom
    of a circle of radius ``circle_radius`` around the floor centre, facing its goal at
    the top. *Circle*: a pedestrian starts on the circle at a uniform angle, each
    coordinate moved by up to ``+-circle_jitter``, and walks to the point opposite its
    start, so every path runs through the centre. *Square*: in a square of side
    ``square_side`` around the centre, a pedestrian starts uniformly in its left or right
    half (even odds) and walks to a uniform point of the other half. Every pedestrian's
    speed is uniform in ``speed_range``. A draw is rejected and repeated when its path is
    not on the free floor (so on the corridor map only the arms are used), when its start
    is closer than the robot-pedestrian start distance to the robot's start or its goal
    to the robot's goal, or when its start (goal) is closer than two radii plus
    :data:`MIN_START_GAP` to another pedestrian's start (goal). Crossing, arrival gap
    and conflict are those of the straight segments, as for ``"random"``; in the circle
    the paths cross at the centre unless parallel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import check_integer, show
from .config import (
    CROWD_SCENARIOS,
    SCENARIOS,
    PedestrianConfig,
    RobotConfig,
    ScenarioConfig,
)
from .maps import FloorMap

#: The paper's poses (Sec. 6): robot (x, y, phi), human (x, y, phi).
PAPER_ROBOT = (2.0, 0.0, 1.78)
PAPER_HUMAN = (4.0, 10.0, 3.69)
#: How far past the crossing the paper scenario's goals lie (m).
PAPER_GOAL_BEYOND = 3.0
#: Minimum body-to-body gap between the two start positions (m).
MIN_START_GAP = 1.0
#: Geometry draws per drawn conflict gap before the gap itself is redrawn.
_GAP_TRIES = 64

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class ScenarioSpec:
    """One drawn episode (all plain floats; m, rad, s).

    Attributes
    ----------
    name : str
        Scenario name.
    robot_start : (x, y, theta)
        Robot start pose; it starts at rest.
    robot_goal : (x, y)
    ped_start : (x, y)
        Pedestrian start; it starts walking towards ``ped_goal`` at ``ped_speed``.
    ped_goal : (x, y)
    ped_speed : float
        Preferred walking speed of this episode (m/s).
    arrival_gap : float
        ``t_R - t_H`` at the crossing of the straight paths (s), > 0 when the pedestrian
        is first; ``math.inf`` when the paths do not cross ahead of both, ``-math.inf``
        when they do but the pedestrian stands still (speed 0).
    conflict : bool
        The paths cross ahead of both and ``|arrival_gap| <= ScenarioConfig.max_gap``.
    crossing : (x, y) or None
        Where the straight paths cross ahead of both agents (for ``"head_on"``: where
        they would meet); None if they do not.
    """

    name: str
    robot_start: tuple[float, float, float]
    robot_goal: tuple[float, float]
    ped_start: tuple[float, float]
    ped_goal: tuple[float, float]
    ped_speed: float
    arrival_gap: float
    conflict: bool
    crossing: tuple[float, float] | None


# --------------------------------------------------------------------------------------
# timing and geometry helpers (scalar, math only)
# --------------------------------------------------------------------------------------


def robot_arrival_time(distance: float, speed: float, accel: float) -> float:
    """Time (s) to cover ``distance`` (m) from rest, accelerating at ``accel`` (m/s^2) up
    to ``speed`` (m/s) and cruising: ``d / v + v / (2 a)`` once cruising is reached."""
    d_acc = speed * speed / (2.0 * accel)
    if distance >= d_acc:
        return distance / speed + speed / (2.0 * accel)
    return math.sqrt(2.0 * max(distance, 0.0) / accel)


def robot_distance_at(t: float, speed: float, accel: float) -> float:
    """Distance (m) covered after ``t`` s under the profile of :func:`robot_arrival_time`."""
    t_acc = speed / accel
    if t >= t_acc:
        return speed * (t - 0.5 * t_acc)
    return 0.5 * accel * t * t


def ray_crossing(x0: float, y0: float, phi0: float, x1: float, y1: float, phi1: float,
                 tol: float = 1e-9):
    """Crossing of the lines ``p0 + s0 u(phi0)`` and ``p1 + s1 u(phi1)``.

    Returns ``(xc, yc, s0, s1)`` with the signed distances along each line (m), or None
    for parallel lines. Same cross-product form as :mod:`hrnav_env.core.geometry`.
    """
    c0, s0_ = math.cos(phi0), math.sin(phi0)
    c1, s1_ = math.cos(phi1), math.sin(phi1)
    den = c0 * s1_ - s0_ * c1
    if abs(den) < tol:
        return None
    dx, dy = x1 - x0, y1 - y0
    a = (dx * s1_ - dy * c1) / den
    b = (dx * s0_ - dy * c0) / den
    return (x0 + a * c0, y0 + a * s0_, a, b)


def wrap_angle(a: float) -> float:
    """``a`` wrapped to [-pi, pi] (rad)."""
    return math.remainder(a, _TWO_PI)


def _lerp(rng_pair, u: float) -> float:
    lo, hi = rng_pair
    return lo + (hi - lo) * u


# --------------------------------------------------------------------------------------
# generators
# --------------------------------------------------------------------------------------


class _Ctx:
    """Everything a generator needs, unpacked once per call."""

    def __init__(self, sc: ScenarioConfig, rc: RobotConfig, pc: PedestrianConfig,
                 fm: FloorMap):
        self.sc, self.rc, self.pc, self.fm = sc, rc, pc, fm
        extra = sc.wall_clearance + (fm.wall_radius if fm.kind != "none" else 0.0)
        self.m_r = rc.radius + extra  # clearance of a robot centre from walls (m)
        self.m_h = pc.radius + extra
        self.v_r = float(sc.robot_speed)
        self.a_r = float(rc.max_wheel_accel)
        self.min_start = rc.radius + pc.radius + MIN_START_GAP

    def t_robot(self, d: float) -> float:
        return robot_arrival_time(d, self.v_r, self.a_r)

    def paths_free(self, rs, rg, hs, hg) -> bool:
        fm = self.fm
        if not fm.segment_free(rs[0], rs[1], rg[0], rg[1], self.m_r):
            return False
        if not fm.segment_free(hs[0], hs[1], hg[0], hg[1], self.m_h):
            return False
        return math.hypot(rs[0] - hs[0], rs[1] - hs[1]) >= self.min_start

    def give_up(self, name: str):
        return RuntimeError(
            f"scenario {name!r}: no valid episode in {self.sc.max_attempts} attempts; the "
            f"floor ({2 * self.fm.half} m, map {self.fm.kind!r}) is too small for the "
            f"ScenarioConfig distance ranges"
        )


def _lane_limit(ctx: _Ctx, radius: float) -> float:
    """Largest lateral lane offset (m) keeping a body of ``radius`` off corridor walls."""
    return max(0.0, min(ctx.sc.crossing_offset,
                        ctx.fm.half_width - radius - ctx.sc.wall_clearance
                        - ctx.fm.wall_radius))


def _crossing(rng: np.random.Generator, ctx: _Ctx) -> ScenarioSpec:
    sc, fm = ctx.sc, ctx.fm
    # the class is drawn once, outside the rejection loop, so the share is not biased
    # towards whichever class fits the floor more easily
    conflict = bool(rng.random() >= sc.no_conflict_share)
    corridor = fm.kind == "corridor"
    u_gap = 0.0
    for attempt in range(sc.max_attempts):
        if attempt % _GAP_TRIES == 0:
            # a conflict's gap is kept over several geometry draws, so the gap stays
            # uniform on [-max_gap, max_gap] although long pedestrian walks (robot
            # first) fit the floor less often than short ones
            u_gap = float(rng.random())
        u = rng.random(11).tolist()
        v_h = _lerp(ctx.pc.speed_range, u[0])
        if corridor:
            th_r = wrap_angle(int(u[1] * 4.0) % 4 * (0.5 * math.pi))
            alpha = 0.5 * math.pi if u[5] < 0.5 else -0.5 * math.pi
            th_h = wrap_angle(th_r + alpha)
            l_r = _lane_limit(ctx, ctx.rc.radius) * (2.0 * u[3] - 1.0)
            l_h = _lane_limit(ctx, ctx.pc.radius) * (2.0 * u[4] - 1.0)
            # lanes are offsets along each path's left normal; perpendicular paths cross
            # at centre + l_r n_R + l_h n_H
            xc = fm.cx - l_r * math.sin(th_r) - l_h * math.sin(th_h)
            yc = fm.cy + l_r * math.cos(th_r) + l_h * math.cos(th_h)
        else:
            th_r = wrap_angle(-math.pi + _TWO_PI * u[1])
            alpha = _lerp(sc.crossing_angle_range, u[2])
            if u[5] < 0.5:
                alpha = -alpha
            th_h = wrap_angle(th_r + alpha)
            xc = fm.cx + sc.crossing_offset * (2.0 * u[3] - 1.0)
            yc = fm.cy + sc.crossing_offset * (2.0 * u[4] - 1.0)
        d_r = _lerp(sc.robot_distance_range, u[6])
        t_r = ctx.t_robot(d_r)
        if conflict:
            gap = sc.max_gap * (2.0 * u_gap - 1.0)
            d_h = v_h * (t_r - gap)
            lo, hi = sc.ped_distance_range
            if not lo <= d_h <= hi:
                continue
        else:
            mag = sc.no_conflict_min_gap + sc.no_conflict_gap_spread * u[7]
            gap = mag if u[8] < 0.5 else -mag
            # d_h < 0: the pedestrian passed the crossing -t_H s ago and walks away from it
            d_h = v_h * (t_r - gap)
            if d_h > sc.ped_distance_range[1]:
                continue
        cr, sr = math.cos(th_r), math.sin(th_r)
        ch, sh = math.cos(th_h), math.sin(th_h)
        g_r = _lerp(sc.goal_beyond_range, u[9])
        g_h = _lerp(sc.goal_beyond_range, u[10])
        rs = (xc - d_r * cr, yc - d_r * sr)
        rg = (xc + g_r * cr, yc + g_r * sr)
        hs = (xc - d_h * ch, yc - d_h * sh)
        walk = max(d_h, 0.0) + g_h  # walk length; past-the-crossing starters still walk g_h
        hg = (hs[0] + walk * ch, hs[1] + walk * sh)
        if not ctx.paths_free(rs, rg, hs, hg):
            continue
        ahead = d_h >= 0.0
        return ScenarioSpec(
            name="crossing",
            robot_start=(rs[0], rs[1], th_r),
            robot_goal=rg,
            ped_start=hs,
            ped_goal=hg,
            ped_speed=v_h,
            arrival_gap=gap if ahead else math.inf,
            conflict=conflict,
            crossing=(xc, yc) if ahead else None,
        )
    raise ctx.give_up("crossing")


def _paper(rng: np.random.Generator, ctx: _Ctx) -> ScenarioSpec:
    v_h = _lerp(ctx.pc.speed_range, float(rng.random()))
    xr, yr, pr = PAPER_ROBOT
    xh, yh, ph = PAPER_HUMAN
    xc, yc, s_r, s_h = ray_crossing(xr, yr, pr, xh, yh, ph)
    g = PAPER_GOAL_BEYOND
    rg = (xc + g * math.cos(pr), yc + g * math.sin(pr))
    hg = (xc + g * math.cos(ph), yc + g * math.sin(ph))
    if not ctx.paths_free((xr, yr), rg, (xh, yh), hg):
        raise ValueError(
            "scenario 'paper' does not fit this floor: the paper's poses and goals "
            f"(robot (2, 0) -> ({rg[0]:.2f}, {rg[1]:.2f}), human (4, 10) -> "
            f"({hg[0]:.2f}, {hg[1]:.2f})) must lie inside WorldConfig.floor_size / "
            "floor_center with the walls' clearance"
        )
    gap = ctx.t_robot(s_r) - s_h / v_h
    return ScenarioSpec(
        name="paper",
        robot_start=(xr, yr, pr),
        robot_goal=rg,
        ped_start=(xh, yh),
        ped_goal=hg,
        ped_speed=v_h,
        arrival_gap=gap,
        conflict=abs(gap) <= ctx.sc.max_gap,
        crossing=(xc, yc),
    )


def _head_on(rng: np.random.Generator, ctx: _Ctx) -> ScenarioSpec:
    sc, fm = ctx.sc, ctx.fm
    corridor = fm.kind == "corridor"
    v, a = ctx.v_r, ctx.a_r
    for _ in range(sc.max_attempts):
        u = rng.random(5).tolist()
        v_h = _lerp(ctx.pc.speed_range, u[0])
        dist = _lerp(sc.head_on_distance_range, u[1])
        if corridor:
            th = wrap_angle(int(u[2] * 4.0) % 4 * (0.5 * math.pi))
            c, s = math.cos(th), math.sin(th)
            lane = min(_lane_limit(ctx, ctx.rc.radius), _lane_limit(ctx, ctx.pc.radius))
            lat = lane * (2.0 * u[3] - 1.0)
            along = sc.crossing_offset * (2.0 * u[4] - 1.0)
            mx, my = fm.cx + along * c - lat * s, fm.cy + along * s + lat * c
        else:
            th = wrap_angle(-math.pi + _TWO_PI * u[2])
            c, s = math.cos(th), math.sin(th)
            mx = fm.cx + sc.crossing_offset * (2.0 * u[3] - 1.0)
            my = fm.cy + sc.crossing_offset * (2.0 * u[4] - 1.0)
        rs = (mx - 0.5 * dist * c, my - 0.5 * dist * s)
        hs = (mx + 0.5 * dist * c, my + 0.5 * dist * s)
        if not ctx.paths_free(rs, hs, hs, rs):
            continue
        # meeting time: robot_distance_at(t) + v_h t = dist (monotone; closed form per phase)
        t = (-v_h + math.sqrt(v_h * v_h + 2.0 * a * dist)) / a
        if t > v / a:
            t = (dist + v * v / (2.0 * a)) / (v + v_h)
        s_r = robot_distance_at(t, v, a)
        return ScenarioSpec(
            name="head_on",
            robot_start=(rs[0], rs[1], th),
            robot_goal=hs,
            ped_start=hs,
            ped_goal=rs,
            ped_speed=v_h,
            arrival_gap=0.0,
            conflict=True,
            crossing=(rs[0] + s_r * c, rs[1] + s_r * s),
        )
    raise ctx.give_up("head_on")


def _free_point(rng: np.random.Generator, ctx: _Ctx, margin: float):
    """A point uniform on the free floor for a body of clearance ``margin`` (m)."""
    fm = ctx.fm
    span = 2.0 * max(fm.half - margin, 0.0)
    x0, y0 = fm.cx - 0.5 * span, fm.cy - 0.5 * span
    for _ in range(ctx.sc.max_attempts):
        u, w = rng.random(2).tolist()
        x, y = x0 + span * u, y0 + span * w
        if fm.is_free(x, y, margin):
            return (x, y)
    raise ctx.give_up("random")


def _random(rng: np.random.Generator, ctx: _Ctx) -> ScenarioSpec:
    sc = ctx.sc
    md = sc.random_min_distance
    for _ in range(sc.max_attempts):
        # each point is drawn on the free floor (a plus covers ~40% of its square), then
        # the pair is rejected as a whole if a path cuts a wall or is too short
        rs, rg = _free_point(rng, ctx, ctx.m_r), _free_point(rng, ctx, ctx.m_r)
        hs, hg = _free_point(rng, ctx, ctx.m_h), _free_point(rng, ctx, ctx.m_h)
        th_u, v_u = rng.random(2).tolist()
        if (math.hypot(rg[0] - rs[0], rg[1] - rs[1]) < md
                or math.hypot(hg[0] - hs[0], hg[1] - hs[1]) < md):
            continue
        if not ctx.paths_free(rs, rg, hs, hg):
            continue
        th_r = wrap_angle(-math.pi + _TWO_PI * th_u)
        v_h = _lerp(ctx.pc.speed_range, v_u)
        return _segment_spec(ctx, "random", (rs[0], rs[1], th_r), rg, hs, hg, v_h)
    raise ctx.give_up("random")


def _segment_spec(ctx: _Ctx, name: str, robot_start, rg, hs, hg, v_h: float) -> ScenarioSpec:
    """The spec of two straight start-to-goal walks, with the crossing, arrival gap and
    conflict flag of the segments (not of the infinite lines): no crossing when the
    segments miss each other; a gap of -inf for a pedestrian that stands still."""
    rs = robot_start
    phi_r = math.atan2(rg[1] - rs[1], rg[0] - rs[0])
    phi_h = math.atan2(hg[1] - hs[1], hg[0] - hs[0])
    cr = ray_crossing(rs[0], rs[1], phi_r, hs[0], hs[1], phi_h)
    gap, crossing = math.inf, None
    if cr is not None:
        xc, yc, s_r, s_h = cr
        len_r = math.hypot(rg[0] - rs[0], rg[1] - rs[1])
        len_h = math.hypot(hg[0] - hs[0], hg[1] - hs[1])
        if 0.0 <= s_r <= len_r and 0.0 <= s_h <= len_h:
            crossing = (xc, yc)
            gap = (ctx.t_robot(s_r) - s_h / v_h) if v_h > 0.0 else -math.inf
    return ScenarioSpec(
        name=name,
        robot_start=robot_start,
        robot_goal=rg,
        ped_start=hs,
        ped_goal=hg,
        ped_speed=v_h,
        arrival_gap=gap,
        conflict=crossing is not None and abs(gap) <= ctx.sc.max_gap,
        crossing=crossing,
    )


# --------------------------------------------------------------------------------------
# CrowdNav layouts: K pedestrians placed together
# --------------------------------------------------------------------------------------


def _crowd_robot(ctx: _Ctx, name: str):
    """Robot start pose and goal of both CrowdNav layouts: from the bottom of the circle
    to its top, heading straight at the goal."""
    fm, r = ctx.fm, ctx.sc.circle_radius
    rs, rg = (fm.cx, fm.cy - r), (fm.cx, fm.cy + r)
    if not fm.segment_free(rs[0], rs[1], rg[0], rg[1], ctx.m_r):
        raise ValueError(
            f"scenario {name!r} does not fit this floor: the robot drives from "
            f"({rs[0]:g}, {rs[1]:g}) to ({rg[0]:g}, {rg[1]:g}) across the floor centre, so "
            f"ScenarioConfig.circle_radius ({r:g} m) plus the robot's radius and the wall "
            f"clearance ({ctx.m_r:g} m) must fit in half the floor ({fm.half:g} m) and in "
            "the map's free space")
    return (rs[0], rs[1], 0.5 * math.pi), rg


def _check_extent(ctx: _Ctx, name: str, extent: float, fields: str) -> None:
    """Pedestrian starts and goals reach ``extent`` (m) from the floor centre in x and y:
    that square (grown by the pedestrian's margin) must lie on the floor, or the draws
    would no longer be uniform over the layout."""
    if extent + ctx.m_h > ctx.fm.half:
        raise ValueError(
            f"scenario {name!r} does not fit this floor: {fields} put pedestrians up to "
            f"{extent:g} m from the floor centre, and with the pedestrian's radius and the "
            f"wall clearance ({ctx.m_h:g} m) that must be <= half the floor "
            f"({ctx.fm.half:g} m); got {extent + ctx.m_h:g} m")


def _circle_draw(rng: np.random.Generator, ctx: _Ctx):
    fm, sc = ctx.fm, ctx.sc
    r, jit = sc.circle_radius, sc.circle_jitter
    u = rng.random(4).tolist()
    a = _TWO_PI * u[0]
    hs = (fm.cx + r * math.cos(a) + jit * (2.0 * u[1] - 1.0),
          fm.cy + r * math.sin(a) + jit * (2.0 * u[2] - 1.0))
    # the point opposite the (jittered) start: every path runs through the centre
    hg = (fm.cx - (hs[0] - fm.cx), fm.cy - (hs[1] - fm.cy))
    return hs, hg, _lerp(ctx.pc.speed_range, u[3])


def _square_draw(rng: np.random.Generator, ctx: _Ctx):
    fm = ctx.fm
    h = 0.5 * ctx.sc.square_side
    u = rng.random(6).tolist()
    side = 1.0 if u[0] < 0.5 else -1.0  # start in the right or the left half
    hs = (fm.cx + side * h * u[1], fm.cy + h * (2.0 * u[2] - 1.0))
    hg = (fm.cx - side * h * u[3], fm.cy + h * (2.0 * u[4] - 1.0))
    return hs, hg, _lerp(ctx.pc.speed_range, u[5])


#: name -> (one pedestrian's draw, how far from the centre its points reach, the fields)
_LAYOUTS = {
    "circle_crossing": (_circle_draw, lambda sc: sc.circle_radius + sc.circle_jitter,
                        "ScenarioConfig.circle_radius + circle_jitter"),
    "square_crossing": (_square_draw, lambda sc: 0.5 * sc.square_side,
                        "ScenarioConfig.square_side / 2"),
}


def _layout(rng: np.random.Generator, ctx: _Ctx, name: str, k: int
            ) -> tuple[ScenarioSpec, ...]:
    """``k`` pedestrians of a CrowdNav layout around one robot, drawn one after the other
    (so the first ``j`` of a draw of ``k`` are the draw of ``j``), each by rejection."""
    draw, extent, fields = _LAYOUTS[name]
    _check_extent(ctx, name, extent(ctx.sc), fields)
    robot_start, rg = _crowd_robot(ctx, name)
    rs = robot_start[:2]
    fm, m_h = ctx.fm, ctx.m_h
    ped_gap = 2.0 * ctx.pc.radius + ctx.sc.crowd_spacing
    specs: list[ScenarioSpec] = []
    for j in range(k):
        for _ in range(ctx.sc.max_attempts):
            hs, hg, v_h = draw(rng, ctx)
            if not fm.segment_free(hs[0], hs[1], hg[0], hg[1], m_h):
                continue
            # No pedestrian starts or stops within min_start of the robot's start or goal.
            # CrowdNav rejects a human starting near the robot's position or its goal; on
            # the circle (antipodal walks) that also keeps human goals off the robot's
            # start. Checking only start-start and goal-goal (the same pair twice on the
            # circle) let a pedestrian walk onto a robot waiting at its start: "wait 10 s,
            # then drive" collided in 30 % of episodes, 0 % with this rule.
            if (min(math.dist(hs, rs), math.dist(hs, rg), math.dist(hg, rs),
                    math.dist(hg, rg)) < ctx.min_start
                    or any(math.dist(hs, o.ped_start) < ped_gap
                           or math.dist(hg, o.ped_goal) < ped_gap for o in specs)):
                continue
            specs.append(_segment_spec(ctx, name, robot_start, rg, hs, hg, v_h))
            break
        else:
            raise RuntimeError(
                f"scenario {name!r}: no place for pedestrian {j} of {k} in "
                f"{ctx.sc.max_attempts} attempts on this floor (map {fm.kind!r}); use fewer "
                "pedestrians, a larger layout or a larger floor")
    return tuple(specs)


def _circle_crossing(rng: np.random.Generator, ctx: _Ctx) -> ScenarioSpec:
    return _layout(rng, ctx, "circle_crossing", 1)[0]


def _square_crossing(rng: np.random.Generator, ctx: _Ctx) -> ScenarioSpec:
    return _layout(rng, ctx, "square_crossing", 1)[0]


_GENERATORS = {"crossing": _crossing, "paper": _paper, "head_on": _head_on,
               "random": _random, "circle_crossing": _circle_crossing,
               "square_crossing": _square_crossing}
assert set(_GENERATORS) == set(SCENARIOS)
assert set(_LAYOUTS) == set(CROWD_SCENARIOS)


def _check_rng(rng) -> None:
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator; got {type(rng).__name__}")


def sample_scenario(rng: np.random.Generator, name: str, scenario: ScenarioConfig,
                    robot: RobotConfig, pedestrian: PedestrianConfig,
                    floor: FloorMap) -> ScenarioSpec:
    """Draw one episode of scenario ``name`` using only ``rng``.

    Raises ``ValueError`` for an unknown name (or the paper and CrowdNav scenarios on a
    floor they do not fit) and ``RuntimeError`` if rejection sampling finds no valid
    episode. A CrowdNav layout gives its first pedestrian (that of
    :func:`sample_crowd_layout` with ``k = 1``).
    """
    gen = _GENERATORS.get(name)
    if gen is None:
        raise ValueError(f"scenario must be one of {SCENARIOS}; got {name!r}")
    _check_rng(rng)
    return gen(rng, _Ctx(scenario, robot, pedestrian, floor))


def sample_crowd_layout(rng: np.random.Generator, name: str, k: int, scenario: ScenarioConfig,
                        robot: RobotConfig, pedestrian: PedestrianConfig,
                        floor: FloorMap) -> tuple[ScenarioSpec, ...]:
    """``k`` pedestrians of the CrowdNav layout ``name`` (one of :data:`CROWD_SCENARIOS`)
    around one robot, using only ``rng``; one :class:`ScenarioSpec` per pedestrian, all
    with the same robot start and goal. ``k = 1`` gives ``(sample_scenario(...),)``.

    Raises ``ValueError`` for another name, ``k < 1`` or a layout that does not fit the
    floor, and ``RuntimeError`` when a pedestrian finds no place.
    """
    if name not in CROWD_SCENARIOS:
        raise ValueError(f"name must be one of {CROWD_SCENARIOS}; got {show(name)}")
    k = check_integer(k, "k", 1)
    _check_rng(rng)
    return _layout(rng, _Ctx(scenario, robot, pedestrian, floor), name, k)
