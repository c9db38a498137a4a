"""Wrappers that hand the cost to safe-RL code in the forms it expects."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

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


class _PenaltyWeight:
    """The ``lam`` attribute of the cost-penalty wrappers: one validation rule for both."""

    @property
    def lam(self) -> float:
        return self._lam

    @lam.setter
    def lam(self, value: float) -> None:
        self._lam = check_real(value, "lam", 0.0)


class CostPenaltyReward(_PenaltyWeight, gym.Wrapper):
    """Reward minus ``lam`` times the cost: ``r' = r - lam * info["cost"]``.

    ``lam`` is a finite real number >= 0 (Python or numpy; bools and strings are
    rejected) and may be changed between steps (a Lagrangian method sets it after each
    rollout). ``info["task_reward"]`` keeps the unpenalised reward.
    """

    def __init__(self, env: gym.Env, lam: float = 1.0):
        super().__init__(env)
        self.lam = lam

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["task_reward"] = reward
        return obs, reward - self._lam * float(info["cost"]), terminated, truncated, info


class VectorCostPenaltyReward(_PenaltyWeight, gym.vector.VectorWrapper):
    """:class:`CostPenaltyReward` for every env of a vector env (``HRCrossingVectorEnv``).

    Env ``i``'s reward becomes ``r_i - lam * cost_i`` in float64, the very operation the
    single wrapper does, so each row equals :class:`CostPenaltyReward`'s reward on the
    single env in the same state. ``cost_i`` is the cost of the step the reward belongs
    to: for an env that ended (and was reset in the same step) that is
    ``info["final_info"]["cost"]``, since ``info["cost"]`` then holds the new episode's
    reset row. ``info["task_reward"]`` (and, for ended envs,
    ``info["final_info"]["task_reward"]``) keeps the unpenalised rewards; ``lam`` as for
    :class:`CostPenaltyReward`, one weight for all envs.
    """

    def __init__(self, env: gym.vector.VectorEnv, lam: float = 1.0):
        gym.vector.VectorWrapper.__init__(self, env)
        self.lam = lam

    def step(self, actions):
        obs, reward, terminated, truncated, info = self.env.step(actions)
        reward = np.asarray(reward, dtype=np.float64)
        cost = np.array(info["cost"], dtype=np.float64)
        every = np.ones(len(reward), bool)
        info["task_reward"], info["_task_reward"] = reward.copy(), every
        done = np.asarray(terminated) | np.asarray(truncated)
        final = info.get("final_info")
        if done.any() and final is not None:
            cost[done] = np.asarray(final["cost"], dtype=np.float64)[done]
            final["task_reward"], final["_task_reward"] = reward.copy(), done.copy()
        return obs, reward - self._lam * cost, terminated, truncated, info
