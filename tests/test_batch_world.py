"""The batched world: equivalence with World (K = 1), per-env seeding, tiling invariants,
K-pedestrian episodes and boundary checks."""

import ast
import math
import pathlib

import numpy as np
import pytest

from hrnav_env.world import (
    PedestrianConfig,
    ScenarioSpec,
    World,
    WorldConfig,
    sample_scenario,
)
from hrnav_env.world.batch import BatchWorld, sample_crowd
from hrnav_env.world.batch.layout import TileLayout, tile_pitch
from hrnav_env.world.batch.world import wrap

BATCH_DIR = pathlib.Path(__file__).resolve().parents[1] / "hrnav_env" / "world" / "batch"
TOL = 1e-9


def spec(robot_start, robot_goal, ped_start, ped_goal, ped_speed=1.2):
    return ScenarioSpec("custom", robot_start, robot_goal, ped_start, ped_goal, ped_speed,
                        math.inf, False, None)


def commands(steps, seed=1):
    """A wandering command sequence (v, omega) that also reverses and turns hard."""
    rng = np.random.default_rng(seed)
    v = np.clip(0.8 + 0.6 * np.sin(np.arange(steps) / 17.0) + 0.2 * rng.standard_normal(steps),
                -1.2, 1.2)
    w = 2.5 * np.sin(np.arange(steps) / 9.0) * rng.random(steps)
    return v, w


def world_row(w):
    return [w.robot_x, w.robot_y, w.robot_theta, w.robot_v, w.robot_omega, *w.robot_wheels,
            w.ped_x, w.ped_y, w.ped_heading, w.ped_vx, w.ped_vy, float(w.ped_at_goal),
            float(w.collided), float(w.hit_wall), w.time]


def batch_row(b, i):
    R, P = b.robots, b.peds
    return [R.x[i], R.y[i], b.robot_theta[i], R.v[i], R.omega[i], R.wheel_left[i],
            R.wheel_right[i], P.x[i, 0], P.y[i, 0], b.ped_heading[i, 0], P.vx[i, 0],
            P.vy[i, 0], float(P.at_goal[i, 0]), float(R.collided[i]), float(R.hit_wall[i]),
            b.time[i]]


def run_world(world, v, w, sense=True):
    rows = []
    for a, c in zip(v, w, strict=True):
        world.step(a, c)
        row = world_row(world)
        if sense:
            row += [*world.measure_pedestrian(), *world.robot_estimate()]
        rows.append(row)
    return np.array(rows)


def run_batch(batch, i, v, w, sense=True):
    n = batch.n_envs
    rows = []
    for a, c in zip(v, w, strict=True):
        batch.step(np.full(n, a), np.full(n, c))
        row = batch_row(batch, i)
        if sense:
            row += [*batch.measure_pedestrians()[i, 0], *batch.robot_estimate()[i]]
        rows.append(row)
    return np.array(rows)


# ------------------------------------------------------------------ equivalence with World


@pytest.mark.parametrize("behaviour", ["ou_walker", "social_force"])
def test_k1_follows_world_from_the_same_seed(behaviour):
    pc = PedestrianConfig(behaviour=behaviour)
    v, w = commands(300)
    world = World(pedestrian=pc)
    world.reset(np.random.default_rng(11))
    ref = run_world(world, v, w)
    # env 2 of 4 (not the first tile), the others on different seeds
    batch = BatchWorld(4, 1, pedestrian=pc)
    batch.reset(seeds=[5, 6, 11, 7])
    got = run_batch(batch, 2, v, w)
    np.testing.assert_allclose(got, ref, rtol=0, atol=TOL)


