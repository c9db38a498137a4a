"""Evaluation of hrnav policies: episodes, metrics with CIs, paired tests, report, plots.

Modules by role: :mod:`.episodes` (running episodes, :class:`EpisodeResult`),
:mod:`.batched` (the same episodes B at a time on the native vector env),
:mod:`.statistics` (intervals, tests, summaries), :mod:`.report` (several policies on the
same seeds, the markdown table and the report folder), :mod:`.plots`, :mod:`.sweeps` (over
heading noise and methods) and :mod:`.cli` (``python -m agents.evaluate``).

Any object with Stable-Baselines3's ``predict(obs, state=None, episode_start=None,
deterministic=True) -> (action, state)`` is a *policy*: a trained ``PPO`` model or one of
the rule-based baselines of :mod:`agents.baselines`.

Seeds
-----
Episode ``i`` of an evaluation is ``env.reset(seed=EVAL_SEED_START + i)`` with
``EVAL_SEED_START = 1_000_000``; the environment is built once per run and reseeded at
every episode, so an episode is a function of its seed only and the same seeds give the
same table (tested). Training code must use seeds below ``EVAL_SEED_START`` (and the
baselines' thresholds were tuned on seeds 0-999), so evaluation episodes are never seen in
training or tuning. All policies of one :func:`evaluate_policies` call run on the same
seeds, which is what makes the paired tests of :func:`paired_comparison` valid.

Metrics (per episode: :class:`EpisodeResult`; aggregated: :func:`summarize`)
-------
* success: ``info["is_success"]`` (goal reached); collision: ``info["collision"]`` (a
  contact; the episode terminates on it, so it counts once); timeout: truncated by the
  time limit without either.
* time to goal (s): ``steps * control_dt`` of successful episodes (``control_dt`` = 0.12 s
  by default); reported as a mean over successes.
* min separation (m): ``info["min_separation"]`` at the end (smallest body-to-body gap).
* discomfort: steps with ``info["costs"]["discomfort"]`` (centre distance below the
  personal-space distance); an episode "has discomfort" if any step does.
* cost: the sum of ``info["cost"]`` (collision risk) over the episode; ``mean_cost`` per
  step.
* path length (m): the robot's travelled distance (``info["robot"]`` positions).
* shield steps: steps where :class:`hrnav_env.safety.SafetyShield` changed the action.
* social-navigation metrics (SPL, speed, acceleration, jerk, min distance, personal-space
  compliance, time to collision, cost rate): :attr:`EpisodeResult.metrics` of every
  episode, :mod:`agents.metrics` for their definitions; ``summarize(...)["social"]``.

Statistics: rates get Wilson score 95 % intervals (:func:`wilson_interval`); means get
percentile-bootstrap 95 % intervals (2000 resamples, fixed RNG seed 0, so they are
reproducible). Paired comparisons on the same seeds use McNemar's exact test on
collisions and on successes (a two-sided binomial test on the discordant pairs) and a
paired bootstrap interval for the time-to-goal difference on the episodes both succeeded.

Command line (see ``python -m agents.evaluate --help``)::

    python -m agents.evaluate --policies goto,ttc,risk_yield,goto_shield --episodes 300 \
        --out runs/eval
    python -m agents.evaluate --policies goto,risk_yield,naive,risk_aware --sweep \
        --episodes 200 --out runs/sweep

PPO names (``naive``, ``risk_aware``, ``lagrangian``, ``mean_only``, ``naive_shield``)
load ``<models>/<name>.zip`` (``naive_shield``: ``naive.zip`` run under the shield at 0.2)
with :func:`agents.ppo.load_model` (``PPO.load`` on the CPU); missing or unloadable files
are skipped with a note.
"""

from .batched import AUTO_BATCH, run_episodes_batched
from .cli import (
    BASELINE_POLICIES,
    DEFAULT_POLICIES,
    PPO_POLICIES,
    build_policies,
    heading_std_list,
    main,
)
from .episodes import DEFAULT_ENV_ID, EVAL_SEED_START, EpisodeResult, make_env, run_episodes
from .plots import (
    MARKERS,
    PALETTE,
    PLOT_STYLE,
    new_figure,
    plot_rates,
    plot_sweep,
    plot_tradeoff,
    plot_trajectories,
    save_figure,
)
from .report import evaluate_policies, format_p, markdown_table, write_report
from .statistics import (
    bootstrap_mean_ci,
    mcnemar_exact,
    paired_comparison,
    summarize,
    wilson_interval,
)
from .sweeps import sweep

__all__ = [
    "AUTO_BATCH",
    "BASELINE_POLICIES",
    "DEFAULT_ENV_ID",
    "DEFAULT_POLICIES",
    "EVAL_SEED_START",
    "MARKERS",
    "PALETTE",
    "PLOT_STYLE",
    "PPO_POLICIES",
    "EpisodeResult",
    "bootstrap_mean_ci",
    "build_policies",
    "evaluate_policies",
    "format_p",
    "heading_std_list",
    "main",
    "make_env",
    "markdown_table",
    "mcnemar_exact",
    "new_figure",
    "paired_comparison",
    "plot_rates",
    "plot_sweep",
    "plot_tradeoff",
    "plot_trajectories",
    "run_episodes",
    "run_episodes_batched",
    "save_figure",
    "summarize",
    "sweep",
    "wilson_interval",
    "write_report",
]
