"""Layering: the math core needs numpy only; importing hrnav_env stays cheap."""

import subprocess
import sys

BLOCKED = ("gymnasium", "pymunk", "pygame", "torch", "stable_baselines3", "scipy",
           "matplotlib", "filterpy")

# makes every BLOCKED package unimportable in a fresh interpreter
BLOCK_PRELUDE = f"""
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] in {BLOCKED!r}:
            raise ImportError("blocked: " + name)
sys.meta_path.insert(0, Block())
"""

CORE_ONLY = BLOCK_PRELUDE + """
import pkgutil, hrnav_env.core
for m in pkgutil.iter_modules(hrnav_env.core.__path__):
    importlib.import_module("hrnav_env.core." + m.name)
print("ok")
"""

LOADED = """
import sys
import hrnav_env
print(",".join(sorted(m for m in {blocked!r} if m in sys.modules)))
"""


def test_core_runs_with_only_numpy():
    # every core module imports with gymnasium, pymunk, pygame, scipy... made unimportable
    out = subprocess.run([sys.executable, "-c", CORE_ONLY], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_hrnav_env_import_is_cheap():
    # gymnasium is needed to register the environment; nothing heavier is loaded
    out = subprocess.run([sys.executable, "-c", LOADED.format(blocked=BLOCKED)],
                         capture_output=True, text=True, check=True)
    assert set(filter(None, out.stdout.strip().split(","))) <= {"gymnasium"}


PAPER_TABLES_ONLY = BLOCK_PRELUDE + """
from hrnav_env.paper.report import build_report, to_markdown
from hrnav_env.paper.tables import ReproductionConfig
rep = build_report(ReproductionConfig(samples=200, filter_runs=10), figures=False)
assert "## Table 3" in to_markdown(rep)
import hrnav_env.paper.figures  # importable; matplotlib is needed only to draw
print("ok")
"""


def test_paper_tables_need_only_numpy():
    # the reproduction's tables and report are layer-1 math; only the figures need matplotlib
    out = subprocess.run([sys.executable, "-c", PAPER_TABLES_ONLY], capture_output=True,
                         text=True)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
