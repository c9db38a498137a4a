"""Trials of the benchmark: planning, training, evaluation, resume, and the two backends.

A *trial* is (env, variant, seed index ``k``). Its work comes in two kinds of job:

* a **training job** per distinct model (env, model variant, ``k``): PPO through
  :func:`agents.ppo.train_variant` into ``<out>/models/<env>/<model>/seed<k>/`` with the
  training seed ``TRAIN_SEED_STRIDE * k`` (env ``i`` starts from that + ``i``; all below the
  evaluation seeds). ``naive_shield`` evaluates the ``naive`` model of the same ``k``, so it
  is trained once. A finished model (``state.json`` completed at the target) is not
  touched again; an interrupted one continues from its most advanced save (``resume=True``,
  checked first with :func:`agents.ppo.check_resumable`).
* an **evaluation job** per trial: the deterministic policy on ``episodes`` held-out
  episodes, seeds ``EVAL_SEED_START + k * episodes + i``; every variant of seed ``k`` sees
  the same episodes (what makes the paired comparisons over seeds valid), and each seed
  its own, so the spread over seeds includes the episode draw. The rule-based variants are
  evaluated per seed too, on that seed's episodes (their spread is the episode draw only).
  The result goes to ``<out>/trials/<env>/<variant>/seed<k>.json`` (its ``metrics``, and
  ``reliability``: the cost's binned reliability summary over the trial's steps,
  :func:`agents.metrics.reliability_bins`); a rerun with the same settings and the same
  resolved env config (:func:`resolved_env`: every default filled in) skips it.

All training jobs run before the evaluation jobs, so two trials never train the same model
at once. ``local`` runs the jobs in this process (``workers=1``) or in a spawned process
pool; ``ray`` submits the same jobs to Ray Tune (:func:`run_ray`: ``threads`` CPUs per job,
the same records and files). Each job pins torch to ``threads`` threads (and
``OMP_NUM_THREADS``) before torch is imported.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from pathlib import Path

from ..evaluation import EVAL_SEED_START
from ..runs import plain
from ..variants import VARIANTS, shield_threshold, training_section

#: Training seed of seed index ``k``: ``TRAIN_SEED_STRIDE * k`` (runs' env seeds disjoint).
TRAIN_SEED_STRIDE = 1000


def safe_name(env_id: str) -> str:
    """A folder name for an env id (``module:Name-v0`` loses its ``:``)."""
    return env_id.replace(":", "_").replace("/", "_")


def train_seed(k: int) -> int:
    return TRAIN_SEED_STRIDE * int(k)


def eval_seed_start(k: int, episodes: int) -> int:
    return EVAL_SEED_START + int(k) * int(episodes)


def trial_path(out: Path, env_id: str, variant: str, k: int) -> Path:
    return Path(out) / "trials" / safe_name(env_id) / variant / f"seed{k}.json"


def model_run_dir(out: Path, env_id: str, model: str, k: int) -> Path:
    return Path(out) / "models" / safe_name(env_id) / model / f"seed{k}"


def pin_threads(threads: int = 1) -> None:
    """Limit BLAS/OpenMP and torch to ``threads`` threads in this process."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = str(threads)
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(int(threads))


