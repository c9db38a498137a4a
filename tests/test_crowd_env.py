"""HRCrowd-v0: K pedestrians, the combined cost, risk-ordered slots, the N = 1 single view,
and agreement with HRCrossing-v0 at K = 1."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import hrnav_env
from hrnav_env.calibration.study import policy_action
from hrnav_env.envs import HRCrossingVectorEnv, HRCrowdEnv, HRCrowdVectorEnv
from hrnav_env.envs.config import EstimatorConfig, HRCrowdConfig
from hrnav_env.envs.crowd import at_least_one, crowd_observation_names
from hrnav_env.envs.observation import observation_names
from hrnav_env.safety import SafetyShield, VectorSafetyShield

#: HRCrossing-v0's tracker speed walk, for a one-pedestrian crowd compared with HRCrossing-v0
#: (HRCrowd-v0's own default is fitted to a crowd whose pedestrians change speed).
CROSSING_TRACKER = {"estimator": {"tracker_speed_rate_std":
                                  EstimatorConfig().tracker_speed_rate_std}}

SLOT = 16  # mask + 4 pedestrian + 7 crossing + 4 uncertainty entries


def _vec(n, **kw):
    return gym.make_vec("HRCrowd-v0", num_envs=n, vectorization_mode="vector_entry_point",
                        **kw)


def _go(obs_rows, env):
    """GoToGoal on the robot block (goal bearing at entries 1-2) at full speed."""
    max_omega = env.config.robot.max_omega
    out = []
    for o in obs_rows:
        a = policy_action(np.concatenate([o[:5], np.zeros(4)]), 1.0, True, max_omega)
        out.append(a)
    return np.stack(out).astype(np.float32)


def test_registered_single_and_vector_envs_and_the_env_checker():
    env = gym.make("HRCrowd-v0")
    assert isinstance(env.unwrapped, HRCrowdEnv)
    assert env.spec.max_episode_steps == hrnav_env.MAX_EPISODE_STEPS
    check_env(env.unwrapped, skip_render_check=True)
    vec = _vec(3)
    assert isinstance(vec.unwrapped, HRCrowdVectorEnv)
    assert vec.single_observation_space == env.observation_space
    k = env.unwrapped.n_peds
    assert k == 5
    assert env.observation_space.shape == (6 + SLOT * k,)


def test_layout_names_and_options():
    names = crowd_observation_names(2, True, True)
    assert names[:6] == ("goal_dist", "goal_cos", "goal_sin", "v", "omega", "risk")
    single = observation_names(True, True)
    assert names[6:6 + SLOT] == ("slot0_mask", *(f"slot0_{n}" for n in single[5:]))
    assert len(crowd_observation_names(3, False, False)) == 5 + 3 * 5
    assert len(crowd_observation_names(3, True, False)) == 5 + 3 * 12
    env = HRCrowdVectorEnv(2, observe_crossing=False, n_peds=3)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (2, 5 + 3 * 5) and env.observation_names == crowd_observation_names(
        3, False, False)


def test_at_least_one_is_one_minus_the_product():
    rng = np.random.default_rng(0)
    p = rng.uniform(0, 1, (200, 5))
    p[0] = 0.0
    p[1, 2] = 1.0
    p[2] = [1e-12, 0, 0, 0, 0]
    direct = 1.0 - np.prod(1.0 - p, axis=1)
    got = at_least_one(p)
    np.testing.assert_allclose(got[3:], direct[3:], rtol=1e-12)
    assert got[0] == 0.0 and not np.signbit(got[0])
    assert got[1] == 1.0
    assert got[2] == pytest.approx(1e-12, rel=1e-9)  # 1 - prod loses it; expm1 keeps it


@pytest.mark.parametrize("kw", [{}, {"uncertainty": "linearization", "n_slots": 3},
                                {"n_slots": 7, "n_peds": 4}], ids=["default", "3slots", "7slots"])
def test_cost_slots_and_space_over_episodes(kw):
    n = 4
    env = _vec(n, **kw)
    base = env.unwrapped
    k, slots = base.n_peds, base.n_slots
    obs, info = env.reset(seed=5)
    env.action_space.seed(1)
    seen_risk = False
    for _ in range(200):
        a = _go(obs, base)
        a[:, 1] += env.action_space.sample()[:, 1] * 0.5
        obs, rew, term, trunc, info = env.step(np.clip(a, -1, 1))
        assert env.observation_space.contains(obs)
        assert np.isfinite(rew).all()
        peds = info["pedestrians"]
        p = peds["risk"]
        assert p.shape == (n, k)
        # the cost is the probability of at least one conflict, an independent product
        live = ~(term | trunc)
        np.testing.assert_allclose(info["cost"][live], 1 - np.prod(1 - p[live], axis=1),
                                   atol=1e-12)
        assert (info["cost"][live] >= p[live].max(axis=1) - 1e-12).all()
        seen_risk |= bool((p[live] > 0.05).any())
        # slots: decreasing risk; mask; the slot's risk entry is that pedestrian's
        o = obs.reshape(n, -1)[:, 6:].reshape(n, slots, SLOT)
        used = min(k, slots)
        for i in np.flatnonzero(live):
            order = peds["slots"][i]
            assert (order[used:] == -1).all() and len(set(order[:used])) == used
            # the slotted pedestrians are the riskiest ones, riskiest first
            np.testing.assert_array_equal(p[i][order[:used]], np.sort(p[i])[::-1][:used])
            r_slots = o[i, :used, -1]
            assert (np.diff(r_slots) <= 1e-6).all()
            np.testing.assert_allclose(r_slots, np.clip(p[i][order[:used]], 0, 1), atol=1e-6)
            assert (o[i, :used, 0] == 1).all() and (o[i, used:] == 0).all()
            np.testing.assert_allclose(obs[i, 5], info["cost"][i], atol=1e-6)
        assert (info["separation"] == peds["separation"].min(axis=1))[live].all()
    assert seen_risk


def test_predicted_risk_at_the_command_is_the_cost():
    env = HRCrowdVectorEnv(3, uncertainty="linearization")
    obs, _ = env.reset(seed=2)
    for _ in range(30):
        a = _go(obs, env)
        obs, _, term, trunc, info = env.step(a)
    v = env.config.robot.max_v * 0.5 * (a[:, 0].astype(np.float64) + 1)
    live = ~(term | trunc)
    np.testing.assert_allclose(env.predicted_risk(v)[live], info["cost"][live], atol=1e-12)


def test_single_view_plays_the_vector_envs_episodes():
    """HRCrowdEnv reset(seed=s + i) is env i of the vector env reset(seed=s), step for step
    until its episode ends; then reset() continues the same stream."""
    n, seed = 3, 11
    vec = HRCrowdVectorEnv(n)
    singles = [HRCrowdEnv() for _ in range(n)]
    ov, _ = vec.reset(seed=seed)
    os_ = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(ov, np.stack(os_))
    ended = np.zeros(n, bool)
    for _ in range(250):
        a = _go(ov, vec)
        ov, rv, tv, trv, iv = vec.step(a)
        for i, e in enumerate(singles):
            if ended[i]:
                continue
            o, r, te, tr, inf = e.step(a[i])
            assert r == pytest.approx(rv[i], abs=1e-12) and te == tv[i]
            done = tv[i] or trv[i]
            ref = iv["final_info"] if done else iv  # the vector env has reset env i
            assert inf["cost"] == pytest.approx(ref["cost"][i], abs=1e-12)
            np.testing.assert_array_equal(inf["pedestrians"]["risk"],
                                          ref["pedestrians"]["risk"][i])
            if done:
                np.testing.assert_array_equal(o, iv["final_obs"][i])
                ended[i] = True
            else:
                np.testing.assert_array_equal(o, ov[i])
        if ended.all():
            break
    assert ended.any()


def test_disabled_autoreset_needs_a_reset():
    env = HRCrowdVectorEnv(2, autoreset_mode="Disabled", max_episode_steps=3)
    assert env.metadata["autoreset_mode"] is AutoresetMode.DISABLED
    env.reset(seed=0)
    for _ in range(3):
        _, _, term, trunc, info = env.step(np.zeros((2, 2)))
    assert trunc.all() and "final_obs" not in info
    with pytest.raises(ResetNeeded, match="env 0"):
        env.step(np.zeros((2, 2)))
    env.reset(options={"reset_mask": np.array([True, True])})
    env.step(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="autoreset_mode"):
        HRCrowdVectorEnv(1, autoreset_mode="NextStep")


def test_one_pedestrian_crowd_is_hrcrossing():
    """n_peds = 1: the same episodes, costs and per-pedestrian entries as HRCrossing-v0
    (with HRCrossing-v0's tracker: HRCrowd-v0's default speed walk is fitted to a crowd)."""
    n = 4
    assert (HRCrowdConfig().estimator.tracker_speed_rate_std
            != CROSSING_TRACKER["estimator"]["tracker_speed_rate_std"])
    crowd = HRCrowdVectorEnv(n, n_peds=1, scenario="crossing", **CROSSING_TRACKER)
    cross = HRCrossingVectorEnv(n)
    oc, _ = crowd.reset(seed=7)
    ox, _ = cross.reset(seed=7)
    for _ in range(120):
        a = _go(ox, cross)
        oc, rc, tc, trc, ic = crowd.step(a)
        ox, rx, tx, trx, ix = cross.step(a)
        np.testing.assert_allclose(ic["cost"], ix["cost"], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(rc, rx, atol=1e-12)
        np.testing.assert_array_equal(tc, tx)
        np.testing.assert_array_equal(oc[:, :5], ox[:, :5])
        np.testing.assert_array_equal(oc[:, 5], ox[:, 19])
        np.testing.assert_array_equal(oc[:, 7:], ox[:, 5:])
        assert (oc[:, 6] == 1).all()


def test_bad_configuration_names_the_field():
    with pytest.raises(ValueError, match="n_peds"):
        HRCrowdVectorEnv(1, n_peds=0)
    with pytest.raises(ValueError, match="n_slots"):
        gym.make("HRCrowd-v0", n_slots=0)
    with pytest.raises(ValueError, match="paper"):
        gym.make("HRCrowd-v0", scenario="paper")
    with pytest.raises(ValueError, match="unknown configuration key"):
        gym.make("HRCrowd-v0", n_ped=3)
    env = gym.make("HRCrowd-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([np.nan, 0.0]))


def test_shields_work_on_the_crowd():
    env = SafetyShield(gym.make("HRCrowd-v0"), threshold=0.1)
    obs, _ = env.reset(seed=3)
    active = lowered = 0
    for _ in range(120):
        _, _, te, tr, info = env.step(np.array([1.0, 0.0], np.float32))
        rec = info["shield"]
        active += rec["active"]
        if rec["active"]:
            # the shield never picks a riskier command; when every candidate is certain
            # to conflict (risk 1) it cannot lower the risk, only keep it
            assert rec["risk_after"] <= rec["risk_before"]
            lowered += rec["risk_after"] < rec["risk_before"]
        if te or tr:
            break
    assert active > 0 and lowered > 0
    venv = VectorSafetyShield(_vec(4), threshold=0.1)
    venv.reset(seed=3)
    for _ in range(40):
        venv.step(np.tile(np.float32([1.0, 0.0]), (4, 1)))


def test_rgb_array_draws_every_pedestrian():
    pytest.importorskip("pygame")
    from hrnav_env.envs.rendering import VERMILLION, Renderer

    env = gym.make("HRCrowd-v0", render_mode="rgb_array")
    env.reset(seed=4)
    for _ in range(10):
        _, _, te, tr, _ = env.step(np.array([0.5, 0.0], np.float32))
        if te or tr:
            break
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3
    state = env.unwrapped.render_state()
    assert len(state["pedestrians"]) == 5
    w = env.unwrapped.engine.world
    r = Renderer("rgb_array", env.unwrapped.config.world.bounds, w.floor.walls, 8)

    img = r.render(state).astype(int)
    for lay in state["pedestrians"]:  # each disc is drawn: behind its heading hand
        ped = lay["pedestrian"]
        back = ped["heading"] + np.pi
        sx, sy = r._s(ped["x"] + 0.5 * ped["radius"] * np.cos(back),
                      ped["y"] + 0.5 * ped["radius"] * np.sin(back))
        assert np.abs(img[round(sy), round(sx)] - np.array(VERMILLION)).sum() < 40


@pytest.mark.parametrize("kw", [{}, {"crossing_covariance": False}, {"observe_crossing": False}],
                         ids=["full", "mean_only", "naive"])
def test_riskiest_pedestrian_view_is_hrcrossings_observation(kw):
    """At K = 1 the view of the crowd observation is HRCrossing-v0's observation."""
    from hrnav_env.envs.crowd import riskiest_pedestrian_columns

    cols = riskiest_pedestrian_columns(*(kw.get(k, True) for k in
                                         ("observe_crossing", "crossing_covariance")))
    crowd = HRCrowdVectorEnv(3, n_peds=1, scenario="crossing", **kw, **CROSSING_TRACKER)
    cross = HRCrossingVectorEnv(3, **kw)
    oc, _ = crowd.reset(seed=9)
    ox, _ = cross.reset(seed=9)
    assert len(cols) == cross.single_observation_space.shape[0]
    for _ in range(60):
        np.testing.assert_allclose(oc[:, cols], ox, atol=1e-6)
        a = _go(ox, cross)
        oc, *_ = crowd.step(a)
        ox, *_ = cross.step(a)


