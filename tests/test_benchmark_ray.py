"""python -m agents.benchmark --backend ray: the same trials as the local backend, on Ray Tune.

Skipped when Ray is not installed (CI): ``pip install -e '.[ray]'`` to run them. The cases:
equality with the local backend on a tiny benchmark (relative ``--out``, as the default
``runs/benchmark`` is), resume, each trial's CPU / thread pinning, an interrupted Tune run,
a failing trial, and the CLI's one-line errors for a bad ``--address`` / ``--storage``.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

import pytest

pytest.importorskip("stable_baselines3")
ray = pytest.importorskip("ray")

from agents.benchmark import __main__ as cli  # noqa: E402
from agents.benchmark import run_benchmark, runner  # noqa: E402
from agents.ppo import load_config  # noqa: E402

# the helper trial functions below are defined here, so Ray must ship them by value
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])

#: The smallest benchmark with both kinds of trial: one learned variant (4096 PPO steps) and
#: one rule-based one, one seed, a few episodes.
TINY = dict(envs=["HRCrossing-v0"], variants=["naive", "ttc"], seeds=1, episodes=3,
            quick=True, n_boot=100, plots=False)


@pytest.fixture
def no_ray():
    """The CLI checks run before Ray starts: make sure no instance is left from a test."""
    ray.shutdown()
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def local_ray():
    runner.connect_ray(None, threads=1)
    yield
    ray.shutdown()


def cli_error(argv, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        cli.main([*argv, "--quick", "--backend", "ray", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2
    assert len(err.splitlines()) == 1, err
    assert not (tmp_path / "out").exists()
    return err


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("address", ["127.0.0.1:{port}", "ray://127.0.0.1:{port}",
                                     "no-port", "127.0.0.1:http", "http://127.0.0.1:{port}"])
def test_bad_address_exits_2_with_one_line(address, capsys, tmp_path, no_ray):
    address = address.format(port=free_port())
    t0 = time.perf_counter()
    err = cli_error(["--address", address], capsys, tmp_path)
    assert "--address" in err and address in err
    assert time.perf_counter() - t0 < 30  # not Ray's minutes of retries
    assert not ray.is_initialized()


def test_bad_storage_exits_2_with_one_line(capsys, tmp_path, no_ray):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for storage in (blocker, blocker / "sub"):
        err = cli_error(["--storage", str(storage)], capsys, tmp_path)
        assert "--storage" in err and str(storage) in err
    assert not ray.is_initialized()  # checked before Ray starts


def test_threads_above_local_cpus_exits_2(capsys, tmp_path, no_ray):
    err = cli_error(["--threads", "64"], capsys, tmp_path)
    assert "--threads" in err and "64" in err


def test_storage_helper_keeps_uris_and_absolutises_folders(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert runner.ray_storage(None) is None
    assert runner.ray_storage("s3://bucket/prefix") == "s3://bucket/prefix"
    assert runner.ray_storage("tune/runs") == str(tmp_path / "tune" / "runs")
    assert not (tmp_path / "tune").exists()  # checked, not created


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory, local_ray):
    """The tiny benchmark, local and on Ray, from a cwd of its own with relative outs."""
    root = tmp_path_factory.mktemp("tiny")
    cwd = os.getcwd()
    os.chdir(root)
    try:
        local = run_benchmark("local_out", **TINY, log=lambda msg: None)
        on_ray = run_benchmark("ray_out", **TINY, backend="ray", storage="tune/store",
                               log=lambda msg: None)
    finally:
        os.chdir(cwd)
    return {"root": root, "local": local, "ray": on_ray}


def test_ray_backend_gives_the_local_results(tiny_runs):
    local, on_ray, root = tiny_runs["local"], tiny_runs["ray"], tiny_runs["root"]
    assert not local["failed"] and not on_ray["failed"]
    key = lambda r: (r["env_id"], r["variant"], r["seed"])  # noqa: E731
    assert sorted(map(key, on_ray["runs"])) == sorted(map(key, local["runs"]))
    assert len(on_ray["runs"]) == 2
    by_key = {key(r): r["metrics"] for r in local["runs"]}
    for r in on_ray["runs"]:
        assert r["metrics"] == by_key[key(r)], key(r)  # fixed seeds: the same numbers
    assert on_ray["aggregate"] == local["aggregate"]
    # the files went to --out relative to the driver's cwd, not into Tune's trial folders
    for r in on_ray["runs"]:
        assert runner.trial_path(root / "ray_out", *key(r)).exists()
    assert (runner.model_run_dir(root / "ray_out", "HRCrossing-v0", "naive", 0)
            / "naive" / "model.zip").exists()
    # --storage: created, and Tune's experiments are in it
    assert {p.name for p in (root / "tune" / "store").iterdir()} \
        >= {"hrnav-benchmark-train", "hrnav-benchmark-eval"}


def test_ray_rerun_redoes_nothing(tiny_runs):
    root = tiny_runs["root"]
    files = sorted((root / "ray_out" / "trials").rglob("*.json")) \
        + sorted((root / "ray_out" / "models").rglob("state.json"))
    before = {p: p.stat().st_mtime_ns for p in files}
    lines: list[str] = []
    cwd = os.getcwd()
    os.chdir(root)
    try:
        again = run_benchmark("ray_out", **TINY, backend="ray", storage="tune/store",
                              log=lines.append)
    finally:
        os.chdir(cwd)
    assert any("(2 done already)" in line and "(1 done)" in line for line in lines), lines
    assert {p: p.stat().st_mtime_ns for p in files} == before
    assert again["runs"] == tiny_runs["ray"]["runs"]


def test_each_ray_trial_gets_one_cpu_and_one_torch_thread(tiny_runs, tmp_path):
    """A learned trial's evaluation (it loads the torch policy) re-run on Ray: the worker
    reports what it ran with."""
    root = tiny_runs["root"]
    _, jobs, _ = runner.plan(root / "ray_out", ["HRCrossing-v0"], ["naive"], 1, 2,
                             {"naive": 4096}, load_config())
    job = {**jobs[0], "path": str(tmp_path / "fresh.json")}  # not finished: really runs
    (rec,) = runner.run_ray(runner.run_eval_job, [job], None, str(tmp_path / "tune"),
                            threads=1, name="pin", log=lambda msg: None)
    assert "error" not in rec and not rec["skipped"]
    assert rec["worker"]["torch_threads"] == 1
    assert rec["worker"]["omp_num_threads"] == "1"
    assert rec["worker"]["cpus"] == 1
    assert rec["worker"]["pid"] != os.getpid()


def _slow_job(job, threads, log):
    time.sleep(60)
    return {"env_id": job["env_id"], "variant": job["variant"], "seed": job["seed"]}


def _half_broken_job(job, threads, log):
    if job["seed"] == 3:
        raise RuntimeError("broken on purpose")
    log(f"job {job['seed']} says hello")
    return {"env_id": job["env_id"], "variant": job["variant"], "seed": job["seed"]}


def _job(k: int) -> dict:
    return {"env_id": "HRCrossing-v0", "variant": "ttc", "seed": k}


def test_interrupted_ray_run_raises_keyboard_interrupt(local_ray, tmp_path):
    """Tune stops on SIGINT/SIGUSR1 and returns; the benchmark must not go on as if the
    unfinished trials were done (the CLI turns this into exit 130, 'rerun to resume')."""
    before = signal.getsignal(signal.SIGUSR1)
    done = threading.Event()

    def stop_once_tune_listens():
        # SIGUSR1 without Tune's handler would end pytest: wait for this run's handler
        while not done.is_set() and signal.getsignal(signal.SIGUSR1) is before:
            time.sleep(0.1)
        if not done.wait(3.0):  # the trials are running by then
            os.kill(os.getpid(), signal.SIGUSR1)

    stopper = threading.Thread(target=stop_once_tune_listens, daemon=True)
    stopper.start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(KeyboardInterrupt):
            runner.run_ray(_slow_job, [_job(0), _job(1)], None, str(tmp_path), threads=1,
                           name="stop", log=lambda msg: None)
    finally:
        done.set()
        stopper.join()
    assert time.perf_counter() - t0 < 45  # stopped, not run to the end


def test_failed_ray_trial_keeps_its_identity_and_logs_reach_the_driver(local_ray, tmp_path):
    lines: list[str] = []
    recs = runner.run_ray(_half_broken_job, [_job(0), _job(3)], None, str(tmp_path),
                          threads=1, name="broken", log=lines.append)
    assert sorted(r["seed"] for r in recs) == [0, 3]
    (bad,) = [r for r in recs if "error" in r]
    assert (bad["env_id"], bad["variant"], bad["seed"]) == ("HRCrossing-v0", "ttc", 3)
    assert "broken on purpose" in bad["error"]
    # Tune does not forward the workers' output: the job's own lines come via the callback
    assert "job 0 says hello" in lines
    assert sum("ray trial failed" in line and "seed 3" in line for line in lines) == 1
