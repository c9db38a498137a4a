"""Command-line hardening (issue 12): unusable output folders, list-valued options, SIGTERM
saving, resume without a save, and ``--env`` values that contradict a variant."""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from hrnav_env.cli import check_output_dir, choice_list, float_list

REPO = Path(__file__).resolve().parents[1]
TRAIN = REPO / "train.py"


def load_train():
    spec = importlib.util.spec_from_file_location("train_script", TRAIN)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run_train(*args, timeout=180) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.run([sys.executable, str(TRAIN), *map(str, args)], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=timeout)


def stderr_lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.strip()]


# --------------------------------------------------------------------------------------
# defect 8: unusable output folders
# --------------------------------------------------------------------------------------


def _unusable(kind: str, tmp_path: Path) -> Path:
    """A path that cannot serve as an output folder, of the given kind."""
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder\n")
    if kind == "regular file":
        return blocker
    if kind == "under a regular file":
        return blocker / "run"
    if kind == "under /proc":
        if not Path("/proc/self").exists():
            pytest.skip("no /proc on this system")
        return Path("/proc/hrnav-no-such-folder/run")
    raise AssertionError(kind)


UNUSABLE = ["regular file", "under a regular file", "under /proc"]


@pytest.mark.parametrize("kind", UNUSABLE)
def test_check_output_dir_refuses_and_leaves_no_trace(tmp_path, kind):
    path = _unusable(kind, tmp_path)
    before = sorted(tmp_path.rglob("*"))
    with pytest.raises(ValueError, match="--out"):
        check_output_dir(path, "--out")
    assert sorted(tmp_path.rglob("*")) == before
    assert (tmp_path / "a_file").read_text() == "not a folder\n"


def test_check_output_dir_accepts_new_and_existing_folders_without_creating(tmp_path):
    new = tmp_path / "x" / "y" / "run"
    assert check_output_dir(new, "--out") == new
    assert not (tmp_path / "x").exists()  # the probe removed what it created
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "keep.txt").write_text("k")
    assert check_output_dir(tmp_path / "old", "--out") == tmp_path / "old"
    assert [p.name for p in (tmp_path / "old").iterdir()] == ["keep.txt"]


@pytest.mark.parametrize("kind", UNUSABLE)
def test_train_refuses_an_unusable_run_dir_before_training(tmp_path, kind):
    path = _unusable(kind, tmp_path)
    res = run_train("--variant", "naive", "--timesteps", "512", "--n-envs", "1",
                    "--eval-episodes", "0", "--no-progress", "--run-dir", path)
    assert res.returncode == 2, res.stdout + res.stderr
    lines = stderr_lines(res.stderr)
    assert len(lines) == 1 and "--run-dir" in lines[0], res.stderr
    assert "training started" not in res.stdout
    assert (tmp_path / "a_file").read_text() == "not a folder\n"


def test_train_eval_only_refuses_an_unusable_run_dir(tmp_path):
    models = tmp_path / "models"
    models.mkdir()
    res = run_train("--eval-only", "--models", models, "--eval-episodes", "1",
                    "--no-progress", "--run-dir", _unusable("under a regular file", tmp_path))
    assert res.returncode == 2, res.stdout + res.stderr
    lines = stderr_lines(res.stderr)
    assert len(lines) == 1 and "--run-dir" in lines[0], res.stderr


@pytest.mark.parametrize("kind", UNUSABLE)
@pytest.mark.parametrize("sweep", [False, True])
def test_evaluate_refuses_an_unusable_out_before_any_episode(tmp_path, kind, sweep, capsys,
                                                             monkeypatch):
    import agents.evaluate as ev
    from agents.evaluation import report, sweeps

    def no_episodes(*args, **kwargs):
        raise AssertionError("an episode ran before --out was checked")

    for module in (report, sweeps):  # where the evaluations look the function up
        monkeypatch.setattr(module, "run_episodes", no_episodes)
    path = _unusable(kind, tmp_path)
    with pytest.raises(SystemExit) as exc:
        ev.main(["--policies", "goto", "--episodes", "1", "--out", str(path),
                 *(["--sweep"] if sweep else [])])
    assert exc.value.code == 2
    lines = stderr_lines(capsys.readouterr().err)
    assert len(lines) == 1 and "--out" in lines[0], lines


