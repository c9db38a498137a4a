"""The calibration study: its geometry, its CLI, and the risk's calibration on fixed seeds."""

import itertools
import json
import math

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


def test_the_crossing_covariance_lowers_the_brier_score_on_fixed_seeds(default_rollouts):
    # issue 9's "the covariance must matter": the same formula with the crossing covariance
    # set to zero scores a Brier more than 10 % worse on these seeds (0.872; it was 0.933
    # with stop 20's overstated tracker speed variance, tracker_speed_rate_std = 0.1)
    from hrnav_env.calibration.baselines import mean_only_risk
    from hrnav_env.safety.risk import RiskConfig

    grown, _ = default_rollouts
    known = grown["known"]
    e = grown["event"][known].astype(float)
    brier = np.mean((grown["cost"][known] - e) ** 2)
    base = np.mean((mean_only_risk(grown, RiskConfig())[known] - e) ** 2)
    assert brier / base < 0.9, brier / base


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


def test_rescoring_the_records_gives_the_env_cost_with_and_without_the_gap_prior(
        default_rollouts):
    # the fit of risk.gap_prior_std and the flat-prior row re-score recorded steps instead
    # of rolling out again; that is exact only if the re-scored cost is the env's own
    from hrnav_env.calibration.baselines import rescored_risk
    from hrnav_env.safety import RiskConfig

    r, _ = default_rollouts
    again = rescored_risk(r, r["sigma"], RiskConfig().prior_std)
    np.testing.assert_allclose(again, r["cost"], rtol=0, atol=1e-12)
    seeds = range(TEST_SEED_START, TEST_SEED_START + 8)
    flat = rollout(Condition("crossing", 0.1, "go_to_goal"), "sigma_point", seeds,
                   env_kwargs={"risk": {"gap_prior": False}})
    prior = rollout(Condition("crossing", 0.1, "go_to_goal"), "sigma_point", seeds)
    # a non-reactive policy: the same trajectories, only the cost differs
    np.testing.assert_array_equal(flat["robot_x"], prior["robot_x"])
    np.testing.assert_allclose(rescored_risk(prior, prior["sigma"], np.inf), flat["cost"],
                               rtol=0, atol=1e-12)
    crossing = prior["applies"] & ~prior["passing"]
    assert np.abs(prior["cost"] - flat["cost"])[crossing].max() > 0.05


def test_the_gap_prior_fit_prefers_a_finite_prior_on_fixed_seeds(default_rollouts):
    from hrnav_env.calibration.report import FIT_PRIOR_STDS, fit_gap_prior_std

    fit = fit_gap_prior_std(default_rollouts[0], log=lambda *a: None)
    brier = {row["prior_std"]: row["brier"] for row in fit["rows"]}
    assert set(brier) == set(FIT_PRIOR_STDS)
    assert np.isfinite(fit["best"]) and brier[fit["best"]] == min(brier.values())
    assert brier[fit["best"]] < 0.99 * brier[np.inf]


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
    # the paired ratio and the targets carry their episode intervals
    ratio = rep["brier_ratios"]["sigma_point"]
    assert ratio["base"] == "mean_only" and ratio["ci"][0] <= ratio["ratio"] <= ratio["ci"][1]
    by_name = {t["name"]: t for t in rep["targets"]}
    assert by_name["Brier <= 0.85 x mean-only Brier"]["value"] == ratio["ratio"]