def plan(out: Path, envs, variants, seeds: int, episodes: int, timesteps: dict,
         cfg: dict) -> tuple[list[dict], list[dict], list[dict]]:
    """The training jobs, evaluation jobs and skipped trials of a benchmark.

    ``timesteps`` maps a model variant to its training target. A learned variant trains
    with its ``ppo.yaml`` section on ``env_id``, that section's ``per_env`` settings for
    it applied (e.g. HRCrowd-v0 on the native vector env); on an env that is not one of
    hrnav's (``hrnav_env.ENVS``) it cannot be trained and is skipped (listed with the
    reason).
    """
    import hrnav_env

    from ..ppo import section_for_env

    out = Path(out)
    train_jobs: dict[tuple, dict] = {}
    eval_jobs, skipped = [], []
    for env_id in envs:
        for name in variants:
            v = VARIANTS[name]
            for k in range(seeds):
                if v.learned and env_id not in hrnav_env.ENVS:
                    skipped.append({"env_id": env_id, "variant": name, "seed": k,
                                    "reason": "agents.ppo.train_variant trains "
                                              f"{', '.join(hrnav_env.ENVS)} only"})
                    continue
                job = {"env_id": env_id, "variant": name, "seed": k, "episodes": episodes,
                       "seed_start": eval_seed_start(k, episodes),
                       "shield": shield_threshold(v, cfg),
                       "path": str(trial_path(out, env_id, name, k))}
                if v.learned:
                    model = v.model_name
                    section = section_for_env(training_section(VARIANTS[model], cfg), env_id)
                    run_dir = model_run_dir(out, env_id, model, k)
                    key = (env_id, model, k)
                    if key not in train_jobs:
                        train_jobs[key] = {
                            "env_id": env_id, "model": model, "train": v.train, "seed": k,
                            "train_seed": train_seed(k), "section": section,
                            "timesteps": int(timesteps[model]), "run_dir": str(run_dir)}
                    job.update(env_kwargs=section["env_kwargs"], train=v.train,
                               model_path=str(run_dir / v.train / "model.zip"),
                               timesteps=int(timesteps[model]), train_seed=train_seed(k))
                else:
                    from ..baselines import BASELINES

                    job.update(env_kwargs=BASELINES[v.baseline]().env_kwargs())
                eval_jobs.append(job)
    return list(train_jobs.values()), eval_jobs, skipped


def resolved_env(env_id: str, env_kwargs: dict) -> dict:
    """The env's whole config for ``env_kwargs`` (every default filled in), as JSON: what a
    trial or a model really ran on. A changed default (stop 20's ``risk.gap_prior``) then
    shows as a changed record, where the kwargs alone stay ``{}``."""
    from ..ppo import check_env_kwargs

    return json.loads(json.dumps(check_env_kwargs(env_kwargs, env_id)))


def _fingerprint(job: dict) -> dict:
    """What a finished trial's result must match to be reused: its settings, the env's
    resolved config (:func:`resolved_env`) and, for a learned variant, the SHA-256 of the
    model file it evaluated (a retrained model is evaluated again)."""
    from ..ppo import TrainingError

    keys = ("env_id", "variant", "seed", "episodes", "seed_start", "shield", "env_kwargs",
            "timesteps", "train_seed")
    out = {k: job.get(k) for k in keys}
    try:
        out["resolved_env"] = resolved_env(job["env_id"], job.get("env_kwargs") or {})
    except TrainingError:  # options the env refuses: the trial fails when it runs
        out["resolved_env"] = None
    if job.get("model_path"):
        model = Path(job["model_path"])
        out["model_sha256"] = (hashlib.sha256(model.read_bytes()).hexdigest()
                               if model.is_file() else None)
    return json.loads(json.dumps(out))


def finished(job: dict) -> dict | None:
    """The stored result of an evaluation job if it exists and matches the job's settings."""
    path = Path(job["path"])
    if not path.exists():
        return None
    try:
        rec = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(rec, dict) or rec.get("settings") != _fingerprint(job) \
            or "metrics" not in rec:
        return None
    return rec


#: The training section a model folder was (or is being) trained with, and the env's
#: resolved config under ``"resolved_env"``, written into it before training starts: a
#: resumed benchmark refuses to reuse or continue a model that ``ppo.yaml`` or the env's
#: defaults have since changed under it.
SECTION_FILE = "benchmark_section.json"


def _training_record(job: dict) -> dict:
    """What a training job's model folder records (:data:`SECTION_FILE`)."""
    section = plain(job["section"])
    return {**section, "resolved_env": resolved_env(job["env_id"],
                                                    section.get("env_kwargs") or {})}


