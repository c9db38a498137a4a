"""Evaluation of ``HRCrossing-v0`` policies: episodes, metrics with CIs, paired tests, report.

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

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hrnav_env.cli import jsonable

from . import metrics as nav_metrics
from .baselines import BASELINES

#: The environment the evaluator builds unless told otherwise.
DEFAULT_ENV_ID = "HRCrossing-v0"

#: First evaluation seed: episode ``i`` uses ``EVAL_SEED_START + i``. Training and tuning
#: use seeds below this.
EVAL_SEED_START = 1_000_000

#: Two-sided 95 % standard-normal quantile.
Z95 = 1.959963984540054

#: Bootstrap settings of the mean intervals (fixed seed: reproducible tables).
N_BOOTSTRAP = 2000
BOOTSTRAP_SEED = 0

#: Okabe-Ito colour-blind-safe palette (policies, in order), and outcome colours.
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000",
           "#F0E442")
MARKERS = ("o", "s", "D", "^", "v", "P", "X", "h")
OUTCOME_COLORS = {"success": "#009E73", "collision": "#D55E00", "timeout": "#999999"}
OUTCOME_HATCHES = {"success": "", "collision": "//", "timeout": ".."}


# ======================================================================================
# episodes
# ======================================================================================


@dataclass
class EpisodeResult:
    """Outcome and metrics of one evaluation episode (module docstring for definitions).

    ``trajectory`` (recorded for ``n_trajectories`` episodes of a run, see
    :func:`run_episodes`) is a dict of numpy arrays over the ``steps + 1`` states (reset
    state first): ``t`` (s),
    ``robot`` (x, y, theta, v), ``pedestrian`` (true x, y, heading, speed),
    ``ped_estimate`` (tracked x, y, heading, speed), ``crossing_mean`` (n, 2),
    ``crossing_cov`` (n, 2, 2), ``crossing_valid`` (n,), ``cost`` (n,), ``shield_active``
    (n,), plus ``robot_goal``, ``ped_goal`` (x, y), ``robot_radius``, ``ped_radius`` (m).
    ``conflict`` is the scenario's conflict flag (``info["scenario"].conflict``: the
    straight paths would meet within the scenario's gap), or None if unknown.
    ``metrics`` holds the social-navigation metrics of the episode
    (:func:`agents.metrics.episode_metrics`, every episode).
    """

    seed: int
    success: bool
    collision: bool
    timeout: bool
    steps: int
    time_to_goal: float | None
    min_separation: float
    discomfort_steps: int
    discomfort: bool
    cost: float
    mean_cost: float
    path_length: float
    shield_steps: int
    trajectory: dict | None = field(default=None, repr=False)
    conflict: bool | None = None
    metrics: dict = field(default_factory=dict, repr=False)

    def to_dict(self, trajectory: bool = False) -> dict:
        """Plain dict (JSON-ready); the trajectory only if asked (as lists)."""
        d = {k: v for k, v in asdict(self).items() if k != "trajectory"}
        if trajectory and self.trajectory is not None:
            d["trajectory"] = {k: np.asarray(v).tolist() for k, v in self.trajectory.items()}
        return d


def make_env(env_kwargs: dict | None = None, shield: float | None = None,
             env_id: str = DEFAULT_ENV_ID):
    """``gym.make(env_id, **env_kwargs)`` (default ``HRCrossing-v0``), wrapped in
    ``SafetyShield(threshold=shield)`` unless ``shield`` is None."""
    import gymnasium as gym

    import hrnav_env  # noqa: F401  (registers HRCrossing-v0)
    from hrnav_env.safety import SafetyShield

    env = gym.make(env_id, **dict(env_kwargs or {}))
    if shield is not None:
        env = SafetyShield(env, threshold=shield)
    return env


def _check_policy_obs(policy, env) -> None:
    space = getattr(policy, "observation_space", None)
    shape = getattr(space, "shape", None)
    if shape is not None and tuple(shape) != tuple(env.observation_space.shape):
        raise ValueError(
            f"policy expects observations of shape {tuple(shape)} but the environment gives "
            f"{tuple(env.observation_space.shape)}; pass the env_kwargs it was trained with "
            "(naive: observe_crossing=False, mean-only: crossing_covariance=False)"
        )


def _progress(iterable, total: int, desc: str, enabled: bool):
    if not enabled:
        return iterable
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover - tqdm is in the train extra
        return iterable
    return tqdm(iterable, total=total, desc=desc, leave=False, dynamic_ncols=True)


def run_episodes(
    policy,
    env_kwargs: dict | None = None,
    n_episodes: int = 500,
    seed_start: int = EVAL_SEED_START,
    deterministic: bool = True,
    shield: float | None = None,
    n_trajectories: int = 0,
    progress: bool = False,
    trajectories_from: str = "conflict",
    label: str | None = None,
    env_id: str = DEFAULT_ENV_ID,
) -> list[EpisodeResult]:
    """Run ``policy`` for ``n_episodes`` episodes, episode ``i`` seeded ``seed_start + i``.

    Parameters
    ----------
    policy
        Anything with SB3's ``predict``; it gets one unbatched observation per call, with
        ``state`` carried over and ``episode_start`` True on an episode's first step.
    env_kwargs : dict, optional
        Overrides for ``gym.make("HRCrossing-v0", ...)`` (e.g. ``observe_crossing=False``
        for a naive policy, ``heading_std=0.2``, ``max_episode_steps=N``).
    deterministic : bool
        Passed to ``predict`` (default True). With ``False`` and an SB3 model, the model's
        ``set_random_seed(seed_start)`` is called first so sampled actions repeat too.
    shield : float, optional
        Wrap the env in ``SafetyShield(env, threshold=shield)``.
    n_trajectories : int
        Record :attr:`EpisodeResult.trajectory` for this many episodes: the first ones
        whose scenario is a conflict (``trajectories_from="conflict"``, the default: the
        encounters worth plotting) or simply the first ones (``"first"``). The conflict
        flag is drawn at reset from the seed alone, so every policy run on the same seeds
        records the same episodes.
    progress : bool
        Show a tqdm progress bar (stderr), labelled ``label`` (default: the policy's
        ``name`` or class).
    env_id : str
        The registered env to build (default ``HRCrossing-v0``).
    """
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, (int, np.integer)) \
            or n_episodes < 1:
        raise ValueError(f"n_episodes must be an integer >= 1; got {n_episodes!r}")
    if not hasattr(policy, "predict"):
        raise ValueError(f"policy must have an SB3-style predict(); got {type(policy).__name__}")
    if trajectories_from not in ("conflict", "first"):
        raise ValueError("trajectories_from must be 'conflict' or 'first'; got "
                         f"{trajectories_from!r}")
    env = make_env(env_kwargs, shield, env_id)
    try:
        _check_policy_obs(policy, env)
        if not deterministic and hasattr(policy, "set_random_seed"):
            policy.set_random_seed(int(seed_start))
        base = env.unwrapped
        cfg = base.config
        dt = float(cfg.world.control_dt)
        radii = (float(cfg.robot.radius), float(cfg.pedestrian.radius))
        goal_tolerance = float(cfg.robot.goal_tolerance)
        name = label if label is not None else getattr(policy, "name", type(policy).__name__)
        out = []
        n_rec = 0

        def want(spec) -> bool:
            return n_rec < n_trajectories and (trajectories_from == "first"
                                               or bool(getattr(spec, "conflict", True)))

        for i in _progress(range(int(n_episodes)), int(n_episodes), str(name), progress):
            res = _episode(env, policy, int(seed_start) + i, deterministic, dt, radii, want,
                           goal_tolerance)
            n_rec += res.trajectory is not None
            out.append(res)
        return out
    finally:
        env.close()


def _pedestrian_states(info) -> tuple[np.ndarray, np.ndarray]:
    """True positions ``(K, 2)`` and velocities ``(K, 2)`` of the pedestrians of a step's
    ``info``: the rows ``(x, y, heading, speed)`` of ``info["pedestrians"]["true"]`` (or of
    ``info["pedestrians"]`` itself) when an env reports a crowd, else the single
    ``info["pedestrian"]["true"]``."""
    peds = info.get("pedestrians")
    if peds is None:
        rows = [info["pedestrian"]["true"]]
    else:
        rows = peds["true"] if isinstance(peds, dict) else peds
    a = np.asarray(rows, dtype=float)
    a = a.reshape(-1, a.shape[-1])
    vel = a[:, 3:4] * np.stack([np.cos(a[:, 2]), np.sin(a[:, 2])], axis=1)
    return a[:, :2], vel


def _episode(env, policy, seed: int, deterministic: bool, dt: float, radii, want,
             goal_tolerance: float = 0.0):
    obs, info = env.reset(seed=seed)
    spec = info.get("scenario")
    record = want(spec)
    # per-step arrays of every episode, for agents.metrics
    poses = [tuple(info["robot"])]
    ped_pos, ped_vel = _pedestrian_states(info)
    peds, peds_v, costs = [ped_pos], [ped_vel], []
    state = None
    episode_start = np.ones((1,), dtype=bool)
    x, y = info["robot"][0], info["robot"][1]
    path = 0.0
    steps = discomfort_steps = shield_steps = 0
    cost = 0.0
    collision = success = truncated = False
    traj = _Recorder(info, spec, radii) if record else None
    while True:
        action, state = policy.predict(obs, state=state, episode_start=episode_start,
                                       deterministic=deterministic)
        episode_start = np.zeros((1,), dtype=bool)
        obs, _, terminated, truncated, info = env.step(np.asarray(action).reshape(2))
        steps += 1
        cost += float(info["cost"])
        poses.append(tuple(info["robot"]))
        ped_pos, ped_vel = _pedestrian_states(info)
        peds.append(ped_pos)
        peds_v.append(ped_vel)
        costs.append(float(info["cost"]))
        discomfort_steps += int(info["costs"]["discomfort"] > 0.0)
        sh = info.get("shield")
        shield_steps += int(bool(sh and sh.get("active")))
        nx, ny = info["robot"][0], info["robot"][1]
        path += math.hypot(nx - x, ny - y)
        x, y = nx, ny
        if traj is not None:
            traj.add(info, steps * dt)
        collision = collision or bool(info["collision"])
        success = bool(info["is_success"]) and not collision
        if terminated or truncated:
            break
    timeout = not (success or collision)
    goal = getattr(spec, "robot_goal", None)
    nav = nav_metrics.episode_metrics(
        np.asarray(poses)[:, :4], np.asarray(peds), costs, dt, radii[0], radii[1],
        goal if goal is not None else poses[0][:2], goal_tolerance, success, collision,
        ped_velocities=np.asarray(peds_v))
    return EpisodeResult(
        seed=seed, success=success, collision=collision, timeout=timeout, steps=steps,
        time_to_goal=steps * dt if success else None,
        min_separation=float(info["min_separation"]),
        discomfort_steps=discomfort_steps, discomfort=discomfort_steps > 0,
        cost=cost, mean_cost=cost / steps, path_length=path, shield_steps=shield_steps,
        trajectory=traj.finish() if traj is not None else None,
        conflict=bool(spec.conflict) if hasattr(spec, "conflict") else None,
        metrics=nav,
    )


class _Recorder:
    """Collects the per-step arrays of :attr:`EpisodeResult.trajectory`."""

    def __init__(self, info, spec, radii):
        self.rows: dict[str, list] = {k: [] for k in (
            "t", "robot", "pedestrian", "ped_estimate", "crossing_mean", "crossing_cov",
            "crossing_valid", "cost", "shield_active")}
        self.static = {
            "robot_goal": tuple(getattr(spec, "robot_goal", (math.nan, math.nan))),
            "ped_goal": tuple(getattr(spec, "ped_goal", (math.nan, math.nan))),
            "robot_radius": radii[0], "ped_radius": radii[1],
        }
        self.add(info, 0.0)

    def add(self, info, t):
        r = self.rows
        cr = info["crossing"]
        r["t"].append(t)
        r["robot"].append(tuple(info["robot"]))
        r["pedestrian"].append(tuple(info["pedestrian"]["true"]))
        r["ped_estimate"].append(tuple(info["pedestrian"]["estimate"]))
        r["crossing_mean"].append(tuple(cr["mean"]))
        r["crossing_cov"].append(np.asarray(cr["cov"], dtype=float))
        r["crossing_valid"].append(bool(cr["valid"]))
        r["cost"].append(float(info["cost"]))
        sh = info.get("shield")
        r["shield_active"].append(bool(sh and sh.get("active")))

    def finish(self) -> dict:
        out = {k: np.asarray(v) for k, v in self.rows.items()}
        out.update({k: np.asarray(v) if isinstance(v, tuple) else v
                    for k, v in self.static.items()})
        return out


# ======================================================================================
# statistics
# ======================================================================================


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion ``k / n`` (default 95 %).

    ``(c - h, c + h)`` with ``c = (p + z^2 / 2n) / (1 + z^2 / n)`` and ``h = z sqrt(p (1 -
    p) / n + z^2 / 4n^2) / (1 + z^2 / n)``; exact 0 and 1 at ``k = 0`` and ``k = n``.
    ``n = 0`` gives ``(0, 1)`` (no information).
    """
    if n < 0 or k < 0 or k > n:
        raise ValueError(f"need 0 <= k <= n; got k={k!r}, n={n!r}")
    if not (math.isfinite(z) and z > 0):
        raise ValueError(f"z must be a finite number > 0; got {z!r}")
    if n == 0:
        return 0.0, 1.0
    p = k / n
    z2 = z * z
    den = 1.0 + z2 / n
    centre = (p + z2 / (2.0 * n)) / den
    half = z * math.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n)) / den
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value for ``b`` and ``c`` discordant pairs.

    Under the null hypothesis each discordant pair goes either way with probability 1/2:
    ``p = min(1, 2 P(X <= min(b, c)))``, ``X ~ Binomial(b + c, 1/2)``; 1 with no
    discordant pairs.
    """
    if b < 0 or c < 0:
        raise ValueError(f"counts must be >= 0; got b={b!r}, c={c!r}")
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0 ** n
    return min(1.0, 2.0 * tail)


def bootstrap_mean_ci(values, level: float = 0.95, n_boot: int = N_BOOTSTRAP,
                      seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
    """Percentile-bootstrap interval of the mean (NaN for no values; a point for one)."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return math.nan, math.nan
    if x.size == 1 or np.all(x == x[0]):
        return float(x[0]), float(x[0])
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(n_boot, x.size))].mean(axis=1)
    a = 0.5 * (1.0 - level)
    lo, hi = np.quantile(means, [a, 1.0 - a])
    return float(lo), float(hi)


