"""Training on the native vector env: the vector cost penalty, the adapter's attribute
lookups, ``vec_env: native`` in agents/ppo.py and the Lagrangian on top of it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch
from stable_baselines3 import PPO

from agents.lagrangian import LagrangianCallback
from agents.ppo import TrainingError, build_vec_env, load_config, train_variant
from hrnav_env.envs import HRCrossingVectorEnv
from hrnav_env.envs.sb3 import sb3_vec_env
from hrnav_env.safety.wrappers import CostPenaltyReward, VectorCostPenaltyReward

LAM = 2.5


def _charge(n: int, steps: int, seed: int = 0) -> np.ndarray:
    """Actions that drive the robots on (full speed, a mild turn) with some noise, so that
    episodes end by collisions and time limits with a cost at the ending step."""
    rng = np.random.default_rng(seed)
    a = np.empty((steps, n, 2), np.float32)
    a[..., 0] = rng.uniform(0.6, 1.0, (steps, n))
    a[..., 1] = rng.uniform(-0.3, 0.3, (steps, n))
    return a


def test_vector_penalty_equals_single_wrapper_per_env():
    n, steps, seed, limit = 4, 160, 7, 60
    vec = VectorCostPenaltyReward(HRCrossingVectorEnv(num_envs=n, max_episode_steps=limit),
                                  lam=LAM)
    singles = [CostPenaltyReward(gym.make("HRCrossing-v0", max_episode_steps=limit), lam=LAM)
               for _ in range(n)]
    vec.reset(seed=seed)
    for i, env in enumerate(singles):
        env.reset(seed=seed + i)
    ended_with_cost = 0
    for a in _charge(n, steps):
        _, rew, term, trunc, info = vec.step(a)
        for i, env in enumerate(singles):
            _, r, t, tr, inf = env.step(a[i])
            assert (t, tr) == (term[i], trunc[i])
            done = t or tr
            where = info["final_info"] if done else info
            # the wrapper's own rule, exactly, with the cost of the step the reward is for
            assert rew[i] == where["task_reward"][i] - LAM * where["cost"][i]
            # and the single wrapper's numbers (the envs agree to ~5e-9 with sigma points)
            assert rew[i] == pytest.approx(r, abs=1e-7)
            assert where["task_reward"][i] == pytest.approx(inf["task_reward"], abs=1e-7)
            if done:
                ended_with_cost += inf["cost"] > 1e-3
                env.reset()
    # the ending step's cost (final_info), not the new episode's reset row, is charged
    assert ended_with_cost >= 1


def test_vector_penalty_checks_lam():
    env = HRCrossingVectorEnv(num_envs=2)
    for bad in (-1.0, float("nan"), True, "1"):
        with pytest.raises(ValueError, match="lam"):
            VectorCostPenaltyReward(env, lam=bad)


def test_adapter_keeps_wrappers_and_finds_their_attributes():
    venv = sb3_vec_env(VectorCostPenaltyReward(HRCrossingVectorEnv(num_envs=3), lam=0.5))
    assert venv.get_attr("lam") == [0.5] * 3
    venv.env_method("set_wrapper_attr", "lam", 1.5)
    assert venv.get_attr("lam") == [1.5] * 3
    assert venv.env_method("get_wrapper_attr", "lam") == [1.5] * 3
    # attributes of the base env are found through the wrapper
    assert venv.get_attr("max_episode_steps")[0] == venv.venv.unwrapped.max_episode_steps
    assert venv.env_is_wrapped(VectorCostPenaltyReward) == [True] * 3
    venv.seed(0)
    venv.reset()
    _, _, _, infos = venv.step(np.zeros((3, 2), np.float32))
    assert all("task_reward" in d for d in infos)


def test_native_equals_dummy_for_the_same_seed():
    args = ({"env_kwargs": {}}, 3)
    nat = build_vec_env({**args[0], "vec_env": "native"}, args[1], seed=5, cost_lambda=1.0)
    dum = build_vec_env({**args[0], "vec_env": "dummy"}, args[1], seed=5, cost_lambda=1.0)
    np.testing.assert_allclose(nat.reset(), dum.reset(), atol=1e-6)
    ended = 0
    for a in _charge(3, 300, seed=1):
        on, rn, dn, inn = nat.step(a)
        od, rd, dd, ind = dum.step(a)
        np.testing.assert_array_equal(dn, dd)
        np.testing.assert_allclose(on, od, atol=1e-6)
        np.testing.assert_allclose(rn, rd, atol=1e-6)
        for x, y in zip(inn, ind, strict=True):
            assert x["cost"] == pytest.approx(y["cost"], abs=1e-7)
            assert x["is_success"] == y["is_success"]
            if "terminal_observation" in y:
                ended += 1
                assert x["TimeLimit.truncated"] == y["TimeLimit.truncated"]
                np.testing.assert_allclose(x["terminal_observation"],
                                           y["terminal_observation"], atol=1e-6)
    assert ended >= 3
    nat.close()
    dum.close()


def test_lagrangian_pushes_lambda_into_the_native_env():
    torch.set_num_threads(1)
    env = build_vec_env({"env_kwargs": {"max_episode_steps": 20}, "vec_env": "native"}, 2,
                        seed=0, cost_lambda=0.0)
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=32, n_epochs=1, seed=0,
                device="cpu", policy_kwargs={"net_arch": [8]})
    cb = LagrangianCallback(cost_budget=0.0, lambda_init=0.0, lambda_lr=0.5, lambda_max=10.0)
    model.learn(32 * 2 * 3, callback=cb)
    assert cb.history, "no rollout finished an episode"
    assert cb.lam > 0.0  # any cost is over a zero budget
    assert env.get_attr("lam") == [cb.lam] * 2


def test_train_variant_native_checkpoints_and_resumes(tmp_path):
    cfg = load_config()
    vcfg = {**cfg["lagrangian"], "vec_env": "native", "n_envs": 2, "n_steps": 64,
            "batch_size": 64, "n_epochs": 1, "checkpoint_freq": 128}
    st = train_variant("lagrangian", {"lagrangian": vcfg}, timesteps=256, run_dir=tmp_path,
                       progress=False, tensorboard=False, log=lambda _m: None)
    assert st["completed"] and st["num_timesteps"] >= 256 and st["lambda"] is not None
    assert list((tmp_path / "lagrangian" / "checkpoints").glob("ppo_*_steps.zip"))
    st2 = train_variant("lagrangian", {"lagrangian": vcfg}, timesteps=512, run_dir=tmp_path,
                        resume=True, progress=False, tensorboard=False, log=lambda _m: None)
    assert st2["num_timesteps"] >= 512 and len(st2["sessions"]) == 2


def test_unknown_vec_env_is_refused():
    cfg = load_config()
    with pytest.raises(TrainingError, match="vec_env must be one of"):
        train_variant("naive", {"naive": {**cfg["naive"], "vec_env": "threads"}},
                      timesteps=64, progress=False, tensorboard=False)


@pytest.mark.parametrize("vec_env", ["native", "dummy"])
def test_a_section_env_id_trains_on_the_crowd(tmp_path, vec_env):
    """env_id: HRCrowd-v0 trains on its own observation (86 entries at K = 5), on the
    native vector env or on single envs, and resumes against the same env."""
    cfg = load_config()
    vcfg = {**cfg["risk_aware"], "env_id": "HRCrowd-v0", "vec_env": vec_env, "n_envs": 2,
            "n_steps": 64, "batch_size": 64, "n_epochs": 1}
    st = train_variant("risk_aware", {"risk_aware": vcfg}, timesteps=128, run_dir=tmp_path,
                       progress=False, tensorboard=False, log=lambda _m: None)
    assert st["completed"]
    model = PPO.load(tmp_path / "risk_aware" / "model.zip")
    assert model.observation_space == gym.make("HRCrowd-v0").observation_space
    st2 = train_variant("risk_aware", {"risk_aware": vcfg}, timesteps=256, run_dir=tmp_path,
                        resume=True, progress=False, tensorboard=False, log=lambda _m: None)
    assert st2["num_timesteps"] >= 256
    # the same model is no HRCrossing-v0 model: resuming it there is refused
    from agents.ppo import check_resumable

    with pytest.raises(TrainingError, match="incompatible"):
        check_resumable("risk_aware", {**vcfg, "env_id": "HRCrossing-v0"}, tmp_path)


def test_unknown_env_id_is_refused():
    cfg = load_config()
    with pytest.raises(TrainingError, match="env_id must be one of"):
        train_variant("naive", {"naive": {**cfg["naive"], "env_id": "CartPole-v1"}},
                      timesteps=64, progress=False, tensorboard=False)


def test_training_benchmark_quick_mode_runs():
    import os
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    res = subprocess.run([sys.executable, str(repo / "benchmarks" / "bench_training.py"),
                          "--quick"], cwd=repo, capture_output=True, text=True, timeout=300,
                         env={**os.environ, "PYTHONUNBUFFERED": "1"})
    assert res.returncode == 0, res.stdout + res.stderr
    rows = {line.split()[0]: line for line in res.stdout.splitlines() if line.strip()}
    assert {"dummy", "native"} <= set(rows) and "vs dummy" in res.stdout


def test_env_workers_shard_the_native_env_and_train_the_lagrangian(tmp_path):
    """env_workers: 2 splits the native env over two worker processes: the same episodes
    as one native env for the same seed, the multiplier pushed into every shard, and a
    Lagrangian run that checkpoints, with the workers closed after it."""
    base = {"env_kwargs": {"max_episode_steps": 20}, "vec_env": "native"}
    one = build_vec_env(base, 3, seed=5, cost_lambda=1.0)
    two = build_vec_env({**base, "env_workers": 2}, 3, seed=5, cost_lambda=1.0)
    try:
        np.testing.assert_array_equal(one.reset(), two.reset())
        ended = 0
        for a in _charge(3, 60, seed=2):
            o1, r1, d1, i1 = one.step(a)
            o2, r2, d2, i2 = two.step(a)
            for x, y in ((o1, o2), (r1, r2), (d1, d2)):
                np.testing.assert_array_equal(x, y)
            for x, y in zip(i1, i2, strict=True):
                assert x["cost"] == y["cost"] and x["is_success"] == y["is_success"]
                if "terminal_observation" in x:
                    ended += 1
                    np.testing.assert_array_equal(x["terminal_observation"],
                                                  y["terminal_observation"])
        assert ended >= 3
        two.env_method("set_wrapper_attr", "lam", 0.25)
        assert two.get_attr("lam") == [0.25] * 3
    finally:
        one.close()
        two.close()
    cfg = load_config()
    vcfg = {**cfg["lagrangian"], "vec_env": "native", "env_workers": 2, "n_envs": 2,
            "n_steps": 64, "batch_size": 64, "n_epochs": 1, "checkpoint_freq": 128}
    st = train_variant("lagrangian", {"lagrangian": vcfg}, timesteps=256, run_dir=tmp_path,
                       progress=False, tensorboard=False, log=lambda _m: None)
    assert st["completed"] and st["num_timesteps"] >= 256 and st["lambda"] is not None
    assert list((tmp_path / "lagrangian" / "checkpoints").glob("ppo_*_steps.zip"))


@pytest.mark.parametrize(("over", "what"), [
    ({"env_workers": 0}, "env_workers must be an integer >= 1"),
    ({"env_workers": True}, "env_workers must be an integer >= 1"),
    ({"env_workers": 2, "vec_env": "dummy"}, "env_workers > 1 needs vec_env: native"),
    ({"env_workers": 9, "vec_env": "native", "n_envs": 8}, "at most n_envs"),
])
def test_bad_env_workers_are_refused(over, what):
    cfg = load_config()
    with pytest.raises(TrainingError, match=what):
        train_variant("naive", {"naive": {**cfg["naive"], **over}}, timesteps=64,
                      progress=False, tensorboard=False)
