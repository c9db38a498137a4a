"""Batched evaluation: the episodes of :func:`~agents.evaluation.run_episodes` played B at a
time on an env's native vector env (issue 10's engine), the policy called on the whole batch.

The episodes are the single path's: episode ``i`` is seeded ``seed_start + i``. The vector
env runs with autoreset disabled; its ``reset(seed=s, options={"reset_mask": m})`` seeds the
``j``-th masked env with ``s + j`` (Gymnasium's rule), so the envs that end in one step start
the next episodes in the queue, in env order. An ended env cannot be stepped (the vector
env raises ``ResetNeeded``), so once the queue is empty the ended envs play spare episodes
(seeds past the last) whose steps are discarded; every result is frozen when its episode
ends. The per-step record and the :class:`~agents.evaluation.EpisodeResult` come from the
same code as the single path's (``records._EpisodeLog``), fed each env's row of the vector
info.

* Rule-based baselines read one pedestrian: on a crowd they get the columns of
  :class:`hrnav_env.envs.crowd.RiskiestPedestrianView`
  (:func:`~hrnav_env.envs.crowd.riskiest_pedestrian_columns`) of the batch.
* The shield is :class:`hrnav_env.safety.VectorSafetyShield`, env ``i``'s decision being the
  single :class:`~hrnav_env.safety.SafetyShield`'s.
* The policy: the rule-based baselines are called on the whole batch (numpy, row by row
  the same numbers). Other policies (SB3 models) too with ``exact=False``; with
  ``exact=True`` (default) they are called one row at a time, because a torch network
  evaluated on a batch of B rows rounds differently from B calls on one row (float32
  matmul blocking): the actions then differ in the last bits (about 1e-8 relative on the
  episode costs in the tests, with equal outcomes). The env step stays batched either way.
* Agreement with the single path: HRCrowd-v0's single env is the engine at N = 1, so with
  ``exact=True`` the two paths give the same numbers (tested bit for bit); HRCrossing-v0's
  single env is a scalar path tied to the vector env to about 1e-9, so numbers agree to
  that and outcomes are equal (tested). Sampled actions (``deterministic=False`` with an
  SB3 model) come in another order than on the single path, so that case is not batched.
"""

from __future__ import annotations

import numpy as np

from hrnav_env.envs import info_row

from .records import DEFAULT_ENV_ID, EpisodeResult, _EpisodeLog, _scenario, check_obs_shape

#: Largest batch :func:`run_episodes_batched` builds (B = min(batch, episodes)).
MAX_BATCH = 1024
#: Envs of the batched path when ``run_episodes(batch="auto")`` takes it.
AUTO_BATCH = 50


def vector_native(env_id: str) -> bool:
    """Whether ``env_id`` is one of hrnav's envs (``hrnav_env.ENVS``), which all have the
    native vector env :class:`~hrnav_env.envs.HRCrossingVectorEnv` (or a subclass)."""
    import hrnav_env

    return isinstance(env_id, str) and env_id.split(":", 1)[-1] in hrnav_env.ENVS


def engine_view(env_id: str) -> bool:
    """Whether ``env_id``'s single env is the N = 1 view of its vector env (HRCrowd-v0), so
    the batched path repeats the single path bit for bit."""
    import hrnav_env
    from hrnav_env.envs.crowd import HRCrowdEnv

    return vector_native(env_id) and issubclass(hrnav_env.env_classes(env_id)[0], HRCrowdEnv)


def make_vector_env(num_envs: int, env_kwargs: dict | None = None,
                    shield: float | None = None, env_id: str = DEFAULT_ENV_ID):
    """``env_id``'s native vector env of ``num_envs`` envs with autoreset disabled (the
    registration's time limit unless ``env_kwargs`` sets ``max_episode_steps``, as
    ``gym.make`` does), wrapped in ``VectorSafetyShield(threshold=shield)`` unless None."""
    from hrnav_env.safety import VectorSafetyShield

    if not vector_native(env_id):
        raise ValueError(f"env_id {env_id!r} has no native vector env (batched evaluation "
                         "runs HRCrossing-v0 and HRCrowd-v0); use batch=None")
    import gymnasium as gym

    import hrnav_env

    spec, vector = gym.spec(env_id), hrnav_env.env_classes(env_id)[1]
    kwargs = {**spec.kwargs, **dict(env_kwargs or {})}
    steps = kwargs.pop("max_episode_steps", None)
    if steps is None:
        steps = spec.max_episode_steps
    env = vector(num_envs=int(num_envs), max_episode_steps=steps, autoreset_mode="Disabled",
                 **kwargs)
    if shield is not None:
        env = VectorSafetyShield(env, threshold=shield)
    return env


def pedestrian_view_columns(base) -> list[int] | None:
    """The observation columns a one-pedestrian policy reads on ``base`` (a vector env):
    a crowd's riskiest pedestrian (:func:`~hrnav_env.envs.crowd.riskiest_pedestrian_columns`),
    None for HRCrossing-v0 (its observation already is that layout)."""
    from hrnav_env.envs.crowd import HRCrowdVectorEnv, riskiest_pedestrian_columns

    if not isinstance(base, HRCrowdVectorEnv):
        return None
    oc = base.config.observation
    return riskiest_pedestrian_columns(oc.observe_crossing, oc.crossing_covariance)


