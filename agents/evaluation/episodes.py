"""Evaluation episodes: one policy on fixed seeds, each episode's outcome and metrics.

Seeds and metric definitions: :mod:`agents.evaluation` (package docstring).
"""

from __future__ import annotations

import numpy as np

from ..seeds import EVAL_SEED_START
from . import batched as _batched
from .records import (
    DEFAULT_ENV_ID,
    EpisodeResult,
    _EpisodeLog,
    _scenario,
    check_obs_shape,
)

# ======================================================================================
# episodes
# ======================================================================================


def make_env(env_kwargs: dict | None = None, shield: float | None = None,
             env_id: str = DEFAULT_ENV_ID, one_pedestrian: bool = False):
    """``gym.make(env_id, **env_kwargs)`` (default ``HRCrossing-v0``), wrapped in
    ``SafetyShield(threshold=shield)`` unless ``shield`` is None. ``one_pedestrian``: a
    crowd env (HRCrowd-v0) is seen through
    :class:`hrnav_env.envs.crowd.RiskiestPedestrianView` (HRCrossing-v0's layout, for the
    rule-based baselines)."""
    import gymnasium as gym

    import hrnav_env  # noqa: F401  (registers the envs)
    from hrnav_env.envs.crowd import HRCrowdEnv, RiskiestPedestrianView
    from hrnav_env.safety import SafetyShield

    env = gym.make(env_id, **dict(env_kwargs or {}))
    if one_pedestrian and isinstance(env.unwrapped, HRCrowdEnv):
        env = RiskiestPedestrianView(env)
    if shield is not None:
        env = SafetyShield(env, threshold=shield)
    return env


def check_policy_obs(policy, env) -> None:
    check_obs_shape(policy, env.observation_space.shape)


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
    batch: int | str | None = "auto",
    exact: bool = True,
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
    batch : "auto", int or None
        How the episodes run. None: one single env (``gym.make``), episode after episode.
        An integer in [1, 1024]: the batched path
        (:func:`agents.evaluation.batched.run_episodes_batched`), ``min(batch,
        n_episodes)`` episodes at a time on the env's native vector env with the policy
        called on the whole batch; it needs an env with one (HRCrossing-v0, HRCrowd-v0)
        and, for a policy with ``set_random_seed`` (SB3), ``deterministic=True``.
        ``"auto"`` (default): the batched path with
        :data:`~agents.evaluation.batched.AUTO_BATCH` envs where it repeats the single
        path bit for bit -- HRCrowd-v0, whose single env is the vector engine at N = 1,
        with a deterministic policy -- else the single path (HRCrossing-v0's single env is
        a separate scalar path that agrees with the vector env to about 1e-9 only).
    exact : bool
        On the batched path, call policies other than the rule-based baselines one
        observation at a time (default True): a torch network on a batch rounds
        differently from one row at a time, so ``exact=False`` (the whole batch in one
        call, faster) gives an SB3 model's episodes to float32 rounding (equal outcomes
        in the tests) rather than bit for bit. Ignored on the single path.
    """
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, (int, np.integer)) \
            or n_episodes < 1:
        raise ValueError(f"n_episodes must be an integer >= 1; got {n_episodes!r}")
    if not hasattr(policy, "predict"):
        raise ValueError(f"policy must have an SB3-style predict(); got {type(policy).__name__}")
    if trajectories_from not in ("conflict", "first"):
        raise ValueError("trajectories_from must be 'conflict' or 'first'; got "
                         f"{trajectories_from!r}")
    from hrnav_env.core._checks import check_bool

    from ..baselines import Baseline

    exact = check_bool(exact, "exact")
    sampled = not deterministic and hasattr(policy, "set_random_seed")
    if isinstance(batch, str) and batch == "auto":
        batch = (_batched.AUTO_BATCH if not sampled and _batched.engine_view(env_id)
                 else None)
    elif batch is not None:
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) \
                or not 1 <= batch <= _batched.MAX_BATCH:
            raise ValueError(f"batch must be 'auto', None or an integer in [1, "
                             f"{_batched.MAX_BATCH}]; got {batch!r}")
        if sampled:
            raise ValueError("batch needs deterministic=True for a policy with sampled "
                             "actions (they would not repeat the single path's); pass "
                             "batch=None")
        if not _batched.vector_native(env_id):
            raise ValueError(f"batch needs an env with hrnav's native vector env "
                             f"(HRCrossing-v0, HRCrowd-v0); {env_id!r} has none: pass "
                             "batch=None")
    if batch is not None:
        return _batched.run_episodes_batched(
            policy, env_kwargs, n_episodes, seed_start, deterministic, shield,
            n_trajectories, progress, trajectories_from, label, env_id, int(batch),
            exact=bool(exact))

    # the rule-based baselines read one pedestrian's entries: a crowd is shown to them as
    # its riskiest pedestrian; learned policies see the env's own observation
    env = make_env(env_kwargs, shield, env_id, one_pedestrian=isinstance(policy, Baseline))
    try:
        check_policy_obs(policy, env)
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


def _episode(env, policy, seed: int, deterministic: bool, dt: float, radii, want,
             goal_tolerance: float = 0.0):
    obs, info = env.reset(seed=seed)
    log = _EpisodeLog(seed, info, want(_scenario(info)), radii)
    state = None
    episode_start = np.ones((1,), dtype=bool)
    steps = 0
    while True:
        action, state = policy.predict(obs, state=state, episode_start=episode_start,
                                       deterministic=deterministic)
        episode_start = np.zeros((1,), dtype=bool)
        obs, _, terminated, truncated, info = env.step(np.asarray(action).reshape(2))
        steps += 1
        log.add(info, steps * dt)
        if terminated or truncated:
            break
    return log.finish(info, truncated, dt, radii, goal_tolerance, env.unwrapped.config.risk)
