"""Smoke test of the speed benchmarks: each script's quick mode runs and prints its table."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"

#: script -> (extra module it needs, a line fragment of its result table)
SCRIPTS = {
    "bench_core.py": ("filterpy", "median/call"),
    "bench_env.py": (None, "step / CartPole"),
    "bench_world.py": (None, "World.step (ou_walker"),
    "bench_batch_world.py": (None, "/ CartPoleVec"),
    "bench_vector_env.py": ("gymnasium", "/ CartPoleVec"),
    "bench_crowd.py": ("gymnasium", "x K=1"),
}


@pytest.mark.parametrize("script", sorted(SCRIPTS))
def test_benchmark_quick_mode_runs(script):
    needs, header = SCRIPTS[script]
    if needs is not None:
        pytest.importorskip(needs)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    res = subprocess.run([sys.executable, str(BENCH / script), "--quick"], cwd=BENCH.parent,
                         env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    assert header in res.stdout, res.stdout
    rows = [line for line in res.stdout.splitlines() if "us" in line or "x" in line]
    assert len(rows) >= 5, res.stdout


def test_makefile_bench_runs_every_script():
    makefile = (BENCH.parent / "Makefile").read_text()
    bench = makefile.split("\nbench:", 1)[1].split("\n\n", 1)[0]
    for script in SCRIPTS:
        assert f"benchmarks/{script}" in bench, script