def test_cli_seed_set_moves_the_held_out_seeds(tmp_path):
    out = tmp_path / "cal"
    assert main(["--episodes", "2", "--quick", "--methods", "sigma_point", "--workers", "1",
                 "--out", str(out), "--json", "--no-figures", "--seed-set", "3"]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["config"]["seed_start"] == 3_030_000
    assert "3030000..3030001" in (out / "report.md").read_text()


@pytest.mark.parametrize("argv, message", [
    (["--episodes", "0"], "--episodes"),
    (["--episodes", "x"], "--episodes"),
    (["--methods", "sigma_point,telepathy"], "methods"),
    (["--workers", "0"], "--workers"),
    (["--seed-set", "-1"], "--seed-set"),
    (["--seed-set", "100"], "--seed-set"),
    (["--seed-set", "2", "--episodes", "10001"], "--seed-set"),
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


def _records(**cols):
    from hrnav_env.calibration.study import Rollouts

    n = len(next(iter(cols.values())))
    base = {"lookahead": np.zeros(n), "ped_cov": np.tile(np.eye(3) * 1e-14, (n, 1, 1)),
            "ped_var_v": np.zeros(n), "robot_phi": np.zeros(n), "robot_x": np.zeros(n),
            "robot_y": np.zeros(n), "path_end": np.full(n, np.inf), "cost": np.zeros(n)}
    base.update({k: np.asarray(v, dtype=float) for k, v in cols.items()})
    r = Rollouts(Condition(), "sampled")
    r.data = base
    return r


def test_sampled_risk_is_the_straight_motions_event_without_uncertainty():
    """Robot along +x at 1 m/s from the origin, pedestrian north at 1 m/s from (5, y0):
    the closest approach of a pedestrian ``delta`` s late is ``|delta| / sqrt(2)`` m, so they
    meet (centre distance < d = 0.8) exactly when ``|delta| < 0.8 sqrt(2) = 1.13`` s, and
    not if the robot's goal ends its path first or the meeting lies beyond the horizon."""
    from hrnav_env.calibration.baselines import sampled_risk

    y0 = [-5.0, -5.5, -5.9, -6.2, -4.0, -5.0, -5.0, -25.0]
    r = _records(ped_phi=np.full(8, np.pi / 2), ped_x=np.full(8, 5.0), ped_y=y0,
                 ped_v=np.ones(8), robot_v=np.ones(8), v_cmd=np.ones(8),
                 path_end=[np.inf] * 5 + [3.0, 4.9, np.inf])
    p = sampled_risk(r, 0.8, 10.0, 1.0, 0.1, 1.0, n_draws=8, dt=0.01)
    # delays 0, 0.5, 0.9, 1.2 and -1.0 s; the goal at 3 m ends the path 2.8 m away from
    # the pedestrian, at 4.9 m 0.14 m from it; the meeting after 25 s is beyond the horizon
    np.testing.assert_array_equal(p, [1, 1, 1, 0, 1, 0, 1, 0])


def test_sampled_risk_spreads_with_the_grown_heading_variance():
    """A certain conflict at 5 s becomes uncertain once the heading variance is grown to
    that look-ahead; the fraction matches an independent count over the same geometry."""
    from hrnav_env.calibration.baselines import sampled_risk
    from hrnav_env.perception.arrival import ou_chord_variance

    r = _records(ped_phi=[np.pi / 2], ped_x=[5.0], ped_y=[-5.0], ped_v=[1.0], robot_v=[1.0],
                 v_cmd=[1.0], lookahead=[5.0])
    p = sampled_risk(r, 0.8, 10.0, 1.0, 0.3, 1.0, n_draws=20000, dt=0.01)[0]
    # the pedestrian's heading error e moves its crossing of the robot's line by about
    # 5 tan(e) along it (as timing); it meets when the closest approach is below d
    sd = np.sqrt(ou_chord_variance(5.0, 0.3, 1.0))
    e = np.random.default_rng(1).normal(0, sd, 200000)
    t = np.linspace(0, 10, 1001)
    hits = 0
    for ei in e[:4000]:
        dx = 5.0 + np.cos(np.pi / 2 + ei) * t - t
        dy = -5.0 + np.sin(np.pi / 2 + ei) * t
        hits += (dx * dx + dy * dy < 0.64).any()
    assert 0.2 < p < 0.95
    assert p == pytest.approx(hits / 4000, abs=0.03)


def test_tracker_speed_fit_sees_a_larger_process_noise_report_a_larger_variance():
    from hrnav_env.calibration.report import TRACKER_SPEED_NOISES, fit_tracker_speed_noise

    fit = fit_tracker_speed_noise(4, 1, log=lambda *_: None)
    rows = fit["rows"]
    assert [r["speed_noise"] for r in rows] == list(TRACKER_SPEED_NOISES)
    # the same trajectories (the tracker does not steer the policies) scored by ever wider
    # reported variances: the z-scores shrink
    for key in ("z_std_used", "z_std_walking"):
        z = [r[key] for r in rows]
        assert all(a > b for a, b in itertools.pairwise(z)), (key, z)
    assert all(0 < r["ratio"] < 1.5 and 0 < r["standing_share"] < 1 for r in rows)
    assert fit["best"] == min(rows, key=lambda r: r["nll_used"])["speed_noise"]


def test_speed_scores_are_honest_for_an_honest_variance():
    from hrnav_env.calibration.metrics import speed_scores

    rng = np.random.default_rng(5)
    sd = rng.uniform(0.02, 0.2, 40_000)
    v = rng.uniform(0.5, 1.5, sd.size)
    v_hat = v + sd * rng.standard_normal(sd.size)
    s = speed_scores(v_hat, sd**2, v)
    assert s["z_std"] == pytest.approx(1.0, abs=0.02) and s["n"] == sd.size
    # the NLL is a proper score: a variance too small or too large by 2x scores worse
    assert s["nll"] < speed_scores(v_hat, 0.25 * sd**2, v)["nll"]
    assert s["nll"] < speed_scores(v_hat, 4.0 * sd**2, v)["nll"]
    assert speed_scores(v_hat, 4.0 * sd**2, v)["z_std"] == pytest.approx(0.5, abs=0.01)
    assert math.isnan(speed_scores([], [], [])["z_std"])
