"""The README's benchmark tables are generated from the committed results.json."""

import json
from pathlib import Path

import pytest

from agents.benchmark.readme import END, START, main, readme_tables, replace_block

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "docs" / "benchmark" / "results.json"


def test_replace_block_keeps_the_markers_and_the_rest():
    text = f"intro\n{START}\nold\n{END}\noutro\n"
    out = replace_block(text, "new table")
    assert out == f"intro\n{START}\nnew table\n{END}\noutro\n"
    assert replace_block(out, "new table") == out  # idempotent
    with pytest.raises(ValueError, match="benchmark:start"):
        replace_block("no markers", "x")


def test_cli_rejects_bad_input(tmp_path, capsys):
    assert main([]) == 2
    assert main([str(tmp_path / "missing.json"), str(tmp_path / "README.md")]) == 2
    assert "error" in capsys.readouterr().err


@pytest.mark.skipif(not RESULTS.exists(), reason="no committed benchmark run")
def test_readme_tables_are_those_of_the_committed_run():
    results = json.loads(RESULTS.read_text(encoding="utf-8"))
    results["settings"].setdefault("out", "docs/benchmark")
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    block = readme.split(START, 1)[1].split(END, 1)[0]
    assert block.strip() == readme_tables(results).strip()
