"""The variant registry (agents/variants.py): every variant resolvable, and every list of
variant or policy names (train.py, the evaluation CLI, the benchmark) derived from it."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from agents import variants as registry
from agents.baselines import BASELINES

REPO = Path(__file__).resolve().parents[1]


def load_train():
    spec = importlib.util.spec_from_file_location("train_script", REPO / "train.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# --------------------------------------------------------------------------------------
# the registry itself
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(registry.VARIANTS))
def test_every_variant_resolves_to_something_buildable(name):
    v = registry.get(name)
    assert v is registry.VARIANTS[name] and v.name == name and v.description
    if v.learned:
        pytest.importorskip("stable_baselines3")
        from agents.ppo import VARIANTS as SECTIONS
        from agents.ppo import check_env_kwargs, load_config

        assert v.train in SECTIONS  # a section of ppo.yaml that agents.ppo can train
        assert registry.get(v.model_name).learned
        section = registry.training_section(v, load_config())
        check_env_kwargs(section["env_kwargs"])  # the env accepts the merged options
        for key, value in v.env_overrides.items():
            assert section["env_kwargs"][key] == value
        assert v.baseline is None
    else:
        assert v.baseline in BASELINES and v.model_name is None and v.model_of is None
        with pytest.raises(ValueError, match="rule-based"):
            registry.training_section(v, {})
    threshold = registry.shield_threshold(v, {})
    assert (threshold is not None) == v.shield


@pytest.mark.parametrize("bad", ["nope", "", None, "Naive"])
def test_unknown_variant_names_the_known_ones(bad):
    with pytest.raises(ValueError, match="unknown variant") as exc:
        registry.get(bad)
    for name in registry.VARIANTS:
        assert name in str(exc.value)


def test_groups_partition_the_registry_in_order():
    learned, baselines = registry.learned_variants(), registry.baseline_variants()
    assert set(learned).isdisjoint(baselines)
    assert set(learned) | set(baselines) == set(registry.VARIANTS)
    order = list(registry.VARIANTS)
    for group in (learned, baselines, registry.section_variants(), registry.train_defaults()):
        assert list(group) == sorted(group, key=order.index)
    assert set(registry.section_variants()) <= set(learned)
    assert set(registry.train_defaults()) <= set(registry.section_variants())


def test_section_variants_are_the_sections_agents_ppo_trains():
    pytest.importorskip("stable_baselines3")
    from agents.ppo import VARIANTS as SECTIONS

    assert registry.section_variants() == SECTIONS
    for name in registry.section_variants():
        v = registry.VARIANTS[name]
        assert v.train == name and v.model_name == name and not v.env_overrides


# --------------------------------------------------------------------------------------
# train.py
# --------------------------------------------------------------------------------------


def test_train_choices_and_defaults_come_from_the_registry():
    train = load_train()
    assert train.ALL_VARIANTS == registry.section_variants()
    assert train.DEFAULT_VARIANTS == registry.train_defaults()
    parser = train.build_parser()
    assert train.parse_variants(["all"], parser) == list(registry.section_variants())
    for name in registry.section_variants():
        assert train.parse_variants([name], parser) == [name]
    help_text = parser.format_help()
    for name in registry.section_variants():
        assert name in help_text


@pytest.mark.parametrize("name", [n for n in registry.VARIANTS
                                  if n not in registry.section_variants()])
def test_train_refuses_variants_without_a_section_of_their_own(name, capsys):
    train = load_train()
    with pytest.raises(SystemExit) as exc:
        train.parse_variants([name], train.build_parser())
    assert exc.value.code == 2
    assert "unknown variant" in capsys.readouterr().err


def test_train_report_follows_a_variant_added_to_the_registry(monkeypatch):
    from agents.baselines import GoToGoal
    from agents.train_run import evaluation_policies

    extra = registry.Variant("risk_aware_shield", "risk_aware under the shield",
                             train="risk_aware", model_of="risk_aware", shield=True)
    monkeypatch.setitem(registry.VARIANTS, extra.name, extra)
    model = GoToGoal()  # stands in for a trained model: only the table is checked
    pols = evaluation_policies({"risk_aware": model}, {"risk_aware": {}}, {}, 0.3)
    assert list(pols)[:2] == ["risk_aware", "risk_aware_shield"]
    assert pols["risk_aware_shield"][0] is model and pols["risk_aware_shield"][2] == 0.3
    assert "risk_aware_shield" not in evaluation_policies(
        {"risk_aware": model}, {"risk_aware": {}}, {}, None)


# --------------------------------------------------------------------------------------
# the evaluation CLI and the benchmark
# --------------------------------------------------------------------------------------


def test_evaluation_policy_names_come_from_the_registry():
    from agents.evaluation import cli

    assert tuple(cli.PPO_POLICIES) == registry.learned_variants()
    assert tuple(cli.BASELINE_POLICIES) == registry.baseline_variants()
    for name, (stem, shield) in cli.PPO_POLICIES.items():
        v = registry.VARIANTS[name]
        assert stem == v.model_name and (shield is not None) == v.shield
    for name, (key, shield) in cli.BASELINE_POLICIES.items():
        v = registry.VARIANTS[name]
        assert key == v.baseline and (shield is not None) == v.shield


def test_default_evaluation_policies_are_the_shipped_ones():
    from agents.evaluation import cli

    names = cli.DEFAULT_POLICIES.split(",")
    assert set(names) <= set(registry.VARIANTS)
    assert set(registry.baseline_variants()) <= set(names)
    for name in names:
        v = registry.VARIANTS[name]
        if v.learned:  # a default PPO policy needs a model that agents/pretrained ships
            assert v.model_name in registry.section_variants()
    skipped = [n for n in registry.learned_variants() if n not in names]
    assert all(registry.VARIANTS[n].model_name not in registry.section_variants()
               for n in skipped)


def test_benchmark_uses_the_same_registry():
    import agents.benchmark as bench
    from agents.benchmark import variants as old_home

    assert old_home.VARIANTS is registry.VARIANTS and bench.VARIANTS is registry.VARIANTS
    assert old_home.training_section is registry.training_section
