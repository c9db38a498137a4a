"""Layering: the math core imports numpy only; importing hrnav_env stays cheap."""

import subprocess
import sys

import pytest

CHECK = """
import sys
import {module}
heavy = sorted(m for m in ("gymnasium", "pymunk", "pygame", "torch", "stable_baselines3",
                           "scipy", "matplotlib") if m in sys.modules)
print(",".join(heavy))
"""


def _loaded(module):
    out = subprocess.run([sys.executable, "-c", CHECK.format(module=module)],
                         capture_output=True, text=True, check=True)
    return set(filter(None, out.stdout.strip().split(",")))


@pytest.mark.parametrize("module", ["hrnav_env.core", "hrnav_env.core.fuzzy",
                                    "hrnav_env.core.estimate"])
def test_core_imports_numpy_only(module):
    assert _loaded(module) == set()


def test_hrnav_env_import_is_cheap():
    # gymnasium is needed to register the environment; nothing heavier
    assert _loaded("hrnav_env") <= {"gymnasium"}
