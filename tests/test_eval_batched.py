"""The batched evaluator (agents.evaluation.batched) against the single-env path."""

import math

import numpy as np
import pytest

from agents.baselines import GoToGoal, RiskYield
from agents.evaluation import batched, run_episodes

EPISODES, BATCH = 5, 3  # more episodes than envs: ended envs restart on the next seeds
SHORT = {"max_episode_steps": 90}  # some episodes hit the time limit


def _tiny_ppo(env_id):
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym
    from stable_baselines3 import PPO

    env = gym.make(env_id)
    return PPO("MlpPolicy", env, seed=3, device="cpu", n_steps=64, batch_size=32,
               policy_kwargs={"net_arch": [16]})


def _policies(env_id):
    return [("goto", GoToGoal()), ("risk_yield", RiskYield()), ("ppo", _tiny_ppo(env_id))]


def _kwargs(policy):
    kw = dict(SHORT)
    if hasattr(policy, "env_kwargs"):
        kw.update(policy.env_kwargs())
    return kw


def _same(a, b):
    assert [r.seed for r in a] == [r.seed for r in b]
    assert [r.to_dict() for r in a] == [r.to_dict() for r in b]
    assert [r.cost_bins for r in a] == [r.cost_bins for r in b]


def _close(a, b, tol=1e-6):
    assert [r.seed for r in a] == [r.seed for r in b]
    for x, y in zip(a, b, strict=True):
        assert (x.success, x.collision, x.timeout, x.steps) == \
            (y.success, y.collision, y.timeout, y.steps)
        assert x.cost_bins["count"] == y.cost_bins["count"]
        assert x.cost_bins["sum_events"] == y.cost_bins["sum_events"]
        for key in x.metrics:
            u, v = x.metrics[key], y.metrics[key]
            assert (math.isnan(u) and math.isnan(v)) or u == pytest.approx(v, rel=tol,
                                                                          abs=tol), key
        assert x.path_length == pytest.approx(y.path_length, rel=tol)
        assert x.cost == pytest.approx(y.cost, rel=tol, abs=tol)


@pytest.mark.parametrize("shield", [None, 0.2])
def test_crowd_batched_is_the_single_path_bit_for_bit(shield):
    for name, pol in _policies("HRCrowd-v0"):
        kw = _kwargs(pol)
        single = run_episodes(pol, kw, n_episodes=EPISODES, seed_start=70, shield=shield,
                              env_id="HRCrowd-v0", batch=None)
        vec = run_episodes(pol, kw, n_episodes=EPISODES, seed_start=70, shield=shield,
                           env_id="HRCrowd-v0", batch=BATCH)
        _same(single, vec)
        if shield is not None:
            assert sum(r.shield_steps for r in vec) > 0, name  # the shield did something
    assert any(r.timeout for r in vec) or any(r.collision for r in vec)


@pytest.mark.parametrize("shield", [None, 0.2])
def test_crossing_batched_agrees_with_the_scalar_single_env(shield):
    for _name, pol in _policies("HRCrossing-v0"):
        kw = _kwargs(pol)
        single = run_episodes(pol, kw, n_episodes=EPISODES, seed_start=40, shield=shield,
                              batch=None)
        vec = run_episodes(pol, kw, n_episodes=EPISODES, seed_start=40, shield=shield,
                           batch=BATCH)
        # ~1e-9 state gaps; a rule or shield choice at its threshold can then flip one step
        # (seen: RiskYield + shield, seed 40, cost 2e-5 relative), so equal outcomes and
        # lengths, numbers to 1e-4
        _close(single, vec, tol=1e-4)


def test_whole_batch_ppo_agrees_to_rounding():
    pol = _tiny_ppo("HRCrowd-v0")
    single = run_episodes(pol, SHORT, n_episodes=4, seed_start=9, env_id="HRCrowd-v0",
                          batch=None)
    fast = run_episodes(pol, SHORT, n_episodes=4, seed_start=9, env_id="HRCrowd-v0",
                        batch=4, exact=False)
    _close(single, fast, tol=1e-5)


