"""HRCrossing-v0: Gymnasium/SB3 conformance, determinism, spaces, physics, risk, scenario."""

import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hrnav_env
from hrnav_env.envs import HRCrossingConfig, HRCrossingEnv
from hrnav_env.envs.observation import observation_names

FAST_MC = {"n_samples": 500, "seed": 0}
METHODS = [
    ("linearization", {}),
    ("sigma_point", {}),
    ("fuzzy_linearization", {}),
    ("fuzzy_sigma_point", {}),
    ("monte_carlo", FAST_MC),
]


def go_to_goal(obs, slow_when_risky=False, threshold=0.3):
    """Steer at the goal at full speed; optionally stop while the cost entry is high."""
    w = max(-1.0, min(1.0, 2.0 * math.atan2(obs[2], obs[1])))
    v = 1.0
    if slow_when_risky and obs[19] > threshold:
        v = -1.0
    return np.array([v, w], dtype=np.float32)


@pytest.mark.parametrize("method, params", METHODS)
@pytest.mark.parametrize("observe_crossing", [True, False])
def test_gymnasium_and_sb3_checkers(method, params, observe_crossing):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    kwargs = {"uncertainty": method, "method_params": params,
              "observe_crossing": observe_crossing}
    env = gym.make("HRCrossing-v0", **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(HRCrossingEnv(**kwargs), warn=True)
    env.close()


def test_registered_with_time_limit_and_module_prefix():
    env = gym.make("HRCrossing-v0")
    assert env.spec.max_episode_steps == hrnav_env.MAX_EPISODE_STEPS
    env2 = gym.make("hrnav_env:HRCrossing-v0", uncertainty="linearization")
    assert env2.unwrapped.config.estimator.uncertainty == "linearization"
    env.reset(seed=0)
    for t in range(hrnav_env.MAX_EPISODE_STEPS):  # noqa: B007 (t is checked after the loop)
        _, _, term, trunc, _ = env.step(np.array([-1.0, 0.0], dtype=np.float32))  # stand still
        if term or trunc:
            break
    assert trunc and not term and t == hrnav_env.MAX_EPISODE_STEPS - 1


def test_observation_modes_and_names():
    for kw, n in (({}, 20), ({"crossing_covariance": False}, 16), ({"observe_crossing": False}, 9)):
        env = HRCrossingEnv(**kw)
        obs, _ = env.reset(seed=1)
        assert obs.shape == (n,) and env.observation_space.shape == (n,)
        assert len(env.observation_names) == n
    assert observation_names(True, True)[19] == "risk"


def _rollout(env, seed, n=60):
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    out = [obs]
    for _ in range(n):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        out.append(np.r_[obs, r, info["cost"], float(term)])
        if term or trunc:
            break
    return out


def test_same_seed_same_episode_different_seed_differs():
    a = _rollout(HRCrossingEnv(), 7)
    b = _rollout(HRCrossingEnv(), 7)
    c = _rollout(HRCrossingEnv(), 8)
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0], c[0])


def test_pickle_round_trip_continues_identically():
    env = HRCrossingEnv()
    env.reset(seed=3)
    for _ in range(5):
        env.step(np.array([0.5, 0.1], dtype=np.float32))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(10):
        a = np.array([0.3, -0.2], dtype=np.float32)
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = clone.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2