def _recorded_section(job: dict):
    """The section recorded in the job's model folder (None: no record); TrainingError
    when the record cannot be read."""
    from ..ppo import TrainingError

    path = Path(job["run_dir"]) / job["train"] / SECTION_FILE
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise TrainingError(f"unreadable {path}: {exc}") from exc


def check_section(job: dict) -> None:
    """Record the job's training section in its model folder, or raise TrainingError when
    the folder holds a model trained with another one (folders from before the record
    existed are taken as they are)."""
    from ..ppo import TrainingError

    vdir = Path(job["run_dir"]) / job["train"]
    want = _training_record(job)
    have = _recorded_section(job)
    if have is not None:
        if have != want:
            keys = sorted(k for k in set(have) | set(want) if have.get(k) != want.get(k))
            if keys == ["resolved_env"]:
                what = ("with another env config than the env's now (its defaults changed, "
                        "or the folder was recorded before env configs were)")
            else:
                what = f"with other PPO settings than ppo.yaml's now (they differ in "\
                       f"{', '.join(keys)})"
            raise TrainingError(
                f"the model in {vdir} was trained {what}; delete that folder to retrain "
                "it, or benchmark into another --out")
        return
    vdir.mkdir(parents=True, exist_ok=True)
    (vdir / SECTION_FILE).write_text(json.dumps(want, indent=1))


def model_done(job: dict) -> bool:
    """Whether a training job's model is complete at its target already."""
    from ..ppo import TrainingError, read_state

    vdir = Path(job["run_dir"]) / job["train"]
    try:
        st = read_state(vdir)
        recorded = _recorded_section(job)
    except TrainingError:
        return False
    return bool(st and st.get("completed") and int(st["num_timesteps"]) >= job["timesteps"]
                and (vdir / "model.zip").exists()
                and (recorded is None or recorded == _training_record(job)))


def _quiet(msg: str) -> None:
    """train_variant's log inside a job: the job prints its own one-line summary."""


def run_training_job(job: dict, threads: int = 1, log: Callable[[str], None] = print) -> dict:
    """Train (or resume) one model; returns ``{"env_id", "model", "seed", "state", "wall_s"}``
    or, on failure, the same with ``"error"``."""
    pin_threads(threads)
    from ..ppo import TrainingError, check_resumable, train_variant

    t0 = time.perf_counter()
    head = {"env_id": job["env_id"], "model": job["model"], "seed": job["seed"]}
    tag = f"[{job['env_id']} {job['model']} seed {job['seed']}]"
    try:
        check_section(job)
        if model_done(job):
            return {**head, "skipped": True, "wall_s": 0.0}
        check_resumable(job["train"], job["section"], job["run_dir"])
        state = train_variant(job["train"], job["section"], timesteps=job["timesteps"],
                              run_dir=job["run_dir"], seed=job["train_seed"], resume=True,
                              progress=False, tensorboard=False, torch_threads=threads,
                              log=_quiet)
        wall = time.perf_counter() - t0
        log(f"{tag} trained to {state['num_timesteps']} steps in {wall:.0f} s")
        return {**head, "skipped": False, "wall_s": wall,
                "num_timesteps": int(state["num_timesteps"])}
    except TrainingError as exc:
        log(f"{tag} training failed: {exc}")
        return {**head, "error": str(exc), "wall_s": time.perf_counter() - t0}


