"""PPO-Lagrangian for ``HRCrossing-v0``: a small SB3 callback on top of ``CostPenaltyReward``.

The problem
-----------
Safe RL as a constrained MDP: maximise the expected task return ``J_R(pi)`` subject to
the expected episode cost ``J_C(pi) = E[sum_t c_t]`` (here ``c_t = info["cost"]``, the
collision risk in [0, 1]) staying at or below a budget ``d``. The Lagrangian relaxation
turns it into the saddle-point problem

    min_{lam >= 0} max_pi  J_R(pi) - lam * (J_C(pi) - d).

The method (Ray, Achiam & Amodei 2019, "Benchmarking Safe Exploration in Deep
Reinforcement Learning", PPO-Lagrangian; see also Stooke, Achiam & Abbeel 2020,
"Responsive Safety in Reinforcement Learning by PID Lagrangian Methods", whose plain
"gradient ascent on the multiplier" is what is done here)
-----------------------------------------------------------------------------------
* The *primal* step is ordinary PPO on the penalised reward ``r_t - lam * c_t``: every
  training env is wrapped in :class:`hrnav_env.safety.wrappers.CostPenaltyReward`, whose
  ``lam`` can be changed while training runs.
* The *dual* step runs after each rollout. The gradient of the Lagrangian with respect to
  ``lam`` is ``-(J_C - d)``; a projected (sub)gradient ascent step for the dual is

      lam <- clip(lam + lambda_lr * (mean_episode_cost - d), 0, lambda_max),

  with ``mean_episode_cost`` the mean of ``sum_t c_t`` over the episodes that *finished*
  during that rollout (a sample estimate of ``J_C`` under the current policy). The
  projection keeps the multiplier feasible (``lam >= 0``); ``lambda_max`` bounds it so a
  few very costly early rollouts cannot swamp the task reward for good.
* The new value is pushed into every env's ``CostPenaltyReward`` (through
  ``VecEnv.env_method("set_wrapper_attr", "lam", value)``, which finds the wrapper however
  deep it sits and works for ``DummyVecEnv`` and ``SubprocVecEnv`` alike).

A rollout in which no episode finished leaves ``lam`` unchanged (no estimate of the cost).
The advantage estimates in a rollout mix rewards penalised with the multiplier in force
when each step was taken; since ``lam`` changes only between rollouts, every rollout is
consistent.

TensorBoard (``self.logger.record``): ``cost/ep_cost_mean`` (mean episode cost of the
episodes finished in the rollout), ``cost/episodes`` and, for the Lagrangian,
``lagrangian/lambda`` and ``lagrangian/cost_budget``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback


class EpisodeCostCallback(BaseCallback):
    """Track the episode cost (sum of ``info["cost"]``) of every env of the training VecEnv.

    ``_on_step`` adds each env's step cost to a per-env accumulator and, where ``dones`` is
    set, closes that env's episode. After each rollout ``last_rollout_costs`` holds the
    costs of the episodes that finished in it, and their mean is logged as
    ``cost/ep_cost_mean``. Used alone for any variant (so every run logs its cost); the
    Lagrangian callback builds on it.
    """

    def __init__(self, verbose: int = 0):
        super().__init__(verbose)
        self._acc: np.ndarray | None = None
        self._finished: list[float] = []
        self.last_rollout_costs: list[float] = []
        self.last_mean_cost: float | None = None

    def _on_training_start(self) -> None:
        self._acc = np.zeros(self.training_env.num_envs, dtype=np.float64)

    def _on_rollout_start(self) -> None:
        self._finished = []

    def _on_step(self) -> bool:
        infos: Sequence[dict] = self.locals["infos"]
        dones = np.asarray(self.locals["dones"], dtype=bool)
        if self._acc is None or len(self._acc) != len(infos):
            self._acc = np.zeros(len(infos), dtype=np.float64)
        for i, info in enumerate(infos):
            self._acc[i] += float(info.get("cost", 0.0))
        for i in np.flatnonzero(dones):
            self._finished.append(float(self._acc[i]))
            self._acc[i] = 0.0
        return True

    def _on_rollout_end(self) -> None:
        self.last_rollout_costs = list(self._finished)
        if self.last_rollout_costs:
            self.last_mean_cost = float(np.mean(self.last_rollout_costs))
            self.logger.record("cost/ep_cost_mean", self.last_mean_cost)
        else:
            self.last_mean_cost = None
        self.logger.record("cost/episodes", len(self.last_rollout_costs))


def dual_update(lam: float, mean_cost: float, budget: float, lr: float,
                lam_max: float) -> float:
    """One projected gradient-ascent step on the multiplier (module docstring)."""
    return float(min(max(lam + lr * (mean_cost - budget), 0.0), lam_max))


def check_lagrangian_params(cost_budget, lambda_init, lambda_lr, lambda_max,
                            prefix: str = "") -> None:
    """Raise ``ValueError`` unless the PPO-Lagrangian parameters are usable.

    ``cost_budget`` and ``lambda_init`` must be finite numbers >= 0, ``lambda_lr`` and
    ``lambda_max`` finite numbers > 0, and ``lambda_init <= lambda_max``. ``prefix`` is
    put before each parameter name in the message (e.g. ``"lagrangian."`` for a config
    section). The one rule set of :class:`LagrangianCallback` and of the training config
    check (:func:`agents.ppo.validate_variant_config`).
    """
    for name, v, lo_ok in (("cost_budget", cost_budget, True),
                           ("lambda_init", lambda_init, True),
                           ("lambda_lr", lambda_lr, False),
                           ("lambda_max", lambda_max, False)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or v < 0 or (v == 0 and not lo_ok):
            cond = ">= 0" if lo_ok else "> 0"
            raise ValueError(f"{prefix}{name} must be a finite number {cond}; got {v!r}")
    if lambda_init > lambda_max:
        raise ValueError(f"{prefix}lambda_init ({lambda_init}) must be <= {prefix}lambda_max "
                         f"({lambda_max})")


class LagrangianCallback(EpisodeCostCallback):
    """Adapt the cost multiplier after every rollout and push it into the envs.

    Parameters
    ----------
    cost_budget : float
        Target mean episode cost ``d`` (>= 0), in units of summed per-step risk.
    lambda_init : float
        Starting multiplier (>= 0). Also used to resume a run with the saved multiplier.
    lambda_lr : float
        Step size of the dual ascent (> 0), multiplier units per unit of cost excess.
    lambda_max : float
        Upper bound of the multiplier (> 0).

    ``lam`` is the current multiplier; ``history`` lists ``(num_timesteps, mean_cost, lam)``
    after each update. The training envs must contain a ``CostPenaltyReward`` wrapper
    (checked when training starts).
    """

    def __init__(self, cost_budget: float, lambda_init: float = 0.0, lambda_lr: float = 0.05,
                 lambda_max: float = 10.0, verbose: int = 0):
        super().__init__(verbose)
        check_lagrangian_params(cost_budget, lambda_init, lambda_lr, lambda_max)
        self.cost_budget = float(cost_budget)
        self.lam = float(lambda_init)
        self.lambda_lr = float(lambda_lr)
        self.lambda_max = float(lambda_max)
        self.history: list[tuple[int, float, float]] = []

    def push_lambda(self) -> None:
        """Set ``lam`` in every env's ``CostPenaltyReward`` and check that they took it."""
        env = self.training_env
        env.env_method("set_wrapper_attr", "lam", self.lam)
        seen = env.get_attr("lam")
        if any(abs(float(v) - self.lam) > 1e-12 for v in seen):  # pragma: no cover
            raise RuntimeError(f"the envs did not take lam={self.lam}: they report {seen}")

    def _on_training_start(self) -> None:
        super()._on_training_start()
        try:
            self.training_env.get_attr("lam")
        except AttributeError as exc:
            raise ValueError("LagrangianCallback needs every training env wrapped in "
                             "CostPenaltyReward") from exc
        self.push_lambda()
        self._record()

    def _on_rollout_end(self) -> None:
        super()._on_rollout_end()
        if self.last_mean_cost is not None:
            self.lam = dual_update(self.lam, self.last_mean_cost, self.cost_budget,
                                   self.lambda_lr, self.lambda_max)
            self.history.append((int(self.num_timesteps), self.last_mean_cost, self.lam))
            self.push_lambda()
        self._record()

    def _record(self) -> None:
        self.logger.record("lagrangian/lambda", self.lam)
        self.logger.record("lagrangian/cost_budget", self.cost_budget)


__all__ = ["EpisodeCostCallback", "LagrangianCallback", "check_lagrangian_params", "dual_update"]