def test_vector_envs():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # subprocesses start fresh: the module prefix makes them import hrnav_env
    venv = make_vec_env("hrnav_env:HRCrossing-v0", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv)
    obs = venv.reset()
    assert obs.shape == (2, 20)
    obs, rew, done, infos = venv.step(np.zeros((2, 2), dtype=np.float32))
    assert np.all(np.isfinite(obs)) and "cost" in infos[0]
    venv.close()
    genv = gym.make_vec("HRCrossing-v0", num_envs=2, vectorization_mode="sync")
    obs, _ = genv.reset(seed=0)
    assert obs.shape == (2, 20)
    genv.close()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 10_000),
    scenario=st.sampled_from(["crossing", "paper", "head_on", "random"]),
    method=st.sampled_from(["linearization", "sigma_point"]),
    heading_std=st.floats(0.0, 0.5),
    sensor_std=st.floats(0.0, 0.3),
    observe=st.booleans(),
    extreme=st.booleans(),
)
def test_random_configs_and_actions_stay_in_space(seed, scenario, method, heading_std,
                                                  sensor_std, observe, extreme):
    env = HRCrossingEnv(scenario=scenario, uncertainty=method, heading_std=heading_std,
                        sensor={"heading_std": sensor_std, "position_std": sensor_std},
                        observe_crossing=observe)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    assert env.observation_space.contains(obs)
    for _ in range(40):
        a = rng.choice([-1.0, 1.0], 2) * (5.0 if extreme else 1.0) if extreme \
            else rng.uniform(-1, 1, 2)
        obs, r, term, trunc, info = env.step(a.astype(np.float32))
        assert env.observation_space.contains(obs), obs
        assert np.all(np.isfinite(obs)) and math.isfinite(r)
        assert 0.0 <= info["cost"] <= 1.0
        if term:
            break


def test_bad_actions_and_config():
    env = HRCrossingEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="action"):
        env.step(np.zeros(3))
    # finite out-of-range values are clipped (documented)
    obs, *_ = env.step(np.array([7.0, -7.0]))
    assert np.all(np.isfinite(obs))
    for kwargs, match in (
        ({"uncertainty": "kalman"}, "uncertainty"),
        ({"scenario": "zigzag"}, "(?i)scenario"),
        ({"pedestrian": {"radius": 0.0}}, "radius"),
        ({"heading_std": -0.1}, "heading_std"),
        ({"sensor.position_std": -1.0}, "position_std"),
        ({"method_params": {"alpha": 0.5}, "uncertainty": "linearization"}, "alpha"),
        ({"pedestrian": {"speed_range": (0.0, 0.0)}}, "speed_range"),
        ({"no_such_key": 1}, "no_such_key"),
    ):
        with pytest.raises(ValueError, match=match):
            gym.make("HRCrossing-v0", **kwargs)
    with pytest.raises(ValueError, match="scenario"):
        env.reset(seed=0, options={"scenario": "zigzag"})


@pytest.mark.parametrize("kwargs, match", [
    # the fast paths read parallel_tol directly: it must be checked at construction
    ({"uncertainty": "linearization", "method_params": {"parallel_tol": float("nan")}},
     "parallel_tol"),
    ({"uncertainty": "sigma_point", "method_params": {"parallel_tol": -1.0}}, "parallel_tol"),
    ({"uncertainty": "sigma_point", "method_params": {"kind": "julier", "parallel_tol": 2.0}},
     "parallel_tol"),
    # non-numbers are a ValueError naming the field, not a TypeError from math.isfinite
    ({"risk": {"margin": "0.2"}}, r"risk\.margin"),
    ({"reward": {"time": None}}, r"reward\.time"),
    ({"observation": {"time_scale": "10"}}, r"observation\.time_scale"),
    ({"estimator": {"min_speed": None}}, r"estimator\.min_speed"),
])
def test_bad_numbers_in_env_config_are_value_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        HRCrossingEnv(**kwargs)


def test_config_object_and_overrides():
    cfg = HRCrossingConfig.from_kwargs(uncertainty="linearization",
                                       **{"pedestrian.heading_std": 0.2})
    env = gym.make("HRCrossing-v0", config=cfg, observe_crossing=False)
    c = env.unwrapped.config
    assert c.estimator.uncertainty == "linearization" and c.pedestrian.heading_std == 0.2
    assert not c.observation.observe_crossing
    assert isinstance(c.to_dict(), dict)


def test_collision_through_pymunk_terminates():
    env = HRCrossingEnv(scenario="head_on", pedestrian={"heading_std": 0.0})
    obs, _ = env.reset(seed=0)
    for _ in range(200):
        # drive at the tracked pedestrian
        w = max(-1.0, min(1.0, 2.0 * math.atan2(obs[6], obs[5])))
        obs, r, term, trunc, info = env.step(np.array([1.0, w], dtype=np.float32))
        if term:
            break
    assert info["collision"] and info["costs"]["collision"] == 1.0 and term
    assert info["rewards"]["collision"] == env.config.reward.collision
    assert not info["is_success"]


