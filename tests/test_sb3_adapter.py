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