def run_eval_job(job: dict, threads: int = 1, log: Callable[[str], None] = print) -> dict:
    """Evaluate one trial and write its JSON; returns the record (``"error"`` on failure)."""
    rec = finished(job)
    if rec is not None:
        return {**rec, "skipped": True}
    pin_threads(threads)
    from hrnav_env.cli import jsonable

    from ..evaluation import run_episodes
    from ..metrics import merge_reliability_bins, run_metrics

    t0 = time.perf_counter()
    head = {"env_id": job["env_id"], "variant": job["variant"], "seed": job["seed"]}
    try:
        v = VARIANTS[job["variant"]]
        if v.learned:
            from ..ppo import load_model

            policy = load_model(job["model_path"])
        else:
            from ..baselines import BASELINES

            policy = BASELINES[v.baseline]()
        res = run_episodes(policy, job["env_kwargs"], n_episodes=job["episodes"],
                           seed_start=job["seed_start"], shield=job["shield"],
                           env_id=job["env_id"], label=job["variant"])
        metrics = run_metrics([r.metrics for r in res])
        # the cost against its realised event, summed over the trial's episodes
        reliability = merge_reliability_bins(r.cost_bins for r in res)
    except Exception as exc:  # one broken trial must not stop the others: recorded
        log(f"[{job['env_id']} {job['variant']} seed {job['seed']}] evaluation failed: "
            f"{type(exc).__name__}: {exc}")
        return {**head, "error": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(limit=3)}
    rec = {**head, "metrics": metrics, "settings": _fingerprint(job),
           "eval_wall_s": time.perf_counter() - t0,
           "outcomes": {"collisions": [r.seed for r in res if r.collision]},
           "reliability": reliability}
    path = Path(job["path"])
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(jsonable(rec), indent=1))
    os.replace(tmp, path)  # a killed sweep never leaves half a result behind
    return {**json.loads(path.read_text()), "skipped": False}


def _init_worker(threads: int) -> None:
    from ..ppo import STOP_SIGNALS

    pin_threads(threads)
    # a stop signal takes the Ctrl-C path (the training saves), once (ppo.interrupt_once):
    # Ctrl-C reaches the workers from the terminal and again from run_local's forward
    for signum in STOP_SIGNALS:
        signal.signal(signum, _stop_worker)


#: Set in a pool worker by its first stop signal: the jobs already queued to it must not
#: start (the executor hands a worker its next job before the running one ends).
_STOPPING = False


def _stop_worker(signum, frame):
    from ..ppo import interrupt_once

    global _STOPPING
    _STOPPING = True
    interrupt_once()


def _in_worker(fn, job: dict, threads: int, log) -> dict:
    """``fn(job, threads, log)`` in a pool worker, unless the run is stopping."""
    if _STOPPING:
        raise KeyboardInterrupt("the run is stopping")
    return fn(job, threads, log)


def run_local(fn, jobs: list[dict], workers: int, threads: int,
              log: Callable[[str], None]) -> list[dict]:
    """Run ``fn(job, threads, log)`` for every job, in-process or in a spawned pool."""
    if not jobs:
        return []
    if workers <= 1 or len(jobs) == 1:
        return [fn(job, threads, log) for job in jobs]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context("spawn")  # no forked torch/OpenMP state in the workers
    from ..ppo import TrainingInterrupted

    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker,
                             initargs=(threads,)) as pool:
        futures = [pool.submit(_in_worker, fn, job, threads, print) for job in jobs]
        try:
            return [f.result() for f in futures]
        except (KeyboardInterrupt, TrainingInterrupted):
            # Stopping (Ctrl-C, or SIGTERM to this process only, as `kill` and schedulers
            # send it): no queued job may start, and every running one is told to save and
            # stop. Otherwise the workers outlive the run and go on writing into its folder.
            for f in futures:
                f.cancel()
            # the executor has no public handle on its processes
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                with contextlib.suppress(OSError):
                    os.kill(proc.pid, signal.SIGTERM)
            raise


def ray_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("ray") is not None \
        and importlib.util.find_spec("ray.tune") is not None


#: Seconds :func:`connect_ray` waits for a TCP connection to ``address`` before giving up;
#: ``ray.init`` itself retries an unreachable cluster for minutes.
RAY_CONNECT_TIMEOUT_S = 5.0
#: Keys of a job (see :func:`plan`) that hold paths: made absolute before a job goes to Ray,
#: whose trials run in a folder of their own (Tune's ``RAY_CHDIR_TO_TRIAL_DIR``).
PATH_KEYS = ("path", "run_dir", "model_path")


