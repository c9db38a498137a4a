"""The SB3 VecEnv adapter of the vector env: infos list, terminal observations, PPO."""

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from hrnav_env.envs.sb3 import sb3_vec_env


def test_infos_carry_terminal_observation_truncation_cost_and_success():
    env = sb3_vec_env(num_envs=4, max_episode_steps=30)
    env.seed(3)
    obs = env.reset()
    assert obs.shape == (4, 20) and len(env.reset_infos) == 4
    ended = 0
    for _ in range(70):
        obs, rew, done, infos = env.step(np.tile(np.float32([1.0, 0.0]), (4, 1)))
        assert rew.shape == (4,) and done.dtype == np.bool_ and len(infos) == 4
        for i, info in enumerate(infos):
            assert 0.0 <= info["cost"] <= 1.0 and isinstance(info["is_success"], bool)
            assert set(info["costs"]) == {"risk", "collision", "discomfort"}
            if done[i]:
                ended += 1
                term_obs = info["terminal_observation"]
                assert term_obs.shape == (20,) and not np.array_equal(term_obs, obs[i])
                # the time limit truncates unless the episode ended on its own
                assert info["TimeLimit.truncated"] == (not (info["is_success"]
                                                            or info["collision"]))
            else:
                assert "terminal_observation" not in info
    assert ended >= 4


def test_infos_hold_each_envs_entry_of_the_vector_info_exactly():
    # the adapter's dicts against the definition: entry i of every copied array (nested
    # dicts entry by entry), as a Python scalar, and the ending step's for an ended env
    import gymnasium as gym

    from hrnav_env.envs.sb3 import INFO_KEYS
    from hrnav_env.safety import VectorCostPenaltyReward

    for wrap in (False, True):
        venv = gym.make_vec("HRCrossing-v0", num_envs=5, vectorization_mode="vector_entry_point",
                            max_episode_steps=25)
        if wrap:
            venv = VectorCostPenaltyReward(venv, 0.5)  # adds the optional task_reward
        env = sb3_vec_env(venv)
        env.seed(5)
        env.reset()
        rng = np.random.default_rng(0)
        seen_final = 0
        for _ in range(40):
            actions = rng.uniform(-1, 1, (5, 2)).astype(np.float32)
            # the same step taken by a twin vector env gives the raw info to compare with
            env.step_async(actions)
            captured = {}
            step = env.venv.step

            def spy(a, _step=step, _captured=captured):
                out = _step(a)
                _captured["info"] = out[4]
                return out

            env.venv.step = spy
            _, _, done, infos = env.step_wait()
            env.venv.step = step
            info = captured["info"]
            keys = INFO_KEYS + (("task_reward",) if wrap else ())
            for i, row in enumerate(infos):
                src = info["final_info"] if done[i] else info
                seen_final += bool(done[i])
                assert set(keys) <= set(row)
                for key in keys:
                    value = src[key]
                    if isinstance(value, dict):
                        want = {k: v[i].item() for k, v in value.items()
                                if not k.startswith("_")}
                    else:
                        want = value[i].item()
                    assert row[key] == want and type(row[key]) is type(want)
        assert seen_final >= 5


def test_same_seed_same_observations():
    a, b = sb3_vec_env(num_envs=2), sb3_vec_env(num_envs=2)
    a.seed(11)
    b.seed(11)
    np.testing.assert_array_equal(a.reset(), b.reset())


def test_rejects_other_envs():
    import gymnasium as gym

    with pytest.raises(ValueError, match="venv"):
        sb3_vec_env(gym.make("CartPole-v1"))


def test_ppo_learns_a_few_hundred_steps():
    from stable_baselines3 import PPO

    env = sb3_vec_env(num_envs=4)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=512)
    assert model.num_timesteps >= 512
    action, _ = model.predict(env.reset(), deterministic=True)
    assert action.shape == (4, 2)


# -- sharded over worker processes -------------------------------------------------------

def _shard(num_envs, lam=0.5, max_episode_steps=25):
    """A picklable shard factory: the adapter over a cost-penalised vector env."""
    from hrnav_env.envs import HRCrossingVectorEnv
    from hrnav_env.safety import VectorCostPenaltyReward

    venv = HRCrossingVectorEnv(num_envs=num_envs, max_episode_steps=max_episode_steps)
    return sb3_vec_env(VectorCostPenaltyReward(venv, lam))


def _broken_shard(num_envs):
    raise ValueError(f"no shard of {num_envs} envs today")