def test_baselines_refuse_a_crowd_observation_and_run_through_the_view():
    from agents.baselines import TTCYield
    from agents.evaluation import run_episodes
    from hrnav_env.envs.crowd import RiskiestPedestrianView

    env = gym.make("HRCrowd-v0")
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="RiskiestPedestrianView"):
        TTCYield().predict(obs)
    view = RiskiestPedestrianView(env)
    o, _ = view.reset(seed=0)
    assert view.observation_space.contains(o) and o.shape == (20,)
    assert o[19] == pytest.approx(obs[5])  # the crowd's cost in the risk entry
    res = run_episodes(TTCYield(), n_episodes=2, env_id="HRCrowd-v0", seed_start=5)
    assert len(res) == 2 and all(r.steps > 0 for r in res)


def test_evaluator_takes_the_crowds_robot_goal_for_spl():
    """The crowd's scenario is one spec per pedestrian: SPL's shortest path is the robot's
    start-to-goal distance (the circle's diameter minus the goal tolerance)."""
    from agents.baselines import GoToGoal
    from agents.evaluation import run_episodes

    env = gym.make("HRCrowd-v0")
    cfg = env.unwrapped.config
    res = run_episodes(GoToGoal(), GoToGoal().env_kwargs(), n_episodes=1, env_id="HRCrowd-v0")
    want = 2 * cfg.scenario.circle_radius - cfg.robot.goal_tolerance
    assert res[0].metrics["shortest_path"] == pytest.approx(want, abs=1e-6)
