"""The small command lines reject bad input with exit 2 and a message (issue 12, 8)."""

import subprocess
import sys
from pathlib import Path

import pytest

from hrnav_env import demo
from hrnav_env.paper.report import main as paper_main


@pytest.mark.parametrize("value", ["-1", "nan", "1e300"])
def test_demo_rejects_a_bad_heading_std(value, capsys):
    with pytest.raises(SystemExit) as exc:
        demo.main(["--heading-std", value])
    assert exc.value.code == 2 and "heading" in capsys.readouterr().err


def test_paper_report_rejects_an_unusable_out(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert paper_main(["--out", str(blocker / "sub"), "--samples", "100"]) == 2
    assert "--out" in capsys.readouterr().err


def test_bench_core_checks_its_json_path_before_running(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    script = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_core.py"
    out = subprocess.run([sys.executable, str(script), "--quick", "--json",
                          str(blocker / "x" / "r.json")], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2 and "--json" in out.stderr
