"""python -m agents.benchmark: the variant registry, bad input, the --quick run and resume."""

from __future__ import annotations

import hashlib
import itertools
import json
import os
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.benchmark import __main__ as cli
from agents.benchmark import runner
from agents.benchmark.variants import VARIANTS, training_section
from agents.ppo import load_config

ROOT = Path(__file__).resolve().parents[1]


def run_cli(argv, capsys):
    code = cli.main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.mark.parametrize("argv, needle", [
    (["--variants", "naive,nope"], "nope"),
    (["--envs", "HRNoSuchEnv-v0"], "HRNoSuchEnv-v0"),
    (["--envs", "CartPole-v1"], "CartPole-v1"),
    (["--seeds", "0"], "--seeds"),
    (["--seeds", "-3"], "--seeds"),
    (["--budget", "0"], "--budget"),
    (["--budget", "nan"], "--budget"),
    (["--episodes", "0"], "--episodes"),
    (["--address", "x:1"], "--backend ray"),
])
def test_bad_input_exits_2_with_one_line(argv, needle, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        cli.main([*argv, "--out", str(tmp_path / "out")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err
    assert not (tmp_path / "out").exists()


def test_unwritable_out_exits_2(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(SystemExit) as exc:
        cli.main(["--quick", "--out", str(blocker / "sub")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--out" in err


def test_ray_backend_without_ray_exits_2(capsys, tmp_path):
    if runner.ray_available():
        pytest.skip("ray is installed")
    with pytest.raises(SystemExit) as exc:
        cli.main(["--backend", "ray", "--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "ray" in err.lower()


def test_default_envs_include_hrcrowd_only_when_registered():
    import gymnasium as gym

    assert cli.default_envs() == ["HRCrossing-v0"] + (
        ["HRCrowd-v0"] if "HRCrowd-v0" in gym.registry else [])
    if "HRCrowd-v0" in gym.registry:
        return
    gym.register(id="HRCrowd-v0", entry_point="hrnav_env.envs.hr_crossing:HRCrossingEnv")
    try:
        assert cli.default_envs() == ["HRCrossing-v0", "HRCrowd-v0"]
    finally:
        del gym.registry["HRCrowd-v0"]


def test_registry_mean_only_is_risk_aware_without_the_covariance():
    import gymnasium as gym

    cfg = load_config()
    mean_only = training_section(VARIANTS["mean_only"], cfg)
    risk_aware = training_section(VARIANTS["risk_aware"], cfg)
    assert mean_only["env_kwargs"] == {**risk_aware["env_kwargs"], "crossing_covariance": False}
    assert {k: v for k, v in mean_only.items() if k != "env_kwargs"} == \
        {k: v for k, v in risk_aware.items() if k != "env_kwargs"}
    env = gym.make("HRCrossing-v0", **mean_only["env_kwargs"])
    full = gym.make("HRCrossing-v0", **risk_aware["env_kwargs"])
    # the mean-only observation loses the 4 covariance/risk entries, keeps the mean ones
    assert env.observation_space.shape[0] == full.observation_space.shape[0] - 4
    env.close()
    full.close()
    assert VARIANTS["naive_shield"].model_name == "naive" and VARIANTS["naive_shield"].shield
    assert not VARIANTS["goto"].learned and VARIANTS["goto_shield"].baseline == "goto"


def test_plan_shares_models_and_episodes_and_skips_untrainable_envs(tmp_path):
    cfg = load_config()
    steps = {m: 4096 for m in ("naive", "risk_aware")}
    train, evals, skipped = runner.plan(tmp_path, ["HRCrossing-v0", "HRFake-v0"],
                                        ["naive", "naive_shield", "risk_aware", "ttc"], 3,
                                        7, steps, cfg)
    # naive and naive_shield share one model per seed; nothing is trained for HRFake-v0
    assert len(train) == 2 * 3
    assert {j["env_id"] for j in train} == {"HRCrossing-v0"}
    assert len({j["train_seed"] for j in train}) == 3
    assert {(s["variant"], s["env_id"]) for s in skipped} == {
        ("naive", "HRFake-v0"), ("naive_shield", "HRFake-v0"), ("risk_aware", "HRFake-v0")}
    crossing = [j for j in evals if j["env_id"] == "HRCrossing-v0"]
    # every variant of seed k sees the same episodes; different k, disjoint episodes
    for k in range(3):
        starts = {j["seed_start"] for j in crossing if j["seed"] == k}
        assert len(starts) == 1
    starts = sorted({j["seed_start"] for j in crossing})
    assert all(b - a >= 7 for a, b in itertools.pairwise(starts))
    shielded = [j for j in crossing if j["variant"] == "naive_shield"]
    naive = [j for j in crossing if j["variant"] == "naive"]
    assert [j["model_path"] for j in shielded] == [j["model_path"] for j in naive]
    assert all(j["shield"] is not None for j in shielded)


def test_quick_run_writes_results_report_plots_and_resumes(capsys, tmp_path):
    out = tmp_path / "bench"
    code, stdout, _ = run_cli(["--quick", "--out", str(out)], capsys)
    assert code == 0, stdout
    res = json.loads((out / "results.json").read_text())
    assert res["settings"]["seeds"] == 2 and res["settings"]["quick"]
    assert len(res["runs"]) == len(VARIANTS) * 2 * len(cli.default_envs())
    assert not res["skipped"]  # PPO trains on every registered hrnav env
    for run in res["runs"]:
        assert set(run) == {"env_id", "variant", "seed", "metrics"}
        m = run["metrics"]
        for key in ("success_rate", "collision_rate", "timeout_rate", "time_to_goal",
                    "cost_rate", "spl", "min_distance"):
            assert key in m
        assert m["success_rate"] + m["collision_rate"] + m["timeout_rate"] == \
            pytest.approx(1.0)
    agg = res["aggregate"]["HRCrossing-v0"]
    assert set(agg) == set(VARIANTS)
    for variant, cell in agg.items():
        for metric, c in cell.items():
            if c["iqm"] is not None:
                assert c["ci"][0] - 1e-12 <= c["iqm"] <= c["ci"][1] + 1e-12, (variant, metric)
    pair = res["paired"]["HRCrossing-v0"]["mean_only - risk_aware"]
    assert pair["metrics"]["collision_rate"]["n_seeds"] == 2
    report = (out / "report.md").read_text()
    assert "Mean-only vs covariance-aware" in report and "| goto_shield |" in report
    assert "Wall time" in report
    for png in ("learning_curves.png", "tradeoff.png"):
        assert (out / png).stat().st_size > 1000

    # the rule-based trial's metrics are reproduced by the evaluator on that seed's episodes
    from agents.baselines import TTCYield
    from agents.evaluate import run_episodes
    from agents.metrics import run_metrics

    run = next(r for r in res["runs"] if r["variant"] == "ttc" and r["seed"] == 1)
    pol = TTCYield()
    direct = run_metrics([r.metrics for r in run_episodes(
        pol, pol.env_kwargs(), n_episodes=10,
        seed_start=runner.eval_seed_start(1, 10))])
    for key in ("success_rate", "collision_rate", "cost_rate", "min_distance"):
        assert run["metrics"][key] == pytest.approx(direct[key])

    # rerun: every trial and model is reused, nothing is rewritten
    trial_files = sorted((out / "trials").rglob("*.json"))
    stamps = [os.stat(p).st_mtime_ns for p in trial_files]
    model_stamp = os.stat(out / "models/HRCrossing-v0/naive/seed0/naive/model.zip").st_mtime_ns
    code, stdout, _ = run_cli(["--quick", "--out", str(out), "--no-plots"], capsys)
    assert code == 0
    assert f"{len(VARIANTS) * 2 * len(cli.default_envs())} done already" in stdout
    assert [os.stat(p).st_mtime_ns for p in trial_files] == stamps
    assert os.stat(out / "models/HRCrossing-v0/naive/seed0/naive/model.zip").st_mtime_ns \
        == model_stamp
    again = json.loads((out / "results.json").read_text())
    assert again["runs"] == res["runs"]


def test_interrupted_training_continues_from_its_save(capsys, tmp_path):
    from agents.ppo import read_state, train_variant

    out = tmp_path / "bench"
    run_dir = runner.model_run_dir(out, "HRCrossing-v0", "naive", 0)
    # a first session that stopped at 2048 of the steps (as a killed sweep leaves it)
    train_variant("naive", load_config(), timesteps=2048, run_dir=run_dir,
                  seed=runner.train_seed(0), progress=False, tensorboard=False,
                  log=lambda m: None)
    code, _, _ = run_cli(["--quick", "--variants", "naive", "--seeds", "1", "--episodes", "3",
                          "--no-plots", "--out", str(out)], capsys)
    assert code == 0
    state = read_state(run_dir / "naive")
    assert state["completed"] and state["num_timesteps"] >= 4096
    assert [s["start_timesteps"] for s in state["sessions"]] == [0, 2048]


def test_failed_trial_is_reported_and_exit_1(capsys, tmp_path, monkeypatch):
    # a rule-based variant whose env options the env refuses: recorded as failed, exit 1
    from agents.benchmark import runner as r

    real_plan = r.plan

    def broken_plan(*a, **kw):
        train, evals, skipped = real_plan(*a, **kw)
        for j in evals:
            j["env_kwargs"] = {"no_such_option": 1}
        return train, evals, skipped

    monkeypatch.setattr(r, "plan", broken_plan)
    code, _, err = run_cli(["--envs", "HRCrossing-v0", "--variants", "goto", "--seeds", "1",
                            "--episodes", "2",
                            "--no-plots", "--out", str(tmp_path / "o")], capsys)
    assert code == 1 and "failed" in err
    res = json.loads((tmp_path / "o/results.json").read_text())
    assert res["runs"] == [] and len(res["failed"]) == 1
    assert "failed" in (tmp_path / "o/report.md").read_text().lower()
    assert np.isfinite(res["settings"]["wall_time_s"])


def test_resume_refuses_a_model_trained_with_other_settings_and_reevaluates_a_new_model(
        capsys, tmp_path):
    import shutil

    out = tmp_path / "bench"
    argv = ["--quick", "--variants", "naive", "--seeds", "1", "--episodes", "3", "--no-plots",
            "--out", str(out)]
    code, _, _ = run_cli(argv, capsys)
    assert code == 0
    vdir = runner.model_run_dir(out, "HRCrossing-v0", "naive", 0) / "naive"
    trial = runner.trial_path(out, "HRCrossing-v0", "naive", 0)
    rec = json.loads(trial.read_text())
    model = vdir / "model.zip"
    assert rec["settings"]["model_sha256"] == hashlib.sha256(model.read_bytes()).hexdigest()

    # another model under the same name (retrained elsewhere): its trial is evaluated again
    other = ROOT / "agents" / "pretrained" / "benchmark" / "HRCrossing-v0" / "naive.zip"
    shutil.copyfile(other, model)
    code, stdout, _ = run_cli(argv, capsys)
    assert code == 0 and "2 trials (1 done already)" in stdout, stdout  # the crowd one kept
    again = json.loads(trial.read_text())
    assert again["settings"]["model_sha256"] == hashlib.sha256(other.read_bytes()).hexdigest()

    # ppo.yaml changed since the model was trained: refused with the folder named, exit 1
    original = (vdir / runner.SECTION_FILE).read_text()
    section = json.loads(original)
    section["learning_rate"] = 0.123
    (vdir / runner.SECTION_FILE).write_text(json.dumps(section))
    code, stdout, err = run_cli(argv, capsys)
    assert code == 1
    assert "other PPO settings" in stdout + err and "learning_rate" in stdout + err

    # the same ppo.yaml, but the env's defaults changed since the model was trained (as
    # risk.gap_prior did at stop 20): refused too, naming the env config
    section = json.loads(original)
    section["resolved_env"]["risk"]["gap_prior"] = False
    (vdir / runner.SECTION_FILE).write_text(json.dumps(section))
    code, stdout, err = run_cli(argv, capsys)
    assert code == 1 and "another env config" in stdout + err, stdout + err


def test_a_trial_evaluated_on_another_env_config_is_evaluated_again(capsys, tmp_path):
    out = tmp_path / "bench"
    argv = ["--envs", "HRCrossing-v0", "--variants", "goto", "--seeds", "1", "--episodes",
            "2", "--no-plots", "--out", str(out)]
    assert run_cli(argv, capsys)[0] == 0
    trial = runner.trial_path(out, "HRCrossing-v0", "goto", 0)
    rec = json.loads(trial.read_text())
    assert rec["settings"]["resolved_env"]["risk"]["gap_prior"] is True
    code, stdout, _ = run_cli(argv, capsys)
    assert code == 0 and "1 done already" in stdout, stdout
    # a trial recorded under other env defaults (here: the flat prior) is not reused
    rec["settings"]["resolved_env"]["risk"]["gap_prior"] = False
    trial.write_text(json.dumps(rec))
    code, stdout, _ = run_cli(argv, capsys)
    assert code == 0 and "0 done already" in stdout, stdout
    assert json.loads(trial.read_text())["settings"]["resolved_env"]["risk"]["gap_prior"]


def _children(pid: int) -> list[int]:
    """Direct child processes of ``pid`` (Linux /proc)."""
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        with open(task / "children") as fh:
            out += [int(c) for c in fh.read().split()]
    return out


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux /proc")
def test_sigterm_saves_the_models_in_training_and_leaves_no_worker_behind(tmp_path):
    # `kill PID` sends SIGTERM to the main process only: its pool's workers must save and
    # stop with it, not go on training into the folder (found when a restarted run's
    # output was being written by the killed run's orphaned workers)
    import signal
    import subprocess
    import sys
    import threading
    import time

    out = tmp_path / "bench"
    proc = subprocess.Popen(
        [sys.executable, "-m", "agents.benchmark", "--envs", "HRCrossing-v0", "--variants",
         "naive,risk_aware", "--seeds", "2", "--workers", "2", "--budget", "1",
         "--episodes", "2", "--no-plots", "--out", str(out)],
        cwd=ROOT, env={**os.environ, "PYTHONUNBUFFERED": "1", "SDL_VIDEODRIVER": "dummy"},
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []

    def reader():
        for line in proc.stdout:
            lines.append(line)

    def training() -> list[Path]:  # a model's monitor file appears with its first episodes
        return list(out.glob("models/HRCrossing-v0/*/seed*/*/session0.monitor.csv"))

    t = threading.Thread(target=reader, daemon=True)
    t.start()
    try:
        deadline = time.monotonic() + 180
        while len(training()) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.5)
        assert len(training()) == 2, "two models never started training: " + "".join(lines)
        time.sleep(2.0)
        workers = _children(proc.pid)
        assert len(workers) >= 2, workers
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=180)
        deadline = time.monotonic() + 30
        while any(Path(f"/proc/{w}").exists() for w in workers) \
                and time.monotonic() < deadline:
            time.sleep(0.5)
        alive = [w for w in workers if Path(f"/proc/{w}").exists()]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    t.join(timeout=10)
    err = proc.stderr.read()
    assert rc == 143, "".join(lines) + err
    assert "interrupted" in err
    assert not alive, f"workers {alive} outlived the run"
    assert len(training()) == 2  # the queued models never started
    states = sorted(out.glob("models/HRCrossing-v0/*/seed*/*/state.json"))
    assert len(states) == 2, states
    for path in states:
        st = json.loads(path.read_text())
        assert st["completed"] is False and 0 < st["num_timesteps"] < st["target_timesteps"]
