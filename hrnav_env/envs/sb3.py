"""Stable-Baselines3 ``VecEnv`` view of :class:`~hrnav_env.envs.vector.HRCrossingVectorEnv`.

SB3 trains on its own ``VecEnv`` API: ``step_wait`` returns ``(obs, rewards, dones,
infos)`` with ``infos`` a list of one dict per env, and an env whose episode ended has
been reset already (the same-step autoreset the vector env does). For an ended env the
dict is the ending step's (from ``final_info``) with ``terminal_observation`` (the
ending observation) and ``TimeLimit.truncated`` (truncated by the time limit and not
terminated), as SB3's ``DummyVecEnv`` gives them; every dict carries ``cost``,
``costs``, ``is_success`` and ``collision`` (and ``task_reward`` under a
:class:`~hrnav_env.safety.wrappers.VectorCostPenaltyReward`).

The vector env may be wrapped (Gymnasium ``VectorWrapper`` layers such as the cost penalty or
:class:`~hrnav_env.safety.VectorSafetyShield`): the adapter steps the outermost wrapper,
and ``get_attr``, ``set_attr`` and ``env_method`` (also SB3's
``env_method("set_wrapper_attr", name, value)``) find the attribute on the outermost
layer of the chain that has it, as ``get_wrapper_attr`` does for a single env; one
vector env holds every env, so its value stands for each of them.

:func:`sb3_sharded_vec_env` splits the envs into shards, one such adapter (over
its own vector env, its own pymunk space) in each, the first in the calling process and
the others in worker processes: the shards step at the same time, on as many cores,
and env ``i`` of the whole plays what env ``i`` of one adapter plays for the same seed
(each env's random streams are its own).

stable-baselines3 is an optional dependency (the ``train`` extra): it is imported when
:func:`sb3_vec_env` or :func:`sb3_sharded_vec_env` is first called, not with this module.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import time
from collections.abc import Callable
from functools import lru_cache
from typing import Any

import numpy as np

from .vector import HRCrossingVectorEnv, check_action_rows

#: info keys copied into every per-env dict (nested dicts copied entry by entry)
INFO_KEYS = ("cost", "costs", "is_success", "collision", "separation", "min_separation")
#: info keys copied where a wrapper adds them
OPTIONAL_INFO_KEYS = ("task_reward",)


def _rows(info: dict, envs) -> list[dict]:
    """The per-env dicts of a vector info dict for the env indices ``envs`` (a slice or an
    index array): each env's entry of every copied key, as Python scalars (nested dicts
    entry by entry).

    Each array is converted once (``tolist``) and the dicts are built from the lists by
    :func:`_row_builder`: the same values as ``value[i].item()`` per entry, without a
    numpy call per env and key (which cost about 4 us per env-step at 256 envs, a quarter
    of the env's own step).
    """
    keys = INFO_KEYS + tuple(k for k in OPTIONAL_INFO_KEYS if k in info)
    layout, columns = [], []
    for key in keys:
        value = info[key]
        if isinstance(value, dict):
            sub = tuple(k for k in value if not k.startswith("_"))
            layout.append((key, sub))
            columns += [value[k][envs].tolist() for k in sub]
        else:
            layout.append((key, None))
            columns.append(value[envs].tolist())
    return _row_builder(tuple(layout))(columns)


@lru_cache(maxsize=64)
def _row_builder(layout: tuple) -> Any:
    """A function from the columns of ``layout`` (``(key, None)`` for a flat key,
    ``(key, subkeys)`` for a nested dict; one list per flat key or subkey, in order) to
    the list of per-env dicts.

    It is one list comprehension over a dict display, generated once per layout (as
    ``collections.namedtuple`` generates its class): about half the time of filling the
    dicts key by key in Python loops, which was a tenth of the training env's step at
    256 envs. The keys are the info dict's own string keys, written with ``repr``.
    """
    names, fields = [], []
    for i, (key, sub) in enumerate(layout):
        if not isinstance(key, str) or not all(isinstance(s, str) for s in sub or ()):
            raise ValueError(f"info keys must be strings; got {layout!r}")
        if sub is None:
            names.append(f"c{i}")
            fields.append(f"{key!r}: c{i}")
        else:
            parts = []
            for j, s in enumerate(sub):
                names.append(f"c{i}_{j}")
                parts.append(f"{s!r}: c{i}_{j}")
            fields.append(f"{key!r}: {{{', '.join(parts)}}}")
    src = (f"lambda columns: [{{{', '.join(fields)}}} "
           f"for {', '.join(names)}, in zip(*columns)]")
    return eval(src, {"__builtins__": {"zip": zip}})  # generated above from the info keys


@lru_cache(maxsize=1)
def _adapter_class():
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv

    class HRCrossingSB3VecEnv(VecEnv):
        """SB3 ``VecEnv`` over one :class:`HRCrossingVectorEnv` (module docstring)."""

        def __init__(self, venv: HRCrossingVectorEnv):
            self.venv = venv
            self._actions = None
            super().__init__(venv.num_envs, venv.single_observation_space,
                             venv.single_action_space)

        def reset(self):
            # SB3's seed(s) sets seeds s, s + 1, ...: the vector env's own rule from s
            seed = self._seeds[0]
            options = self._options[0] or None
            obs, info = self.venv.reset(seed=seed, options=options)
            self._reset_seeds()
            self._reset_options()
            self.reset_infos = _rows(info, slice(None))
            return obs

        def step_async(self, actions: np.ndarray) -> None:
            self._actions = actions

        def step_wait(self):
            obs, rew, term, trunc, info = self.venv.step(self._actions)
            infos = _rows(info, slice(None))
            done = term | trunc
            if done.any():
                ended = np.flatnonzero(done)
                for i, d in zip(ended.tolist(), _rows(info["final_info"], ended), strict=True):
                    d["terminal_observation"] = info["final_obs"][i]
                    d["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
                    infos[i] = d
            return obs, rew.astype(np.float32), done, infos

        def close(self) -> None:
            self.venv.close()

        def _indices(self, indices) -> list[int]:
            if indices is None:
                return list(range(self.num_envs))
            if isinstance(indices, int):
                return [indices]
            return list(indices)

        def _owner(self, name: str):
            """The outermost layer of the wrapper chain holding ``name`` (module docstring);
            AttributeError if none does."""
            layer = self.venv
            while layer is not None:
                if name in vars(layer) or hasattr(type(layer), name):
                    return layer
                layer = getattr(layer, "env", None)
            raise AttributeError(f"no layer of {self.venv!r} has the attribute {name!r}")

        def get_attr(self, attr_name: str, indices=None) -> list[Any]:
            return [getattr(self._owner(attr_name), attr_name)] * len(self._indices(indices))

        def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
            try:
                owner = self._owner(attr_name)
            except AttributeError:
                owner = self.venv
            setattr(owner, attr_name, value)

        def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
            if method_name in ("get_wrapper_attr", "set_wrapper_attr"):
                # Gymnasium's single-env lookups, answered on the vector env's chain
                name, *rest = method_args
                if method_name == "get_wrapper_attr":
                    return self.get_attr(name, indices)
                self.set_attr(name, *rest, indices=indices)
                return [None] * len(self._indices(indices))
            method = getattr(self._owner(method_name), method_name)
            result = method(*method_args, **method_kwargs)
            return [result] * len(self._indices(indices))

        def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
            layer, found = self.venv, False
            while layer is not None and not found:
                found = isinstance(layer, wrapper_class)
                layer = getattr(layer, "env", None)
            return [found] * len(self._indices(indices))

    return HRCrossingSB3VecEnv


def sb3_vec_env(venv: HRCrossingVectorEnv | None = None, num_envs: int = 1, **kwargs):
    """An SB3 ``VecEnv`` over ``venv`` (an ``HRCrossingVectorEnv``, possibly wrapped: the
    wrappers are kept), or over a new ``HRCrossingVectorEnv(num_envs, **kwargs)`` (config
    overrides as for ``gym.make``). Needs stable-baselines3."""
    if venv is None:
        venv = HRCrossingVectorEnv(num_envs=num_envs, **kwargs)
    elif kwargs or num_envs != 1:
        raise ValueError("pass either venv or num_envs/config overrides, not both")
    base = getattr(venv, "unwrapped", venv)
    if not isinstance(base, HRCrossingVectorEnv):
        raise ValueError(f"venv must be an HRCrossingVectorEnv (or a vector wrapper of one); "
                         f"got {type(base).__name__}")
    return _adapter_class()(venv)


# -- sharded over worker processes -------------------------------------------------------

#: Signals a shard worker ignores: a terminal or a scheduler sends Ctrl-C and SIGTERM to
#: the whole process group, and the main process must still be able to talk to its
#: workers while it saves a model; a worker ends when it is closed or its pipe closes.
WORKER_IGNORED_SIGNALS = (signal.SIGINT, signal.SIGTERM)

#: Seconds a worker polls its pipe before it blocks on it. The parent's next command
#: mostly comes within a policy forward pass (about a millisecond); a worker blocked in
#: ``recv`` until then can take milliseconds to be woken on a virtual machine whose idle
#: cores are descheduled. Beyond this, while PPO updates its networks, the worker sleeps.
WORKER_POLL_S = 0.005


def shard_sizes(num_envs: int, workers: int) -> list[int]:
    """Envs per shard: ``num_envs`` split over ``workers`` as evenly as possible, the
    first shards one env larger. ``ValueError`` unless ``1 <= workers <= num_envs``."""
    for name, v in (("num_envs", num_envs), ("workers", workers)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"{name} must be an integer >= 1; got {v!r}")
    if workers > num_envs:
        raise ValueError(f"workers must be at most num_envs ({num_envs}), one env per shard "
                         f"or more; got {workers}")
    base, extra = divmod(int(num_envs), int(workers))
    return [base + (w < extra) for w in range(int(workers))]


def _run_command(shard, cmd: str, data):
    """One command of the sharded env's protocol on ``shard`` (an SB3 ``VecEnv``)."""
    if cmd == "step":
        return shard.step(data)
    if cmd == "reset":
        seed, options = data
        if seed is not None:
            shard.seed(seed)
        shard.set_options(options)
        return shard.reset(), shard.reset_infos
    if cmd == "get_attr":
        return shard.get_attr(data)
    if cmd == "set_attr":
        return shard.set_attr(*data)
    if cmd == "env_method":
        name, args, kwargs = data
        return shard.env_method(name, *args, **kwargs)
    if cmd == "env_is_wrapped":
        return shard.env_is_wrapped(data)
    if cmd == "close":
        return shard.close()
    raise ValueError(f"unknown shard command {cmd!r}")


def _await_command(remote) -> None:
    """Return once ``remote`` has a message, polling for :data:`WORKER_POLL_S` first."""
    deadline = time.perf_counter() + WORKER_POLL_S
    while not remote.poll():
        if time.perf_counter() > deadline:
            remote.poll(None)  # block until the next command
            return


def _shard_worker(remote, parent_remote, make_shard, num_envs: int) -> None:
    """A worker's loop: build its shard (``make_shard(num_envs)``, an SB3 ``VecEnv``) and
    answer the parent's commands (:func:`_run_command`) until ``close`` or the pipe's
    end. An exception is sent back and raised in the parent."""
    parent_remote.close()
    for signum in WORKER_IGNORED_SIGNALS:
        signal.signal(signum, signal.SIG_IGN)
    try:
        shard = make_shard(num_envs)
    except Exception as exc:  # raised in the parent, with its type
        remote.send(("error", exc))
        return
    remote.send(("ok", None))
    while True:
        try:
            _await_command(remote)
            cmd, data = remote.recv()
        except (EOFError, OSError):  # the parent is gone
            break
        try:
            out = _run_command(shard, cmd, data)
        except Exception as exc:  # raised in the parent, with its type
            remote.send(("error", exc))
            continue
        try:
            remote.send(("ok", out))
        except Exception as exc:  # pickling fails before anything is written
            remote.send(("error", RuntimeError(f"the shard's answer to {cmd!r} cannot be sent "
                                               f"to the parent process: {exc}")))
        if cmd == "close":
            break
    remote.close()


@lru_cache(maxsize=1)
def _sharded_class():
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv

    class ShardedSB3VecEnv(VecEnv):
        """SB3 ``VecEnv`` over shards of envs, the first in this process and the others in
        worker processes (module docstring; :func:`sb3_sharded_vec_env`)."""

        _DIED = ("a shard worker of the sharded VecEnv has died (killed, or out of "
                 "memory); close it and build a new one")

        def __init__(self, make_shard: Callable[[int], Any], num_envs: int, workers: int,
                     start_method: str | None = None):
            self.sizes = shard_sizes(num_envs, workers)
            self.offsets = np.concatenate(([0], np.cumsum(self.sizes)[:-1])).tolist()
            if start_method is None:
                # forkserver where there is one (SB3's SubprocVecEnv's choice): fork is
                # unsafe once torch has started threads
                start_method = ("forkserver" if "forkserver" in mp.get_all_start_methods()
                                else "spawn")
            ctx = mp.get_context(start_method)
            self.remotes, self.processes, self.closed = [], [], False
            self._waiting, self._actions, self.local = False, None, None
            try:
                for size in self.sizes[1:]:
                    remote, work_remote = ctx.Pipe()
                    proc = ctx.Process(target=_shard_worker,
                                       args=(work_remote, remote, make_shard, size),
                                       daemon=True)
                    proc.start()
                    work_remote.close()
                    self.remotes.append(remote)
                    self.processes.append(proc)
                # shard 0 steps here while the workers step theirs: on two cores, one
                # worker and this process use both, and nothing waits idle in between
                self.local = make_shard(self.sizes[0])
                self._gather()  # each worker's shard built, or its error raised here
            except BaseException:
                self.close()
                raise
            super().__init__(num_envs, self.local.observation_space,
                             self.local.action_space)

        # -- the pipes ------------------------------------------------------------------
        def _send(self, remote, message) -> None:
            try:
                remote.send(message)
            except OSError as exc:  # BrokenPipeError: the worker is gone
                raise RuntimeError(self._DIED) from exc

        def _receive(self, remote):
            try:
                return remote.recv()
            except (EOFError, OSError) as exc:
                raise RuntimeError(self._DIED) from exc

        def _gather(self, remotes=None, first=None) -> list:
            """The workers' answers (with ``first``, the local shard's, in front), in shard
            order; an error raised once every worker has answered (so that every pipe is
            ready for the next command)."""
            answers = [self._receive(r) for r in (self.remotes if remotes is None else remotes)]
            for status, value in answers:
                if status == "error":
                    raise value
            values = [value for _, value in answers]
            return values if first is None else [first, *values]

        def _command(self, cmd: str, data_of) -> list:
            """``cmd`` on every shard, shard ``w`` given ``data_of(w)``: sent to the workers
            first, run here on shard 0 meanwhile; the answers in shard order."""
            for w, remote in enumerate(self.remotes, start=1):
                self._send(remote, (cmd, data_of(w)))
            try:
                mine = _run_command(self.local, cmd, data_of(0))
            except BaseException:
                self._gather()  # the workers' answers to this command, dropped
                raise
            return self._gather(first=mine)

        def _on(self, w: int, cmd: str, data=None):
            if w == 0:
                return _run_command(self.local, cmd, data)
            self._send(self.remotes[w - 1], (cmd, data))
            return self._gather([self.remotes[w - 1]])[0]

        def _shards_of(self, indices) -> list[tuple[int, list[int]]]:
            """``(shard, local indices)`` of the env ``indices`` (None: all), in order."""
            if indices is None:
                return [(w, list(range(n))) for w, n in enumerate(self.sizes)]
            envs = [indices] if isinstance(indices, (int, np.integer)) else list(indices)
            out: dict[int, list[int]] = {}
            for i in envs:
                if not 0 <= int(i) < self.num_envs:
                    raise ValueError(f"indices must be env indices in [0, {self.num_envs}); "
                                     f"got {i!r}")
                w = int(np.searchsorted(self.offsets, int(i), side="right")) - 1
                out.setdefault(w, []).append(int(i) - self.offsets[w])
            return list(out.items())

        def _slice(self, w: int, rows):
            o = self.offsets[w]
            return rows[o:o + self.sizes[w]]

        # -- the VecEnv API -------------------------------------------------------------
        def reset(self):
            seeds = self._seeds or [None] * self.num_envs
            answers = self._command("reset", lambda w: (seeds[self.offsets[w]],
                                                        self._slice(w, self._options)))
            self._reset_seeds()
            self._reset_options()
            self.reset_infos = [d for _, infos in answers for d in infos]
            return np.concatenate([obs for obs, _ in answers])

        def step_async(self, actions: np.ndarray) -> None:
            # checked here, so that an error names the env by its index in the whole
            actions = check_action_rows(actions, self.num_envs)  # float64, clipped
            for w, remote in enumerate(self.remotes, start=1):
                self._send(remote, ("step", self._slice(w, actions)))
            self._actions, self._waiting = actions, True

        def step_wait(self):
            self._waiting = False
            try:
                mine = self.local.step(self._slice(0, self._actions))
            except BaseException:
                self._gather()
                raise
            answers = self._gather(first=mine)
            obs = np.concatenate([a[0] for a in answers])
            rew = np.concatenate([a[1] for a in answers])
            done = np.concatenate([a[2] for a in answers])
            return obs, rew, done, [d for a in answers for d in a[3]]

        def close(self) -> None:
            if getattr(self, "closed", True):
                return
            self.closed = True
            for remote in self.remotes:
                try:
                    if self._waiting:
                        remote.recv()  # the step answer nobody collected
                    remote.send(("close", None))
                    remote.recv()
                except (EOFError, OSError):
                    pass  # already gone
            for proc in self.processes:
                proc.join(timeout=10)
                if proc.is_alive():
                    proc.terminate()
            for remote in self.remotes:
                remote.close()
            if self.local is not None:
                self.local.close()

        def _per_env(self, cmd: str, data, indices) -> list:
            """``cmd`` on the shards holding ``indices``, one answer per env in order (a
            shard answers one value per env of its own)."""
            out = []
            for w, local in self._shards_of(indices):
                values = self._on(w, cmd, data)
                out += [values[i] for i in local]
            return out

        def get_attr(self, attr_name: str, indices=None) -> list[Any]:
            return self._per_env("get_attr", attr_name, indices)

        def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
            for w, _ in self._shards_of(indices):
                self._on(w, "set_attr", (attr_name, value))

        def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
            return self._per_env("env_method", (method_name, method_args, method_kwargs),
                                 indices)

        def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
            return self._per_env("env_is_wrapped", wrapper_class, indices)

    return ShardedSB3VecEnv


def sb3_sharded_vec_env(make_shard: Callable[[int], Any], num_envs: int, workers: int = 2,
                        start_method: str | None = None):
    """An SB3 ``VecEnv`` of ``num_envs`` envs split into ``workers`` shards
    (:func:`shard_sizes`), each built as ``make_shard(n_w)``: an SB3 ``VecEnv`` such as
    :func:`sb3_vec_env` of an ``HRCrossingVectorEnv`` (wrapped or not). Shard 0 lives in
    this process, the others in ``workers - 1`` worker processes, and all step at the same
    time: ``workers`` cores in use during a step, one worker per core beside this process.
    ``make_shard`` must be picklable (a module-level function or a ``functools.partial``
    of one); the workers start by ``start_method`` (default ``forkserver``, else ``spawn``).

    ``seed(s)`` seeds env ``i`` with ``s + i`` (shard ``w``'s first env with ``s`` plus its
    offset), so the envs play what one adapter of ``num_envs`` envs plays; infos, rewards
    and terminal observations are the shards' own, concatenated in env order.
    ``get_attr``, ``set_attr`` and ``env_method`` reach the shards holding ``indices``.
    Workers ignore Ctrl-C and SIGTERM (:data:`WORKER_IGNORED_SIGNALS`) and end on
    ``close()`` or when this process's pipe closes. Needs stable-baselines3."""
    if not callable(make_shard):
        raise ValueError(f"make_shard must be a callable num_envs -> VecEnv; got "
                         f"{type(make_shard).__name__}")
    return _sharded_class()(make_shard, num_envs, workers, start_method)
