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