# --------------------------------------------------------------------------------------
# defect 9: list-valued options
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("argv, words", [
    (["--heading-stds", "abc"], ["--heading-stds", "abc"]),
    (["--heading-stds", "-0.1"], ["--heading-stds", "heading_std", "[0, "]),
    (["--heading-stds", "0.1,nan"], ["--heading-stds", "finite"]),
    (["--heading-stds", ","], ["--heading-stds", "at least one"]),
    (["--uncertainties", "julier"], ["--uncertainties", "julier", "sigma_point"]),
    (["--uncertainties", "sigma_point,"], None),  # a trailing comma is fine
    (["--policies", "goto,bogus"], ["--policies", "bogus", "ttc"]),
    (["--policies", ""], ["--policies", "at least one"]),
])
def test_evaluate_list_options_are_checked_by_argparse(argv, words, capsys, monkeypatch,
                                                       tmp_path):
    import agents.evaluate as ev
    from agents.evaluation import cli

    calls = []
    monkeypatch.setattr(cli, "sweep", lambda *a, **k: calls.append((a, k)) or {
        "markdown": "", "files": {}})
    base = ["--sweep", "--episodes", "1", "--out", str(tmp_path / "out")]
    if "--policies" not in argv:
        base += ["--policies", "goto"]
    if words is None:
        assert ev.main([*base, *argv]) == 0
        assert calls[0][0][2] == ["sigma_point"]
        return
    with pytest.raises(SystemExit) as exc:
        ev.main([*base, *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    for word in words:
        assert word in err, err
    assert calls == []


def test_list_types_parse_valid_values():
    hs = float_list()("0.02, 0.05,0.1")
    assert hs == [0.02, 0.05, 0.1]
    assert choice_list(("a", "b"))("b,a") == ["b", "a"]
    with pytest.raises(argparse.ArgumentTypeError, match="inf"):
        float_list()("inf")


def test_evaluate_sweep_heading_stds_follow_the_env_config_rule():
    """--heading-stds accepts exactly what the env config accepts for heading_std."""
    from agents.evaluate import heading_std_list
    from hrnav_env import HRCrossingConfig

    for text in ("0", "0.3", "2.5", "1e300", "-1e-9", "-3"):
        try:
            HRCrossingConfig.from_kwargs(None, heading_std=float(text))
            config_ok = True
        except ValueError:
            config_ok = False
        try:
            heading_std_list(text)
            cli_ok = True
        except argparse.ArgumentTypeError:
            cli_ok = False
        assert cli_ok == config_ok, text


# --------------------------------------------------------------------------------------
# defect 1 (CLI side): --env values
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("text, value", [
    ("observe_crossing=true", True),
    ("observe_crossing=TRUE", True),
    ("observe_crossing=tRuE", True),
    ("observe_crossing=False", False),
    ("observe_crossing=maybe", "maybe"),
    ("observe_crossing=yes", "yes"),     # YAML 1.1 would read yes/no/on/off as booleans
    ("observe_crossing=no", "no"),
    ("observe_crossing=On", "On"),
    ("observe_crossing=off", "off"),
    ("heading_std=0.2", 0.2),
    ("pedestrian.speed_range=[1, 1.5]", (1, 1.5)),
    ("observation={observe_crossing: yes, crossing_covariance: FALSE}",
     {"observe_crossing": "yes", "crossing_covariance": False}),
])
def test_env_override_reads_only_true_false_as_booleans(text, value):
    train = load_train()
    key, parsed = train._env_override(text)
    assert key == text.split("=", 1)[0]
    assert parsed == value and type(parsed) is type(value)


@pytest.mark.parametrize("variant", ["naive", "risk_aware"])
def test_non_bool_observation_flag_is_refused_before_the_run_folder(tmp_path, variant):
    from hrnav_env import HRCrossingConfig

    if variant == "risk_aware":  # no variant rule applies: the env config must refuse it
        try:
            HRCrossingConfig.from_kwargs(None, observe_crossing="maybe")
        except ValueError:
            pass
        else:
            pytest.skip("the env config does not yet reject non-bool flags (issue 12, "
                        "defect 1, another branch)")
    run_dir = tmp_path / "run"
    res = run_train("--variant", variant, "--env", "observe_crossing=maybe", "--run-dir",
                    run_dir, "--no-progress")
    assert res.returncode == 2, res.stdout + res.stderr
    assert "observe_crossing" in res.stderr
    assert not run_dir.exists()


@pytest.mark.parametrize("override", [{"observe_crossing": True},
                                      {"observation.observe_crossing": True},
                                      {"observation": {"observe_crossing": True}}])
def test_override_contradicting_a_variant_is_refused(override):
    train = load_train()
    with pytest.raises(ValueError, match=r"naive.*observe_crossing"):
        train.variant_env_kwargs("naive", {"observe_crossing": False}, override)


def test_override_agreeing_with_a_variant_is_merged():
    train = load_train()
    out = train.variant_env_kwargs("naive", {"observe_crossing": False},
                                   {"observe_crossing": False, "heading_std": 0.3})
    assert out == {"observe_crossing": False, "heading_std": 0.3}
    assert train.variant_env_kwargs("risk_aware", {}, {"observe_crossing": False}) == {
        "observe_crossing": False}


def test_train_refuses_naive_with_full_observation(tmp_path):
    run_dir = tmp_path / "run"
    res = run_train("--variant", "naive", "--env", "observe_crossing=true", "--run-dir",
                    run_dir, "--no-progress")
    assert res.returncode == 2, res.stdout + res.stderr
    assert "observe_crossing" in res.stderr and "naive" in res.stderr
    assert not run_dir.exists()


# --------------------------------------------------------------------------------------
# defect 12: SIGTERM saves; --resume needs something to resume
# --------------------------------------------------------------------------------------


def _train_until_started(args: list, timeout: float = 180, new_session: bool = False):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, str(TRAIN), *map(str, args)], cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=new_session)
    lines: list[str] = []
    started = threading.Event()

    def reader():
        for line in proc.stdout:
            lines.append(line)
            if "training started" in line:
                started.set()

    t = threading.Thread(target=reader, daemon=True)
    t.start()
    ok = started.wait(timeout)
    return proc, lines, ok, t