#: The info keys an episode's record reads every step (trajectories read the whole row).
_STEP_KEYS = ("robot", "pedestrians", "pedestrian", "separation", "cost", "costs",
              "shield", "collision", "is_success", "min_separation", "scenario")


def _bar(total: int, desc: str):
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover - tqdm is in the train extra
        return None
    return tqdm(total=total, desc=desc, leave=False, dynamic_ncols=True)


def _predict_rows(policy, obs: np.ndarray, episode_start: np.ndarray,
                  deterministic: bool) -> np.ndarray:
    """The policy's action for each row, one call per row (the single path's call)."""
    rows = []
    for j in range(len(obs)):
        action, state = policy.predict(obs[j], state=None,
                                       episode_start=episode_start[j:j + 1],
                                       deterministic=deterministic)
        if state is not None:
            raise ValueError("a recurrent policy (predict returned a state) cannot be "
                             "evaluated row by row; pass exact=False or batch=None")
        rows.append(np.asarray(action).reshape(2))
    return np.stack(rows)


def run_episodes_batched(
    policy,
    env_kwargs: dict | None = None,
    n_episodes: int = 500,
    seed_start: int = 0,
    deterministic: bool = True,
    shield: float | None = None,
    n_trajectories: int = 0,
    progress: bool = False,
    trajectories_from: str = "conflict",
    label: str | None = None,
    env_id: str = DEFAULT_ENV_ID,
    batch: int = AUTO_BATCH,
    exact: bool = True,
) -> list[EpisodeResult]:
    """:func:`~agents.evaluation.run_episodes` on ``min(batch, n_episodes)`` envs of the
    native vector env (module docstring); same arguments, results in episode order.
    ``exact``: call a policy that is not a rule-based baseline one row at a time (module
    docstring). ``run_episodes`` checks the arguments and calls this."""
    from ..baselines import Baseline

    by_row = bool(exact) and not isinstance(policy, Baseline)

    n = int(n_episodes)
    b = min(int(batch), n)
    env = make_vector_env(b, env_kwargs, shield, env_id)
    try:
        base = env.unwrapped
        cols = pedestrian_view_columns(base) if isinstance(policy, Baseline) else None
        width = base.single_observation_space.shape[0] if cols is None else len(cols)
        check_obs_shape(policy, (width,))
        if not deterministic and hasattr(policy, "set_random_seed"):
            policy.set_random_seed(int(seed_start))
        cfg = base.config
        dt = float(cfg.world.control_dt)
        radii = (float(cfg.robot.radius), float(cfg.pedestrian.radius))
        goal_tolerance = float(cfg.robot.goal_tolerance)
        name = label if label is not None else getattr(policy, "name", type(policy).__name__)
        out: list[EpisodeResult | None] = [None] * n
        logs: list[_EpisodeLog | None] = [None] * b
        episode = np.zeros(b, dtype=np.int64)  # the episode index env j plays
        steps = np.zeros(b, dtype=np.int64)
        n_rec = 0

        def start(ids, first: int, info) -> None:
            # episodes start in index order, so "the first n_trajectories" is the single
            # path's choice
            nonlocal n_rec
            for r, j in enumerate(ids):
                i = first + r
                episode[j], steps[j] = i, 0
                if i >= n:  # a spare episode: stepped, never recorded
                    logs[j] = None
                    continue
                row = info_row(info, j)
                spec = _scenario(row)
                record = n_rec < n_trajectories and (
                    trajectories_from == "first" or bool(getattr(spec, "conflict", True)))
                n_rec += record
                logs[j] = _EpisodeLog(int(seed_start) + i, row, record, radii)

        obs, info = env.reset(seed=int(seed_start))
        start(range(b), 0, info)
        queued = b  # next episode index to start
        state = None
        episode_start = np.ones(b, dtype=bool)
        bar = _bar(n, str(name)) if progress else None
        done = 0
        while done < n:
            o = obs if cols is None else obs[:, cols]
            if by_row:
                action = _predict_rows(policy, o, episode_start, deterministic)
            else:
                action, state = policy.predict(o, state=state, episode_start=episode_start,
                                               deterministic=deterministic)
            episode_start = np.zeros(b, dtype=bool)
            obs, _, terminated, truncated, info = env.step(np.asarray(action).reshape(b, 2))
            steps += 1
            for j in range(b):
                log = logs[j]
                if log is not None:
                    log.add(info_row(info, j, None if log.traj is not None else _STEP_KEYS),
                            int(steps[j]) * dt)
            ended = np.asarray(terminated) | np.asarray(truncated)
            if not ended.any():
                continue
            ids = np.flatnonzero(ended).tolist()
            for j in ids:
                log = logs[j]
                if log is None:
                    continue
                last = info_row(info, j, _STEP_KEYS)
                out[episode[j]] = log.finish(last, bool(truncated[j]), dt, radii,
                                             goal_tolerance, cfg.risk)
                logs[j] = None
                done += 1
                if bar is not None:
                    bar.update(1)
            if done >= n:
                break
            obs, info = env.reset(seed=int(seed_start) + queued,
                                  options={"reset_mask": ended})
            start(ids, queued, info)
            queued += len(ids)
            episode_start[ended] = True
        if bar is not None:
            bar.close()
        return out  # type: ignore[return-value]
    finally:
        env.close()


__all__ = ["AUTO_BATCH", "MAX_BATCH", "engine_view", "make_vector_env",
           "pedestrian_view_columns", "run_episodes_batched", "vector_native"]