def _assert_same_infos(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert set(x) == set(y)
        for key in x:
            if key == "terminal_observation":
                np.testing.assert_array_equal(x[key], y[key])
            else:
                assert x[key] == y[key] and type(x[key]) is type(y[key])


def test_shard_sizes_split_evenly_and_reject_bad_counts():
    from hrnav_env.envs.sb3 import shard_sizes

    assert shard_sizes(5, 2) == [3, 2] and shard_sizes(256, 2) == [128, 128]
    assert shard_sizes(7, 3) == [3, 2, 2] and shard_sizes(4, 1) == [4]
    for n, w, what in ((4, 0, "workers must be an integer >= 1"),
                       (0, 1, "num_envs must be an integer >= 1"),
                       (3, 4, "workers must be at most num_envs"),
                       (4, 1.5, "workers must be an integer")):
        with pytest.raises(ValueError, match=what):
            shard_sizes(n, w)


def test_sharded_env_plays_what_one_adapter_plays_and_forwards_attributes():
    import functools

    from hrnav_env.envs.sb3 import sb3_sharded_vec_env
    from hrnav_env.safety import VectorCostPenaltyReward

    n = 5  # shards of 3 and 2 envs
    sharded = sb3_sharded_vec_env(functools.partial(_shard, lam=0.5), n, workers=2)
    try:
        one = _shard(n, lam=0.5)
        assert sharded.observation_space == one.observation_space
        assert sharded.action_space == one.action_space
        sharded.seed(21)
        one.seed(21)
        np.testing.assert_array_equal(sharded.reset(), one.reset())
        _assert_same_infos(sharded.reset_infos, one.reset_infos)
        rng = np.random.default_rng(4)
        ended = 0
        for _ in range(60):
            actions = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
            got, want = sharded.step(actions), one.step(actions)
            for a, b in zip(got[:3], want[:3], strict=True):
                np.testing.assert_array_equal(a, b)
            assert got[1].dtype == np.float32 and got[2].dtype == np.bool_
            _assert_same_infos(got[3], want[3])
            ended += int(got[2].sum())
        assert ended >= n  # every env went through the time limit's autoreset
        # attributes: each env's value, by global index, across the shards
        assert sharded.get_attr("lam") == [0.5] * n
        sharded.env_method("set_wrapper_attr", "lam", 2.0, indices=[3, 4])  # shard 1 only
        assert sharded.get_attr("lam") == [0.5, 0.5, 0.5, 2.0, 2.0]
        sharded.set_attr("lam", 1.0)
        assert sharded.get_attr("lam", indices=[4, 0]) == [1.0, 1.0]
        assert sharded.env_is_wrapped(VectorCostPenaltyReward) == [True] * n
        with pytest.raises(ValueError, match=r"indices must be env indices in \[0, 5\)"):
            sharded.get_attr("lam", indices=[5])
        # bad actions are named by their env's index in the whole, before any shard steps
        bad = np.zeros((n, 2), np.float32)
        bad[4, 1] = np.nan
        with pytest.raises(ValueError, match=r"actions\[4\] \(env 4\) must be finite"):
            sharded.step(bad)
        with pytest.raises(ValueError, match=r"shape \(5, 2\)"):
            sharded.step(np.zeros((4, 2), np.float32))
        with pytest.raises(ValueError, match="real numbers"):
            sharded.step(np.zeros((n, 2), bool))
        sharded.step(np.zeros((n, 2), np.float32))  # still usable after refusals
    finally:
        sharded.close()
    sharded.close()  # a second close does nothing
    assert all(not p.is_alive() for p in sharded.processes)


def test_sharded_env_reports_a_shard_that_cannot_be_built_or_dies():
    import functools

    from hrnav_env.envs.sb3 import sb3_sharded_vec_env

    with pytest.raises(ValueError, match="no shard of 2 envs today"):
        sb3_sharded_vec_env(_broken_shard, 4, workers=2)
    with pytest.raises(ValueError, match="make_shard must be a callable"):
        sb3_sharded_vec_env("HRCrossing-v0", 4)
    env = sb3_sharded_vec_env(functools.partial(_shard, lam=0.5), 2, workers=2)
    try:
        env.reset()
        assert len(env.processes) == 1  # shard 0 steps in this process
        env.processes[0].kill()
        env.processes[0].join()
        with pytest.raises(RuntimeError, match=r"shard worker .* has died"):
            env.step(np.zeros((2, 2), np.float32))
    finally:
        env.close()
