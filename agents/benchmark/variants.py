"""The benchmark's variant registry: one entry per variant, saying how it is built.

A *learned* variant trains PPO through :func:`agents.ppo.train_variant` with one section
of ``agents/configs/ppo.yaml`` (``train``), optionally with env overrides on top of that
section's ``env_kwargs`` (``env_overrides``, used for training and evaluation alike); a
variant may instead reuse another variant's trained model (``model_of``). A *rule-based*
variant is a key of :data:`agents.baselines.BASELINES`. ``shield`` runs the evaluation
under ``SafetyShield`` at the config's ``evaluation.shield_threshold``.

The mean-only ablation
----------------------
``mean_only`` is ``risk_aware`` (same PPO settings, same reward ``r - cost_lambda * cost``)
with ``crossing_covariance=False``: the observation keeps the crossing *mean* features
(entries 9-15: crossing point, distances and times of both agents to it, validity) but
loses entries 16-19, the crossing covariance (its two stds and correlation) and the risk
entry that is computed from mean and covariance (16 entries instead of 20). The training
reward still carries the covariance-aware cost, so the comparison with ``risk_aware``
isolates what *observing* the uncertainty adds: does the crossing covariance, not just the
mean, make the learned policy safer at equal speed?
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Variant:
    """How one benchmark variant is built (module docstring)."""

    name: str
    description: str
    train: str | None = None
    env_overrides: Mapping = field(default_factory=dict)
    model_of: str | None = None
    baseline: str | None = None
    shield: bool = False

    @property
    def learned(self) -> bool:
        """Whether the variant needs a trained PPO model."""
        return self.train is not None

    @property
    def model_name(self) -> str | None:
        """The variant whose trained model this one evaluates (None: rule-based)."""
        if not self.learned:
            return None
        return self.model_of or self.name


def _ppo(name, description, train=None, **kw) -> Variant:
    return Variant(name, description, train=train or name, **kw)


#: Every variant, in report order.
VARIANTS: dict[str, Variant] = {v.name: v for v in (
    _ppo("naive", "PPO, naive observation (no crossing features), task reward"),
    _ppo("mean_only", "PPO, crossing mean only (crossing_covariance=False), reward - "
         "cost_lambda * cost (risk_aware's config)", train="risk_aware",
         env_overrides={"crossing_covariance": False}),
    _ppo("risk_aware", "PPO, full observation (crossing mean + covariance + risk), reward - "
         "cost_lambda * cost"),
    _ppo("lagrangian", "PPO-Lagrangian, full observation, adaptive cost weight to a budget"),
    _ppo("naive_shield", "the naive PPO model under SafetyShield", train="naive",
         model_of="naive", shield=True),
    Variant("goto", "GoToGoal: straight to the goal, ignores the pedestrian", baseline="goto"),
    Variant("ttc", "TTCYield: time-to-collision rule on the crossing mean", baseline="ttc"),
    Variant("risk_yield", "RiskYield: slows/stops on the crossing risk (mean + covariance)",
            baseline="risk_yield"),
    Variant("goto_shield", "GoToGoal under SafetyShield", baseline="goto", shield=True),
)}


def training_section(variant: Variant, cfg: dict) -> dict:
    """The ``ppo.yaml`` section a learned variant trains with, its env overrides applied."""
    if not variant.learned:
        raise ValueError(f"variant {variant.name!r} is rule-based: nothing to train")
    section = copy.deepcopy(cfg[variant.train])
    section["env_kwargs"] = {**(section.get("env_kwargs") or {}), **variant.env_overrides}
    return section


def shield_threshold(variant: Variant, cfg: dict) -> float | None:
    """The shield threshold the variant is evaluated with (None: no shield)."""
    if not variant.shield:
        return None
    return float(cfg.get("evaluation", {}).get("shield_threshold", 0.2))


__all__ = ["VARIANTS", "Variant", "shield_threshold", "training_section"]
