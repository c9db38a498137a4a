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

stable-baselines3 is an optional dependency (the ``train`` extra): it is imported when
:func:`sb3_vec_env` is first called, not with this module.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from .vector import HRCrossingVectorEnv

#: info keys copied into every per-env dict (nested dicts copied entry by entry)
INFO_KEYS = ("cost", "costs", "is_success", "collision", "separation", "min_separation")
#: info keys copied where a wrapper adds them
OPTIONAL_INFO_KEYS = ("task_reward",)


def _rows(info: dict, envs) -> list[dict]:
    """The per-env dicts of a vector info dict for the env indices ``envs`` (a slice or an
    index array): each env's entry of every copied key, as Python scalars (nested dicts
    entry by entry).

    Each array is converted once (``tolist``) and the dicts are zipped from the lists: the
    same values as ``value[i].item()`` per entry, without a numpy call per env and key
    (which cost about 4 us per env-step at 256 envs, a quarter of the env's own step).
    """
    keys = INFO_KEYS + tuple(k for k in OPTIONAL_INFO_KEYS if k in info)
    rows = [{} for _ in range(len(info["cost"][envs]))]
    for key in keys:
        value = info[key]
        if isinstance(value, dict):
            sub = [k for k in value if not k.startswith("_")]
            columns = zip(*(value[k][envs].tolist() for k in sub), strict=True)
            for row, values in zip(rows, columns, strict=True):
                row[key] = dict(zip(sub, values, strict=True))
        else:
            for row, v in zip(rows, value[envs].tolist(), strict=True):
                row[key] = v
    return rows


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
