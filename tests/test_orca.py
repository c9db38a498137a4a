"""The ``"orca"`` pedestrian model: RVO2's velocities through :class:`OrcaCrowd` (checked
against ORCA's own guarantees by integrating the velocities), and the model in the batched
world and the envs (reproducible episodes, the single view, fewer collisions with a robot
that does not yield)."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from hrnav_env.envs import HRCrossingVectorEnv, HRCrowdEnv, HRCrowdVectorEnv
from hrnav_env.world import PedestrianConfig, World, WorldConfig
from hrnav_env.world.batch import ORCAWalker, make_model
from hrnav_env.world.maps import FloorMap
from hrnav_env.world.orca import OrcaCrowd, import_pyrvo

ORCA = {"pedestrian": {"behaviour": "orca"}}
R = PedestrianConfig().radius


def _needs_pyrvo():
    pytest.importorskip("pyrvo")


def _crowd(n_envs, n_peds, outline=(), dt=0.04, **pc):
    return OrcaCrowd(n_envs, n_peds, PedestrianConfig(**pc), robot_radius=0.3, dt=dt,
                     outline=outline)


def _roll(crowd, pos, pref_speed, goals, robot, steps, dt=0.04):
    """Integrate ORCA's velocities (``pos``: (N, K, 2), preferred velocity toward
    ``goals`` at ``pref_speed``; the robot at ``robot`` = (N, 2) standing); returns the
    positions (steps, N, K, 2) and the velocities."""
    pos = np.array(pos, float)
    vel = np.zeros_like(pos)
    n = pos.shape[0]
    traj, vels = [], []
    for _ in range(steps):
        d = goals - pos
        dist = np.linalg.norm(d, axis=-1, keepdims=True)
        pref = np.where(dist > 1e-9, pref_speed * d / np.maximum(dist, 1e-9), 0.0)
        vx, vy = crowd.velocities(
            pos[..., 0].tolist(), pos[..., 1].tolist(), vel[..., 0].tolist(),
            vel[..., 1].tolist(), pref[..., 0].tolist(), pref[..., 1].tolist(),
            np.full(pos.shape[:2], pref_speed).tolist(), robot[:, 0].tolist(),
            robot[:, 1].tolist(), [0.0] * n, [0.0] * n)
        vel = np.stack([np.array(vx), np.array(vy)], axis=-1)
        pos = pos + dt * vel
        traj.append(pos)
        vels.append(vel)
    return np.array(traj), np.array(vels)


def test_a_lone_pedestrian_walks_its_preferred_velocity():
    _needs_pyrvo()
    crowd = _crowd(1, 1)
    vx, vy = crowd.velocities([[0.0]], [[0.0]], [[0.0]], [[0.0]], [[0.8]], [[-0.6]],
                              [[1.0]], [50.0], [50.0], [0.0], [0.0])
    # RVO2 computes in single precision
    assert vx[0][0] == pytest.approx(0.8, abs=1e-6) and vy[0][0] == pytest.approx(-0.6,
                                                                                  abs=1e-6)


def test_head_on_pedestrians_pass_without_touching_and_within_their_speed():
    """Two pedestrians walking straight at each other (their preferred paths collide head
    on) keep at least two radii apart, never exceed the preferred speed, and both get
    past each other; a third env with the same pair is independent of the first."""
    _needs_pyrvo()
    crowd = _crowd(2, 2)
    start = np.array([[[-3.0, 0.0], [3.0, 0.02]], [[-3.0, 0.0], [3.0, 0.02]]])
    goals = np.array([[[3.0, 0.0], [-3.0, 0.0]], [[3.0, 0.0], [-3.0, 0.0]]])
    robot = np.array([[40.0, 40.0], [40.0, 40.0]])
    traj, vels = _roll(crowd, start, 1.0, goals, robot, 250)
    gap = np.linalg.norm(traj[:, :, 0] - traj[:, :, 1], axis=-1)
    assert gap.min() >= 2 * R - 1e-3, gap.min()
    assert np.linalg.norm(vels, axis=-1).max() <= 1.0 + 1e-5
    np.testing.assert_allclose(traj[-1], goals, atol=0.05)  # both arrived
    np.testing.assert_array_equal(traj[:, 0], traj[:, 1])  # env 1 = env 0, bit for bit
    # without ORCA the straight paths would overlap: the test has teeth
    assert np.abs(start[0, 0, 1] - start[0, 1, 1]) < 2 * R


def test_pedestrians_keep_clear_of_a_standing_robot_and_inside_the_walls():
    """A pedestrian whose straight path runs through a standing robot walks around it; one
    aimed at the wall of an open floor stops at the wall, inside the outline."""
    _needs_pyrvo()
    world = WorldConfig()
    outline = FloorMap(world).outline()
    cx, cy = world.floor_center
    h = 0.5 * world.floor_size
    crowd = _crowd(2, 1, outline=outline)
    # (0.05 m off the robot's line: dead on, a standing agent is ORCA's known deadlock)
    start = np.array([[[cx - 3.0, cy + 0.05]], [[cx, cy]]])
    goals = np.array([[[cx + 3.0, cy + 0.05]], [[cx + h + 5.0, cy]]])  # env 1: past a wall
    robot = np.array([[cx, cy], [cx - 4.0, cy - 4.0]])
    traj, _ = _roll(crowd, start, 1.0, goals, robot, 300)
    to_robot = np.linalg.norm(traj[:, 0, 0] - robot[0], axis=-1)
    assert to_robot.min() >= R + 0.3 - 1e-3, to_robot.min()
    assert traj[-1, 0, 0, 0] > cx + 2.5  # it got past the robot
    assert traj[:, 1, 0, 0].max() <= cx + h - R + 1e-3  # never through the wall
    # it walked up to it, slowing down as it came: ORCA lets the gap to a wall close at
    # no more than gap / orca_time_horizon_obst
    assert traj[-1, 1, 0, 0] > cx + h - R - 1.0


def test_the_simulators_hold_no_state_between_calls():
    """The same inputs give the same velocities whatever was computed before (the world
    relies on it: an env's episode must not depend on the earlier ones)."""
    _needs_pyrvo()
    rng = np.random.default_rng(3)
    crowd = _crowd(3, 4)

    def call(seed):
        g = np.random.default_rng(seed)
        x, y = g.uniform(-3, 3, (2, 3, 4))
        vx, vy, px, py = g.uniform(-1, 1, (4, 3, 4))
        return crowd.velocities(x.tolist(), y.tolist(), vx.tolist(), vy.tolist(),
                                px.tolist(), py.tolist(), g.uniform(0.5, 1.5, (3, 4)).tolist(),
                                [0.0, 1.0, 2.0], [0.0, -1.0, 3.0], [0.5, 0.0, 0.1],
                                [0.0, 0.3, 0.0])

    first = call(1)
    for s in rng.integers(10, 1000, 5):
        call(int(s))
    assert call(1) == first


def test_env_episodes_reproduce_and_the_single_view_plays_the_vector_envs():
    """HRCrowd-v0 with ORCA: the same seed gives the same episodes, observations stay in
    the space, and HRCrowdEnv reset(seed=s + i) plays env i of the vector env."""
    _needs_pyrvo()
    n, seed = 3, 5
    a = np.tile(np.float32([1.0, 0.1]), (n, 1))
    runs = []
    for _ in range(2):
        vec = HRCrowdVectorEnv(n, **ORCA)
        obs, _ = vec.reset(seed=seed)
        seq = [obs]
        for _ in range(120):
            obs, *_ = vec.step(a)
            assert vec.observation_space.contains(obs)
            seq.append(obs)
        runs.append(np.array(seq))
    np.testing.assert_array_equal(runs[0], runs[1])
    single = HRCrowdEnv(**ORCA)
    o, _ = single.reset(seed=seed + 1)
    np.testing.assert_array_equal(o, runs[0][0][1])
    for t in range(1, 40):
        o, _, term, trunc, _ = single.step(a[1])
        if term or trunc:
            break
        np.testing.assert_array_equal(o, runs[0][t][1])


def test_orca_pedestrians_avoid_a_robot_that_does_not_yield():
    """A robot driving straight at full speed through HRCrowd-v0's crossing crowd: with
    ORCA pedestrians far fewer episodes end in a collision than with the walkers that ignore
    the robot (fixed seeds; at stop 23: 0.99 ou_walker, 0.65 social_force, 0.30 orca over
    128 envs x 400 steps)."""
    _needs_pyrvo()

    def collision_rate(behaviour):
        n = 32
        env = HRCrowdVectorEnv(n, pedestrian={"behaviour": behaviour})
        env.reset(seed=0)
        a = np.tile(np.float32([1.0, 0.0]), (n, 1))
        coll = ends = 0
        for _ in range(300):
            _, _, te, tr, info = env.step(a)
            done = te | tr
            if done.any():
                coll += int(info["final_info"]["collision"][done].sum())
                ends += int(done.sum())
        return coll / ends

    walker, orca = collision_rate("ou_walker"), collision_rate("orca")
    assert orca < 0.5 * walker, (orca, walker)


def test_hrcrossing_single_env_follows_its_vector_env_with_orca():
    """HRCrossing-v0's single env (World's scalar step) and its vector env (the batched
    model) call the same ORCA: env i of the vector env reset(seed=s) and the single env
    reset(seed=s + i) walk the same pedestrian (positions and walking directions) under a
    robot that drives at it (within 1e-11 at stop 23; RVO2 computes in single precision,
    so the two worlds' 1e-12 differences could grow to ~1e-7), and ORCA did act: the walk
    is not the plain walker's."""
    _needs_pyrvo()
    import gymnasium as gym

    n, seed = 3, 21
    vec = HRCrossingVectorEnv(n, **ORCA)
    assert isinstance(vec.world._model, ORCAWalker)
    singles = [gym.make("HRCrossing-v0", **ORCA).unwrapped for _ in range(n)]
    vec.reset(seed=seed)
    for i, e in enumerate(singles):
        e.reset(seed=seed + i)
    a = np.tile(np.float32([1.0, 0.0]), (n, 1))
    live = np.ones(n, bool)
    plain = gym.make("HRCrossing-v0").unwrapped
    plain.reset(seed=seed)
    worst = moved = 0.0
    for _ in range(60):
        obs, _, te, tr, _ = vec.step(a)
        assert vec.observation_space.contains(obs)
        for i, e in enumerate(singles):
            if not live[i]:
                continue
            _, _, t1, t2, _ = e.step(a[i])
            if t1 or t2 or te[i] or tr[i]:
                live[i] = False
                continue
            P = vec.world.peds
            worst = max(worst, abs(e.world.ped_x - P.x[i, 0]), abs(e.world.ped_y - P.y[i, 0]),
                        abs(e.world.ped_heading - P.heading[i, 0]))
            if i == 0:
                plain.step(a[0])
                moved = max(moved, abs(plain.world.ped_y - e.world.ped_y),
                            abs(plain.world.ped_x - e.world.ped_x))
    assert worst < 1e-6, worst
    assert moved > 0.05, moved
    assert isinstance(singles[0].world._orca, OrcaCrowd)


def test_orca_world_pickles_and_continues_the_same_walk():
    _needs_pyrvo()
    import pickle

    w = World(pedestrian=PedestrianConfig(behaviour="orca"))
    w.reset(np.random.default_rng(4))
    for _ in range(10):
        w.step(0.8, 0.1)
    twin = pickle.loads(pickle.dumps(w))
    for _ in range(30):
        w.step(0.8, 0.1)
        twin.step(0.8, 0.1)
    assert (twin.ped_x, twin.ped_y, twin.ped_heading) == (w.ped_x, w.ped_y, w.ped_heading)


def test_make_model_needs_the_world_for_orca():
    with pytest.raises(ValueError, match="needs world"):
        make_model(PedestrianConfig(behaviour="orca"), 0.3)


@pytest.mark.parametrize("field, value", [("orca_time_horizon", 0.0),
                                          ("orca_time_horizon_obst", float("nan")),
                                          ("orca_neighbor_dist", 500.0),
                                          ("orca_safety", -0.1)])
def test_bad_orca_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"PedestrianConfig.{field}"):
        PedestrianConfig(behaviour="orca", **{field: value})


def test_missing_pyrvo_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrvo", None)  # import pyrvo then fails
    with pytest.raises(ImportError, match=r"pip install 'hrnav\[orca\]'"):
        import_pyrvo()
    with pytest.raises(ImportError, match="orca"):
        HRCrowdVectorEnv(2, **ORCA)
