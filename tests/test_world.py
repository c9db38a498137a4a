"""The world layer: pymunk physics, differential drive, OU pedestrian, scenarios, configs."""

import ast
import copy
import math
import pathlib
import pickle

import numpy as np
import pytest

from hrnav_env.core.geometry import crossing_point
from hrnav_env.world import (
    PAPER_HUMAN,
    PAPER_ROBOT,
    PedestrianConfig,
    RobotConfig,
    ScenarioConfig,
    ScenarioSpec,
    SensorConfig,
    World,
    WorldConfig,
    robot_arrival_time,
)

WORLD_DIR = pathlib.Path(__file__).resolve().parents[1] / "hrnav_env" / "world"


def spec(robot_start, robot_goal, ped_start, ped_goal, ped_speed=1.2):
    """A hand-made episode (no conflict bookkeeping needed for physics tests)."""
    return ScenarioSpec("custom", robot_start, robot_goal, ped_start, ped_goal, ped_speed,
                        math.inf, False, None)


def parked_ped_far(world, robot_start, robot_goal=(0.0, 0.0)):
    """Robot at ``robot_start``; the pedestrian parked at its goal far away."""
    world.reset_to(spec(robot_start, robot_goal, (500.0, 500.0), (500.0, 500.0)),
                   np.random.default_rng(0))


def state(w):
    return (w.robot_x, w.robot_y, w.robot_theta, w.robot_v, w.robot_omega, w.ped_x, w.ped_y,
            w.ped_heading, w.ped_vx, w.ped_vy, w.collided, w.hit_wall, w.time)


# ------------------------------------------------------------------------- layering


def test_world_imports_neither_gymnasium_nor_pygame():
    banned = {"gymnasium", "gym", "pygame"}
    for path in WORLD_DIR.rglob("*.py"):  # the batch/ subpackage too
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module or ""]
            else:
                continue
            assert not {n.split(".")[0] for n in names} & banned, (path.name, names)


# ------------------------------------------------------------------------- collisions


def test_driving_into_pedestrian_raises_pymunk_collision_flag():
    w = World(WorldConfig(map="none"))
    # pedestrian standing at its goal (3, 5); robot 3 m away driving straight at it
    w.reset_to(spec((0.0, 5.0, 0.0), (9.0, 5.0), (3.0, 5.0), (3.0, 5.0)),
               np.random.default_rng(0))
    flags, seps = [], []
    for _ in range(40):
        w.step(1.0, 0.0)
        flags.append(w.collided)
        seps.append(w.separation)
    first = flags.index(True)
    assert all(s > 0.0 for s in seps[:first])  # no flag before the shapes touched
    assert seps[first] <= 0.05  # ... and the flag came when they met
    assert all(flags[first:])  # pressed against the pedestrian: touching every step
    assert min(seps) > -0.05  # rigid contact: the robot does not drive through
    for _ in range(25):  # back off (wheels first decelerate from +1 m/s): flag clears
        w.step(-1.0, 0.0)
    assert not w.collided and w.separation > 0.0


def test_collision_flag_is_pymunks_not_a_distance_check():
    # same approach with the robot shape's collision type unhooked from the handler:
    # the shapes overlap but no flag is raised, so the flag is pymunk's handler
    w = World(WorldConfig(map="none"))
    w._rshape.collision_type = 0
    w.reset_to(spec((0.0, 5.0, 0.0), (9.0, 5.0), (3.0, 5.0), (3.0, 5.0)),
               np.random.default_rng(0))
    seen_overlap = False
    for _ in range(40):
        w.step(1.0, 0.0)
        seen_overlap |= w.separation < 0.0
        assert not w.collided
    assert seen_overlap


