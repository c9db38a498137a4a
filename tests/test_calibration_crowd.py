"""The crowd cost's calibration study: records, scores and CLI."""

import json

import numpy as np
import pytest

from hrnav_env.calibration.crowd import crowd_rollouts, main, score_crowd


def test_rollouts_pair_each_step_with_every_pedestrians_event():
    r = crowd_rollouts(4, seed_start=123, n_peds=3)
    n = r["cost"].size
    assert r["risk"].shape == (n, 3) and r["event"].shape == (n, 3)
    # the recorded cost is the at-least-one combination of the recorded risks
    np.testing.assert_allclose(r["cost"], 1 - np.prod(1 - r["risk"], axis=1), atol=1e-12)
    s = score_crowd(r)
    assert s["combined"]["n"] == n and s["per_pedestrian"]["n"] == r["known"].sum()
    assert s["combined"]["base_rate"] == pytest.approx(r["event"].any(axis=1).mean())
    # a union is at least as likely as its likeliest member
    assert (r["cost"] >= r["risk"].max(axis=1) - 1e-12).all()


def test_cli_writes_the_report_and_rejects_bad_input(tmp_path, capsys):
    assert main(["--episodes", "2", "--n-peds", "2", "--out", str(tmp_path / "c"),
                 "--no-figures"]) == 0
    res = json.loads((tmp_path / "c" / "report.json").read_text())
    assert res["settings"]["n_peds"] == 2
    assert res["scenarios"]["circle_crossing"]["steps"] > 0
    assert "| cost" in (tmp_path / "c" / "report.md").read_text()
    for bad in (["--episodes", "0"], ["--n-peds", "0"], ["--scenarios", "nowhere"],
                ["--scenarios", "paper"],
                ["--out", "/proc/forbidden"]):
        with pytest.raises(SystemExit) as exc:
            main([*bad, "--no-figures"])
        assert exc.value.code == 2