def test_k1_follows_world_into_a_wall():
    # robot 1 m from the east wall of the default floor (x = 8), driving at it and then
    # along it; the pedestrian far away and parked
    s = spec((7.0, 4.0, 0.2), (20.0, 4.0), (-4.0, 9.0), (-4.0, 9.0))
    v = np.full(200, 1.0)
    w = np.where(np.arange(200) < 60, 0.0, 0.8)
    world = World()
    world.reset_to(s, np.random.default_rng(3))
    ref = run_world(world, v, w)
    batch = BatchWorld(3)
    batch.reset_to([1], [s], [np.random.default_rng(3)])
    got = run_batch(batch, 1, v, w)
    assert ref[:, 14].sum() > 50  # hit_wall in many steps: the contact path is exercised
    np.testing.assert_allclose(got, ref, rtol=0, atol=TOL)


@pytest.mark.parametrize("behaviour", ["ou_walker", "social_force"])
def test_k1_follows_world_into_the_pedestrian(behaviour):
    # head-on: the pedestrian walks at the robot, which keeps driving
    s = spec((-3.0, 5.0, 0.0), (6.0, 5.0), (4.0, 5.05), (-6.0, 5.05), 1.3)
    pc = PedestrianConfig(behaviour=behaviour, heading_std=0.02)
    v = np.full(250, 0.9)
    w = np.zeros(250)
    world = World(pedestrian=pc)
    world.reset_to(s, np.random.default_rng(4))
    ref = run_world(world, v, w)
    batch = BatchWorld(2, pedestrian=pc)
    batch.reset_to([0, 1], [s, s], [np.random.default_rng(9), np.random.default_rng(4)])
    got = run_batch(batch, 1, v, w)
    if behaviour == "ou_walker":
        assert ref[:, 13].sum() > 5  # collided in several steps
    else:
        assert np.abs(ref[:, 8] - 5.05).max() > 0.1  # it sidestepped the robot
    np.testing.assert_allclose(got, ref, rtol=0, atol=TOL)


def test_step_wheels_follows_world():
    world = World()
    world.reset(np.random.default_rng(2))
    batch = BatchWorld(1)
    batch.reset(seeds=[2])
    rng = np.random.default_rng(0)
    for _ in range(150):
        wl, wr = rng.uniform(-1.5, 1.5, 2)
        world.step_wheels(wl, wr)
        batch.step_wheels(np.array([wl]), np.array([wr]))
        np.testing.assert_allclose(batch_row(batch, 0), world_row(world), rtol=0, atol=TOL)


def test_reset_draws_world_scenario():
    batch = BatchWorld(3)
    specs = batch.reset(seeds=[4, 5, 6], scenario="random")
    for s, seed in zip(specs, [4, 5, 6], strict=True):
        ref = World().reset(np.random.default_rng(seed), "random")
        assert s == (ref,)


# ------------------------------------------------------------------ seeding and tiling


def test_env_trajectory_depends_only_on_its_seed():
    v, w = commands(200, seed=3)
    solo = BatchWorld(1)
    solo.reset(seeds=[42])
    ref = run_batch(solo, 0, v, w)
    # same seed in tile 9 of 12, other envs different, and some of them reset midway
    many = BatchWorld(12)
    seeds = list(range(12))
    seeds[9] = 42
    many.reset(seeds=seeds)
    rows = []
    for t, (a, c) in enumerate(zip(v, w, strict=True)):
        many.step(np.full(12, a), np.full(12, c))
        rows.append([*batch_row(many, 9), *many.measure_pedestrians()[9, 0],
                     *many.robot_estimate()[9]])
        if t % 37 == 0:
            many.reset([0, 3, 11])
    np.testing.assert_array_equal(np.array(rows), ref)  # bit for bit


def test_reset_of_a_subset_leaves_other_envs_alone():
    v, w = commands(80)
    a = BatchWorld(3)
    a.reset(seeds=[1, 2, 3])
    b = BatchWorld(3)
    b.reset(seeds=[1, 2, 3])
    for t in range(80):
        a.step(np.full(3, v[t]), np.full(3, w[t]))
        b.step(np.full(3, v[t]), np.full(3, w[t]))
        if t == 40:
            b.reset([1], seeds=[99])
    for arr_a, arr_b in ((a.robots.x, b.robots.x), (a.peds.y, b.peds.y)):
        assert arr_a[0] == arr_b[0] and arr_a[2] == arr_b[2]
        assert arr_a[1] != arr_b[1]