def test_walls_stop_the_robot_and_raise_wall_flag():
    w = World()  # open floor, walls at y = 12 (default floor 14 m around (1, 5))
    parked_ped_far(w, (1.0, 9.0, math.pi / 2))
    hit, ys = False, []
    for _ in range(40):
        w.step(1.0, 0.0)
        hit |= w.hit_wall
        ys.append(w.robot_y)
    assert hit and w.hit_wall
    assert max(ys) + w.robot_config.radius - 12.0 < 0.05  # at most a few cm in
    # an oblique approach slides along the wall instead of stopping
    parked_ped_far(w, (1.0, 9.0, 1.2))
    while not w.hit_wall:
        w.step(1.0, 0.0)
    x_hit = w.robot_x
    for _ in range(20):
        w.step(1.0, 0.0)
        assert w.hit_wall and abs(w.robot_y - 11.7) < 0.05
    assert w.robot_x - x_hit == pytest.approx(20 * 0.12 * math.cos(1.2), rel=0.05)
    assert w.robot_theta == pytest.approx(1.2, abs=1e-9)  # frictionless: no spin


def test_corridor_map_has_walls_where_the_plus_ends():
    w = World(WorldConfig(map="corridor"))
    cx, cy = w.world_config.floor_center
    # drive along the x corridor's centre line: free; then turn into the wall corner
    parked_ped_far(w, (cx - 5.0, cy, 0.0))
    for _ in range(30):
        w.step(1.0, 0.0)
        assert not w.hit_wall
    parked_ped_far(w, (cx + 3.0, cy, math.pi / 2))  # up from the x arm: wall at 1.5 m
    hit = False
    for _ in range(20):
        w.step(1.0, 0.0)
        hit |= w.hit_wall
    assert hit and w.robot_y - cy < 1.5 - w.robot_config.radius + 0.05


# ------------------------------------------------------------------------- robot


def test_diff_drive_follows_analytic_unicycle_arc():
    w = World(WorldConfig(map="none"))
    parked_ped_far(w, (0.0, 0.0, 0.3))
    v, om = 0.6, 0.8
    for _ in range(10):  # wheel targets 0.42 / 0.78 m/s: reached within 0.78 s
        w.step(v, om)
    assert w.robot_v == pytest.approx(v, abs=1e-12)
    assert w.robot_omega == pytest.approx(om, abs=1e-12)
    x0, y0, th0, t0 = w.robot_x, w.robot_y, w.robot_theta, w.time
    for _ in range(50):
        w.step(v, om)
    t = w.time - t0
    r = v / om
    assert w.robot_x == pytest.approx(x0 + r * (math.sin(th0 + om * t) - math.sin(th0)),
                                      abs=1e-9)
    assert w.robot_y == pytest.approx(y0 - r * (math.cos(th0 + om * t) - math.cos(th0)),
                                      abs=1e-9)
    dth = math.remainder(w.robot_theta - (th0 + om * t), 2 * math.pi)
    assert abs(dth) < 1e-9


def test_commands_are_clipped_to_command_and_wheel_limits():
    rc = RobotConfig()
    w = World(WorldConfig(map="none"))
    parked_ped_far(w, (0.0, 0.0, 0.0))
    for _ in range(30):
        w.step(5.0, 0.0)  # v clipped to max_v
    assert w.robot_wheels == pytest.approx((rc.max_v, rc.max_v))
    for _ in range(30):
        w.step(1.0, 2.0)  # wheels 1 -+ 0.45: the right one clips at max_wheel_speed
    wl, wr = w.robot_wheels
    assert wl == pytest.approx(1.0 - 2.0 * rc.wheel_base / 2)
    assert wr == pytest.approx(rc.max_wheel_speed)
    assert w.robot_v == pytest.approx(0.5 * (wl + wr))
    assert w.robot_omega == pytest.approx((wr - wl) / rc.wheel_base)
    for _ in range(30):
        w.step(0.0, -50.0)  # omega clipped to max_omega (wheels -+ 0.45, inside limits)
    assert w.robot_omega == pytest.approx(-rc.max_omega)
    for _ in range(30):
        w.step_wheels(5.0, -5.0)  # wheel mode: only the wheel limits apply
    assert w.robot_wheels == pytest.approx((rc.max_wheel_speed, -rc.max_wheel_speed))
    with pytest.raises(ValueError, match="NaN"):
        w.step(float("nan"), 0.0)


