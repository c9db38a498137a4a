"""Per-env hyperparameters of a ppo.yaml section (``per_env``), as rl-baselines3-zoo keys
them by env id: merged over the section for that env only, validated like the section."""

import copy

import pytest

from agents.benchmark.runner import plan
from agents.ppo import TrainingError, load_config, section_for_env, validate_variant_config


def _cfg_with(per_env):
    cfg = load_config()
    cfg["risk_aware"] = {**cfg["risk_aware"], "per_env": per_env}
    return cfg


def test_section_for_env_merges_env_kwargs_and_replaces_the_rest():
    cfg = load_config()
    base = {**cfg["risk_aware"], "env_kwargs": {"tracker": "none", "uncertainty": "julier"}}
    sec = {**base, "per_env": {"HRCrowd-v0": {"cost_lambda": 0.25, "ent_coef": 0.01,
                                              "env_kwargs": {"uncertainty": "linearization"}}}}
    crowd = section_for_env(sec, "HRCrowd-v0")
    assert crowd["cost_lambda"] == 0.25 and crowd["ent_coef"] == 0.01
    assert crowd["env_kwargs"] == {"tracker": "none", "uncertainty": "linearization"}
    assert crowd["env_id"] == "HRCrowd-v0" and "per_env" not in crowd
    # another env keeps the section's own values; the input is not modified
    single = section_for_env(sec, "hrnav_env:HRCrossing-v0")
    assert single["cost_lambda"] == base["cost_lambda"]
    assert single["env_kwargs"] == base["env_kwargs"]
    assert "ent_coef" not in single or single["ent_coef"] == base.get("ent_coef")
    assert sec["per_env"]["HRCrowd-v0"]["env_kwargs"] == {"uncertainty": "linearization"}


@pytest.mark.parametrize("per_env, match", [
    ({"HRCrowd-v1": {"cost_lambda": 0.2}}, "per_env: unknown env"),
    ({"HRCrowd-v0": {"cost_lambdaa": 0.2}}, "unknown key"),
    ({"HRCrowd-v0": {"cost_lambda": -1.0}}, "cost_lambda must be a finite number >= 0"),
    ({"HRCrowd-v0": {"env_id": "HRCrossing-v0"}}, "cannot set"),
    ({"HRCrowd-v0": 3}, "per_env.HRCrowd-v0 must be a mapping"),
    ([1, 2], "per_env must be a mapping"),
])
def test_bad_per_env_blocks_are_refused_with_the_key(per_env, match):
    section = {**load_config()["risk_aware"], "per_env": per_env}
    with pytest.raises(TrainingError, match=match):
        validate_variant_config("risk_aware", section)


def test_the_benchmark_trains_each_env_with_its_own_settings(tmp_path):
    cfg = _cfg_with({"HRCrowd-v0": {"cost_lambda": 0.2}})
    before = copy.deepcopy(cfg)
    jobs, evals, _ = plan(tmp_path, ["HRCrossing-v0", "HRCrowd-v0"], ["risk_aware"], 1, 5,
                          {"risk_aware": 100}, cfg)
    lam = {j["env_id"]: j["section"]["cost_lambda"] for j in jobs}
    assert lam == {"HRCrossing-v0": cfg["risk_aware"]["cost_lambda"], "HRCrowd-v0": 0.2}
    assert all("per_env" not in j["section"] for j in jobs)
    assert cfg == before
    assert len(evals) == 2


def test_every_learned_variant_trains_the_crowd_on_the_native_vector_env(tmp_path):
    # HRCrowd-v0's single env is the N = 1 view of the batched engine: ppo.yaml's per_env
    # blocks put every section on one native vector env there, and nowhere else
    cfg = load_config()
    models = ["naive", "mean_only", "risk_aware", "lagrangian"]
    jobs, _, _ = plan(tmp_path, ["HRCrossing-v0", "HRCrowd-v0"], models, 1, 5,
                      dict.fromkeys(models, 100), cfg)
    vec = {(j["env_id"], j["model"]): j["section"].get("vec_env", "dummy") for j in jobs}
    assert vec == {**{("HRCrossing-v0", m): "dummy" for m in models},
                   **{("HRCrowd-v0", m): "native" for m in models}}
