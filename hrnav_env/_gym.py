"""Gymnasium conventions shared by the layers: the registered time limit of HRCrossing-v0
and the vector-info masks (every key ``key`` of a vector env's info beside ``_key``).

Plain Python and numpy, so the package's registration, the envs and the safety wrappers
all import it downward.
"""

from __future__ import annotations

import numpy as np

#: Default time limit of HRCrossing-v0 in control steps (30 s at 0.12 s per step).
MAX_EPISODE_STEPS = 250


def info_row(info: dict, i: int = 0, keys=None) -> dict:
    """Env ``i``'s entries of a vector env's ``info`` (the ``_key`` masks dropped, 0-d
    values as Python scalars): what a single env's ``info`` holds for that env.
    ``keys``: only these top-level keys (nested dicts are taken whole)."""
    out = {}
    for key, value in info.items():
        if key.startswith("_") or (keys is not None and key not in keys):
            continue
        if isinstance(value, dict):
            out[key] = info_row(value, i)
        else:
            v = value[i]
            out[key] = v.item() if isinstance(v, np.generic) else v
    return out


def masked_info(info: dict, mask: np.ndarray) -> dict:
    """``info`` with a mask ``_key`` beside every key, nested dicts included."""
    out = {}
    for key, value in info.items():
        out[key] = masked_info(value, mask) if isinstance(value, dict) else value
        out[f"_{key}"] = mask.copy()
    return out
