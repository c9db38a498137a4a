"""The cost's reliability in the benchmark: per-episode pairs and bins, their sum over
trials, the report's table and diagram, and trials written before the bins existed."""

import json

import numpy as np
import pytest

from agents import metrics as M
from agents.benchmark import report, runner
from hrnav_env.calibration.metrics import (
    expected_calibration_error,
    max_bin_gap,
    reliability_table,
)
from hrnav_env.safety.risk import conflict_event


def test_pairs_and_bins_of_a_hand_built_episode():
    # dt 0.5 s, horizon 1 s: a window of 2 steps; the gap dips below the margin after step 3
    gaps = [1.0, 0.9, 0.5, 0.1, 0.6, 0.8, 0.9]
    costs = [0.05, 0.3, 0.95, 0.5, 0.15, 0.0]
    p, y = M.cost_event_pairs(costs, gaps, False, 0.5, 0.2, 1.0)
    assert p.tolist() == costs
    assert y.tolist() == [True, True, True, False, False, False]  # steps 1-3 see step 3
    bins = M.reliability_bins(p, y)
    assert bins["count"] == [2, 1, 0, 1, 0, 1, 0, 0, 0, 1]  # 0.3 opens bin 3
    assert bins["sum_events"] == [1, 0, 0, 1, 0, 0, 0, 0, 0, 1]  # costs 0.05, 0.3, 0.95
    assert bins["sum_predicted"] == pytest.approx([0.05, 0.15, 0, 0.3, 0, 0.5, 0, 0, 0, 0.95])
    # cut by the time limit after 3 s: steps after 3 - 1 = 2 s have unknown events
    p, y = M.cost_event_pairs(costs, gaps, True, 0.5, 0.2, 1.0)
    assert p.tolist() == costs[:4] and y.tolist() == [True, True, True, False]
    with pytest.raises(ValueError, match="gaps must hold"):
        M.cost_event_pairs(costs, gaps[:-1], False, 0.5, 0.2, 1.0)


def test_nearest_gap_event_is_the_or_over_pedestrians():
    rng = np.random.default_rng(0)
    for _ in range(20):
        gaps = rng.uniform(-0.1, 1.5, size=(30, 4))  # (steps + 1, K)
        per_ped = np.array([conflict_event(gaps[:, k].tolist(), 0.3, 5)
                            for k in range(4)]).any(axis=0)[1:]
        _, y = M.cost_event_pairs(np.zeros(29), gaps.min(axis=1), False, 0.1, 0.3, 0.5)
        np.testing.assert_array_equal(y, per_ped)


def test_scores_from_bins_are_the_calibration_metrics_of_the_pairs():
    rng = np.random.default_rng(1)
    p = rng.beta(0.5, 3.0, 5000)
    y = rng.random(5000) < np.clip(1.3 * p, 0, 1)
    half = M.merge_reliability_bins([M.reliability_bins(p[:2000], y[:2000]), None,
                                     M.reliability_bins(p[2000:], y[2000:])])
    whole = M.reliability_bins(p, y)
    assert half["count"] == whole["count"] and half["sum_events"] == whole["sum_events"]
    assert half["sum_predicted"] == pytest.approx(whole["sum_predicted"])
    sc = M.reliability_scores(half)
    assert sc["steps"] == 5000 and sc["base_rate"] == pytest.approx(y.mean())
    assert sc["ece"] == pytest.approx(expected_calibration_error(p, y))
    assert sc["max_bin_gap"] == pytest.approx(max_bin_gap(reliability_table(p, y), 200))
    assert M.merge_reliability_bins([None]) is None


def _records():
    rng = np.random.default_rng(2)
    recs = []
    for env_id in ("HRCrossing-v0", "HRCrowd-v0"):
        for variant in ("goto", "risk_yield"):
            for seed in range(2):
                p = rng.beta(0.5, 3.0, 800)
                y = rng.random(800) < p
                metrics = {m: float(rng.random()) for m in M.RUN_METRICS}
                recs.append({"env_id": env_id, "variant": variant, "seed": seed,
                             "metrics": metrics, "reliability": M.reliability_bins(p, y)})
    return recs