def test_wheel_acceleration_limit_per_substep():
    rc = RobotConfig()
    w = World(WorldConfig(map="none", substeps=1))
    parked_ped_far(w, (0.0, 0.0, 0.0))
    w.step(1.0, 0.0)
    assert w.robot_wheels == pytest.approx((rc.max_wheel_accel * 0.04,) * 2)
    rng = np.random.default_rng(1)
    prev = w.robot_wheels
    limit = rc.max_wheel_accel * 0.04 + 1e-12
    saturated = 0
    for _ in range(300):
        if rng.random() < 0.5:
            w.step(*rng.uniform(-3, 3, 2))
        else:
            w.step_wheels(*rng.uniform(-3, 3, 2))
        cur = w.robot_wheels
        steps = [abs(c - p) for c, p in zip(cur, prev, strict=True)]
        assert max(steps) <= limit
        saturated += max(steps) > limit - 1e-9
        prev = cur
    assert saturated > 50  # the limit was actually exercised


def test_robot_estimate_noise_has_configured_std():
    w = World(robot=RobotConfig(odom_heading_std=0.03, odom_position_std=0.05))
    w.reset(np.random.default_rng(2))
    est = np.array([w.robot_estimate() for _ in range(20000)])
    truth = np.array([w.robot_theta, w.robot_x, w.robot_y])
    err = est - truth
    err[:, 0] = np.remainder(err[:, 0] + np.pi, 2 * np.pi) - np.pi
    assert np.allclose(err.mean(axis=0), 0.0, atol=0.003)
    assert np.allclose(err.std(axis=0), [0.03, 0.05, 0.05], rtol=0.03)
    assert w.robot_estimate_std == (0.03, 0.05, 0.05)


# ------------------------------------------------------------------------- pedestrian


def test_pedestrian_heading_is_ou_with_configured_std_and_correlation():
    sigma, tau = 0.15, 0.25
    w = World(WorldConfig(map="none", substeps=1),
              pedestrian=PedestrianConfig(heading_std=sigma, heading_tau=tau))
    # the pedestrian walks towards a far goal, the robot parked 50 m away: no interaction
    w.reset_to(spec((0.0, -50.0, 0.0), (0.0, -50.0), (0.0, 0.0), (1e5, 0.0)),
               np.random.default_rng(3))
    n = 60000
    dev = np.empty(n)
    for i in range(n):
        goal_dir = math.atan2(-w.ped_y, 1e5 - w.ped_x)  # from the position it aimed from
        w.step(0.0, 0.0)
        dev[i] = w.ped_heading - goal_dir
    assert abs(dev.mean()) < 0.01
    assert dev.std() == pytest.approx(sigma, rel=0.04)
    a = math.exp(-0.04 / tau)
    for lag in (1, 5):
        rho = np.corrcoef(dev[:-lag], dev[lag:])[0, 1]
        assert rho == pytest.approx(a**lag, abs=0.02)
    assert w.ped_speed == pytest.approx(1.2)


def test_sensor_measures_heading_and_position_with_configured_noise():
    w = World(sensor=SensorConfig(heading_std=0.04, position_std=0.1))
    w.reset(np.random.default_rng(4))
    w.step(0.0, 0.0)
    meas = np.array([w.measure_pedestrian() for _ in range(20000)])
    err = meas - [w.ped_heading, w.ped_x, w.ped_y]
    err[:, 0] = np.remainder(err[:, 0] + np.pi, 2 * np.pi) - np.pi
    assert np.allclose(err.mean(axis=0), 0.0, atol=0.005)
    assert np.allclose(err.std(axis=0), [0.04, 0.1, 0.1], rtol=0.03)
    # the true heading is the walking direction
    assert w.ped_heading == pytest.approx(math.atan2(w.ped_vy, w.ped_vx))
    # an external generator is used as given
    a = w.measure_pedestrian(np.random.default_rng(9))
    b = w.measure_pedestrian(np.random.default_rng(9))
    assert a == b


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pedestrian_reaches_its_goal(seed):
    w = World()
    s = w.reset(np.random.default_rng(seed))
    length = math.dist(s.ped_start, s.ped_goal)
    t_max = 1.3 * length / s.ped_speed
    while not w.ped_at_goal and w.time < t_max:
        w.step(0.0, 0.0)  # robot stays at its start, off the pedestrian's path
    assert w.ped_at_goal
    assert math.dist((w.ped_x, w.ped_y), s.ped_goal) <= w.pedestrian_config.goal_tolerance
    x, y = w.ped_x, w.ped_y
    for _ in range(10):
        w.step(0.0, 0.0)
    assert (w.ped_x, w.ped_y, w.ped_speed) == (x, y, 0.0)  # it stays there


