"""The run manager of ``train.py``: a run folder, its resolved config, versions and resume.

A run folder (layout of the variant subfolders: :mod:`agents.ppo`) holds

* ``config.json`` / ``config.yaml``: the resolved config, :class:`RunConfig` (what every
  variant trained with, its target timesteps, the env overrides, one history entry per
  session);
* ``versions.json``: :func:`versions` of the last session.

The config of a variant is merged from three layers, later ones on top
(:func:`resolve_section`): its section of ``agents/configs/ppo.yaml``, the variant's own env
overrides in the registry (:mod:`agents.variants`), then the command line's ``--env`` /
``--uncertainty``. The command line may add env options but not change one the variant
sets (:func:`variant_env_kwargs`).

Resuming delegates to :mod:`agents.ppo` (:func:`agents.ppo.resume_point`,
:func:`agents.ppo.check_resumable`, :func:`agents.ppo.has_save`); this module only decides
whether the run as a whole has something to resume (:meth:`RunFolder.check_resume`).
Nothing here writes before the checks of a session are done: the caller checks, then
calls :meth:`RunFolder.write_config`.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from hrnav_env.cli import check_output_dir

from .variants import VARIANTS, section_variants, training_section

#: The repository (``runs/`` is made here; ``git`` is asked about it).
REPO = Path(__file__).resolve().parents[1]


# ======================================================================================
# paths and versions
# ======================================================================================


def fresh_path(path: Path) -> Path:
    """``path``, or ``path-2``, ``path-3``, ... : the first that does not exist yet."""
    out, k = path, 1
    while out.exists():
        k += 1
        out = path.with_name(f"{path.name}-{k}")
    return out


def default_run_dir(suffix: str = "") -> Path:
    """A fresh ``runs/<timestamp><suffix>`` folder path (not created)."""
    return fresh_path(REPO / "runs" / (time.strftime("%Y%m%d-%H%M%S") + suffix))


def versions() -> dict:
    """Python, platform, core count, the versions of the packages training depends on and
    the git commit (with whether the tree had uncommitted changes)."""
    from importlib import metadata

    out = {"python": platform.python_version(), "platform": platform.platform(),
           "cpu_count": os.cpu_count()}
    for name, dist in (("numpy", "numpy"), ("torch", "torch"), ("stable_baselines3",
                       "stable-baselines3"), ("gymnasium", "gymnasium"), ("pymunk", "pymunk"),
                       ("hrnav", "hrnav"), ("tensorboard", "tensorboard")):
        try:
            out[name] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[name] = None
    try:
        commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"],
                                capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain"],
                               capture_output=True, text=True, timeout=10)
        if commit.returncode == 0:
            out["git_commit"] = commit.stdout.strip()
            out["git_dirty"] = bool(dirty.stdout.strip()) if dirty.returncode == 0 else None
        else:
            out["git_commit"] = None
    except (OSError, subprocess.SubprocessError):
        out["git_commit"] = None
    return out


def plain(x):
    """JSON/YAML-safe copy (tuples to lists, anything else unknown to its string)."""
    return json.loads(json.dumps(x, default=str))


def write_config(folder: Path, config: Mapping) -> None:
    """``config`` as ``config.json`` and ``config.yaml`` (the same content) in ``folder``."""
    folder = Path(folder)
    (folder / "config.json").write_text(json.dumps(plain(config), indent=1))
    (folder / "config.yaml").write_text(yaml.safe_dump(plain(config), sort_keys=False))


# ======================================================================================
# config layers
# ======================================================================================


def _leaves(tree: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_leaves(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def variant_env_kwargs(variant: str, own: dict, overrides: dict) -> dict:
    """The env options a variant trains on: its own (``env_kwargs`` of its config section)
    with the ``--env``/``--uncertainty`` overrides on top.

    The overrides may add options but not change one the variant sets to a non-default
    value (the naive ``observe_crossing=False``): a "naive" model trained on the full
    observation would be mislabelled, in the run and in its report. Fields are compared on
    the resolved config, so every spelling of a field counts (``observe_crossing``,
    ``observation.observe_crossing``, ``observation={...}``). Raises ValueError naming the
    field, or TrainingError for an option the env rejects.
    """
    from .ppo import check_env_kwargs

    merged = {**own, **overrides}
    if own and overrides:
        default = _leaves(check_env_kwargs({}))
        mine = _leaves(check_env_kwargs(own))
        result = _leaves(check_env_kwargs(merged))
        for field_, value in mine.items():
            if value != default[field_] and result[field_] != value:
                raise ValueError(
                    f"the {variant!r} variant trains with {field_}={value!r}; the --env / "
                    f"--uncertainty overrides would change it to {result[field_]!r}. Drop "
                    "that override, or choose a variant that does not set the field")
    return merged


def resolve_section(variant: str, cfg: dict, overrides: dict) -> dict:
    """The config section ``variant`` trains with: its ``ppo.yaml`` section (a copy) <- the
    registry's env overrides of the variant <- ``overrides`` (the command line's), the last
    checked against the first two by :func:`variant_env_kwargs`."""
    section = training_section(VARIANTS[variant], cfg)
    section["env_kwargs"] = variant_env_kwargs(variant, section["env_kwargs"], overrides)
    return section


# ======================================================================================
# the resolved config of a run
# ======================================================================================


@dataclass
class RunConfig:
    """The resolved config of a training run, as ``config.json`` stores it.

    ``variants`` are all the variants the run has trained (over its sessions), ``ppo`` their
    resolved sections (:func:`resolve_section`), ``timesteps`` their target totals and
    ``env_config`` their full env configs. ``extra`` keeps keys of a saved config this
    version does not know, so that a resume writes them back unchanged.
    """

    env_overrides: dict = field(default_factory=dict)
    history: list = field(default_factory=list)
    variants: list = field(default_factory=list)
    seed: int = 0
    timesteps: dict = field(default_factory=dict)
    ppo: dict = field(default_factory=dict)
    evaluation: dict = field(default_factory=dict)
    env_config: dict = field(default_factory=dict)
    torch_threads: int = 1
    extra: dict = field(default_factory=dict)

    _KEYS = ("env_overrides", "history", "variants", "seed", "timesteps", "ppo",
             "evaluation", "env_config", "torch_threads")

    def to_dict(self) -> dict:
        """The ``config.json`` record (known keys in a fixed order, then ``extra``)."""
        return {**{key: getattr(self, key) for key in self._KEYS}, **self.extra}

    @classmethod
    def from_dict(cls, record: Mapping, source: str = "run config") -> RunConfig:
        """The config of a ``config.json`` record; ValueError naming the bad key otherwise.

        ``ppo``, ``variants`` and ``seed`` are required (every run writes them); the other
        keys default as for a run that never set them.
        """
        kinds = {"env_overrides": dict, "history": list, "variants": list, "seed": int,
                 "timesteps": dict, "ppo": dict, "evaluation": dict, "env_config": dict,
                 "torch_threads": int}
        for key in ("ppo", "variants", "seed"):
            if key not in record:
                raise ValueError(f"corrupt {source}: no {key!r}")
        for key, kind in kinds.items():
            value = record.get(key)
            if key in record and (not isinstance(value, kind) or isinstance(value, bool)):
                raise ValueError(f"corrupt {source}: {key!r} must be a {kind.__name__}; got "
                                 f"{value!r}")
        bad = [v for v, section in record["ppo"].items() if not isinstance(section, dict)]
        if bad:
            raise ValueError(f"corrupt {source}: the 'ppo' section(s) {bad} must be mappings")
        unknown = [v for v in record["variants"] if v not in section_variants()]
        if unknown:
            raise ValueError(f"corrupt {source}: unknown variant(s) {unknown} in 'variants'; "
                             f"known: {', '.join(section_variants())}")
        return cls(**{key: record[key] for key in cls._KEYS if key in record},
                   extra={k: v for k, v in record.items() if k not in cls._KEYS})

    def add_session(self, variants: Sequence[str], argv: Sequence[str], resume: bool) -> None:
        """Record a session: its variants join the run's (in registry order) and a history
        entry says when, with which arguments, and whether it resumed."""
        order = section_variants()
        self.variants = sorted(set(self.variants) | set(variants), key=order.index)
        self.history = [*self.history, {"time": time.strftime("%Y-%m-%dT%H:%M:%S"),
                                        "argv": list(argv), "resume": bool(resume),
                                        "variants": list(variants)}]


def new_run_config(variants: Sequence[str], seed: int, overrides: dict, cfg: dict) -> RunConfig:
    """The config of a new run of ``variants``: sections merged from ``cfg`` (the loaded
    ``ppo.yaml``), the registry and ``overrides`` (:func:`resolve_section`)."""
    return RunConfig(env_overrides=dict(overrides), seed=seed,
                     ppo={v: resolve_section(v, cfg, overrides) for v in variants},
                     evaluation=cfg.get("evaluation", {}))


def resumed_run_config(saved: RunConfig, variants: Sequence[str], overrides: dict,
                       config_path: Path | None, seed: int | None,
                       n_steps: int | None = None) -> RunConfig:
    """The config of a session resuming ``saved``: the run's settings, with ``seed`` if
    given. A variant the run has not trained yet gets its section from the default
    ``ppo.yaml`` under the run's env overrides. The env options and hyperparameters of a
    run are fixed: ``overrides`` other than the run's, a ``config_path``, or an ``n_steps``
    (``--n-steps``) other than a saved variant's raise ValueError (a saved model keeps its
    own rollout length)."""
    from .ppo import load_config

    if overrides and overrides != saved.env_overrides:
        raise ValueError(f"--resume cannot change the env options (the run used "
                         f"{saved.env_overrides}; got {overrides}); start a new run instead")
    if config_path is not None:
        raise ValueError("--resume uses the run's saved hyperparameters; drop --config")
    for v in variants:
        have = saved.ppo[v].get("n_steps") if v in saved.ppo else n_steps
        if n_steps is not None and have != n_steps:
            raise ValueError(f"--n-steps: --resume keeps the run's PPO rollout ({v}: "
                             f"n_steps {have}; got {n_steps}); start a new run to change it")
    if seed is not None:
        saved.seed = seed
    missing = [v for v in variants if v not in saved.ppo]
    if missing:
        base = load_config()
        for v in missing:
            saved.ppo[v] = resolve_section(v, base, saved.env_overrides)
    return saved


def set_budgets(config: RunConfig, variants: Sequence[str], n_envs: int | None,
                timesteps: int | None, section: Mapping[str, object] | None = None) -> None:
    """Apply ``--n-envs`` / ``--timesteps`` and the ``section`` keys (``--n-steps``,
    ``--vec-env``, ``--env-workers`` as ``n_steps``, ``vec_env``, ``env_workers``) to the
    sections of ``variants`` (a variant without a target keeps its run's, or its section's
    ``n_timesteps``); checks each section again and the seed against every variant's env
    count (TrainingError), so that a bad combination is refused before the run folder is
    written."""
    from .ppo import check_seed, validate_variant_config

    for v in variants:
        if n_envs is not None:
            config.ppo[v]["n_envs"] = n_envs
        if section:
            config.ppo[v].update(section)
        if n_envs is not None or section:
            validate_variant_config(v, config.ppo[v])
        if timesteps is not None:
            config.timesteps[v] = timesteps
        else:
            config.timesteps.setdefault(v, int(config.ppo[v]["n_timesteps"]))
        check_seed(config.seed, int(config.ppo[v]["n_envs"]))


# ======================================================================================
# the run folder
# ======================================================================================


@dataclass(frozen=True)
class RunFolder:
    """A run folder: checks, the config and versions files, the resume point."""

    path: Path

    def check(self, option: str) -> None:
        """ValueError naming ``option`` unless the folder can be written (or created)."""
        check_output_dir(self.path, option)

    def holds_files(self) -> bool:
        """Whether the folder exists and is not empty (another run, probably)."""
        return self.path.exists() and any(self.path.iterdir())

    def has_config(self) -> bool:
        return (self.path / "config.json").exists()

    def read_config(self) -> RunConfig:
        """The run's :class:`RunConfig`; ValueError if there is none or it is corrupt."""
        path = self.path / "config.json"
        if not path.exists():
            raise ValueError(f"{self.path} holds no run (no config.json); nothing to resume")
        from .ppo import read_json_record

        return RunConfig.from_dict(read_json_record(path, "run config", "ppo"),
                                   f"run config {path}")

    def write_config(self, config: RunConfig) -> None:
        """Write ``config.json`` and ``config.yaml``, creating the folder."""
        self.path.mkdir(parents=True, exist_ok=True)
        write_config(self.path, config.to_dict())

    def write_versions(self, folder: Path | None = None) -> None:
        """``versions.json`` into the run folder (or into ``folder``, e.g. a report's)."""
        (folder or self.path).joinpath("versions.json").write_text(
            json.dumps(versions(), indent=1))

    def variant_dir(self, variant: str) -> Path:
        return self.path / variant

    def resume_point(self, variant: str) -> tuple[Path, dict] | None:
        """The most advanced save of ``variant`` and its state (:func:`agents.ppo.resume_point`)."""
        from .ppo import resume_point

        return resume_point(self.variant_dir(variant))

    def check_resume(self, config: RunConfig, variants: Sequence[str]) -> None:
        """Check, writing nothing, that this session can resume: every variant's save
        loads and fits its env (TrainingError otherwise), and at least one variant of the
        run saved something. A run stopped before its first save (killed, or SIGTERM before
        the handler was in place) would otherwise start again from zero under the old
        run's name: ValueError."""
        from .ppo import check_resumable, has_save

        for v in variants:
            check_resumable(v, config.ppo[v], self.path)
        run_variants = list(config.variants)
        if not any(has_save(self.variant_dir(v)) for v in {*run_variants, *variants}):
            raise ValueError(f"--resume: nothing to resume in {self.path}: no variant of the "
                             f"run ({', '.join(run_variants or variants)}) saved a model or "
                             "checkpoint; start a new run with another --run-dir")

    def report_dir(self) -> Path:
        """Where an evaluation report goes: the run folder, or a fresh ``eval-<time>``
        subfolder if the run folder already has a report (never overwritten)."""
        if not (self.path / "report.md").exists():
            return self.path
        return fresh_path(self.path / ("eval-" + time.strftime("%Y%m%d-%H%M%S")))


__all__ = [
    "REPO",
    "RunConfig",
    "RunFolder",
    "default_run_dir",
    "fresh_path",
    "new_run_config",
    "plain",
    "resolve_section",
    "resumed_run_config",
    "set_budgets",
    "variant_env_kwargs",
    "versions",
    "write_config",
]