def _results(records, with_reliability=True):
    runs = [{k: r[k] for k in ("env_id", "variant", "seed", "metrics")} for r in records]
    res = {"runs": runs, "aggregate": report.aggregate(runs, n_boot=50),
           "paired": report.paired(runs, n_boot=50), "skipped": [], "failed": [],
           "plots": {},
           "settings": {"seeds": 2, "train_seed_stride": 1000, "episodes": 10,
                        "eval_seed_start": 1_000_000, "timesteps": {}, "budget": 1.0,
                        "quick": True, "wall_time_s": 1.0, "workers": 1, "backend": "local",
                        "trial_time_s": 1.0, "train_time_s": 0.0, "n_boot": 50,
                        "variants": ["goto", "risk_yield"]}}
    if with_reliability:
        res["reliability"] = report.reliability(records)
    return res


def test_report_aggregates_bins_over_seeds_and_renders(tmp_path):
    recs = _records()
    rel = report.reliability(recs)
    cell = rel["HRCrowd-v0"]["goto"]
    mine = [r["reliability"] for r in recs if r["env_id"] == "HRCrowd-v0"
            and r["variant"] == "goto"]
    assert cell["n_seeds"] == 2 and cell["steps"] == 1600
    assert cell["bins"]["count"] == [a + b for a, b in zip(*(m["count"] for m in mine),
                                                           strict=True)]
    md = report.markdown(_results(recs))
    assert md.count("### Cost reliability") == 2 and "time-limit cut are dropped" in md
    assert f"| goto | 1600 | {cell['base_rate']:.3f} | {cell['ece']:.3f} |" in md
    path = report.plot_reliability(rel, tmp_path / "reliability.png")
    assert path is not None and path.stat().st_size > 1000


def test_trials_without_bins_still_load_and_say_so(tmp_path):
    recs = _records()
    old = [{k: v for k, v in r.items() if k != "reliability"} for r in recs]
    rel = report.reliability(old)
    assert all(c["bins"] is None and c["ece"] is None for e in rel.values()
               for c in e.values())
    md = report.markdown(_results(old))
    assert md.count("No reliability data") == 2
    assert "No reliability data." in report.markdown(_results(recs, with_reliability=False))
    assert report.plot_reliability(rel, tmp_path / "r.png") is None
    # a mix: the variant's seeds with bins count, the others are named
    mixed = report.reliability(recs[:1] + old[1:])
    c = mixed["HRCrossing-v0"]["goto"]
    assert c["n_seeds"] == 1 and c["seeds_without"] == 1
    assert "| goto | 800 |" in report.markdown(
        {**_results(old), "reliability": mixed})


def test_eval_job_stores_the_bins_of_its_episodes(tmp_path):
    from agents.baselines import GoToGoal
    from agents.evaluation import run_episodes

    job = {"env_id": "HRCrossing-v0", "variant": "goto", "seed": 0, "episodes": 3,
           "seed_start": 123, "shield": None, "env_kwargs": GoToGoal().env_kwargs(),
           "path": str(tmp_path / "trial.json")}
    rec = runner.run_eval_job(job, log=lambda msg: None)
    stored = json.loads((tmp_path / "trial.json").read_text())["reliability"]
    assert rec["reliability"] == stored
    res = run_episodes(GoToGoal(), GoToGoal().env_kwargs(), n_episodes=3, seed_start=123)
    assert sum(stored["count"]) == sum(sum(r.cost_bins["count"]) for r in res) > 0
    assert sum(stored["count"]) <= sum(r.steps for r in res)
    # a trial JSON written before the bins existed is still a finished trial
    del stored
    old = json.loads((tmp_path / "trial.json").read_text())
    old.pop("reliability")
    (tmp_path / "trial.json").write_text(json.dumps(old))
    assert runner.finished(job) is not None
    assert report.reliability([old])["HRCrossing-v0"]["goto"]["bins"] is None