def _walk_past_robot(behaviour, strength, robot_start=(4.0, 5.0, math.pi / 2)):
    w = World(WorldConfig(map="none"), pedestrian=PedestrianConfig(
        behaviour=behaviour, social_strength=strength, heading_std=0.05))
    # a robot standing on the pedestrian's straight path from (0, 5) to (8, 5)
    w.reset_to(spec(robot_start, robot_start[:2], (0.0, 5.0), (8.0, 5.0)),
               np.random.default_rng(5))
    traj, collided = [], False
    for _ in range(100):
        w.step(0.0, 0.0)
        collided |= w.collided
        traj.append((w.ped_x, w.ped_y, w.ped_speed, w.separation, w.ped_at_goal))
    return np.array(traj, dtype=float), collided


def test_social_force_avoids_a_robot_in_front_and_strength_zero_does_not():
    plain, hit_plain = _walk_past_robot("ou_walker", 0.0)
    zero, hit_zero = _walk_past_robot("social_force", 0.0)
    social, hit_social = _walk_past_robot("social_force", 1.5)
    assert hit_plain and hit_zero  # the plain walker walks into the robot
    assert np.array_equal(plain, zero)  # strength 0 is the plain walker, bit for bit
    assert not hit_social
    assert social[:, 3].min() > 0.2  # keeps a gap
    walking = social[:, 4] == 0
    slowed = social[walking, 2].min() < 0.9 * 1.2
    sidestep = np.abs(social[:, 1] - 5.0).max() > 0.5
    assert slowed and sidestep
    assert social[-1, 4] == 1  # and still gets to its goal


def test_social_force_ignores_a_robot_behind():
    plain, _ = _walk_past_robot("ou_walker", 0.0, robot_start=(-1.5, 5.0, 0.0))
    social, _ = _walk_past_robot("social_force", 1.5, robot_start=(-1.5, 5.0, 0.0))
    assert np.array_equal(plain, social)


# ------------------------------------------------------------------------- scenarios


def _sample(name, seed, **kw):
    w = World(**kw)
    return w.reset(np.random.default_rng(seed), name)


@pytest.mark.parametrize("name", ["crossing", "paper", "head_on", "random"])
def test_scenarios_are_seeded(name):
    assert _sample(name, 11) == _sample(name, 11)
    assert _sample(name, 11) != _sample(name, 12)


def _geometry(s):
    """Core 6-input vector of a spec: robot heading, pedestrian start->goal direction."""
    phi_h = math.atan2(s.ped_goal[1] - s.ped_start[1], s.ped_goal[0] - s.ped_start[0])
    return [s.robot_start[2], phi_h, *s.robot_start[:2], *s.ped_start]


def _draw(name, n, seed=0, **kw):
    w = World(**kw)
    rng = np.random.default_rng(seed)
    return w, [w.reset(rng, name) for _ in range(n)]


def test_crossing_conflicts_cross_ahead_within_the_gap():
    w, specs = _draw("crossing", 600)
    sc, rc = w.scenario_config, w.robot_config
    lo, hi = sc.crossing_angle_range
    for s in specs:
        cr = crossing_point(_geometry(s))
        if s.conflict:
            assert abs(s.arrival_gap) <= sc.max_gap
            assert bool(cr.valid) and cr.s_robot > 0 and cr.s_human > 0
            assert np.allclose(cr.point, s.crossing, atol=1e-9)
            angle = abs(math.remainder(_geometry(s)[1] - s.robot_start[2], 2 * math.pi))
            assert lo - 1e-9 <= angle <= hi + 1e-9
            gap = (robot_arrival_time(float(cr.s_robot), sc.robot_speed, rc.max_wheel_accel)
                   - float(cr.s_human) / s.ped_speed)
            assert gap == pytest.approx(s.arrival_gap, abs=1e-9)
        else:
            assert (not bool(cr.valid)) or abs(s.arrival_gap) >= sc.no_conflict_min_gap
        for p, r in ((s.robot_start, rc.radius), (s.robot_goal, rc.radius),
                     (s.ped_start, 0.3), (s.ped_goal, 0.3)):
            assert w.floor.is_free(p[0], p[1], r)
    # the gaps are spread uniformly over the allowed range, both signs
    gaps = np.array([s.arrival_gap for s in specs if s.conflict])
    assert gaps.min() < -1.8 and gaps.max() > 1.8
    assert abs(np.mean(gaps < 0.0) - 0.5) < 0.07
    assert abs(np.mean(np.abs(gaps) < 1.0) - 0.5) < 0.07


