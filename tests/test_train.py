"""train.py end to end (tiny budgets), resume, Ctrl-C, bad input, and the pretrained models."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

pytest.importorskip("stable_baselines3")
from stable_baselines3 import PPO

REPO = Path(__file__).resolve().parents[1]
TRAIN = REPO / "train.py"
PRETRAINED = REPO / "agents" / "pretrained"
TINY = ["--timesteps", "1024", "--n-envs", "2", "--no-progress"]


def run_train(*args, timeout=300) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.run([sys.executable, str(TRAIN), *map(str, args)], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=timeout)


def snapshot(folder: Path) -> dict:
    """path -> (size, mtime_ns, bytes) of every file under ``folder``."""
    return {p.relative_to(folder): (p.stat().st_size, p.stat().st_mtime_ns, p.read_bytes())
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("train") / "run"
    res = run_train(*TINY, "--eval-episodes", "3", "--run-dir", run_dir)
    assert res.returncode == 0, res.stdout + res.stderr
    return run_dir, res


# --------------------------------------------------------------------------------------
# smoke
# --------------------------------------------------------------------------------------


def test_smoke_report_files(tiny_run):
    run_dir, res = tiny_run
    for name in ("report.md", "report.json", "config.yaml", "config.json", "versions.json",
                 "training.json", "training.md"):
        assert (run_dir / name).is_file(), name
    assert list(run_dir.glob("*.png")), "no plots written"
    report = json.loads((run_dir / "report.json").read_text())
    policies = {"naive", "risk_aware", "naive_shield", "GoToGoal", "TTCYield", "RiskYield"}
    assert policies <= set(report["summary"])
    for name in policies:
        s = report["summary"][name]
        assert s["n"] == 3
        for key in ("success", "collision", "timeout"):
            assert 0.0 <= s[key]["rate"] <= 1.0
    assert report["training"]["variants"]["naive"]["num_timesteps"] >= 1024
    md = (run_dir / "report.md").read_text()
    assert "## Training" in md and "steps/s" in md and "env share" in md
    assert "| naive |" in res.stdout  # the table is printed at the end

    cfg = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert cfg == json.loads((run_dir / "config.json").read_text())
    assert cfg["variants"] == ["naive", "risk_aware"]
    assert cfg["ppo"]["naive"]["env_kwargs"] == {"observe_crossing": False}
    assert cfg["ppo"]["risk_aware"]["cost_lambda"] > 0
    assert cfg["env_config"]["naive"]["observation"]["observe_crossing"] is False
    vers = json.loads((run_dir / "versions.json").read_text())
    for key in ("python", "numpy", "torch", "stable_baselines3", "gymnasium", "pymunk",
                "hrnav", "git_commit"):
        assert key in vers
    for v in ("naive", "risk_aware"):
        state = json.loads((run_dir / v / "state.json").read_text())
        assert state["completed"] is True and state["num_timesteps"] >= 1024
        model = PPO.load(run_dir / v / "model.zip", device="cpu")
        assert model.observation_space.shape == ((9,) if v == "naive" else (20,))
    assert json.loads((run_dir / "risk_aware" / "state.json").read_text())["lambda"] > 0


# --------------------------------------------------------------------------------------
# bad input: clear message, non-zero exit, the run untouched
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("args, message", [
    (["--variant", "bogus"], "unknown variant"),
    (["--variant", "naive,bogus"], "unknown variant"),
    (["--timesteps", "-5"], "--timesteps"),
    (["--n-envs", "0"], "--n-envs"),
    (["--seed", "999999999"], "seed"),
    (["--env", "pedestrian.no_such_field=1"], "no_such_field"),
    (["--env", "heading_std=-1"], "heading_std"),
    (["--resume"], "--run-dir"),
    (["--vec-env", "ray"], "--vec-env"),
    (["--n-steps", "0"], "--n-steps"),
    (["--env-workers", "2"], "env_workers > 1 needs vec_env: native"),
    (["--vec-env", "native", "--n-envs", "2", "--env-workers", "3"],
     "env_workers must be at most n_envs"),
    (["--n-envs", "1", "--n-steps", "1"], "rollout (n_envs x n_steps)"),
])
def test_bad_arguments(tmp_path, args, message):
    run_dir = tmp_path / "run"
    extra = [] if "--resume" in args else ["--run-dir", run_dir]
    res = run_train(*args, *extra, "--no-progress", timeout=120)
    assert res.returncode == 2, res.stdout + res.stderr
    assert message in res.stderr
    assert not run_dir.exists() or not any(run_dir.iterdir())


@pytest.mark.parametrize("old, new, message", [
    ("lambda_lr: 0.02", "lambda_lr: 0.0", "lambda_lr"),
    ("lambda_init: 1.0", "lambda_init: 20.0", "lambda_max"),
])
def test_bad_lagrangian_config_is_refused_before_the_run_folder(tmp_path, old, new, message):
    text = (REPO / "agents" / "configs" / "ppo.yaml").read_text()
    assert text.count(old) == 1
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace(old, new))
    run_dir = tmp_path / "run"
    res = run_train("--config", bad, "--variant", "lagrangian", "--run-dir", run_dir,
                    "--no-progress", timeout=120)
    assert res.returncode == 2, res.stdout + res.stderr
    assert message in res.stderr
    assert not run_dir.exists()


def test_existing_run_dir_without_resume_is_refused(tiny_run):
    run_dir, _ = tiny_run
    before = snapshot(run_dir)
    res = run_train(*TINY, "--run-dir", run_dir, timeout=120)
    assert res.returncode == 2
    assert "already holds" in res.stderr and "--resume" in res.stderr
    assert snapshot(run_dir) == before


def _copy_run(tiny_run, tmp_path) -> Path:
    dst = tmp_path / "copy"
    shutil.copytree(tiny_run[0], dst)
    return dst


def test_corrupt_checkpoint_is_refused(tiny_run, tmp_path):
    run_dir = _copy_run(tiny_run, tmp_path)
    (run_dir / "risk_aware" / "model.zip").write_bytes(b"this is not a zip file")
    before = snapshot(run_dir)
    res = run_train("--resume", "--run-dir", run_dir, "--timesteps", "2048",
                    "--eval-episodes", "0", "--no-progress", timeout=120)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "cannot load checkpoint" in res.stderr and "risk_aware" in res.stderr
    assert snapshot(run_dir) == before


def test_incompatible_checkpoint_is_refused(tiny_run, tmp_path):
    run_dir = _copy_run(tiny_run, tmp_path)
    # a naive model (9 observation entries) where the risk-aware one (20) should be
    shutil.copy(run_dir / "naive" / "model.zip", run_dir / "risk_aware" / "model.zip")
    before = snapshot(run_dir)
    res = run_train("--resume", "--run-dir", run_dir, "--timesteps", "2048",
                    "--eval-episodes", "0", "--no-progress", timeout=120)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "incompatible" in res.stderr and "(9,)" in res.stderr and "(20,)" in res.stderr
    assert snapshot(run_dir) == before


def test_eval_only_never_overwrites_a_report(tiny_run, tmp_path):
    run_dir = _copy_run(tiny_run, tmp_path)
    before = snapshot(run_dir)
    res = run_train("--eval-only", "--run-dir", run_dir, "--eval-episodes", "2",
                    "--no-progress", timeout=180)
    assert res.returncode == 0, res.stdout + res.stderr
    after = snapshot(run_dir)
    assert {k: v for k, v in after.items() if k in before} == before
    new = [k for k in after if k not in before]
    assert any(k.name == "report.md" and k.parent.name.startswith("eval-") for k in new)


def test_eval_only_models_folder(tiny_run, tmp_path):
    models = tmp_path / "models"
    models.mkdir()
    shutil.copy(tiny_run[0] / "naive" / "model.zip", models / "naive.zip")
    out = tmp_path / "eval"
    res = run_train("--eval-only", "--models", models, "--run-dir", out, "--eval-episodes",
                    "2", "--no-progress", timeout=180)
    assert res.returncode == 0, res.stdout + res.stderr
    report = json.loads((out / "report.json").read_text())
    assert {"naive", "naive_shield", "GoToGoal"} <= set(report["summary"])
    assert "risk_aware" not in report["summary"]  # absent model: skipped with a note
    assert "no risk_aware model" in res.stdout


def test_resume_of_missing_run_is_refused(tmp_path):
    res = run_train("--resume", "--run-dir", tmp_path / "nope", "--no-progress", timeout=120)
    assert res.returncode == 2 and "no run folder" in res.stderr


# --------------------------------------------------------------------------------------
# resume and Ctrl-C
# --------------------------------------------------------------------------------------


def test_vec_env_and_rollout_flags_train_as_configured(tmp_path):
    """--vec-env native --n-envs 8 --n-steps 64: the run's config, the session and the
    saved model all have that rollout shape (8 x 64 = 512 steps a rollout)."""
    run_dir = tmp_path / "run"
    res = run_train("--variant", "risk_aware", "--vec-env", "native", "--n-envs", "8",
                    "--n-steps", "64", "--timesteps", "1024", "--eval-episodes", "0",
                    "--no-progress", "--run-dir", run_dir, timeout=180)
    assert res.returncode == 0, res.stdout + res.stderr
    cfg = json.loads((run_dir / "config.json").read_text())["ppo"]["risk_aware"]
    assert (cfg["vec_env"], cfg["n_envs"], cfg["n_steps"]) == ("native", 8, 64)
    state = json.loads((run_dir / "risk_aware" / "state.json").read_text())
    assert state["sessions"][-1]["n_envs"] == 8 and state["num_timesteps"] == 1024
    model = PPO.load(run_dir / "risk_aware" / "model.zip", device="cpu")
    assert (model.n_steps, model.n_envs) == (64, 8)


def test_resume_refuses_another_rollout_length(tiny_run, tmp_path):
    run_dir = _copy_run(tiny_run, tmp_path)
    before = snapshot(run_dir)
    res = run_train("--resume", "--run-dir", run_dir, "--variant", "naive", "--n-steps", "8",
                    "--timesteps", "2048", "--eval-episodes", "0", "--no-progress",
                    timeout=120)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "--n-steps" in res.stderr and "start a new run" in res.stderr
    assert snapshot(run_dir) == before


def test_resume_continues_the_step_count(tiny_run, tmp_path):
    run_dir = _copy_run(tiny_run, tmp_path)
    report_before = (run_dir / "report.md").read_bytes()
    res = run_train("--resume", "--run-dir", run_dir, "--variant", "naive", "--timesteps",
                    "2048", "--eval-episodes", "0", "--no-progress", timeout=180)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "resuming from" in res.stdout
    model = PPO.load(run_dir / "naive" / "model.zip", device="cpu")
    assert model.num_timesteps >= 2048
    state = json.loads((run_dir / "naive" / "state.json").read_text())
    assert state["completed"] and state["num_timesteps"] == model.num_timesteps
    assert [s["start_timesteps"] for s in state["sessions"]] == [0, 1024]
    assert (run_dir / "report.md").read_bytes() == report_before  # never overwritten
    cfg = json.loads((run_dir / "config.json").read_text())
    assert cfg["timesteps"]["naive"] == 2048 and cfg["history"][-1]["resume"] is True


def test_ctrl_c_saves_a_loadable_model(tmp_path):
    run_dir = tmp_path / "run"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, str(TRAIN), "--variant", "naive", "--timesteps", "2000000",
         "--n-envs", "2", "--eval-episodes", "0", "--no-progress", "--run-dir", str(run_dir)],
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    started = threading.Event()

    def reader():
        for line in proc.stdout:
            lines.append(line)
            if "training started" in line:
                started.set()

    t = threading.Thread(target=reader, daemon=True)
    t.start()
    try:
        assert started.wait(120), "no 'training started' line: " + "".join(lines)
        time.sleep(3.0)
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    t.join(timeout=10)
    err = proc.stderr.read()
    assert rc == 130, "".join(lines) + err
    assert "interrupted" in err and "--resume" in err
    state = json.loads((run_dir / "naive" / "state.json").read_text())
    assert state["completed"] is False
    assert 0 < state["num_timesteps"] < 2_000_000
    model = PPO.load(run_dir / "naive" / "model.zip", device="cpu")
    assert model.num_timesteps == state["num_timesteps"]


def test_lagrangian_saves_and_resumes_its_multiplier(tmp_path):
    import torch

    from agents.ppo import load_config, train_variant

    torch.set_num_threads(1)
    cfg = load_config()
    cfg["lagrangian"].update(cost_budget=0.0, lambda_lr=0.01, lambda_init=0.0)
    logs: list[str] = []
    st = train_variant("lagrangian", cfg, timesteps=1024, run_dir=tmp_path, n_envs=2,
                       progress=False, tensorboard=False, log=logs.append)
    assert st["lambda"] > 0.0 and st["lambda_history"]  # any cost exceeds a 0 budget
    st2 = train_variant("lagrangian", cfg, timesteps=2048, run_dir=tmp_path, n_envs=2,
                        resume=True, progress=False, tensorboard=False, log=logs.append)
    # the second session starts from the saved multiplier, not from lambda_init = 0
    first = st2["lambda_history"][len(st["lambda_history"])]
    assert first[2] >= st["lambda"]
    assert st2["num_timesteps"] >= 2048 and st2["lambda"] >= st["lambda"]


def test_training_seeds_stay_below_evaluation_seeds():
    from agents.evaluate import EVAL_SEED_START
    from agents.ppo import MAX_TRAIN_SEED, TrainingError, check_seed

    assert MAX_TRAIN_SEED == EVAL_SEED_START
    check_seed(EVAL_SEED_START - 8, 8)
    with pytest.raises(TrainingError):
        check_seed(EVAL_SEED_START - 4, 8)
    with pytest.raises(TrainingError):
        check_seed(-1)


def test_evaluation_policies_names_and_order():
    import importlib.util

    from agents.baselines import GoToGoal

    spec = importlib.util.spec_from_file_location("train_script", TRAIN)
    train = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(train)
    naive = GoToGoal()  # stands in for a model: only its place in the table matters
    pols = train.evaluation_policies({"naive": naive}, {"naive": {"observe_crossing": False}},
                                     {"heading_std": 0.2}, 0.2)
    assert list(pols) == ["naive", "naive_shield", "GoToGoal", "TTCYield", "RiskYield"]
    assert pols["naive_shield"][2] == 0.2
    assert pols["TTCYield"][1] == {"heading_std": 0.2, "crossing_covariance": False}
    assert train.UNCERTAINTIES == ("linearization", "sigma_point", "fuzzy_linearization",
                                   "fuzzy_sigma_point")


# --------------------------------------------------------------------------------------
# pretrained models
# --------------------------------------------------------------------------------------

N_PRETRAINED_EPISODES = 60


@pytest.fixture(scope="module")
def goto_collisions():
    from agents.baselines import GoToGoal
    from agents.evaluate import run_episodes

    pol = GoToGoal()
    res = run_episodes(pol, pol.env_kwargs(), n_episodes=N_PRETRAINED_EPISODES)
    return sum(r.collision for r in res)


@pytest.mark.parametrize("variant", ["naive", "risk_aware", "lagrangian"])
def test_pretrained_model_collides_less_than_goto(variant, goto_collisions):
    path = PRETRAINED / f"{variant}.zip"
    if not path.exists():
        pytest.skip(f"no pretrained model at {path} (train it: see agents/pretrained/README.md)")
    from agents.evaluate import run_episodes

    model = PPO.load(path, device="cpu")
    env_kwargs = {"observe_crossing": False} if variant == "naive" else {}
    assert model.observation_space.shape == ((9,) if variant == "naive" else (20,))
    res = run_episodes(model, env_kwargs, n_episodes=N_PRETRAINED_EPISODES)
    collisions = sum(r.collision for r in res)
    assert collisions < goto_collisions, (variant, collisions, goto_collisions)
