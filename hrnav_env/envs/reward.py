"""The reward of the hrnav environments: one list of terms and one rule (issue 10).

``HRCrossing-v0`` (:class:`~hrnav_env.envs.HRCrossingEnv`), its vector env
(:class:`~hrnav_env.envs.HRCrossingVectorEnv`) and ``HRCrowd-v0`` (which inherits the
vector env's ``step``) all call :func:`step_reward`; what a term means is written here
only. Each term is its weight in :class:`~hrnav_env.envs.config.RewardConfig` (same
field name) times a quantity of the step:

============  =========  ==============================================================
term          kind       quantity
============  =========  ==============================================================
progress      scaled     metres gained toward the goal this step
success       event      1 on the step the goal is reached (without a collision), else 0
collision     event      1 on the step of a collision, else 0
time          per step   1 on every step
risk          scaled     the step's cost (collision risk in [0, 1])
wall          event      1 while the robot touches a wall, else 0
============  =========  ==============================================================

The reward is the sum of the terms in this order (floating-point addition is not
associative, so the order is part of the definition). A step's quantities are plain
floats and bools (single env) or arrays of shape (N,) (vector env); the terms and the sum
come back in the same form.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .config import RewardConfig

SCALED, EVENT, PER_STEP = "scaled", "event", "per step"

#: The reward terms in summation order, with their kind (module docstring).
REWARD_TERM_KINDS = (
    ("progress", SCALED),
    ("success", EVENT),
    ("collision", EVENT),
    ("time", PER_STEP),
    ("risk", SCALED),
    ("wall", EVENT),
)
#: The names of the reward terms (``info["rewards"]`` keys), in summation order.
REWARD_TERMS = tuple(name for name, _ in REWARD_TERM_KINDS)
#: The terms that need a quantity from the step (the per-step ones need none).
QUANTITIES = tuple(name for name, kind in REWARD_TERM_KINDS if kind != PER_STEP)


def step_reward(weights: RewardConfig, quantities: Mapping) -> tuple[dict, object]:
    """The reward terms of one step and their sum.

    ``quantities`` maps every name of :data:`QUANTITIES` to the step's value: a real for a
    scaled term, a truth value for an event; all plain Python values (single env) or all
    arrays of one shape (vector env). Returns ``(terms, reward)``: ``terms`` maps every
    name of :data:`REWARD_TERMS` to weight x quantity (an event that did not happen is
    ``0.0``, never ``-0.0``), ``reward`` is their sum in that order.
    """
    arrays = isinstance(quantities["progress"], np.ndarray)
    terms = {}
    total = None
    for name, kind in REWARD_TERM_KINDS:
        w = getattr(weights, name)
        if kind is SCALED:
            value = w * quantities[name]
        elif kind is EVENT:
            q = quantities[name]
            # a select, not w * q: a negative weight times False would give -0.0
            value = np.where(q, w, 0.0) if arrays else (w if q else 0.0)
        else:
            value = np.full(np.shape(quantities["progress"]), w) if arrays else w
        terms[name] = value
        # the first term starts the sum (0.0 + x would turn a -0.0 into 0.0)
        total = value if total is None else total + value
    return terms, total


def zero_terms(n: int | None = None) -> dict:
    """Every term 0: the ``info["rewards"]`` of a reset (floats, or (n,) arrays)."""
    if n is None:
        return dict.fromkeys(REWARD_TERMS, 0.0)
    return {name: np.zeros(n) for name in REWARD_TERMS}