def test_no_conflict_share_matches_config():
    for share in (0.2, 0.5):
        _, specs = _draw("crossing", 2000, seed=1, scenario=ScenarioConfig(no_conflict_share=share))
        frac = np.mean([not s.conflict for s in specs])
        assert frac == pytest.approx(share, abs=0.035)


def test_paper_scenario_matches_the_paper():
    w, specs = _draw("paper", 20)
    for s in specs:
        assert s.robot_start == PAPER_ROBOT == (2.0, 0.0, 1.78)
        assert s.ped_start == PAPER_HUMAN[:2] == (4.0, 10.0)
        assert math.remainder(_geometry(s)[1] - 3.69, 2 * math.pi) == pytest.approx(0, abs=1e-12)
        assert s.crossing == pytest.approx((0.350, 7.770), abs=1e-3)
        cr = crossing_point(_geometry(s))  # both goals lie past the crossing
        assert math.dist(s.robot_start[:2], s.robot_goal) > cr.s_robot
        assert math.dist(s.ped_start, s.ped_goal) > cr.s_human
        lo, hi = w.pedestrian_config.speed_range
        assert lo <= s.ped_speed <= hi
    w.reset_to(specs[0], np.random.default_rng(0))
    assert (w.robot_x, w.robot_y, w.robot_theta) == pytest.approx((2.0, 0.0, 1.78))
    assert (w.ped_x, w.ped_y) == (4.0, 10.0)


def test_head_on_agents_face_each_other_on_one_line():
    _, specs = _draw("head_on", 50)
    for s in specs:
        th = s.robot_start[2]
        dx, dy = s.ped_start[0] - s.robot_start[0], s.ped_start[1] - s.robot_start[1]
        assert abs(math.cos(th) * dy - math.sin(th) * dx) < 1e-9  # on the robot's line
        assert math.cos(th) * dx + math.sin(th) * dy > 0  # ahead of it
        assert s.ped_goal == s.robot_start[:2] and s.robot_goal == s.ped_start
        assert s.conflict and s.arrival_gap == 0.0


@pytest.mark.parametrize("map_name", ["open", "corridor", "none"])
def test_every_scenario_places_agents_in_free_space(map_name):
    names = ["crossing", "head_on", "random"] + (["paper"] if map_name != "corridor" else [])
    for name in names:
        w, specs = _draw(name, 100, world=WorldConfig(map=map_name))
        m_r = w.robot_config.radius + w.world_config.wall_radius
        m_h = w.pedestrian_config.radius + w.world_config.wall_radius
        for s in specs:
            assert w.floor.segment_free(*s.robot_start[:2], *s.robot_goal, m_r)
            assert w.floor.segment_free(*s.ped_start, *s.ped_goal, m_h)
            assert math.dist(s.robot_start[:2], s.ped_start) > 1.6
    if map_name == "corridor":  # corridor crossings run along the axes, at right angles
        _, specs = _draw("crossing", 50, world=WorldConfig(map="corridor"))
        for s in specs:
            assert math.sin(2 * s.robot_start[2]) == pytest.approx(0.0, abs=1e-12)
            if s.conflict:
                phi_h = _geometry(s)[1]
                assert abs(math.cos(phi_h - s.robot_start[2])) < 1e-9


def test_unknown_or_unusable_scenario_names_raise():
    w = World()
    with pytest.raises(ValueError, match="scenario"):
        w.reset(np.random.default_rng(0), "zigzag")
    with pytest.raises(ValueError, match="paper"):
        World(WorldConfig(map="corridor")).reset(np.random.default_rng(0), "paper")
    with pytest.raises(ValueError, match="Generator"):
        w.reset(np.random.RandomState(0))


