"""The run manager (agents/runs.py): config layers and their contradiction check, the
config round-trip, resume refusals, and a corrupt run config refused with a message."""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

pytest.importorskip("stable_baselines3")

from agents import runs
from agents.ppo import TrainingError, load_config

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def cfg():
    return load_config()


# --------------------------------------------------------------------------------------
# config layers: ppo.yaml section <- the registry's env overrides <- the command line
# --------------------------------------------------------------------------------------


def test_layers_apply_in_order(cfg):
    from agents.ppo import check_env_kwargs

    default_std = check_env_kwargs({})["pedestrian"]["heading_std"]
    base = copy.deepcopy(cfg)
    base["risk_aware"]["env_kwargs"] = {"crossing_covariance": True, "uncertainty":
                                        "linearization", "heading_std": default_std}
    before = copy.deepcopy(base)
    out = runs.resolve_section("mean_only", base, {"heading_std": 0.3, "robot.radius": 0.35})
    # the registry's mean_only override beats the section; the command line beats the
    # section where the section keeps the env default, and adds what neither sets
    assert out["env_kwargs"] == {"crossing_covariance": False, "uncertainty": "linearization",
                                 "heading_std": 0.3, "robot.radius": 0.35}
    # a value the section itself sets (not the env default) is the variant's too
    with pytest.raises(ValueError, match=r"mean_only.*uncertainty"):
        runs.resolve_section("mean_only", base, {"uncertainty": "sigma_point"})
    assert out["cost_lambda"] == base["risk_aware"]["cost_lambda"]  # risk_aware's section
    assert base == before  # the loaded config is not changed


def test_section_of_a_plain_variant_is_its_ppo_yaml_section(cfg):
    out = runs.resolve_section("naive", cfg, {"heading_std": 0.3})
    assert out["env_kwargs"] == {**cfg["naive"]["env_kwargs"], "heading_std": 0.3}
    assert {k: v for k, v in out.items() if k != "env_kwargs"} == {
        k: v for k, v in cfg["naive"].items() if k != "env_kwargs"}


@pytest.mark.parametrize("variant, override, field", [
    ("naive", {"observe_crossing": True}, "observe_crossing"),
    ("naive", {"observation": {"observe_crossing": True}}, "observe_crossing"),
    ("mean_only", {"crossing_covariance": True}, "crossing_covariance"),
    ("mean_only", {"observation.crossing_covariance": True}, "crossing_covariance"),
])
def test_a_command_line_layer_contradicting_the_variant_is_refused(cfg, variant, override,
                                                                   field):
    with pytest.raises(ValueError, match=rf"{variant}.*{field}"):
        runs.resolve_section(variant, cfg, override)


def test_new_run_config_resolves_every_variant(cfg):
    config = runs.new_run_config(["naive", "lagrangian"], 3, {"heading_std": 0.2}, cfg)
    assert list(config.ppo) == ["naive", "lagrangian"] and config.seed == 3
    assert config.env_overrides == {"heading_std": 0.2}
    assert config.evaluation == cfg["evaluation"]
    assert all(s["env_kwargs"]["heading_std"] == 0.2 for s in config.ppo.values())


def test_budgets_explicit_then_run_then_section(cfg):
    config = runs.new_run_config(["naive", "risk_aware"], 0, {}, cfg)
    config.timesteps = {"risk_aware": 5000}  # as a resumed run would have it
    runs.set_budgets(config, ["naive", "risk_aware"], n_envs=None, timesteps=None)
    assert config.timesteps == {"risk_aware": 5000, "naive": cfg["naive"]["n_timesteps"]}
    runs.set_budgets(config, ["naive"], n_envs=2, timesteps=700)
    assert config.timesteps["naive"] == 700 and config.ppo["naive"]["n_envs"] == 2
    assert config.ppo["risk_aware"]["n_envs"] == cfg["risk_aware"]["n_envs"]
    config.seed = 999_999
    with pytest.raises(TrainingError, match="seed"):
        runs.set_budgets(config, ["naive"], n_envs=None, timesteps=None)


# --------------------------------------------------------------------------------------
# the config file
# --------------------------------------------------------------------------------------


def test_config_round_trip(cfg, tmp_path):
    config = runs.new_run_config(["naive"], 7, {"pedestrian.speed_range": (1.0, 1.5)}, cfg)
    runs.set_budgets(config, ["naive"], n_envs=None, timesteps=1234)
    config.extra = {"note": "from another version"}
    config.add_session(["naive"], ["--timesteps", "1234"], resume=False)
    folder = runs.RunFolder(tmp_path / "run")
    folder.write_config(config)
    record = json.loads((folder.path / "config.json").read_text())
    assert yaml.safe_load((folder.path / "config.yaml").read_text()) == record
    assert record == runs.plain(config.to_dict())  # tuples stored as lists, nothing else
    back = folder.read_config()
    assert runs.plain(back.to_dict()) == record
    assert back.seed == 7 and back.timesteps == {"naive": 1234}
    assert back.extra == {"note": "from another version"}
    assert back.history[-1]["argv"] == ["--timesteps", "1234"]