def _mean(values) -> float:
    return float(np.mean(values)) if len(values) else math.nan


def _rate(k: int, n: int) -> dict:
    lo, hi = wilson_interval(k, n)
    return {"count": k, "rate": k / n, "ci": (lo, hi)}


def summarize(results: Sequence[EpisodeResult]) -> dict:
    """Aggregate metrics of a list of episodes.

    Returns a dict with ``n``; ``success``, ``collision``, ``timeout``, ``discomfort``
    (episodes with any discomfort), ``shield_episodes`` (episodes where the shield acted),
    each ``{"count", "rate", "ci"}`` (fractions, Wilson 95 %); ``time_to_goal`` on
    successes, and ``min_separation``, ``cost`` (episode sum), ``mean_cost`` (per step),
    ``path_length``, ``steps``, ``discomfort_steps`` on all episodes, each ``{"mean",
    "ci", "n"}`` (bootstrap 95 %) (``time_to_goal`` also ``median``); ``shield_share``:
    shield-active steps / all steps; ``conflict_collision``: collisions among episodes
    whose scenario was a conflict (``{"count", "rate", "ci"}`` or None); ``seeds``: (first,
    last) seed; ``social``: :func:`agents.metrics.run_metrics` of the episodes' social-
    navigation metrics (when every episode has them).
    """
    res = list(results)
    n = len(res)
    if n == 0:
        raise ValueError("summarize() needs at least one episode")
    out: dict[str, Any] = {"n": n}
    for key in ("success", "collision", "timeout", "discomfort"):
        out[key] = _rate(sum(bool(getattr(r, key)) for r in res), n)
    out["shield_episodes"] = _rate(sum(r.shield_steps > 0 for r in res), n)

    def stat(vals):
        return {"mean": _mean(vals), "ci": bootstrap_mean_ci(vals), "n": len(vals)}

    ttg = [r.time_to_goal for r in res if r.success and r.time_to_goal is not None]
    out["time_to_goal"] = stat(ttg)
    out["time_to_goal"]["median"] = float(np.median(ttg)) if ttg else math.nan
    for key in ("min_separation", "cost", "mean_cost", "path_length", "steps",
                "discomfort_steps"):
        out[key] = stat([float(getattr(r, key)) for r in res])
    total_steps = sum(r.steps for r in res)
    out["shield_share"] = sum(r.shield_steps for r in res) / total_steps if total_steps else 0.0
    conflict = [r for r in res if r.conflict]
    out["conflict_collision"] = (_rate(sum(r.collision for r in conflict), len(conflict))
                                 if conflict else None)
    seeds = [r.seed for r in res]
    out["seeds"] = (min(seeds), max(seeds))
    if all(r.metrics for r in res):
        out["social"] = nav_metrics.run_metrics([r.metrics for r in res])
    return out


