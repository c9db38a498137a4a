"""PPO training for ``HRCrossing-v0``: env construction, checkpoints, Ctrl-C saves, resume.

Three variants, their hyperparameters in ``agents/configs/ppo.yaml``:

* ``naive``: the naive observation (``observe_crossing=False``: goal, own motion and the
  tracked pedestrian) and the pure task reward;
* ``risk_aware``: the full observation (crossing mean, covariance and risk) and a fixed
  risk penalty, every env wrapped in ``CostPenaltyReward(lam=cost_lambda)``;
* ``lagrangian``: the full observation and PPO-Lagrangian (:mod:`agents.lagrangian`): the
  penalty weight adapts so that the mean episode cost meets ``cost_budget``.

Layout of a run folder ``run_dir`` (one subfolder per variant)::

    run_dir/<variant>/model.zip          final model (or the one saved on Ctrl-C/SIGTERM)
    run_dir/<variant>/state.json         timesteps done, target, completed, lambda, timing
    run_dir/<variant>/checkpoints/       ppo_<n>_steps.zip (+ .json with the state)
    run_dir/<variant>/session<k>.monitor.csv  VecMonitor episode log of session k
    run_dir/tb/<variant>_1/              TensorBoard events (when tensorboard is installed)

Training seeds stay below :data:`MAX_TRAIN_SEED` (``agents.evaluate.EVAL_SEED_START``):
env ``i`` of a run with seed ``s`` starts from ``reset(seed=s + i)``, and a resumed
session uses a shifted seed so that it does not replay the first session's episodes.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import importlib.util
import json
import math
import os
import signal
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import yaml
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CallbackList,
    CheckpointCallback,
    ProgressBarCallback,
)
from stable_baselines3.common.vec_env import (
    DummyVecEnv,
    SubprocVecEnv,
    VecEnv,
    VecEnvWrapper,
    VecMonitor,
)

from hrnav_env import CostPenaltyReward

from .lagrangian import EpisodeCostCallback, LagrangianCallback, check_lagrangian_params
from .seeds import EVAL_SEED_START
from .variants import VEC_ENV_KINDS, section_variants

#: Training variants, in the order they are trained.
VARIANTS = section_variants()
#: The hyperparameter file.
DEFAULT_CONFIG = Path(__file__).resolve().parent / "configs" / "ppo.yaml"
#: Env id for training envs: the ``module:`` prefix makes a subprocess import hrnav_env.
#: A variant section's ``env_id`` (e.g. ``HRCrowd-v0``) trains on another hrnav env.
TRAIN_ENV_ID = "hrnav_env:HRCrossing-v0"
#: Training seeds must stay below this: the first evaluation seed (``EVAL_SEED_START``).
MAX_TRAIN_SEED = EVAL_SEED_START

#: Keys of a variant that are not PPO arguments.
_RUN_KEYS = {"env_id", "env_kwargs", "n_envs", "vec_env", "env_workers", "n_timesteps",
             "checkpoint_freq", "policy", "policy_kwargs", "per_env"}
_VARIANT_KEYS = {
    "naive": set(),
    "risk_aware": {"cost_lambda"},
    "lagrangian": {"cost_budget", "lambda_init", "lambda_lr", "lambda_max"},
}
#: PPO constructor arguments accepted from the config.
_PPO_KEYS = {"learning_rate", "n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda",
             "clip_range", "clip_range_vf", "normalize_advantage", "ent_coef", "vf_coef",
             "max_grad_norm", "use_sde", "sde_sample_freq", "target_kl", "stats_window_size"}
#: ``native``: one ``HRCrossingVectorEnv`` holding all envs, through the SB3 adapter
_VEC_ENVS = dict(zip(VEC_ENV_KINDS, (DummyVecEnv, SubprocVecEnv, None), strict=True))
#: Signals that stop a training run after a save (the caller makes them raise
#: KeyboardInterrupt); ignored while that save is written.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class TrainingError(Exception):
    """Bad input or an unusable checkpoint: the message says what and how to fix it."""


class TrainingInterrupted(Exception):
    """Training stopped by a ``KeyboardInterrupt`` (Ctrl-C; ``train.py`` turns SIGTERM into
    one too) after saving; ``state`` is the saved state dict."""

    def __init__(self, message: str, state: dict):
        super().__init__(message)
        self.state = state


# ======================================================================================
# configuration
# ======================================================================================


def load_config(path: Path | str | None = None) -> dict:
    """Read the hyperparameter YAML; keys starting with ``_`` (anchors) are dropped."""
    path = Path(path) if path is not None else DEFAULT_CONFIG
    try:
        raw = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise TrainingError(f"cannot read the config {path}: {exc}") from exc
    if not isinstance(raw, dict):
        raise TrainingError(f"config {path} must be a mapping of variants")
    cfg = {k: v for k, v in raw.items() if not str(k).startswith("_")}
    for variant in VARIANTS:
        if variant not in cfg:
            raise TrainingError(f"config {path} has no section {variant!r}")
        validate_variant_config(variant, cfg[variant])
    return cfg


def validate_variant_config(variant: str, vcfg: dict) -> None:
    """Check a variant's section: known keys, required keys, sane values."""
    if variant not in VARIANTS:
        raise TrainingError(f"unknown variant {variant!r}; choose from {list(VARIANTS)}")
    if not isinstance(vcfg, dict):
        raise TrainingError(f"config section {variant!r} must be a mapping")
    allowed = _RUN_KEYS | _PPO_KEYS | _VARIANT_KEYS[variant]
    unknown = set(vcfg) - allowed
    if unknown:
        raise TrainingError(f"config section {variant!r}: unknown key(s) {sorted(unknown)}; "
                            f"allowed: {sorted(allowed)}")
    required = {"env_kwargs", "n_envs", "n_timesteps", "policy"} | _VARIANT_KEYS[variant]
    missing = required - set(vcfg)
    if missing:
        raise TrainingError(f"config section {variant!r} lacks {sorted(missing)}")
    for key in ("n_envs", "n_timesteps", "checkpoint_freq", "n_steps", "n_epochs",
                "batch_size"):
        if key in vcfg:
            v = vcfg[key]
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise TrainingError(f"{variant}.{key} must be an integer >= 1; got {v!r}")
    # SB3's PPO asserts both deep in its constructor, after the run folder is written
    # (2048 and 64: its defaults when the config gives none)
    n_steps, batch = vcfg.get("n_steps", 2048), vcfg.get("batch_size", 64)
    if vcfg["n_envs"] * n_steps < 2 or batch < 2:
        raise TrainingError(f"{variant}: PPO needs a rollout (n_envs x n_steps) and a "
                            f"batch_size of at least 2; got n_envs {vcfg['n_envs']}, n_steps "
                            f"{n_steps}, batch_size {batch}")
    if vcfg.get("vec_env", "dummy") not in _VEC_ENVS:
        raise TrainingError(f"{variant}.vec_env must be one of {sorted(_VEC_ENVS)}; got "
                            f"{vcfg.get('vec_env')!r}")
    workers = vcfg.get("env_workers", 1)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise TrainingError(f"{variant}.env_workers must be an integer >= 1; got {workers!r}")
    if workers > 1 and vcfg.get("vec_env", "dummy") != "native":
        raise TrainingError(f"{variant}.env_workers > 1 needs vec_env: native (it splits the "
                            f"native vector env into shards in parallel processes); got "
                            f"vec_env {vcfg.get('vec_env', 'dummy')!r}")
    if workers > vcfg.get("n_envs", 1):
        raise TrainingError(f"{variant}.env_workers must be at most n_envs "
                            f"({vcfg.get('n_envs', 1)}); got {workers}")
    if not isinstance(vcfg["env_kwargs"] or {}, dict):
        raise TrainingError(f"{variant}.env_kwargs must be a mapping")
    env_id_of(vcfg, variant)
    per_env = vcfg.get("per_env")
    if per_env is not None:
        _check_per_env(variant, vcfg, per_env)
    for key in _VARIANT_KEYS[variant]:
        v = vcfg[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or v < 0:
            raise TrainingError(f"{variant}.{key} must be a finite number >= 0; got {v!r}")
    if variant == "lagrangian":  # the rules LagrangianCallback enforces, checked up front
        try:
            check_lagrangian_params(vcfg["cost_budget"], vcfg["lambda_init"],
                                    vcfg["lambda_lr"], vcfg["lambda_max"], prefix="lagrangian.")
        except ValueError as exc:
            raise TrainingError(str(exc)) from None


def _check_per_env(variant: str, vcfg: dict, per_env) -> None:
    """Check a section's ``per_env`` block: registered env ids mapping to overrides of the
    section's own keys, each giving a valid section for that env."""
    import hrnav_env

    if not isinstance(per_env, dict):
        raise TrainingError(f"{variant}.per_env must be a mapping of env id -> settings")
    for env_id, over in per_env.items():
        if env_id not in hrnav_env.ENVS:
            raise TrainingError(f"{variant}.per_env: unknown env {env_id!r}; registered: "
                                f"{sorted(hrnav_env.ENVS)}")
        if not isinstance(over, dict):
            raise TrainingError(f"{variant}.per_env.{env_id} must be a mapping")
        bad = set(over) & {"per_env", "env_id"}
        if bad:
            raise TrainingError(f"{variant}.per_env.{env_id} cannot set {sorted(bad)}")
        validate_variant_config(variant, section_for_env(vcfg, env_id))


def section_for_env(vcfg: dict, env_id: str) -> dict:
    """A variant section as it trains on ``env_id``: its ``per_env[env_id]`` settings (if
    any) over its own (``env_kwargs`` merged key by key, everything else replaced), with
    ``env_id`` set and ``per_env`` gone. Hyperparameters keyed by env id, as in
    rl-baselines3-zoo: a crowd needs other penalty weights than one pedestrian."""
    bare = env_id.split(":", 1)[-1]
    out = copy.deepcopy({k: v for k, v in vcfg.items() if k != "per_env"})
    over = copy.deepcopy((vcfg.get("per_env") or {}).get(bare) or {})
    env_kwargs = {**(out.get("env_kwargs") or {}), **(over.pop("env_kwargs", None) or {})}
    out.update(over)
    out["env_kwargs"] = env_kwargs
    out["env_id"] = env_id
    return out


def _variant_cfg(variant: str, cfg: dict) -> dict:
    """The variant's section, whether ``cfg`` is the whole config or the section itself,
    with its ``per_env`` settings for the env it trains on applied."""
    vcfg = cfg[variant] if variant in cfg and isinstance(cfg[variant], dict) else cfg
    validate_variant_config(variant, vcfg)
    if vcfg.get("per_env"):
        return section_for_env(vcfg, env_id_of(vcfg, variant))
    return copy.deepcopy(vcfg)


def env_id_of(vcfg: dict, variant: str = "variant") -> str:
    """The training env id of a variant section: its ``env_id`` (an hrnav env registered
    with Gymnasium, with or without the ``hrnav_env:`` prefix) or :data:`TRAIN_ENV_ID`;
    always returned with the prefix (subprocess workers import the package from it)."""
    import hrnav_env

    env_id = vcfg.get("env_id", TRAIN_ENV_ID)
    bare = env_id.split(":", 1)[-1] if isinstance(env_id, str) else None
    if bare not in hrnav_env.ENVS:
        raise TrainingError(f"{variant}.env_id must be one of {sorted(hrnav_env.ENVS)}; got "
                            f"{env_id!r}")
    return f"hrnav_env:{bare}"


def vector_env_class(env_id: str):
    """The native vector env class of a registered hrnav env id (its vector entry point)."""
    import hrnav_env

    return hrnav_env.env_classes(env_id)[1]


def check_env_kwargs(env_kwargs: dict, env_id: str = TRAIN_ENV_ID) -> dict:
    """Build the env config once (fails early with the env's own message); returns it."""
    config_class = vector_env_class(env_id).config_class
    kwargs = {k: v for k, v in env_kwargs.items() if k != "max_episode_steps"}
    try:
        return config_class.from_kwargs(None, **kwargs).to_dict()
    except (ValueError, TypeError) as exc:
        raise TrainingError(f"invalid environment option: {exc}") from exc


# ======================================================================================
# environments
# ======================================================================================


def make_env_fn(env_kwargs: dict | None = None, cost_lambda: float | None = None,
                env_id: str = TRAIN_ENV_ID, ignore_sigint: bool = False) -> Callable[[], gym.Env]:
    """A thunk building one training env: ``gym.make(env_id, **env_kwargs)``, wrapped in
    ``CostPenaltyReward(lam=cost_lambda)`` unless ``cost_lambda`` is None.

    ``ignore_sigint`` (for ``SubprocVecEnv`` workers) makes the worker ignore Ctrl-C and
    SIGTERM (:data:`STOP_SIGNALS`; a terminal or a scheduler sends them to the whole process
    group), so that the main process can still talk to it while it saves the model; the
    worker ends when the main process closes the envs or its pipe.
    """
    kwargs = dict(env_kwargs or {})

    def _init() -> gym.Env:
        if ignore_sigint:
            for signum in STOP_SIGNALS:
                signal.signal(signum, signal.SIG_IGN)
        env = gym.make(env_id, **kwargs)
        if cost_lambda is not None:
            env = CostPenaltyReward(env, lam=cost_lambda)
        return env

    return _init


class TimedVecEnv(VecEnvWrapper):
    """Measures the wall-clock time spent inside the wrapped VecEnv (``step`` and ``reset``).

    ``env_time`` (s) and ``env_steps`` (VecEnv steps, i.e. ``n_envs`` env steps each) give
    the env's share of the training time.
    """

    def __init__(self, venv: VecEnv):
        super().__init__(venv)
        self.env_time = 0.0
        self.env_steps = 0

    def reset(self):
        t = time.perf_counter()
        obs = self.venv.reset()
        self.env_time += time.perf_counter() - t
        return obs

    def step_async(self, actions):
        t = time.perf_counter()
        self.venv.step_async(actions)
        self.env_time += time.perf_counter() - t

    def step_wait(self):
        t = time.perf_counter()
        out = self.venv.step_wait()
        self.env_time += time.perf_counter() - t
        self.env_steps += 1
        return out


def build_vec_env(variant_cfg: dict, n_envs: int, seed: int,
                  monitor_path: Path | str | None = None,
                  cost_lambda: float | None = None) -> VecEnv:
    """The training VecEnv of a variant: ``n_envs`` envs, timed, under ``VecMonitor``.

    ``VecMonitor`` makes SB3 log ``rollout/ep_rew_mean``, ``ep_len_mean`` and (from
    ``info["is_success"]``) ``rollout/success_rate``; with ``monitor_path`` it also writes
    the episode CSV (reward, length, time, is_success, collision). Every env is wrapped in
    ``CostPenaltyReward(lam=cost_lambda)`` unless ``cost_lambda`` is None (the naive
    variant). Env ``i`` is seeded ``seed + i``; the caller checks the seeds
    (:func:`check_seed`). The config's ``vec_env`` says how the envs run: ``dummy`` (one
    process, one ``gym.make`` env each), ``subproc`` (one subprocess each) or ``native``
    (all in one :class:`hrnav_env.envs.HRCrossingVectorEnv` through the SB3 adapter
    :func:`hrnav_env.envs.sb3.sb3_vec_env`, the penalty by
    :class:`hrnav_env.safety.wrappers.VectorCostPenaltyReward`; the same episodes as
    ``dummy`` for the same seed, to rounding). With ``env_workers: W`` > 1, ``native``
    splits the envs into ``W`` shards, one such vector env each, the first in this
    process and the others in ``W - 1`` worker processes
    (:func:`hrnav_env.envs.sb3.sb3_sharded_vec_env`; the same episodes as one of them):
    the shards step at the same time, on as many cores.
    """
    lam = None if cost_lambda is None else float(cost_lambda)
    kind = variant_cfg.get("vec_env", "dummy")
    env_id = env_id_of(variant_cfg)
    workers = int(variant_cfg.get("env_workers", 1))
    if kind == "native" and workers > 1:
        from hrnav_env.envs.sb3 import sb3_sharded_vec_env

        shard = functools.partial(_native_vec_env, dict(variant_cfg.get("env_kwargs") or {}),
                                  lam=lam, env_id=env_id)
        venv = sb3_sharded_vec_env(shard, int(n_envs), min(workers, int(n_envs)))
    elif kind == "native":
        venv = _native_vec_env(variant_cfg.get("env_kwargs") or {}, int(n_envs), lam, env_id)
    else:
        fns = [make_env_fn(variant_cfg.get("env_kwargs") or {}, lam, env_id=env_id,
                           ignore_sigint=kind == "subproc") for _ in range(int(n_envs))]
        venv = SubprocVecEnv(fns) if kind == "subproc" else DummyVecEnv(fns)
    venv.seed(int(seed))
    filename = str(monitor_path) if monitor_path is not None else None
    return VecMonitor(TimedVecEnv(venv), filename=filename,
                      info_keywords=("is_success", "collision"))


def _native_vec_env(env_kwargs: dict, n_envs: int, lam: float | None = None,
                    env_id: str = TRAIN_ENV_ID) -> VecEnv:
    """``n_envs`` envs in one native vector env (``env_kwargs`` as for ``gym.make``, with
    the registration's time limit unless they set ``max_episode_steps``), penalised by
    ``lam`` unless it is None, as an SB3 ``VecEnv``."""
    from hrnav_env.envs.sb3 import sb3_vec_env
    from hrnav_env.safety.wrappers import VectorCostPenaltyReward

    venv = vector_env_class(env_id)(num_envs=n_envs, **env_kwargs)
    if lam is not None:
        venv = VectorCostPenaltyReward(venv, lam=lam)
    return sb3_vec_env(venv)


def check_seed(seed: int, n_envs: int = 1) -> None:
    """Training seeds ``seed .. seed + n_envs - 1`` must be in ``[0, MAX_TRAIN_SEED)``."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0 \
            or seed + n_envs > MAX_TRAIN_SEED:
        raise TrainingError(f"seed must be an integer in [0, {MAX_TRAIN_SEED - n_envs}] "
                            f"(evaluation uses seeds >= {MAX_TRAIN_SEED}); got {seed!r}")


def _session_seed(seed: int, session: int, n_envs: int) -> int:
    """Seed of the ``session``-th training session (0: the first) of a run."""
    return (seed + 10_007 * session) % (MAX_TRAIN_SEED - n_envs)


def find_timed(env: VecEnv) -> TimedVecEnv | None:
    while env is not None:
        if isinstance(env, TimedVecEnv):
            return env
        env = getattr(env, "venv", None)
    return None


# ======================================================================================
# callbacks and state
# ======================================================================================


class StartedCallback(BaseCallback):
    """Prints one "training started" line when learning begins (a hook for scripts/tests)."""

    def __init__(self, message: str, log: Callable[[str], None]):
        super().__init__()
        self.message = message
        self.log = log

    def _on_training_start(self) -> None:
        self.log(self.message)

    def _on_step(self) -> bool:
        return True


class StateCheckpointCallback(CheckpointCallback):
    """``CheckpointCallback`` that also writes the run state next to each checkpoint zip."""

    def __init__(self, save_freq: int, save_path: str, state_fn: Callable[[], dict],
                 log: Callable[[str], None] | None = None, **kwargs):
        super().__init__(save_freq, save_path, name_prefix="ppo", **kwargs)
        self.state_fn = state_fn
        self.log = log

    def _on_step(self) -> bool:
        saving = self.n_calls % self.save_freq == 0
        out = super()._on_step()
        if saving:
            path = Path(self._checkpoint_path(extension="zip"))
            _write_json(path.with_suffix(".json"), self.state_fn())
            if self.log is not None:
                self.log(f"checkpoint: {path}")
        return out


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, default=str))
    os.replace(tmp, path)


def read_json_record(path: Path, what: str, key: str,
                     error: type[Exception] = ValueError) -> dict:
    """The JSON object in ``path``; raises ``error`` naming ``what`` if unreadable or no ``key``."""
    try:
        record = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise error(f"corrupt {what} {path}: {exc}") from exc
    if not isinstance(record, dict) or key not in record:
        raise error(f"corrupt {what} {path}: no {key!r}")
    return record


def read_state(variant_dir: Path) -> dict | None:
    """The variant's ``state.json`` (None if absent); a corrupt file raises TrainingError."""
    path = Path(variant_dir) / "state.json"
    if not path.exists():
        return None
    return read_json_record(path, "state file", "num_timesteps", TrainingError)


def _checkpoints(variant_dir: Path) -> list[tuple[int, Path]]:
    out = []
    for p in (Path(variant_dir) / "checkpoints").glob("ppo_*_steps.zip"):
        try:
            out.append((int(p.stem.split("_")[1]), p))
        except (IndexError, ValueError):
            continue
    return sorted(out)


def has_save(variant_dir: Path | str) -> bool:
    """Whether a variant folder holds a model or a checkpoint (something to resume)."""
    return (Path(variant_dir) / "model.zip").exists() or bool(_checkpoints(variant_dir))


def resume_point(variant_dir: Path) -> tuple[Path, dict] | None:
    """The most advanced saved model of a variant and its state, or None if there is none.

    Candidates: ``model.zip`` with ``state.json`` and every checkpoint (with its ``.json``
    sidecar); the one with the most timesteps wins, ``model.zip`` on a tie.
    """
    variant_dir = Path(variant_dir)
    best: tuple[int, int, Path, dict] | None = None
    state = read_state(variant_dir)
    model = variant_dir / "model.zip"
    if model.exists():
        if state is None:
            raise TrainingError(f"{model} has no state.json next to it; cannot tell how far "
                                "it got (move it away or restore the state file)")
        best = (int(state["num_timesteps"]), 1, model, state)
    for n, p in _checkpoints(variant_dir):
        side = p.with_suffix(".json")
        try:
            st = json.loads(side.read_text()) if side.exists() else {}
        except (OSError, ValueError):
            st = {}
        st = {**st, "num_timesteps": n}
        if best is None or (n, 0) > best[:2]:
            best = (n, 0, p, st)
    if best is None:
        return None
    return best[2], best[3]


def check_resumable(variant: str, cfg: dict, run_dir: Path | str) -> Path | None:
    """Check, without writing anything, that a variant of a run can be resumed.

    Returns the model file training would continue from (None: nothing saved, the
    variant would start fresh). Raises TrainingError for a corrupt state or model file or
    a model whose observation size does not match the variant's env.
    """
    vcfg = _variant_cfg(variant, cfg)
    point = resume_point(Path(run_dir) / variant)
    if point is None:
        return None
    path = point[0]
    model = load_model(path)
    env = gym.make(env_id_of(vcfg, variant), **(vcfg.get("env_kwargs") or {}))
    want = tuple(env.observation_space.shape)
    env.close()
    have = tuple(model.observation_space.shape)
    if have != want:
        raise TrainingError(
            f"checkpoint {path} is incompatible with the {variant!r} env: the model takes "
            f"observations of shape {have}, the env gives {want} (a model of another "
            "variant, or other env options?)")
    return path


def load_model(path: Path | str, env: VecEnv | None = None, **kwargs) -> PPO:
    """``PPO.load`` with a clear TrainingError for a corrupt or incompatible file."""
    path = Path(path)
    if not path.exists():
        raise TrainingError(f"no model at {path}")
    try:
        return PPO.load(path, env=env, device="cpu", **kwargs)
    except Exception as exc:
        hint = ("the observation does not match (e.g. a naive model, 9 entries, against the "
                "full 20-entry observation, or different --env options)"
                if "spaces do not match" in str(exc) else
                "the file is corrupt, truncated or not an SB3 PPO model")
        raise TrainingError(f"cannot load checkpoint {path}: {type(exc).__name__}: {exc} "
                            f"-- {hint}") from exc


# ======================================================================================
# training
# ======================================================================================


def tensorboard_available() -> bool:
    return importlib.util.find_spec("tensorboard") is not None


def progress_bar_available() -> bool:
    return all(importlib.util.find_spec(m) is not None for m in ("tqdm", "rich"))


def train_variant(
    variant: str,
    cfg: dict,
    timesteps: int | None = None,
    run_dir: Path | str = "runs/ppo",
    seed: int = 0,
    resume: bool = False,
    n_envs: int | None = None,
    progress: bool = True,
    tensorboard: bool = True,
    torch_threads: int | None = 1,
    verbose: int = 0,
    log: Callable[[str], None] = print,
) -> dict:
    """Train (or resume) one variant into ``run_dir/<variant>``; returns its state dict.

    Parameters
    ----------
    variant : str
        ``"naive"``, ``"risk_aware"`` or ``"lagrangian"``.
    cfg : dict
        The config (:func:`load_config`, possibly with overrides) or the variant's section.
    timesteps : int, optional
        Target total timesteps (default: the variant's ``n_timesteps``). On resume,
        training continues from the saved count up to this target.
    seed : int
        Training seed (env ``i`` starts from ``seed + i``); must leave all env seeds below
        :data:`MAX_TRAIN_SEED`.
    resume : bool
        Continue from the most advanced saved model of the variant (``model.zip`` or a
        checkpoint); a variant with nothing saved starts fresh, with a note to ``log``
        (``train.py`` refuses a resume when no variant of the run has a save). Without
        ``resume`` the variant folder must not hold a model already.
    progress, tensorboard : bool
        SB3's progress bar (needs tqdm and rich) and TensorBoard logging into
        ``run_dir/tb`` (needs tensorboard); each is silently off when not installed.
    torch_threads : int, optional
        ``torch.set_num_threads`` (default 1: the env is cheap, the machine shared).

    Returns the saved state (``state.json``): ``num_timesteps``, ``target_timesteps``,
    ``completed``, ``lambda`` (for the penalised variants), per-session timing
    (``sessions``: wall clock, timesteps, steps/s, env time and share).

    Raises
    ------
    TrainingError
        Bad arguments, a run folder that already holds this variant (without ``resume``),
        or a corrupt/incompatible checkpoint.
    TrainingInterrupted
        On KeyboardInterrupt (Ctrl-C; SIGTERM under ``train.py``), after saving
        ``model.zip`` and ``state.json`` (``completed=False``).
    """
    if variant not in VARIANTS:
        raise TrainingError(f"unknown variant {variant!r}; choose from {list(VARIANTS)}")
    vcfg = _variant_cfg(variant, cfg)
    if n_envs is not None:
        if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise TrainingError(f"n_envs must be an integer >= 1; got {n_envs!r}")
        vcfg["n_envs"] = int(n_envs)
    n_envs = int(vcfg["n_envs"])
    target = int(vcfg["n_timesteps"] if timesteps is None else timesteps)
    if target < 1:
        raise TrainingError(f"timesteps must be >= 1; got {target}")
    check_seed(seed, n_envs)
    check_env_kwargs(vcfg.get("env_kwargs") or {}, env_id_of(vcfg, variant))
    if torch_threads is not None:
        import torch

        torch.set_num_threads(int(torch_threads))

    run_dir = Path(run_dir)
    vdir = run_dir / variant
    ckpt_dir = vdir / "checkpoints"
    prev_state: dict | None = None
    start_path: Path | None = None
    if resume:
        point = resume_point(vdir)
        if point is not None:
            start_path, prev_state = point
        else:
            log(f"[{variant}] nothing saved in {vdir} yet: training it from 0 timesteps")
    elif has_save(vdir):
        raise TrainingError(f"{vdir} already holds a trained {variant!r} model; use --resume "
                            "to continue it or choose another run folder")
    vdir.mkdir(parents=True, exist_ok=True)

    sessions = list((prev_state or {}).get("sessions", []))
    session_seed = _session_seed(seed, len(sessions), n_envs)
    lam: float | None = None
    if variant == "risk_aware":
        lam = float(vcfg["cost_lambda"])
    elif variant == "lagrangian":
        saved = (prev_state or {}).get("lambda")
        lam = float(saved) if saved is not None else float(vcfg["lambda_init"])
        if prev_state is not None and saved is None:
            log(f"[{variant}] warning: no saved multiplier next to {start_path}; restarting "
                f"it at lambda_init={lam}")

    # session_seed + n_envs <= MAX_TRAIN_SEED by construction (_session_seed)
    env = build_vec_env(vcfg, n_envs, session_seed,
                        monitor_path=vdir / f"session{len(sessions)}.monitor.csv", cost_lambda=lam)
    timed = find_timed(env)
    tb_dir = str(run_dir / "tb") if tensorboard and tensorboard_available() else None
    try:
        if start_path is not None:
            model = load_model(start_path, env=env, tensorboard_log=tb_dir)
            model.set_random_seed(session_seed)
            done = int(model.num_timesteps)
            log(f"[{variant}] resuming from {start_path} at {done} timesteps")
        else:
            ppo_kwargs = {k: v for k, v in vcfg.items() if k in _PPO_KEYS}
            model = PPO(vcfg["policy"], env, policy_kwargs=vcfg.get("policy_kwargs"),
                        tensorboard_log=tb_dir, seed=session_seed, verbose=verbose,
                        device="cpu", **ppo_kwargs)
            done = 0
    except BaseException:
        env.close()
        raise

    if variant == "lagrangian":
        cost_cb: EpisodeCostCallback = LagrangianCallback(
            vcfg["cost_budget"], lam, vcfg["lambda_lr"], vcfg["lambda_max"])
        cost_cb.history = [tuple(h) for h in (prev_state or {}).get("lambda_history", [])]
    else:
        cost_cb = EpisodeCostCallback()

    def current_lambda() -> float | None:
        return cost_cb.lam if isinstance(cost_cb, LagrangianCallback) else lam

    t_start = time.perf_counter()
    env_time0 = timed.env_time if timed else 0.0

    def session_stats() -> dict:
        wall = time.perf_counter() - t_start
        steps = int(model.num_timesteps) - done
        env_time = (timed.env_time - env_time0) if timed else math.nan
        return {"seed": session_seed, "n_envs": n_envs, "start_timesteps": done,
                "timesteps": steps, "wall_clock_s": wall,
                "steps_per_s": steps / wall if wall > 0 else math.nan,
                "env_time_s": env_time, "env_share": env_time / wall if wall > 0 else math.nan}

    def state(completed: bool) -> dict:
        st = {"variant": variant, "num_timesteps": int(model.num_timesteps),
              "target_timesteps": target, "completed": completed, "lambda": current_lambda(),
              "seed": seed, "sessions": [*sessions, session_stats()],
              "updated": time.strftime("%Y-%m-%dT%H:%M:%S")}
        if isinstance(cost_cb, LagrangianCallback):
            st["cost_budget"] = cost_cb.cost_budget
            st["lambda_history"] = cost_cb.history
        if cost_cb.last_mean_cost is not None:
            st["last_rollout_ep_cost"] = cost_cb.last_mean_cost
        return st

    remaining = target - done
    if remaining <= 0:
        env.close()
        log(f"[{variant}] already at {done} >= {target} timesteps; nothing to train")
        final = {**(prev_state or state(True)), "target_timesteps": max(target, done),
                 "completed": True}
        _write_json(vdir / "state.json", final)
        if start_path != vdir / "model.zip":
            model.save(vdir / "model.zip")
        return final

    callbacks: list[BaseCallback] = [
        cost_cb,
        StateCheckpointCallback(max(int(vcfg.get("checkpoint_freq", 100_000)) // n_envs, 1),
                                str(ckpt_dir), lambda: state(False), log=log),
        StartedCallback(f"[{variant}] training started: {remaining} timesteps to go "
                        f"({done} -> {target}), {n_envs} envs, run folder {vdir}", log),
    ]
    pbar = progress and progress_bar_available()
    if pbar:
        callbacks.append(ProgressBarCallback())
    try:
        model.learn(total_timesteps=remaining, callback=CallbackList(callbacks),
                    reset_num_timesteps=start_path is None, tb_log_name=variant,
                    progress_bar=False)
    except KeyboardInterrupt:
        with _stop_signals_ignored():
            _close_progress(callbacks)
            model.save(vdir / "model.zip")
            st = state(False)
            _write_json(vdir / "state.json", st)
            close_after_interrupt(env)
        raise TrainingInterrupted(
            f"[{variant}] interrupted at {st['num_timesteps']} of {target} timesteps; saved "
            f"{vdir / 'model.zip'} and {vdir / 'state.json'}", st) from None
    except BaseException:
        with contextlib.suppress(Exception):
            env.close()
        raise
    model.save(vdir / "model.zip")
    st = state(True)
    _write_json(vdir / "state.json", st)
    env.close()
    s = st["sessions"][-1]
    log(f"[{variant}] done: {st['num_timesteps']} timesteps in {s['wall_clock_s']:.1f} s "
        f"({s['steps_per_s']:.0f} steps/s, env share {100 * s['env_share']:.0f} %)"
        + (f", lambda {st['lambda']:.3f}" if st["lambda"] is not None else ""))
    return st


def interrupt_once(signum=None, frame=None):
    """Signal handler for :data:`STOP_SIGNALS`: the first one takes the Ctrl-C path
    (``KeyboardInterrupt``, on which :func:`train_variant` saves); every later one is
    ignored, so a second Ctrl-C, or a SIGTERM forwarded after it, cannot break that save."""
    for s in STOP_SIGNALS:
        signal.signal(s, signal.SIG_IGN)
    raise KeyboardInterrupt


@contextlib.contextmanager
def stop_signals_interrupt():
    """Within the block, Ctrl-C and SIGTERM raise ``KeyboardInterrupt`` once
    (:func:`interrupt_once`): installed explicitly, so that training saves even when a shell
    started the process in the background with SIGINT ignored, and on SIGTERM, whose
    default kills without a save. Yields the list of the signals received; the previous
    handlers come back on exit (the caller may be a longer-lived process, a test)."""
    received: list[int] = []

    def handler(signum, frame):
        received.append(signum)
        interrupt_once()

    previous = {signum: signal.signal(signum, handler) for signum in STOP_SIGNALS}
    try:
        yield received
    finally:
        for signum, h in previous.items():
            signal.signal(signum, h)


def stopped_status(received: list[int]) -> int:
    """``128 + signal`` (130 Ctrl-C, 143 SIGTERM), the status a shell shows for a process
    that signal stopped; the first signal counts."""
    return 128 + int(received[0] if received else signal.SIGINT)


@contextlib.contextmanager
def _stop_signals_ignored():
    """Ignore further Ctrl-C or SIGTERM while the interrupted model is being saved (a
    second signal would otherwise leave a half-written model.zip)."""
    try:
        old = {signum: signal.signal(signum, signal.SIG_IGN) for signum in STOP_SIGNALS}
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        for signum, handler in old.items():
            signal.signal(signum, handler)


def close_after_interrupt(env: VecEnv, timeout: float = 10.0) -> None:
    """Close training envs after a KeyboardInterrupt without waiting for replies that will
    never come.

    The interrupt can land inside ``SubprocVecEnv.step_wait`` after some workers' replies
    were read; ``SubprocVecEnv.close`` would then wait for one more reply from every
    worker and hang for good (the workers ignore the stop signals, so nothing ends them).
    Here the pending replies are dropped, each worker is told to close, and one still
    alive after ``timeout`` seconds is killed. Other VecEnvs are closed as usual.
    """
    sub = env
    while sub is not None and not isinstance(sub, SubprocVecEnv):
        sub = getattr(sub, "venv", None)
    if sub is not None and not sub.closed:
        for remote in sub.remotes:
            with contextlib.suppress(Exception):  # a worker that is gone already
                remote.send(("close", None))
        deadline = time.monotonic() + timeout
        for process in sub.processes:
            process.join(max(0.0, deadline - time.monotonic()))
            if process.is_alive():
                process.kill()
                process.join(1.0)
        for remote in sub.remotes:
            with contextlib.suppress(Exception):
                remote.close()
        sub.waiting = False
        sub.closed = True  # the wrappers' close below then only closes their own files
    with contextlib.suppress(Exception):
        env.close()


def _close_progress(callbacks) -> None:
    for cb in callbacks:
        if isinstance(cb, ProgressBarCallback) and hasattr(cb, "pbar"):
            with contextlib.suppress(Exception):
                cb.pbar.close()


def measure_env_speed(env_kwargs: dict | None = None, n_steps: int = 3000,
                      seed: int = 0) -> dict:
    """Raw ``env.step`` speed of one env (random actions, resets included)."""
    env = gym.make(TRAIN_ENV_ID, **dict(env_kwargs or {}))
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1.0, 1.0, (n_steps, 2)).astype(np.float32)
    env.reset(seed=seed)
    t_step = 0.0
    t0 = time.perf_counter()
    for a in actions:
        t = time.perf_counter()
        _, _, term, trunc, _ = env.step(a)
        t_step += time.perf_counter() - t
        if term or trunc:
            env.reset()
    wall = time.perf_counter() - t0
    env.close()
    return {"steps": n_steps, "step_time_s": t_step, "wall_clock_s": wall,
            "steps_per_s": n_steps / t_step, "us_per_step": 1e6 * t_step / n_steps}


__all__ = [
    "DEFAULT_CONFIG",
    "MAX_TRAIN_SEED",
    "STOP_SIGNALS",
    "TRAIN_ENV_ID",
    "VARIANTS",
    "TimedVecEnv",
    "TrainingError",
    "TrainingInterrupted",
    "build_vec_env",
    "check_env_kwargs",
    "check_resumable",
    "check_seed",
    "close_after_interrupt",
    "has_save",
    "interrupt_once",
    "load_config",
    "load_model",
    "make_env_fn",
    "measure_env_speed",
    "resume_point",
    "stop_signals_interrupt",
    "stopped_status",
    "train_variant",
]
