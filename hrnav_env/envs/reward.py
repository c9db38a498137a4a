"""The reward of the hrnav environments: one list of terms and one rule (issue 10).

``HRCrossing-v0`` (:class:`~hrnav_env.envs.HRCrossingEnv`), its vector env
(:class:`~hrnav_env.envs.HRCrossingVectorEnv`) and ``HRCrowd-v0`` (which inherits the
vector env's ``step``) all call :func:`step_reward`; what a term means is written here
only. Each term is its weight in
:class:`~hrnav_env.envs.config.RewardConfig` (same field name) times a quantity of the
step:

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
come back in the same form::

    terms, reward = step_reward(config.reward, progress=..., success=..., collision=...,
                                risk=..., wall=...)
"""

from __future__ import annotations

import numpy as np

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


#: How a term of each kind is computed from its weight ``w.<name>`` and its quantity
#: (the argument ``<name>``): (plain values, arrays). An event is a select, not
#: ``w * q``: a negative weight times False would give -0.0.
_FORMS = {
    SCALED: ("w.{n} * {n}", "w.{n} * {n}"),
    EVENT: ("(w.{n} if {n} else 0.0)", "np.where({n}, w.{n}, 0.0)"),
    PER_STEP: ("w.{n}", "np.full(np.shape({first}), w.{n})"),
}

_STEP_REWARD_DOC = """The reward terms of one step and their sum.

    ``weights`` is the :class:`~hrnav_env.envs.config.RewardConfig`; the keyword
    arguments, one per name of :data:`QUANTITIES`, are the step's quantities: a real for a
    scaled term, a truth value for an event; all plain Python values (single env) or all
    arrays of one shape (vector env). Returns ``(terms, reward)``: ``terms`` maps every
    name of :data:`REWARD_TERMS` to weight x quantity (an event that did not happen is
    ``0.0``, never ``-0.0``), ``reward`` is their sum in that order.

    Generated from :data:`REWARD_TERM_KINDS` by :func:`_compile_step_reward`.
    """


def _compile_step_reward():
    """:func:`step_reward` as one straight-line function per form, built from
    :data:`REWARD_TERM_KINDS` (as :mod:`dataclasses` builds ``__init__``).

    Why generated: the single env pays for every Python-level operation of its reward; a
    loop over the list, or a dict of quantities, cost 0.3 to 1.5 us per step more than
    the straight-line code, which is about what the hand-written copies cost. Generating
    it keeps the list the only place that names the terms. The sum is written
    ``t_a + t_b + ...``, which Python evaluates left to right: the order of the list.
    """
    for name, _ in REWARD_TERM_KINDS:
        assert name.isidentifier(), name
    first = QUANTITIES[0]
    lines = [f"def step_reward(weights, *, {', '.join(QUANTITIES)}):",
             "    w = weights",
             f"    if isinstance({first}, np.ndarray):"]
    for form in (1, 0):
        if form == 0:
            lines.append("    else:")
        for name, kind in REWARD_TERM_KINDS:
            expr = _FORMS[kind][form].format(n=name, first=first)
            lines.append(f"        t_{name} = {expr}")
    terms = ", ".join(f"{name!r}: t_{name}" for name in REWARD_TERMS)
    total = " + ".join(f"t_{name}" for name in REWARD_TERMS)
    lines.append(f"    return {{{terms}}}, {total}")
    source = "\n".join(lines)
    namespace = {"np": np, "__name__": __name__}
    exec(source, namespace)  # the source is built above from constants only
    fn = namespace["step_reward"]
    fn.__doc__ = _STEP_REWARD_DOC + "\n    Source::\n\n" + "\n".join(
        "        " + line for line in source.splitlines()) + "\n"
    return fn


step_reward = _compile_step_reward()


def zero_terms(n: int | None = None) -> dict:
    """Every term 0: the ``info["rewards"]`` of a reset (floats, or (n,) arrays)."""
    if n is None:
        return dict.fromkeys(REWARD_TERMS, 0.0)
    return {name: np.zeros(n) for name in REWARD_TERMS}
