"""Ship one seed of a benchmark run's trained models, with what reproduces their numbers.

``python -m agents.benchmark.pretrained --run OUT --seed 0 --dest agents/pretrained/benchmark``
copies every learned variant's model of seed index ``--seed`` from a benchmark folder
(``OUT/models/<env>/<model>/seed<k>/<section>/model.zip``) to
``DEST/<env>/<variant>.zip`` and writes ``DEST/manifest.json``: per model the env id,
variant, seed index, training seed and steps, the env kwargs and shield threshold the
benchmark evaluated it with, the trial's metrics (``OUT/trials/...``, the numbers of
``results.json``) and, as a check anyone can rerun, the outcome and length of its first
``--check-episodes`` held-out episodes (re-evaluated here with the benchmark's seeds).

``naive_shield`` is not copied (it is the ``naive`` model under the shield); its manifest
entry points at ``naive.zip``.
"""

from __future__ import annotations

import argparse
import filecmp
import json
import shutil
import sys
from pathlib import Path

from hrnav_env.cli import check_output_dir, int_at_least, jsonable

from ..variants import VARIANTS
from .runner import model_run_dir, safe_name, trial_path

#: Episodes re-evaluated per model for the manifest's reproducibility check.
CHECK_EPISODES = 20


def episode_outcomes(entry: dict, model_path: Path, episodes: int) -> list[dict]:
    """The first ``episodes`` held-out episodes of a manifest entry, evaluated again:
    ``[{"seed", "outcome", "steps"}]`` with outcome ``success``/``collision``/``timeout``."""
    from ..evaluation import run_episodes
    from ..ppo import load_model

    res = run_episodes(load_model(model_path), entry["env_kwargs"], n_episodes=episodes,
                       seed_start=entry["seed_start"], shield=entry["shield"],
                       env_id=entry["env_id"], progress=False)
    return [{"seed": r.seed, "steps": r.steps,
             "outcome": "success" if r.success else "collision" if r.collision
             else "timeout"} for r in res]


def package(run: Path, seed: int, dest: Path, check_episodes: int = CHECK_EPISODES,
            log=print) -> dict:
    """Copy seed ``seed``'s models of the benchmark folder ``run`` into ``dest``; returns
    the manifest (also written to ``dest/manifest.json``)."""
    entries = []
    for trial in sorted(Path(run, "trials").glob(f"*/*/seed{seed}.json")):
        rec = json.loads(trial.read_text())
        v = VARIANTS.get(rec["variant"])
        if v is None or not v.learned:
            continue
        env_id, settings = rec["env_id"], rec["settings"]
        if trial != trial_path(run, env_id, v.name, seed):
            continue
        src = model_run_dir(run, env_id, v.model_name, seed) / v.train / "model.zip"
        if not src.is_file():
            raise FileNotFoundError(f"no model for {env_id} {v.name} seed {seed}: {src}")
        file = f"{safe_name(env_id)}/{v.model_name}.zip"
        entry = {"env_id": env_id, "variant": v.name, "model": file, "seed": seed,
                 "train_seed": settings["train_seed"], "timesteps": settings["timesteps"],
                 "env_kwargs": settings["env_kwargs"], "shield": settings["shield"],
                 "seed_start": settings["seed_start"], "episodes": settings["episodes"],
                 "metrics": rec["metrics"]}
        target = dest / file
        target.parent.mkdir(parents=True, exist_ok=True)
        # a model shipped from an earlier run is replaced: the manifest's metrics are this
        # run's (naive_shield points at the naive model copied just before)
        if not (target.exists() and filecmp.cmp(src, target, shallow=False)):
            shutil.copyfile(src, target)
        entry["check"] = episode_outcomes(entry, target, min(check_episodes,
                                                              entry["episodes"]))
        log(f"{env_id} {v.name}: {file} ({entry['timesteps']:,} steps)")
        entries.append(entry)
    if not entries:
        raise FileNotFoundError(f"no learned trial of seed {seed} under {run}/trials")
    manifest = {"source": "python -m agents.benchmark (docs/benchmark/results.json)",
                "seed": seed, "models": entries}
    (dest / "manifest.json").write_text(json.dumps(jsonable(manifest), indent=1) + "\n")
    return manifest


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m agents.benchmark.pretrained",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--run", required=True, type=Path, help="a benchmark --out folder")
    p.add_argument("--seed", type=int_at_least(0), default=0, help="seed index (default 0)")
    p.add_argument("--dest", type=Path, default=Path("agents/pretrained/benchmark"))
    p.add_argument("--check-episodes", type=int_at_least(1), default=CHECK_EPISODES)
    args = p.parse_args(argv)
    try:
        check_output_dir(args.dest, "--dest")
        package(args.run, args.seed, args.dest, args.check_episodes)
    except (ValueError, FileNotFoundError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
