"""The crowd world of HRCrowd-v0: pedestrian-pedestrian social force and the CrowdNav
circle / square crossing layouts, in the batched world and the single one."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import hrnav_env  # noqa: F401 - registers the envs
from hrnav_env.world import (
    CROWD_SCENARIOS,
    PedestrianConfig,
    ScenarioConfig,
    ScenarioSpec,
    World,
    WorldConfig,
    sample_crowd_layout,
    sample_scenario,
)
from hrnav_env.world.batch import (
    BatchWorld,
    CrowdWalker,
    OUWalker,
    RobotAvoidingWalker,
    RobotView,
    crowd_push,
    make_model,
    sample_crowd,
)
from hrnav_env.world.batch.state import PedestrianState

BEHAVIOURS = ("ou_walker", "social_force")


def _trajectory(batch: BatchWorld, steps: int = 80) -> list[tuple[np.ndarray, ...]]:
    """Pedestrian ``(N, K)`` and robot ``(N,)`` state arrays after each step under a
    fixed command."""
    n = batch.n_envs
    out = []
    for t in range(steps):
        batch.step(np.full(n, 0.8), np.full(n, 0.4 * math.sin(0.1 * t)))
        P, R = batch.peds, batch.robots
        out.append(tuple(a.copy() for a in (P.x, P.y, P.heading, P.vx, P.vy, R.x, R.y,
                                            R.angle)))
    return out


def _run(n, k, pedestrian, scenario="crossing", seeds=None, steps=80):
    batch = BatchWorld(n, k, pedestrian=pedestrian, scenario=ScenarioConfig(name=scenario))
    batch.reset(seeds=list(range(n)) if seeds is None else seeds)
    return _trajectory(batch, steps)


def _same(a, b, env=None) -> bool:
    """Bit-identical trajectories (of env ``env`` only, if given)."""
    pick = (lambda arr: arr) if env is None else (lambda arr: arr[env])
    return all(np.array_equal(pick(p), pick(q)) for u, v in zip(a, b, strict=True)
               for p, q in zip(u, v, strict=True))


def _args(world: WorldConfig | None = None, scenario: ScenarioConfig | None = None):
    w = World(world, scenario=scenario)
    return (w.scenario_config, w.robot_config, w.pedestrian_config, w.floor)


# ------------------------------------------------------------------ configuration


@pytest.mark.parametrize("cls, field, bad", [
    (PedestrianConfig, "crowd_strength", [-0.1, 10.5, math.nan, math.inf, True, "1", None]),
    (PedestrianConfig, "crowd_range", [0.0, 0.005, 11.0, math.nan, False, "0.5"]),
    (PedestrianConfig, "crowd_anisotropy", [-0.01, 1.01, math.nan, True, "0.5"]),
    (ScenarioConfig, "circle_radius", [0.0, -4.0, 1001.0, math.inf, True, "4"]),
    (ScenarioConfig, "circle_jitter", [-0.1, 1001.0, math.nan, True, "0.5"]),
    (ScenarioConfig, "square_side", [0.0, -10.0, 1001.0, math.nan, False, "10"]),
])
def test_new_config_fields_reject_bad_values_naming_the_field(cls, field, bad):
    for value in bad:
        with pytest.raises(ValueError, match=rf"{cls.__name__}\.{field} must be"):
            cls(**{field: value})


def test_crowd_scenario_names_are_accepted_everywhere():
    for name in CROWD_SCENARIOS:
        assert ScenarioConfig(name=name).name == name
    with pytest.raises(ValueError, match=r"ScenarioConfig\.name must be one of"):
        ScenarioConfig(name="circle")


# ------------------------------------------------------------------ the crowd force


@pytest.mark.parametrize("behaviour", BEHAVIOURS)
def test_strength_zero_or_one_pedestrian_leaves_trajectories_bit_identical(behaviour):
    plain = PedestrianConfig(behaviour=behaviour)
    on = PedestrianConfig(behaviour=behaviour, crowd_strength=2.0, crowd_range=1.0)
    # K = 1: nobody to be repelled by
    assert _same(_run(3, 1, on), _run(3, 1, plain))
    # K = 3, strength 0: the other crowd fields change nothing
    off = PedestrianConfig(behaviour=behaviour, crowd_range=2.0, crowd_anisotropy=0.1)
    assert _same(_run(2, 3, off), _run(2, 3, plain))
    assert type(make_model(off, 0.3)) is type(make_model(plain, 0.3))
    # and the force does act once switched on with K > 1
    assert not _same(_run(2, 3, on), _run(2, 3, plain))
    base = RobotAvoidingWalker if behaviour == "social_force" else OUWalker
    model = make_model(on, 0.3)
    assert isinstance(model, CrowdWalker) and type(model.base) is base


def _pair_spec(start, goal, speed=1.2):
    # the robot parked in a corner, far from the pedestrians' line
    return ScenarioSpec("custom", (-4.5, -1.5, 0.0), (-4.5, -1.0), start, goal, speed,
                        math.inf, False, None)


def _head_on_gaps(pedestrian, steps=120):
    batch = BatchWorld(1, 2, pedestrian=pedestrian)
    batch.reset_to([0], [(_pair_spec((-2.0, 5.0), (4.0, 5.1)),
                          _pair_spec((4.0, 5.1), (-2.0, 5.0)))], [np.random.default_rng(0)])
    gaps = []
    for _ in range(steps):
        batch.step(np.zeros(1), np.zeros(1))
        P = batch.peds
        gaps.append(math.hypot(P.x[0, 0] - P.x[0, 1], P.y[0, 0] - P.y[0, 1])
                    - 2 * pedestrian.radius)
    return np.array(gaps), batch


@pytest.mark.parametrize("behaviour", BEHAVIOURS)
def test_head_on_pedestrians_keep_a_larger_gap_with_the_force_on(behaviour):
    off, _ = _head_on_gaps(PedestrianConfig(behaviour=behaviour))
    gaps = {}
    for strength in (1.5, 3.0):
        on, batch = _head_on_gaps(PedestrianConfig(behaviour=behaviour,
                                                   crowd_strength=strength))
        gaps[strength] = on.min()
        assert batch.peds.at_goal.all()  # they get past each other
    assert off.min() < 0.0  # without it they walk into each other (contact overlap)
    assert 0.0 < gaps[1.5] < gaps[3.0]  # with it they keep apart, more so when stronger


def _push(x, y, heading, moving=None, **kw):
    x, y, heading = (np.atleast_2d(np.asarray(v, float)) for v in (x, y, heading))
    moving = np.ones(x.shape, bool) if moving is None else np.atleast_2d(moving)
    cfg = PedestrianConfig(crowd_strength=kw.pop("strength", 1.0), **kw)
    return crowd_push(x, y, np.cos(heading), np.sin(heading), moving, cfg)


def test_push_on_a_from_b_mirrors_b_from_a_for_a_symmetric_pair():
    rng = np.random.default_rng(5)
    for _ in range(200):
        cx, cy = rng.uniform(-5, 5, 2)
        hx, hy = rng.uniform(-1.5, 1.5, 2)
        h = rng.uniform(-math.pi, math.pi)
        # point reflection through (cx, cy): b's position and heading mirror a's
        fx, fy = _push([cx + hx, cx - hx], [cy + hy, cy - hy], [h, h + math.pi])
        assert fx[0, 0] == pytest.approx(-fx[0, 1], rel=1e-12, abs=1e-15)
        assert fy[0, 0] == pytest.approx(-fy[0, 1], rel=1e-12, abs=1e-15)
        # pushed apart, along the line between them
        assert fx[0, 0] * hx + fy[0, 0] * hy > 0.0
        assert abs(fx[0, 0] * hy - fy[0, 0] * hx) <= 1e-12 * math.hypot(fx[0, 0], fy[0, 0])
        # reflection across the x axis mirrors the push too
        gx, gy = _push([cx + hx, cx - hx], [-(cy + hy), -(cy - hy)], [-h, -h - math.pi])
        np.testing.assert_allclose(gx, fx, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(gy, -fy, rtol=1e-12, atol=1e-15)


def test_push_is_anisotropic_and_decays_exponentially_with_the_gap():
    r, rng_b = 0.3, 0.5
    for lam in (0.0, 0.3, 1.0):
        # a neighbour 1 m ahead and (in another env) one 1 m behind, heading +x
        fx, _ = _push([[0.0, 1.0], [0.0, -1.0]], [[0.0, 0.0], [0.0, 0.0]],
                      [[0.0, 0.0], [0.0, 0.0]], crowd_anisotropy=lam, crowd_range=rng_b)
        ahead, behind = -fx[0, 0], fx[1, 0]
        assert ahead == pytest.approx(math.exp(-(1.0 - 2 * r) / rng_b))
        assert behind == pytest.approx(lam * ahead, abs=1e-15)
        # side-on it weighs half way
        _, fy = _push([[0.0, 0.0]], [[0.0, 1.0]], [[0.0, 0.0]], crowd_anisotropy=lam,
                      crowd_range=rng_b)
        assert -fy[0, 0] == pytest.approx(0.5 * (1.0 + lam) * ahead)
    gaps = np.array([0.1, 0.4, 0.9])
    fx, _ = _push(np.stack([np.zeros(3), 2 * r + gaps], 1), np.zeros((3, 2)), np.zeros((3, 2)),
                  strength=1.3, crowd_range=rng_b)
    np.testing.assert_allclose(-fx[:, 0], 1.3 * np.exp(-gaps / rng_b), rtol=1e-12)
    # overlapping bodies get the contact value, not more
    fx, _ = _push([[0.0, 0.4]], [[0.0, 0.0]], [[0.0, 0.0]], strength=1.3)
    assert -fx[0, 0] == pytest.approx(1.3)


def test_push_is_finite_when_pedestrians_coincide_and_spares_standing_ones():
    fx, fy = _push([[1.0, 1.0, 1.0 + 1e-13, 2.0]], [[2.0, 2.0, 2.0, 2.0]], [[0.3] * 4],
                   strength=2.0)
    assert np.isfinite(fx).all() and np.isfinite(fy).all()
    assert (np.hypot(fx, fy) <= 2.0 * 3 + 1e-12).all()  # at most full strength per neighbour
    fx, fy = _push([[0.0, 0.5]], [[0.0, 0.0]], [[0.0, math.pi]], moving=[[False, True]])
    assert fx[0, 0] == 0.0 and fy[0, 0] == 0.0 and fx[0, 1] > 0.0  # a standing one stays
    # in the world: two pedestrians placed on the same spot step without NaN
    pc = PedestrianConfig(crowd_strength=1.5)
    batch = BatchWorld(1, 3, pedestrian=pc)
    same = _pair_spec((1.0, 5.0), (5.0, 5.0))
    batch.reset_to([0], [(same, same, _pair_spec((1.0, 5.0), (1.0, 9.0)))],
                   [np.random.default_rng(1)])
    for _ in range(40):
        batch.step(np.zeros(1), np.zeros(1))
        P = batch.peds
        assert np.isfinite(np.stack([P.x, P.y, P.vx, P.vy, P.heading])).all()


def test_walking_speed_never_exceeds_the_preferred_speed():
    rng = np.random.default_rng(2)
    for behaviour in BEHAVIOURS:
        pc = PedestrianConfig(behaviour=behaviour, crowd_strength=10.0, crowd_range=2.0)
        model = make_model(pc, 0.3)
        for _ in range(30):
            peds = PedestrianState.zeros(4, 6)
            peds.x[:], peds.y[:] = rng.uniform(0, 3, (2, 4, 6))
            peds.goal_x[:], peds.goal_y[:] = rng.uniform(-5, 8, (2, 4, 6))
            peds.offset[:] = rng.normal(0, 0.2, (4, 6))
            peds.preferred_speed[:] = rng.uniform(0.5, 1.5, (4, 6))
            robot = RobotView(*(rng.uniform(0, 3, (4, 1)) for _ in range(2)),
                              *(rng.uniform(-1, 1, (4, 1)) for _ in range(2)))
            vx, vy = model.velocity(peds, robot)
            assert (np.hypot(vx, vy) <= peds.preferred_speed * (1 + 1e-12)).all()
            speed = np.hypot(vx, vy)
            walking = ~peds.at_goal & (speed > 1e-9)
            # the heading follows the velocity it walks with
            np.testing.assert_allclose(np.cos(peds.heading)[walking],
                                       vx[walking] / speed[walking], atol=1e-12)


def test_envs_never_feel_each_others_pedestrians():
    rng = np.random.default_rng(4)
    x0, y0, h0 = rng.uniform(0, 2, (3, 1, 4))
    alone = _push(x0, y0, h0)
    # env 1's pedestrians on (or right next to) env 0's
    both = _push(np.concatenate([x0, x0 + 1e-3]), np.concatenate([y0, y0]),
                 np.concatenate([h0, -h0]))
    for a, b in zip(alone, both, strict=True):
        np.testing.assert_array_equal(b[0], a[0])
    # in the world: env 0 runs the same whatever the other envs hold
    pc = PedestrianConfig(crowd_strength=1.5, behaviour="social_force")
    one = _run(1, 4, pc, "circle_crossing", seeds=[7])
    assert _same(one, _run(3, 4, pc, "circle_crossing", seeds=[7, 8, 9]), env=0)
    assert _same(one, _run(2, 4, pc, "circle_crossing", seeds=[7, 100]), env=0)


# ------------------------------------------------------------------ the CrowdNav layouts


@pytest.mark.parametrize("name", CROWD_SCENARIOS)
def test_same_rng_gives_the_same_crowd_and_k1_is_the_lone_draw(name):
    args = _args()
    a = sample_crowd(np.random.default_rng(11), name, 5, *args)
    b = sample_crowd(np.random.default_rng(11), name, 5, *args)
    assert a == b and len(a) == 5
    assert a != sample_crowd(np.random.default_rng(12), name, 5, *args)
    # drawn one pedestrian after the other: a smaller crowd is a prefix
    assert sample_crowd(np.random.default_rng(11), name, 3, *args) == a[:3]
    lone = sample_scenario(np.random.default_rng(11), name, *args)
    assert a[0] == lone
    assert sample_crowd_layout(np.random.default_rng(11), name, 1, *args) == (lone,)
    # BatchWorld.reset draws the same crowd from the same seed
    batch = BatchWorld(2, 5, scenario=ScenarioConfig(name=name))
    assert batch.reset(seeds=[11, 12])[0] == a


def _check_layout(name, specs, args):
    sc, rc, pc, fm = args
    extra = sc.wall_clearance + (fm.wall_radius if fm.kind != "none" else 0.0)
    m_r, m_h = rc.radius + extra, pc.radius + extra
    cx, cy = fm.center
    r = sc.circle_radius
    rs, rg = specs[0].robot_start, specs[0].robot_goal
    assert rs == pytest.approx((cx, cy - r, math.pi / 2)) and rg == pytest.approx((cx, cy + r))
    assert fm.segment_free(rs[0], rs[1], rg[0], rg[1], m_r)
    ped_gap = 2 * pc.radius + sc.crowd_spacing
    robot_gap = rc.radius + pc.radius + 1.0
    for i, s in enumerate(specs):
        assert s.name == name and s.robot_start == rs and s.robot_goal == rg
        (hx, hy), (gx, gy) = s.ped_start, s.ped_goal
        assert fm.segment_free(hx, hy, gx, gy, m_h)
        # nobody starts or stops on the robot's start or goal (CrowdNav's rule): a pedestrian
        # stopping on the robot's start would walk into a robot that waits there
        for p in ((hx, hy), (gx, gy)):
            assert math.dist(p, rs[:2]) >= robot_gap and math.dist(p, rg) >= robot_gap
        for o in specs[:i]:
            assert math.dist(s.ped_start, o.ped_start) >= ped_gap
            assert math.dist(s.ped_goal, o.ped_goal) >= ped_gap
        assert pc.speed_range[0] <= s.ped_speed <= pc.speed_range[1]
        if name == "circle_crossing":
            j = sc.circle_jitter
            assert (gx - cx, gy - cy) == pytest.approx((cx - hx, cy - hy), abs=1e-12)
            dist = math.hypot(hx - cx, hy - cy)
            assert r - math.sqrt(2) * j - 1e-12 <= dist <= r + math.sqrt(2) * j + 1e-12
        else:
            h = 0.5 * sc.square_side
            assert (hx - cx) * (gx - cx) <= 0.0  # opposite halves
            assert max(abs(hx - cx), abs(hy - cy), abs(gx - cx), abs(gy - cy)) <= h
        # the encounter fields describe the straight walks
        if s.crossing is None:
            assert s.arrival_gap == math.inf and not s.conflict
        else:
            xc, yc = s.crossing
            for (ax, ay), (bx, by) in ((rs[:2], rg), (s.ped_start, s.ped_goal)):
                assert abs((bx - ax) * (yc - ay) - (by - ay) * (xc - ax)) < 1e-9
                assert min(ax, bx) - 1e-9 <= xc <= max(ax, bx) + 1e-9
            assert s.conflict == (abs(s.arrival_gap) <= sc.max_gap)


@pytest.mark.parametrize("name", CROWD_SCENARIOS)
@pytest.mark.parametrize("map_name, k", [("open", 5), ("none", 5), ("corridor", 2)])
def test_layouts_place_everyone_on_free_floor_with_the_spacing_rules(name, map_name, k):
    args = _args(WorldConfig(map=map_name))
    crossed = 0
    for seed in range(150):
        specs = sample_crowd(np.random.default_rng(seed), name, k, *args)
        assert len(specs) == k
        _check_layout(name, specs, args)
        crossed += sum(s.crossing is not None for s in specs)
    if name == "circle_crossing":
        assert crossed == 150 * k  # every path runs through the centre


def test_layouts_follow_the_configured_size():
    sc = ScenarioConfig(circle_radius=3.0, circle_jitter=0.0, square_side=6.0)
    args = _args(scenario=sc)
    cx, cy = args[3].center
    for seed in range(30):
        circle = sample_crowd(np.random.default_rng(seed), "circle_crossing", 4, *args)
        for s in circle:
            assert math.hypot(s.ped_start[0] - cx, s.ped_start[1] - cy) == pytest.approx(3.0)
        _check_layout("circle_crossing", circle, args)
        square = sample_crowd(np.random.default_rng(seed), "square_crossing", 4, *args)
        _check_layout("square_crossing", square, args)


@pytest.mark.parametrize("name", CROWD_SCENARIOS)
def test_layouts_with_standing_pedestrians_report_no_conflict(name):
    w = World(pedestrian=PedestrianConfig(speed_range=(0.0, 0.0)),
              scenario=ScenarioConfig(name=name))
    args = (w.scenario_config, w.robot_config, w.pedestrian_config, w.floor)
    for seed in range(20):
        for s in sample_crowd(np.random.default_rng(seed), name, 3, *args):
            assert s.ped_speed == 0.0 and not s.conflict
            assert s.arrival_gap == (-math.inf if s.crossing is not None else math.inf)


def test_layouts_that_do_not_fit_the_floor_raise_naming_the_field():
    with pytest.raises(ValueError, match="circle_radius"):
        World(scenario=ScenarioConfig(name="circle_crossing", circle_radius=6.5))
    with pytest.raises(ValueError, match="circle_jitter"):
        World(scenario=ScenarioConfig(name="circle_crossing", circle_jitter=2.5))
    with pytest.raises(ValueError, match="square_side"):
        BatchWorld(1, 3, scenario=ScenarioConfig(name="square_crossing", square_side=13.0))
    # the robot drives across the circle in the square layout too: it must fit the floor
    with pytest.raises(ValueError, match="circle_radius"):
        World(WorldConfig(floor_size=6.0), scenario=ScenarioConfig(name="square_crossing",
                                                                   square_side=2.0))
    # too many pedestrians for the circle: the constructor's dry run says so
    with pytest.raises(ValueError, match="no place for pedestrian"):
        BatchWorld(1, 12, scenario=ScenarioConfig(name="circle_crossing", circle_radius=2.0,
                                                  circle_jitter=0.0))


def test_sample_crowd_checks_k_and_the_layout_name():
    args = _args()
    for k in (0, -1, 1.5, True, "2", None):
        with pytest.raises(ValueError, match=r"\bk\b"):
            sample_crowd(np.random.default_rng(0), "crossing", k, *args)
        with pytest.raises(ValueError, match=r"\bk\b"):
            sample_crowd_layout(np.random.default_rng(0), "circle_crossing", k, *args)
    with pytest.raises(ValueError, match="circle_crossing"):
        sample_crowd_layout(np.random.default_rng(0), "crossing", 2, *args)
    with pytest.raises(ValueError, match="Generator"):
        sample_crowd_layout(np.random.RandomState(0), "circle_crossing", 2, *args)


def test_new_fields_do_not_change_the_other_scenarios_draws():
    plain = _args()
    moved = _args(scenario=ScenarioConfig(circle_radius=2.0, circle_jitter=0.0,
                                          square_side=3.0))
    for name in ("crossing", "paper", "head_on", "random"):
        for seed in range(20):
            assert (sample_scenario(np.random.default_rng(seed), name, *moved)
                    == sample_scenario(np.random.default_rng(seed), name, *plain))
    for seed in range(10):
        assert (sample_crowd(np.random.default_rng(seed), "crossing", 4, *moved)
                == sample_crowd(np.random.default_rng(seed), "crossing", 4, *plain))


@pytest.mark.parametrize("name", CROWD_SCENARIOS)
def test_single_env_runs_the_layouts(name):
    env = gym.make("HRCrossing-v0", scenario=name)
    obs, info = env.reset(seed=3)
    spec = info["scenario"]
    assert spec == sample_scenario(np.random.default_rng(3), name, *_args())
    assert env.observation_space.contains(obs)
    for _ in range(30):
        obs, _, term, trunc, _ = env.step(env.action_space.sample())
        assert np.isfinite(obs).all()
        if term or trunc:
            break
    env.close()
    w = World(scenario=ScenarioConfig(name=name))
    assert w.reset(np.random.default_rng(3)) == spec


def test_crowd_spacing_is_configurable_and_ten_fit_on_the_default_circle():
    import gymnasium as gym


    env = gym.make_vec("HRCrowd-v0", num_envs=4, vectorization_mode="vector_entry_point",
                       n_peds=10)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="crowd_spacing"):
        gym.make("HRCrowd-v0", **{"scenario.crowd_spacing": -0.1})
