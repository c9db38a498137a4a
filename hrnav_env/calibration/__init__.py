"""Calibration study of the collision-risk cost and of the crossing covariance.

``python -m hrnav_env.calibration --episodes N --out DIR [--json]`` rolls out non-reactive
policies, pairs every step's predicted risk with the realised event
(:func:`hrnav_env.safety.risk.conflict_event`) and every predicted crossing with where the
two actual trajectories crossed, and reports reliability, ECE, Brier, log-loss, AUROC and
the crossing ellipses' coverage by estimation method and against baselines.
"""