def paired_comparison(a: Sequence[EpisodeResult], b: Sequence[EpisodeResult]) -> dict:
    """Paired comparison of two policies on the same seeds (``a`` relative to ``b``).

    Episodes are matched by seed (both lists must hold the same seeds). Returns
    ``collision`` and ``success``, each ``{"a_only", "b_only", "both", "neither",
    "p_value", "diff"}`` (``diff`` = rate(a) - rate(b); ``p_value`` from McNemar's exact
    test on the discordant pairs ``a_only``/``b_only``); ``time_to_goal``: ``{"n",
    "mean_diff", "ci"}`` of ``a - b`` (s) on the episodes both succeeded (paired bootstrap
    95 %); ``min_separation``: the same for the min separation on all episodes (m); ``n``.
    """
    da = {r.seed: r for r in a}
    db = {r.seed: r for r in b}
    if len(da) != len(a) or len(db) != len(b):
        raise ValueError("paired_comparison: duplicate seeds in a result list")
    if set(da) != set(db):
        raise ValueError("paired_comparison needs results on the same seeds; "
                         f"{len(set(da) ^ set(db))} seed(s) differ")
    if not da:
        raise ValueError("paired_comparison needs at least one episode")
    seeds = sorted(da)
    out: dict[str, Any] = {"n": len(seeds)}
    for key in ("collision", "success"):
        xa = [bool(getattr(da[s], key)) for s in seeds]
        xb = [bool(getattr(db[s], key)) for s in seeds]
        a_only = sum(p and not q for p, q in zip(xa, xb, strict=True))
        b_only = sum(q and not p for p, q in zip(xa, xb, strict=True))
        both = sum(p and q for p, q in zip(xa, xb, strict=True))
        out[key] = {"a_only": a_only, "b_only": b_only, "both": both,
                    "neither": len(seeds) - a_only - b_only - both,
                    "p_value": mcnemar_exact(a_only, b_only),
                    "diff": (sum(xa) - sum(xb)) / len(seeds)}
    d = [da[s].time_to_goal - db[s].time_to_goal for s in seeds
         if da[s].success and db[s].success]
    out["time_to_goal"] = {"n": len(d), "mean_diff": _mean(d), "ci": bootstrap_mean_ci(d)}
    d = [da[s].min_separation - db[s].min_separation for s in seeds]
    out["min_separation"] = {"n": len(d), "mean_diff": _mean(d), "ci": bootstrap_mean_ci(d)}
    return out


# ======================================================================================
# reports
# ======================================================================================


def _pct(rate: dict) -> str:
    lo, hi = rate["ci"]
    return f"{100 * rate['rate']:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"


def _num(stat: dict, digits: int = 2) -> str:
    m = stat["mean"]
    return "–" if not math.isfinite(m) else f"{m:.{digits}f}"


def _num_ci(stat: dict, digits: int = 2) -> str:
    m = stat["mean"]
    if not math.isfinite(m):
        return "–"
    lo, hi = stat["ci"]
    return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def format_p(p: float) -> str:
    """A p-value for a table: 3 significant digits, ``<0.001`` below that."""
    if p < 1e-3:
        return "<0.001"
    return f"{p:.3f}"


def markdown_table(summaries: dict[str, dict], paired: dict[str, dict] | None = None,
                   reference: str | None = None) -> str:
    """The Markdown results table (one row per policy, columns as in the module docs)."""
    ref_col = f"p collision vs {reference}" if reference is not None else None
    head = ["policy", "success % [95% CI]", "collision % [95% CI]", "timeout % [95% CI]",
            "time to goal (s) [95% CI]", "min sep (m)", "discomfort %", "mean cost",
            "path (m)"]
    if ref_col:
        head.append(ref_col)
    lines = ["| " + " | ".join(head) + " |",
             "|" + "|".join(["---"] + ["--:"] * (len(head) - 1)) + "|"]
    for name, s in summaries.items():
        row = [name, _pct(s["success"]), _pct(s["collision"]), _pct(s["timeout"]),
               _num_ci(s["time_to_goal"]), _num(s["min_separation"]),
               f"{100 * s['discomfort']['rate']:.1f}", _num(s["cost"]),
               _num(s["path_length"])]
        if ref_col:
            if name == reference:
                row.append("(reference)")
            elif paired and name in paired:
                row.append(format_p(paired[name]["collision"]["p_value"]))
            else:
                row.append("–")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def _unpack(spec) -> tuple[Any, dict, float | None]:
    if hasattr(spec, "predict"):
        return spec, {}, None
    if not isinstance(spec, (tuple, list)) or len(spec) not in (2, 3):
        raise ValueError("each policy must be given as (policy, env_kwargs, shield) "
                         f"or (policy, env_kwargs); got {spec!r}")
    policy, kwargs = spec[0], dict(spec[1] or {})
    shield = spec[2] if len(spec) == 3 else None
    return policy, kwargs, shield


