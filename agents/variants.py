"""The variant registry: one entry per variant, saying how it is built and where it is used.

Every list of variant or policy names derives from :data:`VARIANTS`, so a new variant is
added here and nowhere else:

* ``python -m agents.benchmark`` runs every variant (:func:`get` resolves a name);
* ``python train.py`` trains the :func:`section_variants` (``--variant``; ``all``), by
  default the :func:`train_defaults`, and reports the models it trained, their shielded
  forms and the unshielded rule-based variants (:func:`train_report_variants`);
* ``python -m agents.evaluate`` knows every variant by name (:func:`learned_variants`:
  ``<models>/<model_name>.zip``; :func:`baseline_variants`) and by default evaluates those
  whose model ``agents/pretrained`` ships (:func:`default_evaluation_policies`).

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
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Variant:
    """How one variant is built (module docstring)."""

    name: str
    description: str
    train: str | None = None
    env_overrides: Mapping = field(default_factory=dict)
    model_of: str | None = None
    baseline: str | None = None
    shield: bool = False
    #: Trained by ``python train.py`` when no ``--variant`` is given.
    train_default: bool = False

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
    _ppo("naive", "PPO, naive observation (no crossing features), task reward",
         train_default=True),
    _ppo("mean_only", "PPO, crossing mean only (crossing_covariance=False), reward - "
         "cost_lambda * cost (risk_aware's config)", train="risk_aware",
         env_overrides={"crossing_covariance": False}),
    _ppo("risk_aware", "PPO, full observation (crossing mean + covariance + risk), reward - "
         "cost_lambda * cost", train_default=True),
    _ppo("lagrangian", "PPO-Lagrangian, full observation, adaptive cost weight to a budget"),
    _ppo("naive_shield", "the naive PPO model under SafetyShield", train="naive",
         model_of="naive", shield=True),
    Variant("goto", "GoToGoal: straight to the goal, ignores the pedestrian", baseline="goto"),
    Variant("ttc", "TTCYield: time-to-collision rule on the crossing mean", baseline="ttc"),
    Variant("risk_yield", "RiskYield: slows/stops on the crossing risk (mean + covariance)",
            baseline="risk_yield"),
    Variant("goto_shield", "GoToGoal under SafetyShield", baseline="goto", shield=True),
)}


#: The shield threshold when the config does not give one (``evaluation.shield_threshold``
#: of ``agents/configs/ppo.yaml`` holds the same value).
DEFAULT_SHIELD_THRESHOLD = 0.2
#: How a learned variant's training envs run (``vec_env`` of its section; ``train.py
#: --vec-env``): one process, a process per env, or one batched vector env. Kept here, not
#: in :mod:`agents.ppo` which builds them, so that the command line needs no torch.
VEC_ENV_KINDS = ("dummy", "subproc", "native")


def get(name: str) -> Variant:
    """The variant called ``name``; ValueError listing the known names otherwise."""
    try:
        return VARIANTS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown variant {name!r}; choose from {', '.join(VARIANTS)}") from None


def learned_variants() -> tuple[str, ...]:
    """The variants evaluated with a trained PPO model (their own or another's), in order."""
    return tuple(v.name for v in VARIANTS.values() if v.learned)


def baseline_variants() -> tuple[str, ...]:
    """The rule-based variants (no model), in order."""
    return tuple(v.name for v in VARIANTS.values() if not v.learned)


def section_variants() -> tuple[str, ...]:
    """The learned variants that train one section of ``ppo.yaml`` as it is, under their
    own name: what ``train.py`` trains and ``agents/pretrained`` ships (the sections
    :data:`agents.ppo.VARIANTS` knows). ``mean_only`` trains ``risk_aware``'s section with
    an env override, so it is a benchmark variant only."""
    return tuple(v.name for v in VARIANTS.values()
                 if v.learned and v.train == v.name and v.model_of is None
                 and not v.env_overrides)


def train_defaults() -> tuple[str, ...]:
    """What ``python train.py`` trains without ``--variant``."""
    return tuple(v.name for v in VARIANTS.values() if v.train_default)


def train_report_variants(trained: Collection[str]) -> tuple[str, ...]:
    """The variants in ``train.py``'s report when the models of ``trained`` exist: the
    learned variants whose model is among them (shielded ones too), then the rule-based
    variants without a shield."""
    return (tuple(v.name for v in VARIANTS.values() if v.learned and v.model_name in trained)
            + tuple(v.name for v in VARIANTS.values() if not v.learned and not v.shield))


def default_evaluation_policies() -> tuple[str, ...]:
    """``python -m agents.evaluate``'s default policies: every rule-based variant, then the
    learned variants whose model is one ``train.py`` trains (the shipped models)."""
    shipped = section_variants()
    return baseline_variants() + tuple(
        name for name in learned_variants() if VARIANTS[name].model_name in shipped)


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
    return float(cfg.get("evaluation", {}).get("shield_threshold", DEFAULT_SHIELD_THRESHOLD))


__all__ = [
    "DEFAULT_SHIELD_THRESHOLD",
    "VARIANTS",
    "VEC_ENV_KINDS",
    "Variant",
    "baseline_variants",
    "default_evaluation_policies",
    "get",
    "learned_variants",
    "section_variants",
    "shield_threshold",
    "train_defaults",
    "train_report_variants",
    "training_section",
]