@pytest.fixture(scope="module")
def sigterm_run(tmp_path_factory):
    """A naive run stopped by SIGTERM after it has trained at least one rollout."""
    run_dir = tmp_path_factory.mktemp("sigterm") / "run"
    proc, lines, ok, t = _train_until_started(
        ["--variant", "naive", "--timesteps", "2000000", "--n-envs", "2",
         "--eval-episodes", "0", "--no-progress", "--no-tensorboard", "--run-dir", run_dir])
    try:
        assert ok, "no 'training started' line: " + "".join(lines)
        time.sleep(2.0)  # a few env steps in (the save records num_timesteps > 0)
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    t.join(timeout=10)
    return run_dir, rc, "".join(lines), proc.stderr.read()


def test_sigterm_saves_model_and_state(sigterm_run):
    from stable_baselines3 import PPO

    run_dir, rc, out, err = sigterm_run
    assert rc == 143, out + err
    assert "Traceback" not in err, err
    assert "--resume" in err
    state = json.loads((run_dir / "naive" / "state.json").read_text())
    assert state["completed"] is False
    assert 0 < state["num_timesteps"] < 2_000_000
    model = PPO.load(run_dir / "naive" / "model.zip", device="cpu")
    assert model.num_timesteps == state["num_timesteps"]


def test_resume_after_sigterm_continues_from_the_saved_steps(sigterm_run, tmp_path):
    import shutil

    run_dir = tmp_path / "run"
    shutil.copytree(sigterm_run[0], run_dir)
    saved = json.loads((run_dir / "naive" / "state.json").read_text())["num_timesteps"]
    res = run_train("--resume", "--run-dir", run_dir, "--timesteps", saved + 512,
                    "--eval-episodes", "0", "--no-progress", "--no-tensorboard")
    assert res.returncode == 0, res.stdout + res.stderr
    assert f"at {saved} timesteps" in res.stdout
    state = json.loads((run_dir / "naive" / "state.json").read_text())
    assert [s["start_timesteps"] for s in state["sessions"]] == [0, saved]
    assert state["completed"] and state["num_timesteps"] >= saved + 512


