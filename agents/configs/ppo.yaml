# PPO hyperparameters for HRCrossing-v0, keyed by training variant (rl-baselines3-zoo style).
#
# Variants
#   naive       the naive observation (goal, own motion, tracked pedestrian; 9 entries:
#               env_kwargs observe_crossing: false) and the pure task reward.
#   risk_aware  the full observation (crossing mean + covariance + risk; 20 entries) and a
#               fixed risk penalty: reward - cost_lambda * info["cost"] (CostPenaltyReward).
#   lagrangian  the full observation and an adaptive penalty (PPO-Lagrangian,
#               agents/lagrangian.py): the multiplier follows the episode cost to cost_budget.
#
# Keys of a variant
#   env_kwargs      gym.make("HRCrossing-v0", **env_kwargs) overrides (train.py --env adds more)
#   n_envs          parallel training envs; vec_env: dummy (one process), subproc (one
#                   process per env) or native (all envs in one HRCrossingVectorEnv, the
#                   same episodes as dummy for the same seed to rounding; faster only for
#                   large n_envs: python benchmarks/bench_training.py)
#   env_workers     native only: split the n_envs into this many shards, one vector env
#                   each, the first in the training process and the others in worker
#                   processes, stepping at the same time (default 1: one, in process)
#   n_timesteps     default training budget (env steps over all envs)
#   checkpoint_freq save a checkpoint every this many env steps (all envs together)
#   policy, policy_kwargs and the PPO arguments: passed to stable_baselines3.PPO as they are
#   per_env         {env id: settings}: replaces the variant's settings when it trains on
#                   that env (env_kwargs merged key by key); e.g. HRCrowd-v0 below
#
# The default budgets are sized so that `python train.py` (naive + risk_aware, then the
# 500-episode evaluation) takes about 10 minutes on a 2-core CPU (~4-5k env steps/s per
# PPO run with torch on one thread; the env alone steps at ~15k/s).

# shared PPO settings (YAML anchor; merged into each variant below)
_ppo: &ppo
  n_envs: 8
  vec_env: dummy
  n_timesteps: 1000000
  checkpoint_freq: 100000
  policy: MlpPolicy
  policy_kwargs:
    net_arch: [64, 64]
  learning_rate: 3.0e-4
  n_steps: 256          # per env: a rollout is n_envs * n_steps = 2048 steps
  batch_size: 512
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5

naive:
  <<: *ppo
  env_kwargs:
    observe_crossing: false
  # HRCrowd-v0's single env is the N = 1 view of the batched engine (~1.5-2.3 ms a step),
  # so every variant trains it on one native vector env of n_envs
  per_env:
    HRCrowd-v0: {vec_env: native}

risk_aware:
  <<: *ppo
  env_kwargs: {}
  # Fixed weight of the risk penalty: the training reward is r - cost_lambda * cost with
  # cost = info["cost"], the per-step collision risk in [0, 1]. A step at risk 1 then costs
  # as much as cost_lambda metres of progress; a collision costs 10 (reward.collision) and a
  # typical conflict accumulates a risk of 5-15 over its steps, so 1.0 makes the agent yield
  # to a likely conflict without making it afraid of every pedestrian.
  cost_lambda: 1.0
  # HRCrowd-v0 (5 pedestrians crossing the robot's path at once): with cost_lambda 1.0
  # and the default time penalty (-0.01 per step) PPO learns to stand still before it
  # ever reaches the goal (the 5-seed run before this block: 22 % success, 77 % timeouts)
  # although "wait, then drive" succeeds in 100 % of the episodes; waiting at the start
  # costs an episode cost of ~6 (GoToGoal: ~27; with the cost that stands a stopping robot
  # at its stopping point, 5.4 for "wait 10 s, then GoToGoal", 100 % success, fit seeds).
  # A lighter penalty alone still froze
  # (0.3: no success in 92k steps); with a time penalty of 0.05 per step, standing still
  # for the whole episode costs as much as a collision (probe, seed 0: 85 % training
  # success after 150k steps).
  per_env:
    HRCrowd-v0:
      vec_env: native
      cost_lambda: 0.3
      env_kwargs: {reward: {time: -0.05}}

lagrangian:
  <<: *ppo
  env_kwargs: {}
  # Target mean episode cost (sum over an episode of the per-step risk in [0, 1]) of the
  # training episodes. For scale, with the calibrated arrival-time cost (500 evaluation
  # episodes): GoToGoal 15.9, the naive PPO 2.65, risk_aware (cost_lambda 1.0) 0.33. With
  # the earlier cost a budget of 0.3 was right; with the calibrated one it drove lambda to
  # 5.1 and the policy to 13.3 s to the goal (risk_aware: 8.2 s), so the budget is 0.5.
  # The final policy is evaluated deterministically on other seeds, which can land a
  # little above the training average (the multiplier oscillates around the budget).
  cost_budget: 0.5
  lambda_init: 1.0       # start at the risk_aware weight; the dual ascent then adapts it
  # multiplier change per unit of episode-cost excess, per rollout (~20 episodes). 0.05
  # overshot early (lambda ~3.6) and then oscillated around the budget; the final policy
  # sat at a low point (eval cost 0.39 > 0.3). 0.02 settles smoothly (eval cost 0.28).
  lambda_lr: 0.02
  lambda_max: 10.0
  # HRCrowd-v0: the budget above is out of reach in a crowd (a robot that waits at its
  # start until the crowd has passed accrues an episode cost of ~6; 5.4 since a stopping
  # robot is scored standing, which keeps "wait, then drive" within 6), so the multiplier ran
  # to lambda_max and the policy froze (0-6 % success over 5 seeds). Budget 6, and the
  # multiplier starts at 0 and rises slowly, so the policy learns to reach the goal before
  # the penalty bites (probe, seed 0: 96 % training success, 4 % collisions at 150k steps).
  per_env:
    HRCrowd-v0: {vec_env: native, cost_budget: 6.0, lambda_init: 0.0, lambda_lr: 0.0005}

# Evaluation after training (train.py)
evaluation:
  n_episodes: 500
  shield_threshold: 0.2    # the shielded naive PPO: SafetyShield(threshold=0.2)
  n_trajectories: 3
  reference: naive
