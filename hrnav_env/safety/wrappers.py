"""Wrappers that hand the cost to safe-RL code in the forms it expects."""

from __future__ import annotations

import gymnasium as gym

from .._validate import check_real


class SafetyGymnasiumWrapper(gym.Wrapper):
    """Safety-Gymnasium's 6-tuple step: ``(obs, reward, cost, terminated, truncated, info)``.

    ``cost`` is ``info["cost"]`` (the collision-risk cost in [0, 1]). ``reset`` is
    unchanged. Note that this no longer satisfies Gymnasium's 5-tuple API, by design: it is
    for safe-RL libraries that consume the 6-tuple.
    """

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, float(info["cost"]), terminated, truncated, info


class CostPenaltyReward(gym.Wrapper):
    """Reward minus ``lam`` times the cost: ``r' = r - lam * info["cost"]``.

    ``lam`` is a finite real number >= 0 (Python or numpy; bools and strings are
    rejected) and may be changed between steps (a Lagrangian method sets it after each
    rollout). ``info["task_reward"]`` keeps the unpenalised reward.
    """

    def __init__(self, env: gym.Env, lam: float = 1.0):
        super().__init__(env)
        self.lam = lam

    @property
    def lam(self) -> float:
        return self._lam

    @lam.setter
    def lam(self, value: float) -> None:
        self._lam = check_real(value, "lam", 0.0)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["task_reward"] = reward
        return obs, reward - self._lam * float(info["cost"]), terminated, truncated, info