def _cluster_endpoint(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of a ``host:port`` or ``ray://host:port`` address; ``None`` for the
    addresses Ray resolves itself (``auto``, ``local``)."""
    text = address.strip()
    if text in ("auto", "local"):
        return None
    if "://" in text:
        scheme, _, text = text.partition("://")
        if scheme != "ray":
            raise ValueError(f"unsupported scheme {scheme!r}; give host:port, "
                             "ray://host:port or auto")
    host, sep, port = text.rstrip("/").rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError("expected host:port (e.g. 10.0.0.5:6379), ray://host:port or auto")
    return host.strip("[]"), int(port)


@contextlib.contextmanager
def _fd2_to(file):
    """Point file descriptor 2 (native code's stderr) at ``file`` inside the block
    (``None``: leave it alone)."""
    if file is None:
        yield
        return
    sys.stderr.flush()
    saved = os.dup(2)
    os.dup2(file.fileno(), 2)
    try:
        yield
    finally:
        sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)


def connect_ray(address: str | None = None, threads: int = 1, option: str = "address",
                threads_option: str = "threads", timeout: float = RAY_CONNECT_TIMEOUT_S) -> None:
    """Join the Ray cluster at ``address``, or start a local instance when it is ``None``.

    Raises ``ValueError`` naming ``option`` when the cluster cannot be reached (a plain TCP
    probe first, so that a wrong address fails in seconds, not after Ray's minutes of
    retries), and, naming ``threads_option``, when a local instance has fewer CPUs than
    ``threads``: a trial asks for ``threads`` CPUs and would wait forever. (A cluster that
    was joined may autoscale, so its current size is not checked.) Does nothing if Ray is
    initialised already.
    """
    import logging

    import ray

    if ray.is_initialized():
        return
    if address is not None:
        import socket

        try:
            endpoint = _cluster_endpoint(address)
        except ValueError as exc:
            raise ValueError(f"{option}: {address!r}: {exc}") from None
        if endpoint is not None:
            try:
                socket.create_connection(endpoint, timeout=timeout).close()
            except OSError as exc:
                raise ValueError(f"{option}: no Ray cluster reachable at {address} "
                                 f"({exc.strerror or exc})") from None
    with tempfile.TemporaryFile(mode="w+") as native_log:
        try:
            # Ray's C++ client logs every failed attempt to join to file descriptor 2 (a
            # line a second): held back, so that a failure is one line; replayed otherwise.
            # Only when joining: a local start spawns Ray's processes, which must not
            # inherit the temporary file.
            with _fd2_to(native_log if address is not None else None):
                ray.init(address=address, log_to_driver=False, logging_level=logging.WARNING)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            text = str(exc).strip()
            first = text.splitlines()[0] if text else type(exc).__name__
            raise ValueError(f"{option}: cannot join the Ray cluster at {address}: "
                             f"{first}") from None
        native_log.seek(0)
        sys.stderr.write(native_log.read())
    if address is None:
        cpus = ray.cluster_resources().get("CPU", 0)
        if cpus < threads:
            ray.shutdown()
            raise ValueError(f"{threads_option}: each trial asks for {threads} CPUs but the local "
                             f"Ray instance has {cpus:g}; give at most {cpus:g}")


def ray_storage(storage: str | None, option: str = "storage") -> str | None:
    """Tune's storage path: a URI (``s3://...``) as given, a local folder checked with
    :func:`hrnav_env.cli.check_output_dir` and made absolute (Tune rejects relative ones);
    ``None`` keeps Tune's default, ``~/ray_results``."""
    if storage is None or "://" in storage:
        return storage
    from hrnav_env.cli import check_output_dir

    return str(check_output_dir(Path(storage).expanduser(), option).absolute())


def _ray_trainable(config: dict, fn: Callable, threads: int) -> dict:
    """One Tune trial: runs ``fn`` on ``config["job"]`` in this worker.

    The job's log lines and the worker's thread settings travel back with the record, for
    the driver to print (Tune workers' output is not forwarded) and to check the pinning.
    """
    pin_threads(threads)
    lines: list[str] = []
    rec = fn(config["job"], threads, lines.append)
    torch = sys.modules.get("torch")
    try:
        import ray

        cpus = ray.get_runtime_context().get_assigned_resources().get("CPU")
    except Exception:  # an info field only: never fail a finished job over it
        cpus = None
    worker = {"torch_threads": torch.get_num_threads() if torch is not None else None,
              "omp_num_threads": os.environ.get("OMP_NUM_THREADS"), "cpus": cpus,
              "pid": os.getpid()}
    return {"record": json.dumps({**rec, "worker": worker}), "log": json.dumps(lines)}


def _trial_watch(log: Callable[[str], None]):
    """A Tune callback in the driver: prints each finished trial's log lines and keeps each
    trial's job by trial folder (a Tune result of a trial that failed before reporting
    carries no config; its ``path`` is what identifies it)."""
    from ray import tune

    class _TrialWatch(tune.Callback):
        def __init__(self):
            self.jobs: dict[str, dict] = {}

        def on_trial_start(self, iteration, trials, trial, **info):
            self.jobs[trial.path] = trial.config["job"]

        def on_trial_result(self, iteration, trials, trial, result, **info):
            for line in json.loads(result.get("log", "[]")):
                log(line)

        def on_trial_error(self, iteration, trials, trial, **info):
            job = trial.config.get("job", {})
            log(f"[{job.get('env_id')} {job.get('model', job.get('variant'))} seed "
                f"{job.get('seed')}] ray trial failed: see {trial.error_file}")

    return _TrialWatch()


def _job_head(job: dict | None) -> dict:
    """The identity of a job as the records of its kind carry it (``{}`` for ``None``)."""
    if job is None:
        return {}
    keys = ("env_id", "model", "seed") if "model" in job else ("env_id", "variant", "seed")
    return {k: job[k] for k in keys}


def run_ray(fn, jobs: list[dict], address: str | None, storage: str | None, threads: int,
            name: str, log: Callable[[str], None] = print) -> list[dict]:
    """Run ``fn(job, threads, log)`` for every job as a Ray Tune trial of ``threads`` CPUs.

    A grid over the job list, in the job list's order. The jobs write their results under
    the benchmark's out folder as in the local backend (their paths are made absolute; on a
    multi-node cluster the folder must be reachable from every node at the same path);
    Tune's own records go to ``storage``/``name``. Returns one record per job (``"error"``
    for a trial that raised); a Tune run stopped early (Ctrl-C, SIGUSR1) raises
    ``KeyboardInterrupt`` after Tune has stopped its trials, as the local backend does.
    """
    if not jobs:
        return []
    connect_ray(address, threads)
    from ray import tune

    jobs = [{**job, **{k: str(Path(job[k]).absolute()) for k in PATH_KEYS if k in job}}
            for job in jobs]
    watch = _trial_watch(log)
    tuner = tune.Tuner(
        tune.with_resources(tune.with_parameters(_ray_trainable, fn=fn, threads=int(threads)),
                            {"cpu": threads}),
        param_space={"job": tune.grid_search(jobs)},
        # one worker process runs trial after trial: no torch import per trial
        tune_config=tune.TuneConfig(reuse_actors=True),
        run_config=tune.RunConfig(name=name, storage_path=ray_storage(storage), verbose=0,
                                  callbacks=[watch]),
    )
    grid = tuner.fit()
    out, unfinished = [], 0
    for result in grid:
        if result.error is not None:
            out.append({**_job_head(watch.jobs.get(result.path)),
                        "error": f"ray trial failed: {result.error}"})
        elif "record" in (result.metrics or {}):
            out.append(json.loads(result.metrics["record"]))
        else:  # stopped by Tune before it reported
            unfinished += 1
    if unfinished:
        raise KeyboardInterrupt(f"{unfinished} Ray Tune trial(s) stopped before the end")
    return out


__all__ = ["PATH_KEYS", "connect_ray", "finished", "model_done", "plan",
           "ray_available", "ray_storage", "run_eval_job", "run_local", "run_ray",
           "run_training_job"]