def test_world_never_touches_the_global_rngs():
    import random

    py_state = random.getstate()
    np_state = np.random.get_state()  # noqa: NPY002 - checking the legacy global RNG
    w = World(pedestrian=PedestrianConfig(behaviour="social_force"))
    rng = np.random.default_rng(3)
    for name in ("crossing", "paper", "head_on", "random"):
        w.reset(rng, name)
        _drive(w, 20)
    assert random.getstate() == py_state
    after = np.random.get_state()  # noqa: NPY002
    assert after[0] == np_state[0] and np.array_equal(after[1], np_state[1])
    assert after[2:] == np_state[2:]


# ------------------------------------------------------------------------- configuration


@pytest.mark.parametrize(("factory", "field"), [
    (lambda: WorldConfig(dt=0.0), "dt"),
    (lambda: WorldConfig(dt=float("nan")), "dt"),
    (lambda: WorldConfig(substeps=0), "substeps"),
    (lambda: WorldConfig(substeps=2.5), "substeps"),
    (lambda: WorldConfig(map="maze"), "map"),
    (lambda: WorldConfig(floor_size=-3.0), "floor_size"),
    (lambda: WorldConfig(corridor_width=20.0), "corridor_width"),
    (lambda: RobotConfig(radius=0.0), "radius"),
    (lambda: RobotConfig(radius=True), "radius"),
    (lambda: RobotConfig(wheel_base=-0.1), "wheel_base"),
    (lambda: RobotConfig(max_wheel_accel=0.0), "max_wheel_accel"),
    (lambda: RobotConfig(max_v=2.0), "max_v"),
    (lambda: RobotConfig(odom_heading_std=-0.01), "odom_heading_std"),
    (lambda: PedestrianConfig(radius=-0.3), "radius"),
    (lambda: PedestrianConfig(speed_range=(1.5, 1.0)), "speed_range"),
    (lambda: PedestrianConfig(speed_range=(-1.0, 1.0)), "speed_range"),
    (lambda: PedestrianConfig(heading_std=-0.1), "heading_std"),
    (lambda: PedestrianConfig(heading_tau=0.0), "heading_tau"),
    (lambda: PedestrianConfig(behaviour="zombie"), "behaviour"),
    (lambda: PedestrianConfig(social_strength=-1.0), "social_strength"),
    (lambda: SensorConfig(position_std=-0.1), "position_std"),
    (lambda: SensorConfig(heading_std=float("inf")), "heading_std"),
    (lambda: ScenarioConfig(name="zigzag"), "name"),
    (lambda: ScenarioConfig(no_conflict_share=1.5), "no_conflict_share"),
    (lambda: ScenarioConfig(max_gap=3.0, no_conflict_min_gap=2.0), "no_conflict_min_gap"),
    (lambda: ScenarioConfig(crossing_angle_range=(0.5, 4.0)), "crossing_angle_range"),
    (lambda: ScenarioConfig(robot_distance_range=(0.0, 3.0)), "robot_distance_range"),
    # cross-config checks, made by World
    (lambda: World(pedestrian=PedestrianConfig(speed_range=(0.0, 0.0))), "speed_range"),
    (lambda: World(scenario=ScenarioConfig(robot_speed=1.1)), "robot_speed"),
    (lambda: World(WorldConfig(map="corridor"), scenario=ScenarioConfig(name="paper")),
     "map"),
    (lambda: World(WorldConfig(floor_size=4.0)), "floor"),
    (lambda: World(WorldConfig(floor_size=8.0), scenario=ScenarioConfig(name="paper")),
     "floor"),
])
def test_bad_config_raises_value_error_naming_the_field(factory, field):
    with pytest.raises(ValueError, match=field):
        factory()


def test_standing_pedestrian_is_fine_for_random_scenarios():
    w = World(pedestrian=PedestrianConfig(speed_range=(0.0, 0.0)),
              scenario=ScenarioConfig(name="random"))
    s = w.reset(np.random.default_rng(0))
    w.step(0.5, 0.0)
    assert s.ped_speed == 0.0 and w.ped_speed == 0.0


