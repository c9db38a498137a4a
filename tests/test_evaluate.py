"""Evaluation API: Wilson intervals, metrics, reproducibility, McNemar test, report files."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from agents.baselines import GoToGoal
from agents.evaluate import (
    EVAL_SEED_START,
    EpisodeResult,
    evaluate_policies,
    mcnemar_exact,
    paired_comparison,
    run_episodes,
    summarize,
    sweep,
    wilson_interval,
)

Z = 1.959963984540054


def wilson_closed_form(k, n, z=Z):
    """The textbook score interval, written independently of the implementation."""
    p = k / n
    a = 2 * n * p + z * z
    b = z * math.sqrt(z * z + 4 * n * p * (1 - p))
    c = 2 * (n + z * z)
    return (a - b) / c, (a + b) / c


# -- Wilson ------------------------------------------------------------------------------


@pytest.mark.parametrize("k, n, expected", [
    (0, 10, (0.0, 0.2775)),
    (5, 10, (0.2366, 0.7634)),
    (10, 10, (0.7225, 1.0)),
    # Newcombe (1998), Stat. Med. 17:857, Table I, method 3 (score, no continuity corr.)
    (81, 263, (0.2553, 0.3662)),
    (15, 148, (0.0624, 0.1605)),
    (0, 20, (0.0, 0.1611)),
    (1, 29, (0.0061, 0.1718)),
])
def test_wilson_known_values(k, n, expected):
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(expected[0], abs=5e-5)
    assert hi == pytest.approx(expected[1], abs=5e-5)


@pytest.mark.parametrize("k, n", [(0, 1), (1, 1), (3, 7), (0, 500), (7, 500), (250, 500),
                                  (499, 500), (500, 500)])
def test_wilson_matches_closed_form(k, n):
    lo, hi = wilson_interval(k, n)
    elo, ehi = wilson_closed_form(k, n)
    assert lo == pytest.approx(max(elo, 0.0), abs=1e-12)
    assert hi == pytest.approx(min(ehi, 1.0), abs=1e-12)
    assert 0.0 <= lo <= k / n <= hi <= 1.0


def test_wilson_other_z_and_bad_input():
    lo, hi = wilson_interval(5, 10, z=1.0)
    assert (lo, hi) == pytest.approx(wilson_closed_form(5, 10, 1.0))
    assert wilson_interval(0, 0) == (0.0, 1.0)
    for k, n in ((-1, 5), (6, 5)):
        with pytest.raises(ValueError):
            wilson_interval(k, n)


# -- metrics on hand-made episodes ---------------------------------------------------------


def ep(seed, outcome, steps=100, ttg=None, min_sep=1.0, disc=0, cost=0.0, path=5.0,
       shield=0, conflict=True):
    return EpisodeResult(
        seed=seed, success=outcome == "s", collision=outcome == "c", timeout=outcome == "t",
        steps=steps, time_to_goal=ttg if outcome == "s" else None, min_separation=min_sep,
        discomfort_steps=disc, discomfort=disc > 0, cost=cost, mean_cost=cost / steps,
        path_length=path, shield_steps=shield, conflict=conflict)


def test_summarize_hand_made():
    res = [
        ep(0, "s", steps=50, ttg=6.0, min_sep=0.5, disc=3, cost=2.0, path=6.0, shield=5),
        ep(1, "s", steps=70, ttg=8.4, min_sep=1.5, cost=1.0, path=7.0),
        ep(2, "c", steps=30, min_sep=0.0, disc=4, cost=5.0, path=3.0, shield=10),
        ep(3, "t", steps=250, min_sep=2.0, cost=0.0, path=1.0, conflict=False),
    ]
    s = summarize(res)
    assert s["n"] == 4
    assert s["success"]["count"] == 2 and s["success"]["rate"] == 0.5
    assert s["collision"]["count"] == 1 and s["collision"]["rate"] == 0.25
    assert s["timeout"]["count"] == 1
    assert s["success"]["ci"] == pytest.approx(wilson_interval(2, 4))
    assert s["time_to_goal"]["mean"] == pytest.approx(7.2)  # successes only
    assert s["time_to_goal"]["n"] == 2
    lo, hi = s["time_to_goal"]["ci"]
    assert 6.0 <= lo <= 7.2 <= hi <= 8.4
    assert s["min_separation"]["mean"] == pytest.approx(1.0)
    assert s["discomfort"]["rate"] == 0.5
    assert s["cost"]["mean"] == pytest.approx(2.0)
    assert s["path_length"]["mean"] == pytest.approx(4.25)
    assert s["shield_share"] == pytest.approx(15 / 400)
    assert s["shield_episodes"]["count"] == 2
    assert s["conflict_collision"]["count"] == 1 and s["conflict_collision"]["rate"] == 1 / 3
    assert s["seeds"] == (0, 3)
    with pytest.raises(ValueError):
        summarize([])


def test_summarize_no_success_has_nan_time():
    s = summarize([ep(0, "c"), ep(1, "t")])
    assert math.isnan(s["time_to_goal"]["mean"])
    assert s["success"]["rate"] == 0.0


class RamIntoPedestrian:
    """Scripted: full speed, steering at the tracked pedestrian (obs[5], obs[6])."""

    def __init__(self):
        self.calls = 0

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        self.calls += 1
        bearing = math.atan2(float(obs[6]), float(obs[5]))
        return np.array([1.0, np.clip(2.0 * bearing, -1, 1)], dtype=np.float32), state


def test_collision_counted_once_and_episode_ends():
    pol = RamIntoPedestrian()
    res = run_episodes(pol, {"scenario": "head_on"}, n_episodes=4, seed_start=123)
    assert [r.seed for r in res] == [123, 124, 125, 126]
    for r in res:
        assert r.collision and not r.success and not r.timeout
        assert r.steps < 250  # terminated on the contact, not by the time limit
        assert r.time_to_goal is None
        assert r.min_separation <= 1e-2
    assert pol.calls == sum(r.steps for r in res)  # no step after the collision
    s = summarize(res)
    assert s["collision"]["count"] == 4 and s["collision"]["rate"] == 1.0


def test_same_seeds_same_summary():
    kw = {"n_episodes": 5, "seed_start": EVAL_SEED_START}
    a = run_episodes(GoToGoal(), **kw)
    b = run_episodes(GoToGoal(), **kw)
    assert [r.to_dict() for r in a] == [r.to_dict() for r in b]
    assert summarize(a) == summarize(b)
    assert [r.seed for r in a] == list(range(EVAL_SEED_START, EVAL_SEED_START + 5))
    c = run_episodes(GoToGoal(), n_episodes=5, seed_start=EVAL_SEED_START + 5)
    assert [r.to_dict() for r in a] != [r.to_dict() for r in c]


def test_shield_steps_and_trajectory():
    res = run_episodes(GoToGoal(), n_episodes=6, shield=0.2, n_trajectories=1,
                       trajectories_from="first")
    assert res[0].trajectory is not None and all(r.trajectory is None for r in res[1:])
    tr = res[0].trajectory
    n = res[0].steps + 1
    assert tr["robot"].shape == (n, 4) and tr["crossing_cov"].shape == (n, 2, 2)
    assert tr["crossing_valid"].shape == (n,) and tr["t"][-1] == pytest.approx(0.12 * (n - 1))
    assert res[0].path_length == pytest.approx(
        np.sum(np.hypot(*np.diff(tr["robot"][:, :2], axis=0).T)))
    assert res[0].shield_steps == int(tr["shield_active"].sum())
    assert any(r.shield_steps > 0 for r in res)  # GoToGoal alone runs into the shield


def test_run_episodes_checks_observation_shape():
    class Fake:
        class observation_space:
            shape = (9,)

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.zeros(2), state

    with pytest.raises(ValueError, match="observe_crossing=False"):
        run_episodes(Fake(), n_episodes=1)
    with pytest.raises(ValueError):
        run_episodes(GoToGoal(), n_episodes=0)


# -- paired comparison ----------------------------------------------------------------------


def test_mcnemar_exact_against_binomial():
    # two-sided exact binomial test of b successes out of b + c at p = 1/2
    def binom_two_sided(b, c):
        n = b + c
        probs = [math.comb(n, i) * 0.5 ** n for i in range(n + 1)]
        p_obs = probs[b]
        return min(1.0, sum(p for p in probs if p <= p_obs * (1 + 1e-12)))

    for b, c in ((7, 1), (1, 7), (10, 3), (0, 6), (5, 5), (0, 0), (20, 9)):
        assert mcnemar_exact(b, c) == pytest.approx(binom_two_sided(b, c) if b + c else 1.0)
    assert mcnemar_exact(7, 1) == pytest.approx(18 / 256)  # 2 (C(8,0) + C(8,1)) / 2^8


def test_paired_comparison_hand_made_table():
    # collisions: 7 only in a, 1 only in b, 2 both, 10 neither (20 shared seeds)
    a, b = [], []
    pattern = [("c", "s")] * 7 + [("s", "c")] * 1 + [("c", "c")] * 2 + [("s", "s")] * 10
    for i, (oa, ob) in enumerate(pattern):
        a.append(ep(100 + i, oa, ttg=8.0 + 0.1 * i))
        b.append(ep(100 + i, ob, ttg=7.0 + 0.1 * i))
    out = paired_comparison(a[::-1], b)  # order does not matter: matched by seed
    col = out["collision"]
    assert (col["a_only"], col["b_only"], col["both"], col["neither"]) == (7, 1, 2, 10)
    assert col["p_value"] == pytest.approx(18 / 256)
    assert col["diff"] == pytest.approx((9 - 3) / 20)
    suc = out["success"]
    assert (suc["a_only"], suc["b_only"]) == (1, 7)
    assert suc["p_value"] == pytest.approx(18 / 256)
    t = out["time_to_goal"]
    assert t["n"] == 10 and t["mean_diff"] == pytest.approx(1.0)
    assert t["ci"] == pytest.approx((1.0, 1.0))
    with pytest.raises(ValueError, match="same seeds"):
        paired_comparison(a, b[:-1])


# -- report ---------------------------------------------------------------------------------


def test_report_files(tmp_path):
    pytest.importorskip("matplotlib")
    pols = {"goto": (GoToGoal(), {}, None), "goto_shield": (GoToGoal(), {}, 0.2)}
    res = evaluate_policies(pols, n_episodes=4, out_dir=tmp_path, n_trajectories=1,
                            progress=False)
    assert res["reference"] == "goto"
    assert set(res["summary"]) == {"goto", "goto_shield"} and set(res["paired"]) == {
        "goto_shield"}
    md = res["markdown"]
    for col in ("policy", "success %", "collision %", "timeout %", "time to goal (s)",
                "min sep (m)", "discomfort %", "mean cost", "path (m)",
                "p collision vs goto"):
        assert col in md
    assert md.count("\n") == 3  # header, rule, two rows
    assert "(reference)" in md
    for name in ("report.md", "report.json", "episodes.csv", "rates.png", "tradeoff.png",
                 "trajectories.png"):
        f = tmp_path / name
        assert f.exists() and f.stat().st_size > 0, name
    assert (tmp_path / "rates.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert md in (tmp_path / "report.md").read_text()
    data = json.loads((tmp_path / "report.json").read_text())
    assert data["n_episodes"] == 4 and data["seed_start"] == EVAL_SEED_START
    assert data["reference"] == "goto"
    s = data["summary"]["goto"]
    for key in ("success", "collision", "timeout", "time_to_goal", "min_separation",
                "discomfort", "cost", "path_length", "shield_share"):
        assert key in s
    assert len(s["success"]["ci"]) == 2
    assert "p_value" in data["paired"]["goto_shield"]["collision"]
    assert len(data["episodes"]["goto"]) == 4
    assert data["setup"]["goto_shield"]["shield"] == 0.2
    kept = [r for r in res["results"]["goto"] if r.trajectory is not None]
    assert len(kept) == 1


def test_sweep_tiny(tmp_path):
    pytest.importorskip("matplotlib")
    out = sweep({"goto": (GoToGoal(), {}, None)}, heading_stds=(0.02, 0.2),
                uncertainties=("linearization",), n_episodes=2, out_dir=tmp_path)
    assert [(r["uncertainty"], r["heading_std"]) for r in out["rows"]] == [
        ("linearization", 0.02), ("linearization", 0.2)]
    assert out["markdown"].count("\n") == 3
    for name in ("sweep.md", "sweep.json", "sweep.png"):
        assert (tmp_path / name).stat().st_size > 0


# -- observation check up front and the command line ---------------------------------------


def test_evaluate_policies_checks_every_observation_before_any_episode():
    calls = []

    class Counting(GoToGoal):
        def predict(self, *args, **kwargs):
            calls.append(1)
            return super().predict(*args, **kwargs)

    class Naive:  # a model trained on the naive observation, evaluated on the full one
        class observation_space:
            shape = (9,)

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.zeros(2), state

    with pytest.raises(ValueError, match=r"'naive'.*observe_crossing=False"):
        evaluate_policies({"goto": Counting(), "naive": (Naive(), {}, None)}, n_episodes=2,
                          progress=False)
    assert calls == []  # the first policy did not run an episode


@pytest.mark.parametrize("argv, message", [
    (["--episodes", "0"], "--episodes"),
    (["--episodes", "two"], "--episodes"),
    (["--trajectories", "-1"], "--trajectories"),
    (["--seed-start", "-5"], "--seed-start"),
    (["--sweep", "--stochastic"], "--stochastic"),
    (["--sweep", "--reference", "goto", "--trajectories", "2"], "--reference, --trajectories"),
])
def test_cli_rejects_bad_options(argv, message, capsys):
    from agents.evaluate import main

    with pytest.raises(SystemExit) as exc:
        main(["--policies", "goto", *argv])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_cli_baseline_names():
    from agents.evaluate import BASELINE_POLICIES, build_policies

    pols = build_policies(list(BASELINE_POLICIES))
    assert list(pols) == ["goto", "ttc", "risk_yield", "goto_shield"]
    assert [type(p).__name__ for p, _, _ in pols.values()] == [
        "GoToGoal", "TTCYield", "RiskYield", "GoToGoal"]
    assert [sh for _, _, sh in pols.values()] == [None, None, None, 0.2]
