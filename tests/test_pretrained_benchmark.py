"""The shipped benchmark models (agents/pretrained/benchmark) are the committed benchmark's:
their manifest matches docs/benchmark/results.json, and they replay their episodes."""

import json
from pathlib import Path

import gymnasium as gym
import pytest

import hrnav_env  # noqa: F401
from agents.benchmark.pretrained import episode_outcomes

ROOT = Path(__file__).resolve().parents[1]
DEST = ROOT / "agents" / "pretrained" / "benchmark"
MANIFEST = DEST / "manifest.json"
RESULTS = ROOT / "docs" / "benchmark" / "results.json"
#: Episodes replayed per model here (the manifest holds more; the rest is the same check).
REPLAYED = 4


def _entries():
    if not MANIFEST.is_file():
        return []
    return json.loads(MANIFEST.read_text())["models"]


def _ids(entries):
    return [f"{e['env_id']}-{e['variant']}" for e in entries]


def test_every_learned_benchmark_variant_ships_a_model():
    pytest.importorskip("stable_baselines3")
    entries = _entries()
    runs = json.loads(RESULTS.read_text())["runs"]
    from agents.variants import VARIANTS

    seed = json.loads(MANIFEST.read_text())["seed"]
    want = {(r["env_id"], r["variant"]) for r in runs
            if r["seed"] == seed and VARIANTS[r["variant"]].learned}
    assert {(e["env_id"], e["variant"]) for e in entries} == want
    metrics = {(r["env_id"], r["variant"]): r["metrics"] for r in runs if r["seed"] == seed}
    for e in entries:
        # the model behind the README's table for that seed, by its own numbers
        assert e["metrics"] == metrics[(e["env_id"], e["variant"])], (e["env_id"], e["variant"])
        assert (DEST / e["model"]).is_file()


@pytest.mark.parametrize("entry", _entries(), ids=_ids(_entries()))
def test_a_shipped_model_fits_its_env_and_replays_its_episodes(entry):
    pytest.importorskip("stable_baselines3")
    from agents.ppo import load_model

    model = load_model(DEST / entry["model"])
    env = gym.make(entry["env_id"], **entry["env_kwargs"])
    assert model.observation_space.shape == env.observation_space.shape
    again = episode_outcomes(entry, DEST / entry["model"], REPLAYED)
    assert again == entry["check"][:REPLAYED]


def test_packaging_replaces_a_model_shipped_from_an_earlier_run(tmp_path):
    # a benchmark folder holding one learned trial (a shipped model as its model.zip), and
    # a destination still holding another model under the same name: the run's model wins
    pytest.importorskip("stable_baselines3")
    import shutil

    from agents.benchmark.pretrained import package
    from agents.benchmark.runner import model_run_dir, trial_path
    from agents.variants import VARIANTS

    entry = next(e for e in _entries() if e["env_id"] == "HRCrossing-v0"
                 and e["variant"] == "naive")
    v = VARIANTS["naive"]
    run = tmp_path / "run"
    trial = trial_path(run, entry["env_id"], "naive", 0)
    trial.parent.mkdir(parents=True)
    settings = {k: entry[k] for k in ("episodes", "seed_start", "shield", "env_kwargs",
                                      "timesteps", "train_seed")}
    trial.write_text(json.dumps({"env_id": entry["env_id"], "variant": "naive", "seed": 0,
                                 "metrics": entry["metrics"],
                                 "settings": {"env_id": entry["env_id"], "variant": "naive",
                                              "seed": 0, **settings}}))
    src = model_run_dir(run, entry["env_id"], v.model_name, 0) / v.train / "model.zip"
    src.parent.mkdir(parents=True)
    shutil.copyfile(DEST / entry["model"], src)
    dest = tmp_path / "dest"
    stale = dest / entry["model"]
    stale.parent.mkdir(parents=True)
    shutil.copyfile(DEST / "HRCrossing-v0" / "mean_only.zip", stale)
    manifest = package(run, 0, dest, check_episodes=2, log=lambda m: None)
    assert stale.read_bytes() == src.read_bytes()
    assert manifest["models"][0]["check"] == entry["check"][:2]