def test_configs_are_frozen_and_report_derived_values():
    wc = WorldConfig(substeps=4)
    assert wc.control_dt == pytest.approx(0.16)
    assert wc.bounds == (-6.0, -2.0, 8.0, 12.0)
    with pytest.raises(AttributeError):
        wc.dt = 0.1
    w = World(wc)
    assert w.control_dt == pytest.approx(0.16)
    w.reset(np.random.default_rng(0))
    for k in range(1, 4):
        w.step(0.2, 0.0)
        assert w.time == pytest.approx(k * 0.16)


# ------------------------------------------------------------------------- determinism


def _drive(w, n, start=0):
    out = []
    for i in range(start, start + n):
        w.step(1.0, 0.4 * math.sin(0.05 * i))
        out.append(state(w) + w.measure_pedestrian() + w.robot_estimate())
    return out


@pytest.mark.parametrize("behaviour", ["ou_walker", "social_force"])
def test_pickle_round_trip_steps_identically(behaviour):
    w = World(pedestrian=PedestrianConfig(behaviour=behaviour))
    w.reset(np.random.default_rng(21))
    _drive(w, 7)
    clone = pickle.loads(pickle.dumps(w))
    assert state(clone) == state(w) and clone.spec == w.spec
    a, b = _drive(w, 150, 7), _drive(clone, 150, 7)
    assert a == b
    deep = copy.deepcopy(clone)
    assert _drive(deep, 30) == _drive(clone, 30)
    assert clone.reset(np.random.default_rng(5)) == w.reset(np.random.default_rng(5))


def test_pickle_mid_contact_keeps_flags_and_stays_in_step():
    w = World(WorldConfig(map="none"))
    w.reset_to(spec((0.0, 5.0, 0.0), (9.0, 5.0), (3.0, 5.0), (3.0, 5.0)),
               np.random.default_rng(0))
    while not w.collided:
        w.step(1.0, 0.0)
    clone = pickle.loads(pickle.dumps(w))
    assert clone.collided
    for _ in range(10):
        w.step(1.0, 0.0)
        clone.step(1.0, 0.0)
        assert clone.collided and w.collided
        assert state(clone) == state(w)  # the contact response is all in picklable state


def test_episode_depends_only_on_the_reset_rng():
    fresh = World()
    fresh.reset(np.random.default_rng(8))
    used = World()
    used.reset(np.random.default_rng(1))
    _drive(used, 120)  # a long history, probably with contacts
    used.reset(np.random.default_rng(8))
    assert _drive(fresh, 100) == _drive(used, 100)


def test_measuring_does_not_change_the_pedestrian_path():
    quiet, busy = World(), World()
    quiet.reset(np.random.default_rng(13))
    busy.reset(np.random.default_rng(13))
    for _ in range(80):
        quiet.step(0.5, 0.1)
        busy.step(0.5, 0.1)
        for _ in range(3):  # an env that measures a lot draws from the same generator
            busy.measure_pedestrian()
            busy.robot_estimate()
        assert state(quiet) == state(busy)


def test_fast_path_equals_public_pymunk_api(monkeypatch):
    fast = World(pedestrian=PedestrianConfig(behaviour="social_force"))
    monkeypatch.setattr(World, "use_fast_path", False)
    slow = World(pedestrian=PedestrianConfig(behaviour="social_force"))
    assert slow._f[0] is not fast._f[0]
    for seed in (0, 1):
        assert fast.reset(np.random.default_rng(seed)) == slow.reset(np.random.default_rng(seed))
        assert _drive(fast, 120) == _drive(slow, 120)
    into_ped = spec((0.0, 5.0, 0.0), (9.0, 5.0), (3.0, 5.0), (3.0, 5.0))
    for w in (fast, slow):
        w.reset_to(into_ped, np.random.default_rng(0))
    a, b = [], []
    for _ in range(40):  # straight into the pedestrian: both contact-handler paths run
        fast.step(1.0, 0.0)
        slow.step(1.0, 0.0)
        a.append(state(fast))
        b.append(state(slow))
    assert any(row[10] for row in a)
    assert a == b
