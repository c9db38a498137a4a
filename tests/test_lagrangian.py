"""PPO-Lagrangian: the dual update and the callback that drives CostPenaltyReward."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

from agents.lagrangian import EpisodeCostCallback, LagrangianCallback, dual_update
from hrnav_env.safety.wrappers import CostPenaltyReward

EP_LEN = 5


class ConstantCostEnv(gym.Env):
    """Episodes of EP_LEN steps, reward 1 and cost ``cost`` every step."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)

    def __init__(self, cost: float):
        self.cost = cost
        self._t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._t = 0
        return np.zeros(2, dtype=np.float32), {}

    def step(self, action):
        self._t += 1
        return (np.zeros(2, dtype=np.float32), 1.0, self._t >= EP_LEN, False,
                {"cost": self.cost})


def _tiny_ppo(cost: float, lam0: float, n_envs: int = 2):
    torch.set_num_threads(1)
    venv = DummyVecEnv([lambda: CostPenaltyReward(ConstantCostEnv(cost), lam=lam0)
                        for _ in range(n_envs)])
    return PPO("MlpPolicy", venv, n_steps=16, batch_size=16, n_epochs=1, seed=0,
               device="cpu", policy_kwargs={"net_arch": [8]}), venv


def test_dual_update_projected_ascent():
    assert dual_update(1.0, 3.0, 1.0, 0.1, 10.0) == pytest.approx(1.2)   # over budget: up
    assert dual_update(1.0, 0.0, 1.0, 0.1, 10.0) == pytest.approx(0.9)   # under: down
    assert dual_update(0.05, 0.0, 1.0, 0.1, 10.0) == 0.0                 # never below 0
    assert dual_update(9.9, 100.0, 1.0, 0.1, 10.0) == 10.0               # capped


def test_multiplier_rises_over_budget_and_wrappers_see_it():
    cost = 0.5  # episode cost 2.5
    model, venv = _tiny_ppo(cost, lam0=0.0)
    cb = LagrangianCallback(cost_budget=1.0, lambda_init=0.0, lambda_lr=0.1, lambda_max=10.0)
    model.learn(16 * 2 * 4, callback=cb)
    assert len(cb.history) == 4
    lams = [h[2] for h in cb.history]
    assert all(b > a for a, b in zip([0.0, *lams[:-1]], lams, strict=True))
    for _, mean_cost, _ in cb.history:
        assert mean_cost == pytest.approx(cost * EP_LEN)
    assert cb.lam == pytest.approx(4 * 0.1 * (cost * EP_LEN - 1.0))
    # every env's wrapper took the new multiplier ...
    assert venv.get_attr("lam") == [pytest.approx(cb.lam)] * 2
    # ... and penalises with it
    wrapper = venv.envs[0]
    wrapper.reset()
    _, r, *_ = wrapper.step(np.zeros(2, dtype=np.float32))
    assert r == pytest.approx(1.0 - cb.lam * cost)


def test_multiplier_falls_under_budget_and_stays_nonnegative():
    model, venv = _tiny_ppo(0.1, lam0=0.3)  # episode cost 0.5, budget 5: excess -4.5
    cb = LagrangianCallback(cost_budget=5.0, lambda_init=0.3, lambda_lr=0.05, lambda_max=10.0)
    model.learn(16 * 2 * 4, callback=cb)
    lams = [h[2] for h in cb.history]
    assert lams[0] == pytest.approx(0.3 - 0.05 * 4.5)
    assert lams[1:] == [0.0] * (len(lams) - 1)
    assert min(lams) >= 0.0
    assert venv.get_attr("lam") == [0.0, 0.0]


def test_multiplier_capped_at_lambda_max():
    model, _ = _tiny_ppo(1.0, lam0=0.0)
    cb = LagrangianCallback(cost_budget=0.0, lambda_init=0.0, lambda_lr=1.0, lambda_max=0.2)
    model.learn(16 * 2 * 2, callback=cb)
    assert cb.lam == 0.2


def test_initial_multiplier_is_pushed_and_wrapper_is_required():
    model, venv = _tiny_ppo(0.1, lam0=0.0)
    cb = LagrangianCallback(cost_budget=0.5, lambda_init=0.7, lambda_lr=0.0 + 1e-9)
    model.learn(16, callback=cb)  # fewer steps than a rollout needs: one rollout
    assert venv.get_attr("lam")[0] == pytest.approx(cb.lam, abs=1e-6)

    plain = PPO("MlpPolicy", DummyVecEnv([lambda: ConstantCostEnv(0.1)]), n_steps=16,
                batch_size=16, n_epochs=1, device="cpu")
    with pytest.raises(ValueError, match="CostPenaltyReward"):
        plain.learn(16, callback=LagrangianCallback(cost_budget=0.5))


def test_episode_costs_tracked_across_rollout_boundaries():
    # n_steps=16 is not a multiple of the episode length: episodes straddle rollouts
    model, _ = _tiny_ppo(0.2, lam0=0.0, n_envs=1)
    cb = EpisodeCostCallback()
    model.learn(16 * 3, callback=cb)
    assert cb.last_rollout_costs
    assert cb.last_rollout_costs == [pytest.approx(0.2 * EP_LEN)] * len(cb.last_rollout_costs)


@pytest.mark.parametrize("kwargs", [
    {"cost_budget": -1.0}, {"cost_budget": 1.0, "lambda_lr": 0.0},
    {"cost_budget": 1.0, "lambda_init": 5.0, "lambda_max": 1.0},
    {"cost_budget": float("nan")},
])
def test_bad_parameters(kwargs):
    with pytest.raises(ValueError):
        LagrangianCallback(**kwargs)


@pytest.mark.parametrize("kwargs", [
    {"cost_budget": 1.0, "lambda_lr": 0.0},
    {"cost_budget": 1.0, "lambda_max": 0.0, "lambda_init": 0.0},
    {"cost_budget": 1.0, "lambda_init": 5.0, "lambda_max": 1.0},
    {"cost_budget": float("inf")},
    {"cost_budget": True},
])
def test_training_config_uses_the_callback_rules(kwargs):
    from agents.ppo import TrainingError, load_config, validate_variant_config

    section = load_config()["lagrangian"]
    validate_variant_config("lagrangian", section)
    LagrangianCallback(section["cost_budget"], section["lambda_init"], section["lambda_lr"],
                       section["lambda_max"])
    with pytest.raises(ValueError):
        LagrangianCallback(**{"lambda_init": 0.0, **kwargs})
    with pytest.raises(TrainingError):
        validate_variant_config("lagrangian", {**section, "lambda_init": 0.0, **kwargs})
