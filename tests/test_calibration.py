"""The calibration study: its geometry, its CLI, and the risk's calibration on fixed seeds."""

import json

import numpy as np
import pytest

from hrnav_env.calibration.report import main, score
from hrnav_env.calibration.study import TEST_SEED_START, Condition, realised_crossings, rollout
from hrnav_env.safety.risk import arrival_risk


def test_realised_crossing_of_two_straight_walks():
    # robot along +x from (-4, 0), pedestrian along +y from (1, -3), 0.1 m per step
    t = np.arange(80) * 0.1
    robot = np.stack([-4.0 + t, 0.0 * t], axis=1)
    ped = np.stack([1.0 + 0.0 * t, -3.0 + 0.8 * t], axis=1)
    pts, found, at_r, at_h = realised_crossings(robot, ped)
    # the robot passes x = 1 after 50 steps, the pedestrian y = 0 after 37.5
    assert found[:37].all() and not found[38:].any()
    np.testing.assert_allclose(pts[found], np.tile([1.0, 0.0], (found.sum(), 1)), atol=1e-9)
    assert at_r[0] == pytest.approx(50.0) and at_h[0] == pytest.approx(37.5)


def test_paths_that_never_meet_have_no_realised_crossing():
    t = np.arange(30) * 0.1
    robot = np.stack([t, 0.0 * t], axis=1)
    ped = np.stack([t, 1.0 + 0.0 * t], axis=1)
    assert not realised_crossings(robot, ped)[1].any()


@pytest.fixture(scope="module")
def default_rollouts():
    seeds = range(TEST_SEED_START, TEST_SEED_START + 60)
    grown = rollout(Condition("crossing", 0.1, "go_to_goal"), "sigma_point", seeds)
    static = rollout(Condition("crossing", 0.1, "go_to_goal"), "sigma_point", seeds,
                     env_kwargs={"risk": {"grow_to_arrival": False}})
    return grown, static


def test_cost_is_calibrated_on_fixed_seeds(default_rollouts):
    grown, _ = default_rollouts
    s = score(grown)
    p, c = s["probability"], s["crossing"]
    assert p["n"] > 2000 and 0.15 < p["base_rate"] < 0.5
    assert p["ece"] < 0.04, p["ece"]
    assert p["auroc"] > 0.95, p["auroc"]
    # the crossing ellipses hold the realised crossings as often as a Gaussian's would
    assert c["n"] > 500
    assert 0.32 < c["coverage_1sigma"] < 0.47 and 0.80 < c["coverage_2sigma"] < 0.93, c


def test_growth_to_arrival_is_what_makes_the_ellipses_honest(default_rollouts):
    grown, static = default_rollouts
    c_grown, c_static = score(grown)["crossing"], score(static)["crossing"]
    # the paper's static covariance (present uncertainty only) is far too narrow
    assert c_static["coverage_2sigma"] < 0.6 < c_grown["coverage_2sigma"]
    assert c_grown["mean_nll"] < c_static["mean_nll"] - 1.0


def test_recorded_cost_is_the_risk_model_of_the_recorded_estimate(default_rollouts):
    r, _ = default_rollouts
    idx = np.nonzero(r["applies"] & ~r["passing"])[0][::23]
    from hrnav_env.safety import RiskConfig, goal_window_factor

    cfg = RiskConfig()
    for i in idx:
        pose = (r["robot_phi"][i], r["robot_x"][i], r["robot_y"][i], r["ped_phi"][i],
                r["ped_x"][i], r["ped_y"][i])
        f = goal_window_factor(*pose, r["robot_v"][i], r["v_cmd"][i], r["ped_v"][i], 0.6,
                               1.0, cfg, r["path_end"][i])
        res = arrival_risk(r["xc"][i], r["yc"][i], r["pxx"][i], r["pxy"][i], r["pyy"][i],
                           *pose[:3], *pose[3:], r["robot_v"][i], r["v_cmd"][i],
                           r["ped_v"][i], r["ped_var_v"][i], 0.6, 1.0, cfg, window_scale=f)
        assert res.risk == pytest.approx(r["cost"][i], abs=1e-12)
    assert len(idx) > 50