def evaluate_policies(
    policies: dict[str, tuple],
    n_episodes: int = 500,
    out_dir: Path | str | None = None,
    reference: str | None = None,
    n_trajectories: int = 3,
    progress: bool = True,
    seed_start: int = EVAL_SEED_START,
    deterministic: bool = True,
) -> dict:
    """Evaluate several policies on the same seeds; optionally write a report.

    Parameters
    ----------
    policies : dict
        ``name -> (policy, env_kwargs, shield)`` (``shield`` a threshold or None; a
        2-tuple ``(policy, env_kwargs)`` or a bare policy also work).
    n_episodes : int
        Episodes per policy, seeds ``seed_start + i``.
    out_dir : path, optional
        If given, writes ``report.md`` (setup and table), ``report.json`` (summaries,
        paired tests, setup, per-episode metrics), ``episodes.csv``, ``rates.png``,
        ``tradeoff.png`` and ``trajectories.png`` there.
    reference : str, optional
        Policy the others are paired-tested against; default: the first one.
    n_trajectories : int
        Example episodes plotted per policy, the same seeds for all: among the first
        ``TRAJECTORY_POOL * n_trajectories`` conflict episodes (:func:`run_episodes`),
        those where the policies' outcomes differ most; only their trajectories are kept
        in ``results``.
    progress : bool
        tqdm progress bars (stderr). Nothing is printed otherwise.

    Returns
    -------
    dict
        ``summary`` (name -> :func:`summarize`), ``paired`` (name -> :func:`paired_comparison`
        of that policy against the reference, for every other policy), ``reference``,
        ``markdown`` (the table), ``n_episodes``, ``seed_start``, ``setup`` (name ->
        env_kwargs, shield, repr), ``results`` (name -> list of :class:`EpisodeResult`),
        ``files`` (name -> path written; empty without ``out_dir``).
    """
    if not policies:
        raise ValueError("evaluate_policies needs at least one policy")
    specs = {name: _unpack(spec) for name, spec in policies.items()}
    names = list(specs)
    if reference is None:
        reference = names[0]
    if reference not in specs:
        raise ValueError(f"reference {reference!r} is not one of the policies {names}")
    # every policy's observation must fit its env: fail before any episode is run
    for name, (policy, kwargs, shield) in specs.items():
        env = make_env(kwargs, shield)
        try:
            _check_policy_obs(policy, env)
        except ValueError as exc:
            raise ValueError(f"policy {name!r}: {exc}") from None
        finally:
            env.close()
    results = {}
    # record a pool of candidate examples, keep the most telling n_trajectories of them
    pool = min(int(n_episodes), TRAJECTORY_POOL * int(n_trajectories))
    for name, (policy, kwargs, shield) in specs.items():
        results[name] = run_episodes(policy, kwargs, n_episodes=n_episodes,
                                     seed_start=seed_start, deterministic=deterministic,
                                     shield=shield, n_trajectories=pool,
                                     progress=progress, label=name)
    _keep_examples(results, int(n_trajectories))
    summary = {name: summarize(r) for name, r in results.items()}
    paired = {name: paired_comparison(results[name], results[reference])
              for name in names if name != reference}
    table = markdown_table(summary, paired, reference)
    setup = {name: {"env_kwargs": kwargs, "shield": shield, "policy": _describe(policy)}
             for name, (policy, kwargs, shield) in specs.items()}
    out = {"summary": summary, "paired": paired, "reference": reference, "markdown": table,
           "n_episodes": int(n_episodes), "seed_start": int(seed_start),
           "deterministic": bool(deterministic), "setup": setup, "results": results,
           "files": {}}
    if out_dir is not None:
        out["files"] = write_report(out, Path(out_dir))
    return out


#: :func:`evaluate_policies` records this many times ``n_trajectories`` candidate examples.
TRAJECTORY_POOL = 6


def _keep_examples(results: dict[str, list[EpisodeResult]], n: int) -> list[int]:
    """Keep the trajectories of the ``n`` most telling recorded seeds, drop the others.

    Among the seeds recorded for every policy, those where the policies' outcomes differ
    most (distinct outcomes, then any collision) come first, ties in seed order. Returns
    the kept seeds.
    """
    recorded = [{r.seed for r in res if r.trajectory is not None} for res in results.values()]
    common = set.intersection(*recorded) if recorded else set()
    by_seed = {name: {r.seed: r for r in res} for name, res in results.items()}

    def score(seed):
        outs = [("collision" if d[seed].collision else "success" if d[seed].success
                 else "timeout") for d in by_seed.values()]
        return (-len(set(outs)), -int("collision" in outs), seed)

    keep = sorted(common, key=score)[:n]
    kept = set(keep)
    for res in results.values():
        for r in res:
            if r.trajectory is not None and r.seed not in kept:
                r.trajectory = None
    return sorted(keep)


def _describe(policy) -> str:
    text = repr(policy)
    if text.startswith("<"):  # default object repr (e.g. an SB3 model): the class is enough
        text = type(policy).__module__ + "." + type(policy).__name__
    return text


