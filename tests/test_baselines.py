"""Rule-based baselines: interface, observation checks, batching, and that yielding helps."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hrnav_env  # noqa: F401  (registers HRCrossing-v0)
from agents.baselines import (
    OBSERVATION_ENV_KWARGS,
    OBSERVATION_SIZES,
    GoToGoal,
    RiskYield,
    TTCYield,
    observation_mode,
)
from agents.evaluate import run_episodes, summarize

N_SEEDS = 40
# training-range seeds (below EVAL_SEED_START), not the evaluation seeds
SEED_START = 5_000


def test_names_and_required_observations():
    for cls, mode in ((GoToGoal, "naive"), (TTCYield, "mean_only"), (RiskYield, "full")):
        b = cls()
        assert b.required_obs == mode and isinstance(b.name, str) and b.name
        assert b.n_obs_required == OBSERVATION_SIZES[mode]
        env = gym.make("HRCrossing-v0", **b.env_kwargs())
        assert env.observation_space.shape == (OBSERVATION_SIZES[mode],)
        obs, _ = env.reset(seed=0)
        action, state = b.predict(obs)
        assert state is None
        assert action.shape == (2,) and action.dtype == np.float32
        assert env.action_space.contains(action)
        env.close()
    assert OBSERVATION_ENV_KWARGS["naive"] == {"observe_crossing": False}
    assert observation_mode(16) == "mean_only"
    with pytest.raises(ValueError):
        observation_mode(12)


def test_go_to_goal_on_every_observation_mode():
    for kwargs in OBSERVATION_ENV_KWARGS.values():
        env = gym.make("HRCrossing-v0", **kwargs)
        obs, _ = env.reset(seed=1)
        a, _ = GoToGoal().predict(obs)
        assert a[0] == 1.0 and -1.0 <= a[1] <= 1.0
        env.close()


@pytest.mark.parametrize("cls", [TTCYield, RiskYield])
def test_yielding_baselines_reject_naive_observation(cls):
    env = gym.make("HRCrossing-v0", observe_crossing=False)
    obs, _ = env.reset(seed=0)
    env.close()
    with pytest.raises(ValueError, match="observation"):
        cls().predict(obs)
    with pytest.raises(ValueError):
        cls().predict(np.stack([obs, obs]))
    with pytest.raises(ValueError):
        run_episodes(cls(), {"observe_crossing": False}, n_episodes=1)


def test_risk_yield_rejects_mean_only_observation():
    with pytest.raises(ValueError, match="full"):
        RiskYield().predict(np.zeros(16, dtype=np.float32))
    TTCYield().predict(np.zeros(16, dtype=np.float32))  # enough for TTC


def test_bad_shapes_and_parameters():
    with pytest.raises(ValueError):
        GoToGoal().predict(np.zeros((2, 3, 20)))
    with pytest.raises(ValueError):
        GoToGoal().predict(np.full(20, np.nan))
    with pytest.raises(ValueError):
        RiskYield(risk_low=0.5, risk_high=0.2)
    with pytest.raises(ValueError):
        TTCYield(window=-1.0)


def _observations(n_steps: int = 60) -> np.ndarray:
    """Real observations from a few episodes plus random vectors in the Box."""
    env = gym.make("HRCrossing-v0")
    rows = []
    pol = GoToGoal()
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        for _ in range(n_steps):
            rows.append(obs)
            obs, _, term, trunc, _ = env.step(pol.predict(obs)[0])
            if term or trunc:
                break
    env.close()
    rng = np.random.default_rng(0)
    rand = rng.uniform(-1, 1, (50, 20)).astype(np.float32)
    rand[:, 15] = rng.integers(0, 2, 50)  # valid flag
    rand[:, 19] = rng.uniform(0, 1, 50)  # risk
    return np.vstack([np.array(rows), rand])


@pytest.mark.parametrize("policy", [GoToGoal(), TTCYield(), RiskYield(),
                                    RiskYield(detour_gain=0.5), TTCYield(guard=False)])
def test_batched_predict_equals_per_row(policy):
    obs = _observations()
    batch, _ = policy.predict(obs)
    assert batch.shape == (len(obs), 2) and batch.dtype == np.float32
    rows = np.array([policy.predict(o)[0] for o in obs])
    np.testing.assert_array_equal(batch, rows)
    assert np.all(np.abs(batch) <= 1.0)
    again, _ = policy.predict(obs, deterministic=False)
    np.testing.assert_array_equal(batch, again)  # deterministic policies


def test_risk_yield_slows_with_risk():
    obs = np.zeros((5, 20), dtype=np.float32)
    obs[:, 1] = 1.0  # goal straight ahead
    obs[:, 5] = 1.0  # pedestrian far ahead (guard quiet)
    obs[:, 15] = 1.0
    obs[:, 19] = [0.0, 0.02, 0.06, 0.1, 0.5]
    a, _ = RiskYield(risk_low=0.02, risk_high=0.1).predict(obs)
    np.testing.assert_allclose(a[:, 0], [1.0, 1.0, 0.0, -1.0, -1.0], atol=1e-6)
    np.testing.assert_allclose(a[:, 1], 0.0)


def test_ttc_stops_only_in_the_window():
    obs = np.zeros((3, 16), dtype=np.float32)
    obs[:, 1] = 1.0
    obs[:, 5] = 1.0
    obs[:, 15] = 1.0
    obs[:, 11] = 3.0 / 15.0  # robot 3 m before the crossing: 3 s at 1 m/s
    obs[:, 14] = np.array([3.5, 6.0, 0.5]) / 10.0  # pedestrian's time to it
    a, _ = TTCYield(window=1.5).predict(obs)
    np.testing.assert_array_equal(a[:, 0], [-1.0, 1.0, 1.0])


def test_yielding_collides_less_than_go_to_goal():
    goto = run_episodes(GoToGoal(), n_episodes=N_SEEDS, seed_start=SEED_START)
    risk = run_episodes(RiskYield(), n_episodes=N_SEEDS, seed_start=SEED_START)
    sg, sr = summarize(goto), summarize(risk)
    assert sg["collision"]["count"] >= 4  # the scenario does produce conflicts
    assert sr["collision"]["count"] <= sg["collision"]["count"] / 2
    no_collision = [r for r in goto if not r.collision]
    assert sum(r.success for r in no_collision) >= 0.9 * len(no_collision)
    # yielding costs some time but reaches the goal
    assert sr["success"]["rate"] >= 0.9


def test_hard_coded_scales_match_the_env_defaults():
    from agents import baselines
    from hrnav_env import HRCrossingConfig

    cfg = HRCrossingConfig()
    assert baselines.DISTANCE_SCALE == cfg.observation.distance_scale
    assert baselines.TIME_SCALE == cfg.observation.time_scale
    assert baselines.MAX_V == cfg.robot.max_v
    assert baselines.MAX_OMEGA == cfg.robot.max_omega
    # ped_vx, ped_vy are divided by max_v + the pedestrian's top walking speed
    assert baselines.VELOCITY_SCALE == cfg.robot.max_v + cfg.pedestrian.speed_range[1]