def test_scenario_is_well_posed():
    """Ignoring the pedestrian collides often; slowing on a high cost collides far less."""
    n = 60
    rates = {}
    for slow in (False, True):
        env = HRCrossingEnv()
        collisions = 0
        for s in range(n):
            obs, _ = env.reset(seed=5000 + s)
            for _ in range(250):
                obs, _, term, _, info = env.step(go_to_goal(obs, slow))
                if term:
                    break
            collisions += info["collision"]
        rates[slow] = collisions / n
    assert 0.15 <= rates[False] <= 0.55, rates
    assert rates[True] <= 0.5 * rates[False], rates


def test_render_rgb_array_and_video(tmp_path):
    pytest.importorskip("pygame")
    env = gym.make("HRCrossing-v0", render_mode="rgb_array")
    assert env.metadata["render_fps"] == pytest.approx(1 / 0.12, rel=1e-3)
    env.reset(seed=0)
    f1 = env.render()
    for _ in range(5):
        env.step(np.array([1.0, 0.0], dtype=np.float32))
    f2 = env.render()
    assert f1.shape == f2.shape and f1.ndim == 3 and f1.shape[2] == 3 and f1.dtype == np.uint8
    assert np.any(f1 != f2)
    env.close()
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    venv = RecordVideo(gym.make("HRCrossing-v0", render_mode="rgb_array"), str(tmp_path / "v"),
                       episode_trigger=lambda e: True, disable_logger=True)
    venv.reset(seed=0)
    for _ in range(15):
        venv.step(np.array([1.0, 0.0], dtype=np.float32))
    venv.close()
    videos = list((tmp_path / "v").glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 0


def test_structured_cholesky_equals_the_general_factor():
    from hrnav_env.core import fastpath
    from hrnav_env.core.fastpath import block_cholesky

    rng = np.random.default_rng(0)
    for _ in range(50):
        a = rng.normal(size=(3, 3)) * 0.1
        ph = a @ a.T + 1e-4 * np.eye(3)
        hv, pv = rng.uniform(1e-5, 1e-2, 2)
        cov = np.zeros((6, 6))
        cov[0, 0], cov[2, 2], cov[3, 3] = hv, pv, pv
        cov[np.ix_([1, 4, 5], [1, 4, 5])] = ph
        rows = cov.tolist()
        general = fastpath.cholesky_active(rows, list(range(6)), float(cov.diagonal().max()))
        block = block_cholesky(float(hv), float(pv), ph.tolist())
        np.testing.assert_allclose(block, general, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("scenario", ["crossing", "head_on"])
def test_observed_times_are_arrival_times_whatever_model_scores_the_risk(scenario):
    # entries 13-14 are the times to the crossing (robot holding its command, with its
    # speed ramp): also on steps whose risk is a closest approach (a stopping robot, a
    # head-on course), whose t_robot is the time of that approach and t_human 0
    from hrnav_env.safety import robot_arrival

    env = gym.make("HRCrossing-v0", scenario=scenario)
    base = env.unwrapped
    cfg = base.config
    checked = 0
    for seed in range(6):
        obs, _ = env.reset(seed=seed)
        for k in range(40):
            a = np.array([-1.0 if (k // 10) % 2 == 0 else 0.6, 0.0], np.float32)
            obs, _, term, trunc, _ = env.step(a)
            if term or trunc:
                break
            e = base.estimate()
            if not (e.crossing.valid and e.conflict.applies and e.conflict.passing):
                continue
            v_min = cfg.risk.v_min
            t_h = e.crossing.s_human / max(e.pedestrian_speed, v_min)
            t_r = robot_arrival(e.crossing.s_robot, e.robot_speed, e.commanded_speed,
                                cfg.robot.max_wheel_accel, v_min)[0]
            assert obs[14] == pytest.approx(np.clip(t_h / 10.0, -1, 1), abs=1e-6)
            assert obs[13] == pytest.approx(np.clip(t_r / 10.0, -1, 1), abs=1e-6)
            checked += 1
    assert checked >= 20, checked