def write_report(evaluation: dict, out_dir: Path) -> dict:
    """Write the files of :func:`evaluate_policies` for its return value; returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    files = {}
    ref = evaluation["reference"]
    n = evaluation["n_episodes"]
    s0 = evaluation["seed_start"]
    md = [
        "# HRCrossing-v0 evaluation",
        "",
        f"{n} episodes per policy on seeds {s0}-{s0 + n - 1} (episode i: `reset(seed="
        f"{s0} + i)`), {'deterministic' if evaluation['deterministic'] else 'stochastic'} "
        "actions; all policies on the same seeds.",
        "",
        evaluation["markdown"],
        "",
        "Rates: Wilson 95 % intervals. Time to goal: mean over successful episodes, "
        "bootstrap 95 % interval. Min sep: mean over episodes of the smallest body gap. "
        "Discomfort: episodes with any step inside the personal-space distance. Mean "
        "cost: mean over episodes of the summed collision-risk cost. Path: mean robot path "
        f"length. p: McNemar exact test on collisions, paired by seed, vs `{ref}`.",
        "",
        "## Paired comparisons vs " + f"`{ref}`",
        "",
        "| policy | collisions only policy / only ref | p | successes only policy / only "
        "ref | p | Δ time to goal (s) [95% CI], n both |",
        "|---|--:|--:|--:|--:|--:|",
    ]
    for name, p in evaluation["paired"].items():
        t = p["time_to_goal"]
        dt = ("–" if not math.isfinite(t["mean_diff"]) else
              f"{t['mean_diff']:+.2f} [{t['ci'][0]:+.2f}, {t['ci'][1]:+.2f}], {t['n']}")
        md.append(f"| {name} | {p['collision']['a_only']} / {p['collision']['b_only']} | "
                  f"{format_p(p['collision']['p_value'])} | {p['success']['a_only']} / "
                  f"{p['success']['b_only']} | {format_p(p['success']['p_value'])} | {dt} |")
    md += ["", "## Setup", ""]
    for name, st in evaluation["setup"].items():
        md.append(f"- **{name}**: `{st['policy']}`, env kwargs `{st['env_kwargs']}`, "
                  f"shield {st['shield']}")
    md += ["", "![rates](rates.png)", "", "![trade-off](tradeoff.png)", "",
           "![trajectories](trajectories.png)", ""]
    path = out_dir / "report.md"
    path.write_text("\n".join(md))
    files["report.md"] = path

    payload = {k: evaluation[k] for k in ("n_episodes", "seed_start", "deterministic",
                                          "reference", "summary", "paired", "setup",
                                          "markdown")}
    payload["episodes"] = {name: [r.to_dict() for r in res]
                           for name, res in evaluation["results"].items()}
    path = out_dir / "report.json"
    path.write_text(json.dumps(jsonable(payload), indent=1))
    files["report.json"] = path

    path = out_dir / "episodes.csv"
    cols = [f for f in EpisodeResult.__dataclass_fields__ if f not in ("trajectory", "metrics")]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["policy", *cols])
        for name, res in evaluation["results"].items():
            for r in res:
                d = r.to_dict()
                w.writerow([name, *("" if d[c] is None else d[c] for c in cols)])
    files["episodes.csv"] = path

    files["rates.png"] = plot_rates(evaluation["summary"], out_dir / "rates.png")
    files["tradeoff.png"] = plot_tradeoff(evaluation["summary"], out_dir / "tradeoff.png")
    if any(r.trajectory is not None for res in evaluation["results"].values() for r in res):
        files["trajectories.png"] = plot_trajectories(evaluation["results"],
                                                      out_dir / "trajectories.png")
    return files


# ======================================================================================
# plots (matplotlib's object API with the Agg canvas: no pyplot, no global backend)
# ======================================================================================

_RC = {
    "font.size": 10, "axes.titlesize": 10, "axes.labelsize": 10, "xtick.labelsize": 9,
    "ytick.labelsize": 9, "legend.fontsize": 9, "axes.spines.top": False,
    "axes.spines.right": False, "savefig.dpi": 150, "savefig.bbox": "tight",
    "font.family": "DejaVu Sans", "axes.grid": False,
}


def _figure(w: float, h: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=150)
    return path


def plot_rates(summaries: dict[str, dict], path: Path) -> Path:
    """Grouped bars: success / collision / timeout rate per policy with Wilson 95 % CIs."""
    import matplotlib as mpl

    names = list(summaries)
    keys = ("success", "collision", "timeout")
    with mpl.rc_context(_RC):
        fig = _figure(max(4.5, 1.25 * len(names) + 1.5), 3.4)
        ax = fig.add_subplot()
        width = 0.26
        x = np.arange(len(names))
        for j, key in enumerate(keys):
            rates = np.array([100 * summaries[n][key]["rate"] for n in names])
            lo = np.array([100 * summaries[n][key]["ci"][0] for n in names])
            hi = np.array([100 * summaries[n][key]["ci"][1] for n in names])
            pos = x + (j - 1) * width
            ax.bar(pos, rates, width, color=OUTCOME_COLORS[key], hatch=OUTCOME_HATCHES[key],
                   edgecolor="white" if key == "success" else "black", linewidth=0.4,
                   label=key, yerr=np.vstack([rates - lo, hi - rates]), capsize=2.5,
                   error_kw={"elinewidth": 0.9, "ecolor": "black"})
            for px, r, h in zip(pos, rates, hi, strict=True):
                ax.text(px, h + 1.5, f"{r:.0f}" if r >= 10 else f"{r:.1f}", ha="center",
                        va="bottom", fontsize=7.5)
        ax.set_xticks(x, names, rotation=20 if len(names) > 4 else 0,
                      ha="right" if len(names) > 4 else "center")
        ax.set_ylabel("episodes (%)")
        ax.set_ylim(0, 109)
        ax.set_yticks(range(0, 101, 20))
        ax.yaxis.grid(True, color="0.9", linewidth=0.6)
        ax.set_axisbelow(True)
        n = next(iter(summaries.values()))["n"]
        ax.set_title(f"Episode outcomes ({n} episodes per policy, 95 % Wilson CIs)")
        ax.legend(ncols=3, loc="upper center", bbox_to_anchor=(0.5, -0.16 if len(names) <= 4
                                                                else -0.25), frameon=False)
        return _save(fig, path)


def plot_tradeoff(summaries: dict[str, dict], path: Path) -> Path:
    """Time to goal (successes) vs collision rate per policy, both with 95 % CIs."""
    import matplotlib as mpl

    with mpl.rc_context(_RC):
        fig = _figure(5.2, 3.8)
        ax = fig.add_subplot()
        for i, (name, s) in enumerate(summaries.items()):
            c = s["collision"]
            t = s["time_to_goal"]
            if not math.isfinite(t["mean"]):
                continue
            xr = 100 * c["rate"]
            xerr = [[xr - 100 * c["ci"][0]], [100 * c["ci"][1] - xr]]
            yerr = [[t["mean"] - t["ci"][0]], [t["ci"][1] - t["mean"]]]
            ax.errorbar(xr, t["mean"], xerr=xerr, yerr=yerr, fmt=MARKERS[i % len(MARKERS)],
                        color=PALETTE[i % len(PALETTE)], markersize=7, capsize=3,
                        elinewidth=1.1, markeredgecolor="black", markeredgewidth=0.5,
                        label=name)
        ax.set_xlabel("collision rate (% of episodes)")
        ax.set_ylabel("time to goal on successes (s)")
        ax.set_xlim(left=-0.04 * max(1.0, ax.get_xlim()[1]))
        ax.grid(True, color="0.9", linewidth=0.6)
        ax.set_axisbelow(True)
        ax.set_title("Safety vs efficiency (95 % CIs; lower left is better)")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False,
                  borderaxespad=0)
        return _save(fig, path)


def _ellipse_points(mean, cov, k: float, n: int = 64) -> np.ndarray | None:
    cov = np.asarray(cov, dtype=float)
    if not np.all(np.isfinite(cov)):
        return None
    w, v = np.linalg.eigh(0.5 * (cov + cov.T))
    w = np.clip(w, 0.0, None)
    a = np.linspace(0.0, 2.0 * np.pi, n)
    circle = np.stack([np.cos(a), np.sin(a)])
    return (np.asarray(mean, dtype=float)[:, None] + k * (v * np.sqrt(w)) @ circle).T


def _time_cmap():
    import matplotlib as mpl
    from matplotlib.colors import ListedColormap

    # viridis without its palest yellows, which vanish on a white background
    return ListedColormap(mpl.colormaps["viridis"](np.linspace(0.0, 0.88, 256)),
                          name="viridis_dark")


def plot_trajectories(results: dict[str, list[EpisodeResult]], path: Path,
                      every: float = 1.0, max_per_policy: int = 4) -> Path:
    """Example episodes: one row per policy, one column per (shared) seed.

    Robot (solid line, circles) and pedestrian (dashed line, triangles) true paths, the
    markers every ``every`` seconds coloured by time (the same colour is the same instant),
    starts (open circles) and goals (stars), the estimated crossing mean (+) with its 1-
    and 2-sigma covariance ellipses at the same instants while the crossing is valid, and
    the collision point if any. An inset zooms on the crossing region, where the ellipses
    (typically 0.1-0.5 m) are readable.
    """
    import matplotlib as mpl
    from matplotlib.lines import Line2D

    rows = {name: [r for r in res if r.trajectory is not None][:max_per_policy]
            for name, res in results.items()}
    rows = {k: v for k, v in rows.items() if v}
    if not rows:
        raise ValueError("no recorded trajectories (run with n_trajectories > 0)")
    ncols = max(len(v) for v in rows.values())
    t_max = max(float(r.trajectory["t"][-1]) for v in rows.values() for r in v)
    cmap = _time_cmap()
    norm = mpl.colors.Normalize(0.0, max(t_max, 1e-6))
    # a shared window per column (same seed): every policy's paths on that seed
    limits = []
    for j in range(ncols):
        pts = [np.vstack([r.trajectory["robot"][:, :2], r.trajectory["pedestrian"][:, :2],
                          np.asarray(r.trajectory["robot_goal"])[None],
                          np.asarray(r.trajectory["ped_goal"])[None]])
               for v in rows.values() if j < len(v) for r in [v[j]]]
        p = np.vstack(pts)
        p = p[np.all(np.isfinite(p), axis=1)]
        lo, hi = p.min(axis=0) - 0.8, p.max(axis=0) + 0.8
        c, h = 0.5 * (lo + hi), 0.5 * max(hi - lo)
        limits.append((c - h, c + h))
    with mpl.rc_context({**_RC, "axes.spines.top": True, "axes.spines.right": True}):
        fig = _figure(3.0 * ncols + 1.0, 3.0 * len(rows) + 0.7)
        axes = fig.subplots(len(rows), ncols, squeeze=False)
        for i, (name, eps) in enumerate(rows.items()):
            for j in range(ncols):
                ax = axes[i][j]
                if j >= len(eps):
                    ax.set_axis_off()
                    continue
                r = eps[j]
                _draw_episode(ax, r, cmap, norm, every)
                (x0, y0), (x1, y1) = limits[j]
                ax.set_xlim(x0, x1)
                ax.set_ylim(y0, y1)
                ax.set_aspect("equal")
                ax.tick_params(labelsize=8)
                _crossing_inset(ax, r, cmap, norm, every)
                outcome = (f"success, {r.time_to_goal:.1f} s" if r.success else
                           "collision" if r.collision else "timeout")
                ax.set_title(f"seed {r.seed}: {outcome}", fontsize=9)
                if j == 0:
                    ax.set_ylabel(f"{name}\ny (m)", fontsize=10)
                if i == len(rows) - 1:
                    ax.set_xlabel("x (m)")
        sm = mpl.cm.ScalarMappable(norm=norm, cmap=cmap)
        fig.colorbar(sm, ax=axes, label="time (s)", shrink=min(0.6, 2.2 / len(rows)),
                     pad=0.01, aspect=25)
        handles = [
            Line2D([], [], color="0.25", lw=2.0, marker="o", ms=5, mec="black",
                   label="robot"),
            Line2D([], [], color="0.25", lw=1.2, ls=(0, (4, 2)), marker="^", ms=5,
                   mec="black", label="pedestrian"),
            Line2D([], [], color="black", marker="o", ls="none", ms=8, mfc="none",
                   label="start"),
            Line2D([], [], color="black", marker="*", ls="none", ms=11, mfc="white",
                   label="robot goal"),
            Line2D([], [], color="black", marker="*", ls="none", ms=11, mfc="0.6",
                   label="pedestrian goal"),
            Line2D([], [], color="0.25", marker="+", ls="none", ms=7, mew=1.2,
                   label="crossing mean"),
            Line2D([], [], color="0.25", lw=1.0, label="1σ ellipse"),
            Line2D([], [], color="0.25", lw=0.8, ls=(0, (1, 1)), label="2σ ellipse"),
            Line2D([], [], color="#D55E00", marker="X", ls="none", ms=9, mec="black",
                   label="collision"),
        ]
        fig.legend(handles=handles, loc="outside lower center", ncols=5, frameon=False)
        return _save(fig, path)


def _marks(t: np.ndarray, every: float) -> np.ndarray:
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    return np.arange(0, len(t), max(1, round(every / dt)))


def _draw_episode(ax, r: EpisodeResult, cmap, norm, every, inset: bool = False):
    tr = r.trajectory
    t = tr["t"]
    marks = _marks(t, every)
    ms = 14 if inset else 18
    for key, ls, lw, marker in (("robot", "-", 1.8, "o"), ("pedestrian", (0, (4, 2)), 1.1,
                                                           "^")):
        xy = tr[key][:, :2]
        ax.plot(xy[:, 0], xy[:, 1], color="0.3", lw=lw, ls=ls, zorder=3,
                solid_capstyle="round")
        ax.scatter(xy[marks, 0], xy[marks, 1], c=t[marks], cmap=cmap, norm=norm,
                   marker=marker, s=ms, edgecolors="black", linewidths=0.4, zorder=4)
        if not inset:
            ax.plot(xy[0, 0], xy[0, 1], marker="o", ms=8, mfc="none", mec="black", zorder=5)
    if not inset:
        ax.plot(*tr["robot_goal"], marker="*", ms=13, mfc="white", mec="black", zorder=5)
        ax.plot(*tr["ped_goal"], marker="*", ms=13, mfc="0.6", mec="black", zorder=5)
    valid = tr["crossing_valid"]
    for idx in marks:
        if not valid[idx]:
            continue
        col = cmap(norm(t[idx]))
        mean, cov = tr["crossing_mean"][idx], tr["crossing_cov"][idx]
        for sig, lw, ls in ((1.0, 1.0, "-"), (2.0, 0.8, (0, (1, 1)))):
            e = _ellipse_points(mean, cov, sig)
            if e is not None:
                ax.plot(e[:, 0], e[:, 1], color=col, lw=lw, ls=ls, zorder=2)
        ax.plot(mean[0], mean[1], marker="+", color=col, ms=7 if inset else 6, mew=1.2,
                zorder=2)
    if r.collision:
        x, y = tr["robot"][-1, :2]
        ax.plot(x, y, marker="X", ms=10 if inset else 12, color="#D55E00", mec="black",
                mew=0.6, zorder=6)


def _crossing_inset(ax, r: EpisodeResult, cmap, norm, every, size: float = 0.4):
    """Zoom on the crossing estimates, in the panel corner with the fewest path points."""
    tr = r.trajectory
    marks = _marks(tr["t"], every)
    sel = marks[tr["crossing_valid"][marks]]
    if sel.size == 0:
        return None
    means = tr["crossing_mean"][sel]
    stds = np.sqrt(np.clip(np.stack([tr["crossing_cov"][sel, 0, 0],
                                     tr["crossing_cov"][sel, 1, 1]], axis=1), 0.0, None))
    lo = (means - 2.2 * stds).min(axis=0)
    hi = (means + 2.2 * stds).max(axis=0)
    centre = 0.5 * (lo + hi)
    half = max(0.75, 0.55 * float(np.max(hi - lo)))
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    if half > 0.3 * (x1 - x0):  # the ellipses are already large: no zoom needed
        return None
    pts = np.vstack([tr["robot"][:, :2], tr["pedestrian"][:, :2],
                     np.asarray(tr["robot_goal"])[None], np.asarray(tr["ped_goal"])[None],
                     means])
    fx = (pts[:, 0] - x0) / (x1 - x0)
    fy = (pts[:, 1] - y0) / (y1 - y0)
    zoom_f = ((centre[0] - x0) / (x1 - x0), (centre[1] - y0) / (y1 - y0))
    best, best_key = None, None
    for cx in (0.02, 0.98 - size):
        for cy in (0.02, 0.98 - size):
            inside = np.sum((fx > cx - 0.03) & (fx < cx + size + 0.03)
                            & (fy > cy - 0.03) & (fy < cy + size + 0.03))
            covers = (cx - 0.05 < zoom_f[0] < cx + size + 0.05
                      and cy - 0.05 < zoom_f[1] < cy + size + 0.05)
            key = (int(covers), int(inside))
            if best_key is None or key < best_key:
                best, best_key = (cx, cy), key
    ins = ax.inset_axes([best[0], best[1], size, size])
    _draw_episode(ins, r, cmap, norm, every, inset=True)
    ins.set_xlim(centre[0] - half, centre[0] + half)
    ins.set_ylim(centre[1] - half, centre[1] + half)
    ins.set_aspect("equal")
    ins.set_xticks([])
    ins.set_yticks([])
    for sp in ins.spines.values():
        sp.set_linewidth(0.6)
        sp.set_edgecolor("0.35")
    ins.set_facecolor("white")
    ins.text(0.03, 0.03, f"{2 * half:.1f} m", transform=ins.transAxes, fontsize=6.5,
             color="0.3", va="bottom", ha="left")
    ax.indicate_inset_zoom(ins, edgecolor="0.45", alpha=0.9, linewidth=0.6)
    return ins


# ======================================================================================
# sweep over pedestrian heading noise and uncertainty methods
# ======================================================================================


def sweep(
    policies: dict[str, tuple],
    heading_stds: Sequence[float] = (0.02, 0.05, 0.1, 0.2),
    uncertainties: Sequence[str] = ("linearization", "sigma_point"),
    n_episodes: int = 200,
    out_dir: Path | str | None = None,
    seed_start: int = EVAL_SEED_START,
    progress: bool = False,
) -> dict:
    """Evaluate each policy at each pedestrian heading-noise std and uncertainty method.

    For every policy ``(policy, env_kwargs, shield)``, every ``uncertainty`` (the crossing
    estimator: it changes the crossing covariance, hence the observation's uncertainty
    entries, the risk and the shield) and every ``heading_std`` (the pedestrian's
    Ornstein-Uhlenbeck heading std, rad: env override ``heading_std=...``), runs
    ``n_episodes`` on the seeds ``seed_start + i`` (the same for every cell).

    Returns ``rows`` (one dict per cell: policy, uncertainty, heading_std, the
    :func:`summarize` output under ``summary``), ``markdown`` (a table) and ``files``
    (``sweep.md``, ``sweep.json``, ``sweep.png`` when ``out_dir`` is given).
    """
    if not policies:
        raise ValueError("sweep needs at least one policy")
    specs = {name: _unpack(spec) for name, spec in policies.items()}
    rows = []
    for name, (policy, kwargs, shield) in specs.items():
        for method in uncertainties:
            for hs in heading_stds:
                env_kwargs = {**kwargs, "uncertainty": method, "heading_std": float(hs)}
                res = run_episodes(policy, env_kwargs, n_episodes=n_episodes,
                                   seed_start=seed_start, shield=shield, progress=progress,
                                   label=f"{name} {method} {hs:g}")
                rows.append({"policy": name, "uncertainty": method, "heading_std": float(hs),
                             "summary": summarize(res)})
    head = ["policy", "uncertainty", "heading std (rad)", "success % [95% CI]",
            "collision % [95% CI]", "timeout % [95% CI]", "time to goal (s)", "mean cost"]
    lines = ["| " + " | ".join(head) + " |",
             "|" + "|".join(["---", "---"] + ["--:"] * (len(head) - 2)) + "|"]
    for row in rows:
        s = row["summary"]
        lines.append("| " + " | ".join([
            row["policy"], row["uncertainty"], f"{row['heading_std']:g}", _pct(s["success"]),
            _pct(s["collision"]), _pct(s["timeout"]), _num_ci(s["time_to_goal"]),
            _num(s["cost"])]) + " |")
    table = "\n".join(lines)
    out = {"rows": rows, "markdown": table, "n_episodes": int(n_episodes),
           "seed_start": int(seed_start), "heading_stds": [float(h) for h in heading_stds],
           "uncertainties": list(uncertainties),
           "setup": {name: {"env_kwargs": kw, "shield": sh, "policy": _describe(p)}
                     for name, (p, kw, sh) in specs.items()},
           "files": {}}
    if out_dir is not None:
        d = Path(out_dir)
        d.mkdir(parents=True, exist_ok=True)
        files = {}
        p = d / "sweep.md"
        p.write_text(
            "# HRCrossing-v0 sweep: pedestrian heading noise x uncertainty method\n\n"
            f"{n_episodes} episodes per cell on seeds {seed_start}-{seed_start + n_episodes - 1}"
            " (the same in every cell). Rates with Wilson 95 % CIs; time to goal on "
            "successes with bootstrap 95 % CIs.\n\n" + table + "\n\n![sweep](sweep.png)\n")
        files["sweep.md"] = p
        p = d / "sweep.json"
        p.write_text(json.dumps(jsonable({k: v for k, v in out.items() if k != "files"}),
                                indent=1))
        files["sweep.json"] = p
        files["sweep.png"] = plot_sweep(out, d / "sweep.png")
        out["files"] = files
    return out


def plot_sweep(sweep_result: dict, path: Path) -> Path:
    """Collision and success rate (95 % CIs) vs pedestrian heading std, per policy/method."""
    import matplotlib as mpl
    from matplotlib.lines import Line2D

    rows = sweep_result["rows"]
    names = list(dict.fromkeys(r["policy"] for r in rows))
    methods = list(dict.fromkeys(r["uncertainty"] for r in rows))
    styles = ("-", "--", ":", "-.")
    n_series = len(names) * len(methods)
    with mpl.rc_context(_RC):
        fig = _figure(9.0, 3.6)
        axes = fig.subplots(1, 2)
        for ax, key, label in ((axes[0], "collision", "collision rate (%)"),
                               (axes[1], "success", "success rate (%)")):
            for i, name in enumerate(names):
                for j, method in enumerate(methods):
                    sel = sorted((r for r in rows if r["policy"] == name
                                  and r["uncertainty"] == method),
                                 key=lambda r: r["heading_std"])
                    if not sel:
                        continue
                    # dodge series sideways on the log axis so error bars do not overlap
                    shift = 1.0 + 0.025 * ((i * len(methods) + j) - (n_series - 1) / 2)
                    x = np.array([r["heading_std"] for r in sel]) * shift
                    y = np.array([100 * r["summary"][key]["rate"] for r in sel])
                    lo = np.array([100 * r["summary"][key]["ci"][0] for r in sel])
                    hi = np.array([100 * r["summary"][key]["ci"][1] for r in sel])
                    ax.errorbar(x, y, yerr=np.vstack([y - lo, hi - y]),
                                color=PALETTE[i % len(PALETTE)], ls=styles[j % len(styles)],
                                marker=MARKERS[i % len(MARKERS)], ms=5, capsize=2.5, lw=1.4,
                                elinewidth=0.8, markeredgecolor="black",
                                markeredgewidth=0.4)
            hs = sweep_result["heading_stds"]
            ax.set_xscale("log")
            ax.set_xticks(hs, [f"{h:g}" for h in hs])
            ax.minorticks_off()
            ax.set_xlabel("pedestrian heading noise std (rad)")
            ax.set_ylabel(label)
            ax.grid(True, color="0.9", linewidth=0.6)
            ax.set_axisbelow(True)
        axes[1].set_ylim(top=100.5)
        axes[0].set_ylim(bottom=-0.5)
        handles = [Line2D([], [], color=PALETTE[i % len(PALETTE)], marker=MARKERS[i % 8],
                          markeredgecolor="black", markeredgewidth=0.4, lw=1.4, label=n)
                   for i, n in enumerate(names)]
        handles += [Line2D([], [], color="0.3", ls=styles[j % len(styles)], lw=1.4,
                           label=m) for j, m in enumerate(methods)]
        fig.legend(handles=handles, loc="outside right center", frameon=False)
        n = sweep_result["n_episodes"]
        fig.suptitle(f"Robustness to pedestrian heading noise ({n} episodes per point, "
                     "95 % Wilson CIs)", fontsize=10)
        return _save(fig, path)


# ======================================================================================
# command line
# ======================================================================================

#: PPO policies of the command line: name -> (model file stem, shield threshold).
PPO_POLICIES = {
    "naive": ("naive", None),
    "risk_aware": ("risk_aware", None),
    "lagrangian": ("lagrangian", None),
    "mean_only": ("mean_only", None),
    "naive_shield": ("naive", 0.2),
}
#: Baseline policies of the command line: name -> (key of :data:`agents.baselines.BASELINES`,
#: shield threshold).
BASELINE_POLICIES = {
    **{name: (name, None) for name in BASELINES},
    "goto_shield": ("goto", 0.2),
}
DEFAULT_POLICIES = "goto,ttc,risk_yield,goto_shield,naive,risk_aware,lagrangian,naive_shield"


def build_policies(names: Sequence[str], models_dir: Path | str = "agents/pretrained",
                   log=None) -> dict[str, tuple]:
    """``name -> (policy, env_kwargs, shield)`` for command-line policy names.

    Baselines get the smallest observation they need; a PPO model's environment is chosen
    from its observation size (9: ``observe_crossing=False``, 16:
    ``crossing_covariance=False``, 20: default). Missing model files are skipped, with a
    note passed to ``log`` (a callable taking a string; default: print to stderr).
    """
    from . import baselines

    if log is None:
        def log(msg):
            print(msg, file=sys.stderr)
    models_dir = Path(models_dir)
    out = {}
    for name in names:
        if name in BASELINE_POLICIES:
            key, shield = BASELINE_POLICIES[name]
            pol = BASELINES[key]()
            out[name] = (pol, pol.env_kwargs(), shield)
        elif name in PPO_POLICIES:
            stem, shield = PPO_POLICIES[name]
            path = models_dir / f"{stem}.zip"
            if not path.exists():
                log(f"note: skipping {name!r}: no model at {path}")
                continue
            from .ppo import TrainingError, load_model

            try:
                model = load_model(path)
            except TrainingError as exc:  # corrupt / incompatible file: say so, go on
                log(f"note: skipping {name!r}: {exc}")
                continue
            n_obs = int(model.observation_space.shape[0])
            mode = baselines.observation_mode(n_obs)
            out[name] = (model, dict(baselines.OBSERVATION_ENV_KWARGS[mode]), shield)
        else:
            raise ValueError(f"unknown policy {name!r}; known: "
                             f"{sorted(BASELINE_POLICIES) + sorted(PPO_POLICIES)}")
    return out


def _check_heading_std(value: float) -> None:
    """The env config's rule for the pedestrian heading std (one rule, in one place)."""
    from hrnav_env import HRCrossingConfig

    HRCrossingConfig.from_kwargs(None, heading_std=value)