def test_resume_with_nothing_saved_is_refused(sigterm_run, tmp_path):
    import shutil

    run_dir = tmp_path / "run"
    shutil.copytree(sigterm_run[0], run_dir)
    for name in ("model.zip", "state.json"):
        (run_dir / "naive" / name).unlink()
    shutil.rmtree(run_dir / "naive" / "checkpoints", ignore_errors=True)
    before = sorted(p.relative_to(run_dir) for p in run_dir.rglob("*"))
    res = run_train("--resume", "--run-dir", run_dir, "--eval-episodes", "0", "--no-progress")
    assert res.returncode == 2, res.stdout + res.stderr
    assert "nothing to resume" in res.stderr and "naive" in res.stderr
    assert "training started" not in res.stdout
    assert sorted(p.relative_to(run_dir) for p in run_dir.rglob("*")) == before


# --------------------------------------------------------------------------------------
# other numeric options: a range, checked by argparse
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("value", ["0", "2147483648", "many"])
def test_torch_threads_out_of_range_is_refused_by_argparse(value, capsys):
    train = load_train()
    with pytest.raises(SystemExit) as exc:
        train.build_parser().parse_args(["--torch-threads", value])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--torch-threads" in err
    assert (f"[1, {train.MAX_TORCH_THREADS}]" if value != "many" else "integer") in err


def test_subprocess_envs_close_after_an_interrupt_between_replies():
    """An interrupt inside SubprocVecEnv.step_wait after the first worker's reply was read
    must not leave the save path waiting forever for a second reply from that worker."""
    import numpy as np

    from agents.ppo import build_vec_env, close_after_interrupt, find_timed

    env = build_vec_env({"vec_env": "subproc", "env_kwargs": {}}, n_envs=2, seed=0)
    sub = find_timed(env).venv
    processes = list(sub.processes)
    try:
        env.reset()
        sub.step_async(np.zeros((2, 2), dtype=np.float32))
        sub.remotes[0].recv()  # as if KeyboardInterrupt hit before remotes[1].recv()
        closer = threading.Thread(target=close_after_interrupt, args=(env, 10.0),
                                  daemon=True)
        closer.start()
        closer.join(60)
        assert not closer.is_alive(), "closing the envs hung"
        assert not any(p.is_alive() for p in processes)
    finally:
        for p in processes:
            if p.is_alive():
                p.kill()


def test_sigterm_to_the_process_group_saves_a_sharded_run_and_ends_its_workers(tmp_path):
    """env_workers: 2 (the native env split over a worker process): a SIGTERM sent to the
    whole process group, as a scheduler sends it, still saves the model, and no worker (nor
    the forkserver) outlives the run."""
    import yaml

    from agents.ppo import DEFAULT_CONFIG

    cfg = yaml.safe_load(DEFAULT_CONFIG.read_text())
    cfg["naive"].update({"vec_env": "native", "env_workers": 2, "n_envs": 4, "n_steps": 64,
                         "batch_size": 64})
    config = tmp_path / "ppo.yaml"
    config.write_text(yaml.safe_dump(cfg))
    run_dir = tmp_path / "run"
    proc, lines, ok, t = _train_until_started(
        ["--config", config, "--variant", "naive", "--timesteps", "2000000",
         "--eval-episodes", "0", "--no-progress", "--no-tensorboard", "--run-dir", run_dir],
        new_session=True)
    try:
        assert ok, "no 'training started' line: " + "".join(lines)
        time.sleep(3.0)
        os.killpg(proc.pid, signal.SIGTERM)  # the main process and its worker alike
        rc = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    t.join(timeout=10)
    err = proc.stderr.read()
    assert rc == 143, "".join(lines) + err
    assert "Traceback" not in err, err
    state = json.loads((run_dir / "naive" / "state.json").read_text())
    assert state["completed"] is False and 0 < state["num_timesteps"] < 2_000_000
    assert (run_dir / "naive" / "model.zip").exists()
    import shutil

    if shutil.which("pgrep") is None:
        return  # nothing to list the session's processes with
    deadline = time.time() + 15
    left = None
    while time.time() < deadline:
        left = subprocess.run(["pgrep", "-s", str(proc.pid)], capture_output=True, text=True)
        if not left.stdout.strip():
            break
        time.sleep(0.5)
    assert not left.stdout.strip(), f"processes left in the run's session: {left.stdout}"