def test_sensing_some_envs_draws_only_from_their_streams():
    """measure_pedestrians / robot_estimate with env_ids: each listed env gets the next
    draws of its own stream (World's sequence, across noise blocks), in the order listed,
    and the unlisted envs' streams do not move."""
    seeds = [5, 6, 7]
    worlds = []
    for s in seeds:
        w = World()
        w.reset(np.random.default_rng(s))
        worlds.append(w)
    batch = BatchWorld(3)
    batch.reset(seeds=seeds)
    for t in range(30):  # 30 x 6 normals: several of World's 64-normal blocks
        got = [*batch.measure_pedestrians(env_ids=[1])[0, 0], *batch.robot_estimate(env_ids=[1])[0]]
        ref = [*worlds[1].measure_pedestrian(), *worlds[1].robot_estimate()]
        np.testing.assert_allclose(got, ref, rtol=0, atol=TOL, err_msg=f"call {t}")
    # listed out of order: rows follow env_ids
    two = batch.robot_estimate(env_ids=np.array([2, 0]))
    np.testing.assert_allclose(two, [worlds[2].robot_estimate(), worlds[0].robot_estimate()],
                               rtol=0, atol=TOL)
    # all envs: each continues its own stream
    ref = np.array([w.measure_pedestrian() for w in worlds])
    np.testing.assert_allclose(batch.measure_pedestrians()[:, 0], ref, rtol=0, atol=TOL)
    assert batch.measure_pedestrians(env_ids=[]).shape == (0, 1, 3)
    # explicit generators: one per listed env
    g = [np.random.default_rng(3)]
    z = batch.robot_estimate(rngs=g, env_ids=[2])
    assert z.shape == (1, 3)
    np.testing.assert_allclose(z[0], worlds[2].robot_estimate(np.random.default_rng(3)),
                               rtol=0, atol=TOL)


def test_bad_sensing_arguments():
    batch = BatchWorld(3)
    batch.reset(seeds=0)
    for bad in ([3], [1, 1], [-1], [0.5], "0", [[0]]):
        with pytest.raises(ValueError, match="env_ids must be a sequence of distinct integers"):
            batch.measure_pedestrians(env_ids=bad)
        with pytest.raises(ValueError, match="env_ids must be a sequence of distinct integers"):
            batch.robot_estimate(env_ids=bad)
    g = np.random.default_rng(0)
    with pytest.raises(ValueError, match=r"rngs must be None or 2 numpy.random.Generator "
                                         r"objects \(one per env in env_ids\)"):
        batch.robot_estimate(rngs=[g], env_ids=[0, 1])
    with pytest.raises(ValueError, match=r"rngs must be None or 3 .*\(one per env\)"):
        batch.measure_pedestrians(rngs=[g, g])
    with pytest.raises(ValueError, match="rngs must be None"):
        batch.measure_pedestrians(rngs=g)


def test_no_cross_env_contacts_at_the_same_local_position():
    # envs 0 and 1 start the same head-on encounter; env 1 also gets a second copy of
    # env 0's robot position in its own tile, so the two tiles' bodies sit at the same
    # local positions: each env must behave exactly like it does alone
    s = spec((-3.0, 5.0, 0.0), (6.0, 5.0), (4.0, 5.05), (-6.0, 5.05), 1.3)
    v, w = np.full(120, 0.9), np.zeros(120)
    solo = BatchWorld(1)
    solo.reset_to([0], [s], [np.random.default_rng(4)])
    ref = run_batch(solo, 0, v, w)
    pair = BatchWorld(2)
    pair.reset_to([0, 1], [s, s], [np.random.default_rng(4), np.random.default_rng(4)])
    got0, got1 = [], []
    for a, c in zip(v, w, strict=True):
        pair.step(np.full(2, a), np.full(2, c))
        got0.append([*batch_row(pair, 0), *pair.measure_pedestrians()[0, 0],
                     *pair.robot_estimate()[0]])
        got1.append(batch_row(pair, 1))
    np.testing.assert_array_equal(np.array(got0), ref)
    np.testing.assert_array_equal(np.array(got1), ref[:, :len(got1[0])])


