"""agents.stats: IQM, stratified bootstrap CIs and the paired seed comparison."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from agents import stats as S


def test_iqm_matches_a_direct_trimmed_mean():
    x = np.array([9.0, 1.0, 5.0, 3.0, 7.0, 100.0, -50.0, 4.0])  # n = 8: drop 2 at each end
    srt = sorted(x)
    assert S.iqm(x) == pytest.approx(np.mean(srt[2:6]))
    # n = 5: floor(1.25) = 1 from each end
    y = [4.0, 0.0, 2.0, 10.0, 3.0]
    assert S.iqm(y) == pytest.approx((2.0 + 3.0 + 4.0) / 3)
    # n < 4: nothing trimmed
    assert S.iqm([1.0, 2.0, 6.0]) == pytest.approx(3.0)
    # along an axis: row by row
    rows = np.array([x, x[::-1] * 2])
    assert np.allclose(S.iqm(rows, axis=1), [np.mean(srt[2:6]), 2 * np.mean(srt[2:6])])


def test_iqm_agrees_with_scipy_trim_mean():
    scipy_stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(3)
    for n in range(1, 30):
        x = rng.normal(size=n)
        assert S.iqm(x) == pytest.approx(scipy_stats.trim_mean(x, 0.25))


def test_bootstrap_ci_is_reproducible_and_brackets_the_estimate():
    x = np.random.default_rng(0).normal(2.0, 1.0, size=10)
    a = S.stratified_bootstrap_ci(x, np.mean, n_boot=500, seed=7)
    b = S.stratified_bootstrap_ci(x, np.mean, n_boot=500, seed=7)
    assert a == b
    lo, hi = a["ci"]
    assert lo <= a["estimate"] <= hi
    assert a["estimate"] == pytest.approx(x.mean())


def test_mean_ci_covers_the_true_mean_at_about_the_nominal_rate():
    # percentile intervals of the mean of 20 normal draws: coverage near 95 % (a little
    # under for small n); 300 repetitions, generous bounds
    rng = np.random.default_rng(12345)
    covered = 0
    reps = 300
    for r in range(reps):
        x = rng.normal(1.0, 2.0, size=20)
        lo, hi = S.stratified_bootstrap_ci(x, np.mean, n_boot=400, seed=r)["ci"]
        covered += lo <= 1.0 <= hi
    assert 0.85 <= covered / reps <= 0.99


def test_stratified_resampling_keeps_each_task_apart():
    # two tasks with constant but different scores: any within-task resample is the same,
    # so the interval of the pooled mean collapses; a pooled (unstratified) resample would not
    scores = {"a": np.zeros(5), "b": np.ones(5)}
    res = S.stratified_bootstrap_ci(scores, np.mean, n_boot=200)
    assert res["ci"] == [pytest.approx(0.5), pytest.approx(0.5)]
    assert res["n_runs"] == 10
    # the 2-D (runs, tasks) form means the same
    res2 = S.stratified_bootstrap_ci(np.column_stack([np.zeros(5), np.ones(5)]), np.mean,
                                     n_boot=200)
    assert res2["ci"] == res["ci"]


def test_sign_flip_pvalue_is_exact():
    d = np.array([1.0, 2.0, 3.0, -0.5, 4.0])
    obs = abs(d.mean())
    count = sum(abs(np.dot(s, d)) / 5 >= obs - 1e-12
                for s in itertools.product((1, -1), repeat=5))
    assert S.sign_flip_pvalue(d) == pytest.approx(count / 32)
    # all positive: only the observed pattern and its mirror reach it
    assert S.sign_flip_pvalue([1.0, 1.0, 2.0, 3.0, 1.0]) == pytest.approx(2 / 32)
    assert S.min_sign_flip_pvalue(5) == pytest.approx(2 / 32)
    assert S.sign_flip_pvalue([0.0, 0.0]) == 1.0


def test_sign_flip_pvalue_is_roughly_uniform_under_the_null():
    # many seeds (Monte Carlo branch) on symmetric noise: P(p < 0.1) near 0.1
    rng = np.random.default_rng(1)
    ps = [S.sign_flip_pvalue(rng.normal(size=20), n_flips=2000, seed=i) for i in range(200)]
    assert 0.03 <= np.mean(np.array(ps) < 0.1) <= 0.2


def test_paired_comparison_on_common_seeds():
    a = {0: 0.9, 1: 0.8, 2: 0.95, 3: 0.85, 4: 0.9, 9: 0.1}
    b = {0: 0.7, 1: 0.6, 2: 0.8, 3: 0.75, 4: 0.7}
    res = S.paired_comparison(a, b, n_boot=500)
    assert res["n_seeds"] == 5 and res["seeds"] == [0, 1, 2, 3, 4]
    diffs = [a[s] - b[s] for s in range(5)]
    assert res["mean_diff"]["estimate"] == pytest.approx(np.mean(diffs))
    assert res["iqm_diff"]["estimate"] == pytest.approx(
        S.iqm([a[s] for s in range(5)]) - S.iqm([b[s] for s in range(5)]))
    lo, hi = res["mean_diff"]["ci"]
    assert 0 < lo <= hi  # every seed improved
    assert res["p_value"] == pytest.approx(2 / 32)
    # one common seed: no test
    assert S.paired_comparison({0: 1.0}, {0: 2.0})["p_value"] is None


@pytest.mark.parametrize("call, match", [
    (lambda: S.iqm([]), "at least one"),
    (lambda: S.iqm([1.0, math.nan]), "finite"),
    (lambda: S.stratified_bootstrap_ci([1.0, 2.0], level=1.5), "level"),
    (lambda: S.stratified_bootstrap_ci([1.0, 2.0], n_boot=0), "n_boot"),
    (lambda: S.paired_comparison({0: 1.0}, {0: 1.0}, n_boot=-1), "n_boot"),
])
def test_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()


@pytest.mark.filterwarnings("ignore:random_state is deprecated:FutureWarning")
def test_agrees_with_rliable():
    rly_metrics = pytest.importorskip("rliable.metrics")
    rly_library = pytest.importorskip("rliable.library")
    rng = np.random.default_rng(5)
    scores = rng.uniform(0, 1, size=(10, 3))  # (runs, tasks)
    assert S.iqm(scores) == pytest.approx(rly_metrics.aggregate_iqm(scores))
    point, interval = rly_library.get_interval_estimates(
        {"x": scores}, lambda x: np.array([rly_metrics.aggregate_iqm(x)]), reps=4000,
        random_state=np.random.RandomState(0))
    ours = S.stratified_bootstrap_ci(scores, S.iqm, n_boot=4000, seed=0)
    assert ours["estimate"] == pytest.approx(point["x"][0])
    # different random draws: the ends agree to within bootstrap noise
    assert ours["ci"][0] == pytest.approx(interval["x"][0, 0], abs=0.02)
    assert ours["ci"][1] == pytest.approx(interval["x"][1, 0], abs=0.02)
