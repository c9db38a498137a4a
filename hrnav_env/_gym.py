"""Gymnasium conventions shared by the layers: the registered time limit of HRCrossing-v0
and the vector-info masks (every key ``key`` of a vector env's info beside ``_key``).

Plain Python and numpy, so the package's registration, the envs and the safety wrappers
all import it downward.
"""

from __future__ import annotations

import numpy as np

#: Default time limit of HRCrossing-v0 in control steps (30 s at 0.12 s per step).
MAX_EPISODE_STEPS = 250


def masked_info(info: dict, mask: np.ndarray) -> dict:
    """``info`` with a mask ``_key`` beside every key, nested dicts included."""
    out = {}
    for key, value in info.items():
        out[key] = masked_info(value, mask) if isinstance(value, dict) else value
        out[f"_{key}"] = mask.copy()
    return out