def test_no_cross_env_contacts_on_an_open_map_without_walls():
    # map "none": env 0's robot is put exactly where env 1's pedestrian walks (absolute
    # coordinates): pymunk sees them overlap, the world must ignore it
    wc = WorldConfig(map="none")
    batch = BatchWorld(2, world=wc)
    pitch = batch.layout.origins[1, 0] - batch.layout.origins[0, 0]
    ped = spec((-3.0, -3.0, 0.0), (-3.0, 8.0), (1.0, 5.0), (5.0, 5.0), 1.0)
    robot = spec((1.0 + pitch, 5.0, 0.0), (30.0, 5.0), (-4.0, -4.0), (-4.0, -4.0), 0.0)
    batch.reset_to([0, 1], [robot, ped], [np.random.default_rng(0), np.random.default_rng(1)])
    solo = BatchWorld(1, world=wc)
    solo.reset_to([0], [ped], [np.random.default_rng(1)])
    for _ in range(40):
        batch.step(np.array([0.5, 0.0]), np.zeros(2))
        solo.step(np.zeros(1), np.zeros(1))
        assert not batch.robots.collided.any()
        np.testing.assert_array_equal(batch.peds.x[1], solo.peds.x[0])


def test_bodies_stay_on_their_floor():
    wc = WorldConfig()
    batch = BatchWorld(8, 3, world=wc)
    batch.reset(seeds=list(range(8)))
    rng = np.random.default_rng(0)
    x0, y0, x1, y1 = wc.bounds
    for _ in range(400):
        batch.step(rng.uniform(-1, 1, 8), rng.uniform(-2, 2, 8))
        for xs, ys, r in ((batch.robots.x, batch.robots.y, batch.robot_config.radius),
                          (batch.peds.x, batch.peds.y, batch.pedestrian_config.radius)):
            # bodies may press into a wall by the contact slop and one step's closing motion
            assert (xs - r > x0 - 0.05).all() and (xs + r < x1 + 0.05).all()
            assert (ys - r > y0 - 0.05).all() and (ys + r < y1 + 0.05).all()


def test_tiles_are_apart_and_in_one_binade():
    wc = WorldConfig()
    batch = BatchWorld(130)
    lay = batch.layout
    o = lay.origins
    assert (o == np.round(o)).all()
    x0, y0, x1, y1 = wc.bounds
    r = wc.wall_radius
    lo = o + np.array([x0, y0]) - 2 * r
    hi = o + np.array([x1, y1]) + 2 * r
    lo_all, hi_all = lo.min(), hi.max()
    e = lay.exponent
    assert 2.0 ** e <= lo_all and hi_all < 2.0 ** (e + 1)
    # no two tiles' padded boxes overlap: neighbours are a pitch apart, the box is smaller
    pitch = tile_pitch(wc, batch.robot_config, batch.pedestrian_config)
    assert (hi - lo).max() + 2 * 0.2 < pitch
    assert len({tuple(p) for p in o.tolist()}) == 130
    # env i's origin does not depend on N
    np.testing.assert_array_equal(TileLayout(5, wc, batch.robot_config,
                                             batch.pedestrian_config).origins, o[:5])


# ------------------------------------------------------------------ K pedestrians