def test_cli_quick_run_writes_the_report(tmp_path):
    out = tmp_path / "cal"
    assert main(["--episodes", "3", "--quick", "--methods", "linearization,sigma_point",
                 "--workers", "1", "--out", str(out), "--json"]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert {"linearization", "sigma_point", "mean_only", "constant_velocity"} <= set(
        rep["primary"])
    assert len(rep["targets"]) == 5
    for name in ("report.md", "reliability.png", "coverage.png"):
        assert (out / name).stat().st_size > 0
    assert "Targets" in (out / "report.md").read_text()


@pytest.mark.parametrize("argv, message", [
    (["--episodes", "0"], "--episodes"),
    (["--episodes", "x"], "--episodes"),
    (["--methods", "sigma_point,telepathy"], "methods"),
    (["--workers", "0"], "--workers"),
])
def test_cli_rejects_bad_input_with_exit_2(argv, message, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_cli_rejects_an_unwritable_out(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(SystemExit) as exc:
        main(["--episodes", "1", "--out", str(blocker / "sub")])
    assert exc.value.code == 2 and "--out" in capsys.readouterr().err


def test_scheduled_policies_stand_while_they_wait_then_drive():
    import math

    from hrnav_env.calibration.study import POLICIES, policy_action, scheduled_action

    obs = np.zeros(9, np.float32)
    obs[1], obs[2] = 0.6, 0.8  # goal bearing: ahead and to the left
    wait = POLICIES["wait_then_go"]
    for t in (0.0, 1.0, wait.wait - 1e-9):
        np.testing.assert_array_equal(scheduled_action(wait, obs, t, 1.5), [-1.0, 0.0])
    np.testing.assert_array_equal(scheduled_action(wait, obs, wait.wait, 1.5),
                                  policy_action(obs, wait.speed, wait.steer, 1.5))
    assert POLICIES["stand"].wait == math.inf
    np.testing.assert_array_equal(scheduled_action(POLICIES["stand"], obs, 1e6, 1.5),
                                  [-1.0, 0.0])


def test_stopping_part_scores_a_robot_that_never_moves(tmp_path):
    from hrnav_env.calibration.report import StudyConfig, run_study

    with pytest.raises(ValueError, match="stopping"):
        StudyConfig(stopping=("moonwalk",))
    cfg = StudyConfig(episodes=2, methods=("sigma_point",), noise_levels=(), scenarios=(),
                      workers=1)
    res = run_study(cfg, log=lambda *_: None)
    s = res["stopping"]["stand"]["sigma_point"]
    assert s["episodes"] == 2 and s["probability"]["n"] > 0
    r = rollout(Condition("crossing", 0.1, "stand"), "sigma_point", [TEST_SEED_START])
    assert (r["v_cmd"] == 0.0).all() and r.n > 50
    # the risk of a standing robot is a closest approach, wherever the model applies
    assert (r["passing"] | ~r["applies"]).all()


def test_goal_direction_estimate_sharpens_the_risk_on_fixed_seeds():
    """risk.goal_direction (the chord heading toward the goal direction estimated from the
    track) predicts the same events better, and its crossing ellipses stay honest."""
    from hrnav_env.calibration.study import FIT_SEED_START

    seeds = range(FIT_SEED_START, FIT_SEED_START + 200)
    scores = {}
    for goal in (False, True):
        rolls = [rollout(Condition("crossing", 0.1, pol), "sigma_point", seeds,
                         env_kwargs={"risk": {"goal_direction": goal}})
                 for pol in ("go_to_goal", "straight")]
        p = np.concatenate([r["cost"][r["known"]] for r in rolls])
        e = np.concatenate([r["event"][r["known"]] for r in rolls]).astype(float)
        scores[goal] = (np.mean((p - e) ** 2), score(rolls[1])["crossing"])
    (b_off, _), (b_on, c_on) = scores[False], scores[True]
    assert b_on < 0.98 * b_off, (b_on, b_off)  # measured 0.0456 vs 0.0475
    assert 0.80 < c_on["coverage_2sigma"] < 0.93, c_on