def test_trajectories_are_the_same_episodes_and_arrays():
    kw = dict(n_episodes=6, seed_start=300, n_trajectories=2, shield=0.2)
    single = run_episodes(GoToGoal(), batch=None, **kw)
    vec = run_episodes(GoToGoal(), batch=4, **kw)
    rec_s = [r.seed for r in single if r.trajectory is not None]
    rec_v = [r.seed for r in vec if r.trajectory is not None]
    assert rec_s == rec_v and len(rec_s) == 2
    for x, y in zip(single, vec, strict=True):
        if x.trajectory is None:
            continue
        for key, arr in x.trajectory.items():
            np.testing.assert_allclose(np.asarray(y.trajectory[key], dtype=float),
                                       np.asarray(arr, dtype=float), rtol=1e-6, atol=1e-7,
                                       err_msg=key)


def test_crowd_trajectories_hold_every_pedestrian():
    kw = dict(n_episodes=3, seed_start=40, n_trajectories=2, env_id="HRCrowd-v0")
    single = run_episodes(GoToGoal(), batch=None, **kw)
    vec = run_episodes(GoToGoal(), batch=3, **kw)
    recorded = [r for r in single if r.trajectory is not None]
    assert len(recorded) == 2
    for x, y in zip(single, vec, strict=True):
        if x.trajectory is None:
            assert y.trajectory is None
            continue
        tr = x.trajectory
        n = x.steps + 1
        assert tr["pedestrians"].shape == (n, 5, 4) and tr["ped_goals"].shape == (5, 2)
        np.testing.assert_array_equal(tr["pedestrian"], tr["pedestrians"][:, 0])
        np.testing.assert_array_equal(tr["ped_goal"], tr["ped_goals"][0])
        # pedestrians walk toward their own goals: the goal gap shrinks for the walkers
        gap = np.linalg.norm(tr["pedestrians"][:, :, :2] - tr["ped_goals"], axis=-1)
        assert (gap[-1] <= gap[0] + 1e-9).sum() >= 3
        for key, arr in tr.items():
            np.testing.assert_array_equal(np.asarray(y.trajectory[key]), np.asarray(arr),
                                          err_msg=key)


def test_auto_batches_the_crowd_only(monkeypatch):
    calls = []
    real = batched.run_episodes_batched

    def spy(*args, **kwargs):
        calls.append(args[10])
        return real(*args, **kwargs)

    monkeypatch.setattr(batched, "run_episodes_batched", spy)
    crowd = run_episodes(GoToGoal(), SHORT, n_episodes=2, env_id="HRCrowd-v0")
    assert calls == ["HRCrowd-v0"]
    run_episodes(GoToGoal(), SHORT, n_episodes=2)  # HRCrossing-v0: the scalar single env
    assert calls == ["HRCrowd-v0"]
    _same(crowd, run_episodes(GoToGoal(), SHORT, n_episodes=2, env_id="HRCrowd-v0",
                              batch=None))


def test_bad_batch_arguments_raise_naming_them():
    for bad in (0, -1, 2.5, True, "yes", batched.MAX_BATCH + 1):
        with pytest.raises(ValueError, match="batch must be"):
            run_episodes(GoToGoal(), n_episodes=1, batch=bad)
    with pytest.raises(ValueError, match="exact must be a bool"):
        run_episodes(GoToGoal(), n_episodes=1, batch=2, exact=1)
    with pytest.raises(ValueError, match="native vector env"):
        run_episodes(GoToGoal(), n_episodes=1, env_id="CartPole-v1", batch=2)
    pol = _tiny_ppo("HRCrossing-v0")
    with pytest.raises(ValueError, match="deterministic=True"):
        run_episodes(pol, n_episodes=1, deterministic=False, batch=2)