def test_crowd_k1_is_sample_scenario_and_k_specs_share_the_robot():
    w = World()
    args = (w.scenario_config, w.robot_config, w.pedestrian_config, w.floor)
    one = sample_crowd(np.random.default_rng(3), "crossing", 1, *args)
    assert one == (sample_scenario(np.random.default_rng(3), "crossing", *args),)
    many = sample_crowd(np.random.default_rng(3), "crossing", 5, *args)
    assert many[0] == one[0]
    fm, pc = w.floor, w.pedestrian_config
    for s in many:
        assert s.robot_start == one[0].robot_start and s.robot_goal == one[0].robot_goal
        assert fm.segment_free(*s.ped_start, *s.ped_goal, pc.radius)
    starts = np.array([s.ped_start for s in many])
    d = np.hypot(*(starts[:, None] - starts[None]).transpose(2, 0, 1))
    assert (d[~np.eye(5, dtype=bool)] >= 2 * pc.radius).all()


def test_k5_envs_step_and_measure():
    batch = BatchWorld(3, 5)
    batch.reset(seeds=[0, 1, 2])
    for _ in range(50):
        batch.step(np.full(3, 0.7), np.zeros(3))
    assert batch.measure_pedestrians().shape == (3, 5, 3)
    assert batch.robot_estimate().shape == (3, 3)
    assert batch.separation.shape == (3, 5)
    assert np.isfinite(batch.peds.x).all()
    # pedestrians walk (not all parked): positions changed from the start
    starts = np.array([[s.ped_start[0] for s in sp] for sp in batch.specs])
    assert (np.abs(batch.peds.x - starts) > 0.1).any()


# ------------------------------------------------------------------ boundaries


def test_bad_commands_name_the_env():
    batch = BatchWorld(3)
    with pytest.raises(ValueError, match=r"v_cmd\[1\] \(env 1\) is NaN"):
        batch.step(np.array([0.0, np.nan, 0.0]), np.zeros(3))
    with pytest.raises(ValueError, match="omega_cmd must be an array of 3"):
        batch.step(np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="w_left must be an array of 3"):
        batch.step_wheels(np.array(["a", "b", "c"]), np.zeros(3))


@pytest.mark.parametrize("kwargs, match", [
    ({"n_envs": 0}, "n_envs must be an integer in"),
    ({"n_envs": 2.0}, "n_envs must be an integer in"),
    ({"n_envs": 2, "n_peds": 0}, "n_peds must be an integer in"),
    ({"n_envs": 2, "n_peds": True}, "n_peds must be an integer in"),
])
def test_bad_sizes(kwargs, match):
    with pytest.raises(ValueError, match=match):
        BatchWorld(**kwargs)


def test_bad_reset_arguments():
    batch = BatchWorld(3)
    with pytest.raises(ValueError, match="env_ids must be a sequence of distinct integers"):
        batch.reset([0, 3])
    with pytest.raises(ValueError, match="env_ids must be a sequence of distinct integers"):
        batch.reset([1, 1])
    with pytest.raises(ValueError, match="seeds must have one entry per reset env"):
        batch.reset([0, 1], seeds=[1])
    with pytest.raises(ValueError, match=r"seeds\[0\] must be an integer >= 0"):
        batch.reset([0], seeds=[-1])
    with pytest.raises(ValueError, match="scenario 'paper' has a single fixed pedestrian"):
        BatchWorld(2, 3).reset(scenario="paper")
    with pytest.raises(ValueError, match="scenario must be one of"):
        batch.reset(scenario="nope")


def test_wrap_is_math_remainder():
    a = np.random.default_rng(0).uniform(-40, 40, 5000)
    np.testing.assert_array_equal(wrap(a), [math.remainder(x, 2 * math.pi) for x in a])


def test_batch_imports_neither_gymnasium_nor_pygame():
    banned = {"gymnasium", "gym", "pygame"}
    for path in BATCH_DIR.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module or ""]
            else:
                continue
            assert not {n.split(".")[0] for n in names} & banned, (path.name, names)