def test_sessions_join_variants_in_registry_order():
    config = runs.RunConfig(variants=["risk_aware"])
    config.add_session(["lagrangian", "naive"], [], resume=True)
    assert config.variants == ["naive", "risk_aware", "lagrangian"]
    assert [h["resume"] for h in config.history] == [True]


@pytest.mark.parametrize("record, message", [
    ({"variants": ["naive"], "seed": 0}, "no 'ppo'"),
    ({"ppo": {}, "seed": 0}, "no 'variants'"),
    ({"ppo": {}, "variants": ["naive"]}, "no 'seed'"),
    ({"ppo": {}, "variants": "naive", "seed": 0}, "'variants' must be a list"),
    ({"ppo": {}, "variants": ["naive"], "seed": "0"}, "'seed' must be a int"),
    ({"ppo": {}, "variants": ["naive"], "seed": True}, "'seed' must be a int"),
    ({"ppo": [], "variants": ["naive"], "seed": 0}, "'ppo' must be a dict"),
    ({"ppo": {"naive": 5}, "variants": ["naive"], "seed": 0}, "must be mappings"),
    ({"ppo": {}, "variants": ["bogus"], "seed": 0}, "unknown variant"),
    ({"ppo": {}, "variants": [], "seed": 0, "timesteps": [1]}, "'timesteps' must be a dict"),
])
def test_corrupt_config_records_are_refused(record, message):
    with pytest.raises(ValueError, match=message):
        runs.RunConfig.from_dict(record)


def test_missing_config_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r"no config\.json"):
        runs.RunFolder(tmp_path).read_config()


# --------------------------------------------------------------------------------------
# resume
# --------------------------------------------------------------------------------------


def test_resume_keeps_the_run_settings(cfg):
    saved = runs.new_run_config(["naive"], 5, {"heading_std": 0.2}, cfg)
    out = runs.resumed_run_config(copy.deepcopy(saved), ["naive", "risk_aware"],
                                  {"heading_std": 0.2}, None, None)
    assert out.seed == 5 and out.ppo["naive"] == saved.ppo["naive"]
    # a variant the run had not trained: the default section under the run's env options
    assert out.ppo["risk_aware"]["env_kwargs"] == {"heading_std": 0.2}
    assert runs.resumed_run_config(copy.deepcopy(saved), ["naive"], {}, None, 9).seed == 9


@pytest.mark.parametrize("overrides, config_path, message", [
    ({"heading_std": 0.3}, None, "cannot change the env options"),
    ({}, Path("other.yaml"), "drop --config"),
])
def test_resume_refuses_new_settings(cfg, overrides, config_path, message):
    saved = runs.new_run_config(["naive"], 0, {"heading_std": 0.2}, cfg)
    with pytest.raises(ValueError, match=message):
        runs.resumed_run_config(saved, ["naive"], overrides, config_path, None)


def test_resume_with_nothing_saved_is_refused(cfg, tmp_path):
    folder = runs.RunFolder(tmp_path)
    config = runs.new_run_config(["naive", "risk_aware"], 0, {}, cfg)
    config.add_session(["naive", "risk_aware"], [], resume=False)
    (tmp_path / "naive").mkdir()  # a variant folder without a model or a checkpoint
    assert folder.resume_point("naive") is None and folder.resume_point("risk_aware") is None
    with pytest.raises(ValueError, match="nothing to resume") as exc:
        folder.check_resume(config, ["naive"])
    assert "naive, risk_aware" in str(exc.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["naive"]  # nothing written


def test_resume_check_delegates_a_corrupt_save_to_agents_ppo(cfg, tmp_path):
    folder = runs.RunFolder(tmp_path)
    config = runs.new_run_config(["naive"], 0, {}, cfg)
    ckpt = tmp_path / "naive" / "checkpoints"
    ckpt.mkdir(parents=True)
    (ckpt / "ppo_2048_steps.zip").write_bytes(b"not a zip")
    assert folder.resume_point("naive")[1]["num_timesteps"] == 2048
    with pytest.raises(TrainingError, match="cannot load"):
        folder.check_resume(config, ["naive"])


def test_train_refuses_a_corrupt_run_config_with_a_message(tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "config.json").write_text(json.dumps({"ppo": {}, "variants": ["naive"]}))
    before = (run_dir / "config.json").read_bytes()
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    res = subprocess.run([sys.executable, str(REPO / "train.py"), "--resume", "--run-dir",
                          str(run_dir), "--no-progress"], cwd=REPO, env=env,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "Traceback" not in res.stderr and "no 'seed'" in res.stderr
    assert sorted(p.name for p in run_dir.iterdir()) == ["config.json"]
    assert (run_dir / "config.json").read_bytes() == before


def test_versions_name_the_packages_and_the_commit():
    v = runs.versions()
    for key in ("python", "platform", "cpu_count", "numpy", "torch", "stable_baselines3",
                "gymnasium", "pymunk", "git_commit"):
        assert key in v
