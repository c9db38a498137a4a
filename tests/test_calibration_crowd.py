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


def test_rollouts_record_the_tracked_speed_and_the_true_one():
    r = crowd_rollouts(3, seed_start=321, n_peds=2)
    n = r["cost"].size
    for key in ("speed", "speed_var", "true_speed"):
        assert r[key].shape == (n, 2)
    assert (r["speed_var"] > 0).all() and (r["true_speed"] >= 0).all()
    # the tracker follows the true speed (errors of a few tenths at most, on average less)
    assert np.mean(np.abs(r["speed"] - r["true_speed"])) < 0.15


def test_each_env_default_tracks_its_pedestrians_speed_honestly():
    # the tracker's speed walk is fitted per env (report.fit_tracker_speed_noise,
    # crowd.fit_tracker_speed_noise): on fixed fit seeds, the walking speed's z-score std is
    # near 1 at each env's default, and HRCrossing-v0's value is far too tight for a crowd
    # whose pedestrians repel each other
    import gymnasium as gym

    from hrnav_env.calibration.metrics import speed_scores
    from hrnav_env.calibration.study import FIT_SEED_START

    def walking_z(**kw):
        r = crowd_rollouts(12, seed_start=FIT_SEED_START, **kw)
        w = r["true_speed"] > 0
        return speed_scores(r["speed"][w], r["speed_var"][w], r["true_speed"][w])["z_std"]

    crossing_default = gym.make("HRCrossing-v0").unwrapped.config.estimator
    assert 0.6 < walking_z() < 1.4
    assert walking_z(estimator={
        "tracker_speed_rate_std": crossing_default.tracker_speed_rate_std}) > 2.0
    # HRCrossing-v0's own pedestrian (one, no crowd force) at its default
    assert 0.6 < walking_z(n_peds=1, scenario="crossing", pedestrian={"crowd_strength": 0.0},
                           estimator={"tracker_speed_rate_std":
                                      crossing_default.tracker_speed_rate_std}) < 1.4


def test_speed_fit_and_cli_table(tmp_path):
    from hrnav_env.calibration.crowd import fit_tracker_speed_noise

    fit = fit_tracker_speed_noise(2, "circle_crossing", n_peds=3, noises=(0.05, 0.4),
                                  log=lambda *_: None)
    lo, hi = fit["rows"]
    assert lo["z_std_walking"] > hi["z_std_walking"] and fit["best"] in (0.05, 0.4)
    assert main(["--episodes", "2", "--n-peds", "2", "--out", str(tmp_path / "c"),
                 "--no-figures", "--fit"]) == 0
    assert "Fit of `estimator.tracker_speed_rate_std`" in (tmp_path / "c" / "report.md").read_text()


def test_cli_behaviour_option(tmp_path, monkeypatch):
    """--behaviour orca scores ORCA pedestrians (the report says so); --behaviour with an
    unknown model, or orca without pyrvo installed, exits 2 before any rollout."""
    import sys

    with pytest.raises(SystemExit) as exc:
        main(["--behaviour", "teleport", "--no-figures", "--out", str(tmp_path / "x")])
    assert exc.value.code == 2
    monkeypatch.setitem(sys.modules, "pyrvo", None)
    with pytest.raises(SystemExit) as exc:
        main(["--behaviour", "orca", "--episodes", "2", "--no-figures",
              "--out", str(tmp_path / "y")])
    assert exc.value.code == 2 and not (tmp_path / "y").exists()
    monkeypatch.undo()
    pytest.importorskip("pyrvo")
    assert main(["--episodes", "2", "--n-peds", "2", "--behaviour", "orca", "--no-figures",
                 "--out", str(tmp_path / "c")]) == 0
    res = json.loads((tmp_path / "c" / "report.json").read_text())
    assert res["settings"]["behaviour"] == "orca"
    md = (tmp_path / "c" / "report.md").read_text()
    assert "--behaviour orca" in md and "walking by `orca`" in md