def heading_std_list(text: str) -> list[float]:
    """argparse type of ``--heading-stds``: comma-separated values the env accepts."""
    from hrnav_env.cli import float_list

    return float_list(_check_heading_std, "heading std")(text)


def main(argv: Sequence[str] | None = None) -> int:
    from hrnav_env.cli import check_output_dir, choice_list, int_at_least
    from hrnav_env.core import METHODS

    parser = argparse.ArgumentParser(
        prog="python -m agents.evaluate",
        description="Evaluate HRCrossing-v0 policies on fixed seeds (EVAL_SEED_START + i) "
                    "and write a report (Markdown table, JSON, plots).",
        epilog="Exit status: 0 ok, 1 no policy could be loaded, 2 bad input.")
    parser.add_argument("--policies", default=DEFAULT_POLICIES,
                        type=choice_list([*BASELINE_POLICIES, *PPO_POLICIES], "policy"),
                        help=f"comma-separated names (default: {DEFAULT_POLICIES})")
    parser.add_argument("--episodes", type=int_at_least(1), default=500,
                        help="episodes per policy")
    parser.add_argument("--out", type=Path, default=Path("runs/eval"), help="output folder")
    parser.add_argument("--models", type=Path, default=Path("agents/pretrained"),
                        help="folder of PPO models <name>.zip")
    parser.add_argument("--reference", default=None,
                        help="policy for the paired tests (default: the first)")
    parser.add_argument("--seed-start", type=int_at_least(0), default=EVAL_SEED_START)
    parser.add_argument("--trajectories", type=int_at_least(0), default=None,
                        help="example episodes plotted per policy (default 3)")
    parser.add_argument("--stochastic", action="store_true",
                        help="sample actions instead of deterministic ones")
    parser.add_argument("--sweep", action="store_true",
                        help="sweep pedestrian heading std x uncertainty method instead")
    parser.add_argument("--heading-stds", type=heading_std_list, default="0.02,0.05,0.1,0.2",
                        help="sweep: pedestrian heading stds (rad, comma-separated, >= 0)")
    parser.add_argument("--uncertainties", default="linearization,sigma_point",
                        type=choice_list(METHODS, "uncertainty method"),
                        help=f"sweep: uncertainty methods (comma-separated: {', '.join(METHODS)})")
    parser.add_argument("--progress", action="store_true", help="show progress bars")
    args = parser.parse_args(argv)
    if args.sweep:
        ignored = [opt for opt, given in (("--stochastic", args.stochastic),
                                          ("--reference", args.reference is not None),
                                          ("--trajectories", args.trajectories is not None))
                   if given]
        if ignored:
            parser.error(f"--sweep does not use {', '.join(ignored)}")
    try:  # the report is written at the end: an unusable folder must fail now
        check_output_dir(args.out, "--out")
    except ValueError as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")

    try:
        policies = build_policies(args.policies, args.models)
    except ValueError as exc:
        parser.error(str(exc))
    if not policies:
        print("no policies to evaluate", file=sys.stderr)
        return 1
    if args.sweep:
        res = sweep(policies, args.heading_stds, args.uncertainties, n_episodes=args.episodes,
                    out_dir=args.out, seed_start=args.seed_start, progress=args.progress)
    else:
        reference = args.reference
        if reference is not None and reference not in policies:
            parser.error(f"--reference {reference!r} is not among the evaluated policies "
                         f"{list(policies)}")
        n_traj = 3 if args.trajectories is None else args.trajectories
        res = evaluate_policies(policies, n_episodes=args.episodes, out_dir=args.out,
                                reference=reference, n_trajectories=n_traj,
                                progress=args.progress, seed_start=args.seed_start,
                                deterministic=not args.stochastic)
    print(res["markdown"])
    for path in res["files"].values():
        print(f"wrote {path}", file=sys.stderr)
    return 0


__all__ = [
    "EVAL_SEED_START",
    "EpisodeResult",
    "bootstrap_mean_ci",
    "build_policies",
    "evaluate_policies",
    "make_env",
    "markdown_table",
    "mcnemar_exact",
    "paired_comparison",
    "run_episodes",
    "summarize",
    "sweep",
    "wilson_interval",
]


if __name__ == "__main__":
    sys.exit(main())
