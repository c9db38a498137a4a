"""Tests for hrnav_env.calibration.metrics and .plots against independent oracles."""

import math
import struct
import warnings

import numpy as np
import pytest

from hrnav_env.calibration import metrics as M

# ----------------------------------------------------------------------------- oracles


def _loop_table(p, y, n_bins):
    """Per-bin (count, mean p, rate) by an explicit loop over the bins' own edges."""
    edges = [b / n_bins for b in range(n_bins + 1)]
    rows = []
    for b in range(n_bins):
        lo, hi = edges[b], edges[b + 1]
        members = [i for i in range(len(p))
                   if lo <= p[i] < hi or (b == n_bins - 1 and p[i] == 1.0)]
        if members:
            rows.append((len(members), sum(p[i] for i in members) / len(members),
                         sum(y[i] for i in members) / len(members)))
        else:
            rows.append((0, math.nan, math.nan))
    return rows


def _pairwise_auc(p, y):
    pos = [a for a, t in zip(p, y, strict=True) if t]
    neg = [a for a, t in zip(p, y, strict=True) if not t]
    wins = sum(1.0 if a > b else 0.5 if a == b else 0.0 for a in pos for b in neg)
    return wins / (len(pos) * len(neg))


def _random_pairs(seed, n=400, decimals=None):
    rng = np.random.default_rng(seed)
    p = rng.random(n)
    if decimals is not None:  # coarse predictions: many ties, some exactly on bin edges
        p = np.round(p, decimals)
    y = (rng.random(n) < p).astype(int)
    return p, y


# ----------------------------------------------------------------------------- probabilities


@pytest.mark.parametrize("seed,decimals,n_bins", [(0, None, 10), (1, 1, 10), (2, 2, 7)])
def test_reliability_and_ece_match_a_loop(seed, decimals, n_bins):
    p, y = _random_pairs(seed, decimals=decimals)
    table = M.reliability_table(p, y, n_bins)
    rows = _loop_table(list(p), list(y), n_bins)
    np.testing.assert_array_equal(table["count"], [r[0] for r in rows])
    np.testing.assert_allclose(table["mean_predicted"], [r[1] for r in rows], rtol=1e-12)
    np.testing.assert_allclose(table["observed_rate"], [r[2] for r in rows], rtol=1e-12)
    assert list(table["edges"]) == [b / n_bins for b in range(n_bins + 1)]
    assert table["count"].sum() == p.size
    ece = sum(n / p.size * abs(rate - mp) for n, mp, rate in rows if n)
    assert M.expected_calibration_error(p, y, n_bins) == pytest.approx(ece, rel=1e-12)


def test_reliability_wilson_bounds_match_the_scalar_wilson_interval():
    evaluate = pytest.importorskip("agents.evaluate")
    p, y = _random_pairs(3, n=300, decimals=2)
    table = M.reliability_table(p, y, 10)
    for n, k, lo, hi in zip(table["count"], table["n_events"], table["lo"], table["hi"],
                            strict=True):
        if n == 0:
            assert math.isnan(lo) and math.isnan(hi)
        else:
            assert (lo, hi) == pytest.approx(evaluate.wilson_interval(int(k), int(n)), abs=1e-12)


def test_empty_bins_are_nan_and_skipped_by_ece():
    p = np.array([0.05, 0.05, 0.95, 1.0])
    y = np.array([0, 1, 1, 1])
    table = M.reliability_table(p, y, 10)
    assert list(table["count"]) == [2, 0, 0, 0, 0, 0, 0, 0, 0, 2]  # p = 1 in the last bin
    assert np.isnan(table["observed_rate"][1:9]).all()
    assert M.expected_calibration_error(p, y) == pytest.approx(
        0.5 * abs(0.5 - 0.05) + 0.5 * abs(1.0 - 0.975))


def test_brier_and_log_loss_match_a_loop():
    p, y = _random_pairs(4)
    p[:3] = [0.0, 1.0, 1.0]
    y[:3] = [1, 1, 0]  # two confident misses: the clip must bound their cost
    eps = 1e-9
    brier = sum((a - t) ** 2 for a, t in zip(p, y, strict=True)) / p.size
    terms = []
    for a, t in zip(p, y, strict=True):
        q = min(max(a, eps), 1.0 - eps)
        terms.append(-math.log(q) if t else -math.log(1.0 - q))
    assert M.brier_score(p, y) == pytest.approx(brier, rel=1e-12)
    assert M.log_loss(p, y, eps=eps) == pytest.approx(sum(terms) / p.size, rel=1e-9)


def test_brier_skill_against_the_base_rate_and_a_reference():
    p, y = _random_pairs(5)
    base = np.mean(y)
    bs_ref = np.mean((base - y) ** 2)
    assert M.brier_skill(p, y) == pytest.approx(1.0 - M.brier_score(p, y) / bs_ref)
    assert M.brier_skill(p, y, p_ref=p) == pytest.approx(0.0)
    assert M.brier_skill(y.astype(float), y, p_ref=0.5) == 1.0
    assert math.isnan(M.brier_skill(p, y, p_ref=y.astype(float)))  # perfect reference


@pytest.mark.parametrize("seed,decimals", [(6, None), (7, 1), (8, 0)])
def test_auroc_matches_the_pairwise_definition_with_ties(seed, decimals):
    p, y = _random_pairs(seed, n=300, decimals=decimals)
    assert M.auroc(p, y) == pytest.approx(_pairwise_auc(list(p), list(y)), rel=1e-12)


def test_auroc_matches_scipy_mann_whitney():
    stats = pytest.importorskip("scipy.stats")
    p, y = _random_pairs(9, n=2000, decimals=2)
    u = stats.mannwhitneyu(p[y == 1], p[y == 0]).statistic
    assert M.auroc(p, y) == pytest.approx(u / (np.sum(y) * np.sum(1 - y)), rel=1e-12)


def test_auroc_separation_ties_and_one_class():
    y = np.array([0, 0, 1, 1, 0, 1])
    assert M.auroc(y.astype(float), y) == 1.0  # p = 1 exactly on the events
    assert M.auroc(1.0 - y, y) == 0.0
    assert M.auroc(np.full(6, 0.3), y) == 0.5  # all tied
    assert math.isnan(M.auroc([0.2, 0.9], [1, 1]))


def test_calibrated_predictions_pass_and_distorted_ones_fail():
    rng = np.random.default_rng(2024)
    p = rng.random(200_000)
    y = rng.random(p.size) < p  # calibrated by construction

    def outside(q):
        t = M.reliability_table(q, y, 10)
        has = t["count"] > 0
        inside = (t["mean_predicted"] >= t["lo"]) & (t["mean_predicted"] <= t["hi"])
        return int(np.sum(has & ~inside))

    assert M.expected_calibration_error(p, y) < 0.01
    # each bin's 95 % interval holds its true rate (the bin's mean p) with >= 95 %
    # probability; 3 or more of 10 bins missing would happen about once in a hundred seeds
    assert outside(p) <= 2
    summary = M.summarize_probabilities(p, y, min_count=200)
    assert summary["max_bin_gap"] < 0.01
    for distorted in (p**2, np.sqrt(p)):
        assert M.expected_calibration_error(distorted, y) > 0.1
        assert outside(distorted) >= 8
        assert M.summarize_probabilities(distorted, y)["max_bin_gap"] > 0.15


def test_max_bin_gap_ignores_sparse_bins():
    p = np.r_[np.full(300, 0.15), np.full(5, 0.95)]
    y = np.r_[np.zeros(255), np.ones(45), np.zeros(5)]  # 15 % in the full bin
    table = M.reliability_table(p, y)
    assert M.max_bin_gap(table, min_count=200) == pytest.approx(0.0, abs=1e-12)
    assert M.max_bin_gap(table, min_count=1) == pytest.approx(0.95)
    assert math.isnan(M.max_bin_gap(table, min_count=1000))


# ----------------------------------------------------------------------------- bootstrap


def test_bootstrap_of_duplicated_episodes_equals_the_step_bootstrap():
    # every episode is k copies of one step: resampling episodes is resampling the steps
    p, y = _random_pairs(10, n=60)
    k = 5
    pg, yg, g = np.repeat(p, k), np.repeat(y, k), np.repeat(np.arange(p.size), k)
    for fn in (M.brier_score, M.auroc, M.expected_calibration_error):
        by_episode = M.bootstrap_ci(fn, pg, yg, n_boot=50, seed=3, groups=g)
        by_step = M.bootstrap_ci(fn, p, y, n_boot=50, seed=3)
        assert by_episode == pytest.approx(by_step, rel=1e-12)


def test_bootstrap_is_seeded_brackets_the_estimate_and_widens_for_correlated_steps():
    rng = np.random.default_rng(11)
    n_ep, length = 40, 25
    # one probability and one outcome per episode: steps within an episode are copies
    p = np.repeat(rng.random(n_ep), length)
    y = np.repeat(rng.random(n_ep) < 0.5, length)
    g = np.repeat(np.arange(n_ep), length)
    ci_g = M.bootstrap_ci(M.brier_score, p, y, n_boot=300, seed=0, groups=g)
    assert ci_g == M.bootstrap_ci(M.brier_score, p, y, n_boot=300, seed=0, groups=g)
    assert ci_g[0] <= M.brier_score(p, y) <= ci_g[1]
    ci_iid = M.bootstrap_ci(M.brier_score, p, y, n_boot=300, seed=0)
    assert (ci_g[1] - ci_g[0]) > 2.0 * (ci_iid[1] - ci_iid[0])
    assert M.bootstrap_ci(M.brier_score, p, y, groups=[f"ep{i:03d}" for i in g]) == \
        M.bootstrap_ci(M.brier_score, p, y, groups=g)


def test_bootstrap_skips_nan_replicates_and_summary_reports_cis():
    p = np.array([0.9, 0.1, 0.8, 0.2])
    y = np.array([1, 0, 1, 0])
    lo, hi = M.bootstrap_ci(M.auroc, p, y, n_boot=100, seed=1)
    assert lo == hi == 1.0  # every two-class resample is perfectly separated
    lo, hi = M.bootstrap_ci(M.auroc, [0.5], [1], n_boot=10)  # one class: every replicate NaN
    assert math.isnan(lo) and math.isnan(hi)
    pp, yy = _random_pairs(12, n=500)
    s = M.summarize_probabilities(pp, yy, groups=np.arange(500) // 10, n_boot=40)
    for key in ("ece", "brier", "auroc"):
        lo, hi = s[f"{key}_ci"]
        assert lo <= hi
    assert "ece_ci" not in M.summarize_probabilities(pp, yy)
    assert s["n"] == 500 and s["base_rate"] == pytest.approx(np.mean(yy))


def _bin_gap(k):
    """The gap of bin ``k`` of the reliability table, as a bootstrap metric."""
    def fn(pp, yy):
        t = M.reliability_table(pp, yy)
        return t["observed_rate"][k] - t["mean_predicted"][k]
    return fn


def _episode_data(seed, n_ep, length, shift=0.0):
    """A forecast calibrated by construction (``shift`` 0): every episode has one true
    probability, predicted at each of its steps, and one outcome shared by all of them."""
    rng = np.random.default_rng(seed)
    pe = rng.random(n_ep)
    ye = (rng.random(n_ep) < pe).astype(float)
    p = np.clip(np.repeat(pe, length) + shift, 0.0, 1.0)
    return p, np.repeat(ye, length), np.repeat(np.arange(n_ep), length)


def test_bin_gap_intervals_are_the_bootstrap_of_each_bins_gap():
    # the fast per-group sums against bootstrap_ci re-binning every resample (same seed)
    p, y, g = _episode_data(5, 120, 9)
    p = np.clip(p + np.random.default_rng(6).normal(0.0, 0.03, p.size), 0.0, 1.0)
    iv = M.bin_gap_intervals(p, y, g, n_boot=60, seed=4)
    table = M.reliability_table(p, y)
    np.testing.assert_allclose(iv["gap"], table["observed_rate"] - table["mean_predicted"],
                               atol=1e-12)
    for k in range(10):
        lo, hi = M.bootstrap_ci(_bin_gap(k), p, y, n_boot=60, seed=4, groups=g)
        assert (iv["gap_lo"][k], iv["gap_hi"][k]) == pytest.approx((lo, hi), abs=1e-12)
        members = (np.minimum((p * 10).astype(int), 9) == k) | ((k == 9) & (p == 1.0))
        assert iv["episodes"][k] == np.unique(g[members]).size
        assert iv["obs_lo"][k] <= table["observed_rate"][k] <= iv["obs_hi"][k] or (
            iv["obs_lo"][k] == pytest.approx(table["observed_rate"][k]))
    with pytest.raises(ValueError, match="groups"):
        M.bin_gap_intervals(p, y, None)


def test_episode_intervals_cover_a_calibrated_forecast_where_wilson_intervals_do_not():
    # 40 data sets of 800 episodes x 20 steps (about 80 episodes per bin, the regime of
    # the study's few hundred); each bin's true gap is 0. Episode intervals cover it about
    # 95 % of the time; Wilson intervals, which count 20 copies of one outcome as 20
    # trials, far less often.
    episode, wilson, n = 0, 0, 0
    for rep in range(40):
        p, y, g = _episode_data(100 + rep, 800, 20)
        table = M.reliability_table(p, y)
        iv = M.bin_gap_intervals(p, y, g, n_boot=200, seed=rep)
        for k in np.flatnonzero(table["count"] >= 200):
            n += 1
            episode += iv["gap_lo"][k] <= 0.0 <= iv["gap_hi"][k]
            wilson += table["lo"][k] <= table["mean_predicted"][k] <= table["hi"][k]
    assert n == 400
    assert 0.90 <= episode / n <= 0.99
    assert wilson / n < 0.6


def test_bin_verdicts_separate_a_shifted_forecast_from_a_calibrated_one():
    from hrnav_env.calibration.report import bin_verdicts

    p, y, g = _episode_data(7, 3000, 10)
    calibrated = bin_verdicts(M.summarize_probabilities(p, y, groups=g, n_boot=100), 0.08)
    assert calibrated["beyond"] == [] and len(calibrated["biased"]) <= 2
    assert len(calibrated["within"]) >= 8
    p_low, y_low, g_low = _episode_data(7, 3000, 10, shift=-0.2)  # under-predicts by 0.2
    low = bin_verdicts(M.summarize_probabilities(p_low, y_low, groups=g_low, n_boot=100), 0.08)
    assert len(low["beyond"]) >= 6 and low["within"] == [] and len(low["biased"]) >= 8
    lo, hi = low["worst_ci"]
    assert lo > 0.08 and lo <= hi


def test_brier_ratio_ci_is_the_paired_episode_bootstrap():
    p_ref, y, g = _episode_data(8, 80, 12)
    rng = np.random.default_rng(9)
    p = np.clip(p_ref + rng.normal(0.0, 0.1, p_ref.size), 0.0, 1.0)
    lo, hi = M.brier_ratio_ci(p, p_ref, y, g, n_boot=150, seed=2)
    # the documented resampling rule, re-implemented: 80 episode draws per resample
    draws = np.random.default_rng(2)
    ratios = []
    for _ in range(150):
        pick = draws.integers(0, 80, size=80)
        take = np.concatenate([np.flatnonzero(g == e) for e in pick])
        ratios.append(np.mean((p[take] - y[take]) ** 2) / np.mean((p_ref[take] - y[take]) ** 2))
    assert (lo, hi) == pytest.approx(tuple(np.quantile(ratios, [0.025, 0.975])), rel=1e-10)
    ratio = np.mean((p - y) ** 2) / np.mean((p_ref - y) ** 2)
    assert lo <= ratio <= hi and lo > 1.0  # the noisy copy is worse on every resample
    assert M.brier_ratio_ci(p_ref, p_ref, y, g, n_boot=20) == (1.0, 1.0)
    with pytest.raises(ValueError, match="p_ref"):
        M.brier_ratio_ci(p, p_ref[:-1], y, g)
    with pytest.raises(ValueError, match="groups"):
        M.brier_ratio_ci(p, p_ref, y, None)


# ----------------------------------------------------------------------------- crossing points


def _gaussians(seed, n):
    rng = np.random.default_rng(seed)
    mean = rng.normal(scale=3.0, size=(n, 2))
    a = rng.normal(size=(n, 2, 2))
    cov = a @ np.swapaxes(a, 1, 2) + 0.05 * np.eye(2)
    x = mean + np.einsum("nij,nj->ni", np.linalg.cholesky(cov), rng.normal(size=(n, 2)))
    return x, mean, cov


def test_mahalanobis_matches_the_inverse():
    x, mean, cov = _gaussians(20, 200)
    d = x - mean
    want = np.einsum("ni,nij,nj->n", d, np.linalg.inv(cov), d)
    np.testing.assert_allclose(M.mahalanobis_sq(x, mean, cov), want, rtol=1e-9)
    # a shared mean / covariance broadcasts
    np.testing.assert_allclose(M.mahalanobis_sq(x, mean[0], cov[0]),
                               np.einsum("ni,ij,nj->n", x - mean[0], np.linalg.inv(cov[0]),
                                         x - mean[0]), rtol=1e-9)


def test_coverage_of_samples_from_the_predicted_gaussians():
    n = 40_000
    x, mean, cov = _gaussians(21, n)
    cover = M.ellipse_coverage(M.mahalanobis_sq(x, mean, cov), levels=(1, 2))
    for k, target in ((1, 1 - math.exp(-0.5)), (2, 1 - math.exp(-2.0))):
        assert M.expected_gaussian_coverage(k) == pytest.approx(target)
        se = math.sqrt(target * (1 - target) / n)
        assert abs(cover[k] - target) < 3 * se
    wide = M.ellipse_coverage(M.mahalanobis_sq(x, mean, 4.0 * cov))
    assert wide[1] > cover[1] + 0.3 and wide[2] > cover[2] + 0.1
    s = M.summarize_crossing(x, mean, cov)
    assert s["n"] == n
    assert s["coverage_1sigma"] == cover[1] and s["coverage_2sigma"] == cover[2]
    assert s["median_d2"] == pytest.approx(2 * math.log(2), rel=0.03)  # chi2(2) median
    assert s["expected_2sigma"] == pytest.approx(0.8647, abs=1e-4)


def test_crossing_intervals_are_the_episode_bootstrap_of_coverage_and_nll():
    x, mean, cov = _gaussians(23, 600)
    g = np.arange(600) // 6  # 100 episodes of 6 points
    s = M.summarize_crossing(x, mean, cov, groups=g, n_boot=80, seed=5)
    assert "coverage_2sigma_ci" not in M.summarize_crossing(x, mean, cov)
    d2 = M.mahalanobis_sq(x, mean, cov)
    nll = M.gaussian_nll(x, mean, cov)
    # bootstrap_ci re-scoring every resample of the same seed is the oracle; its metric
    # sees the points' indices through p (a probability-valued stand-in) and looks them up
    idx = np.arange(600) / 599.0
    for key, values in (("coverage_1sigma", d2 <= 1.0), ("coverage_2sigma", d2 <= 4.0),
                        ("mean_nll", nll)):
        def fn(pp, _yy, v=values):
            return float(np.mean(v[np.rint(pp * 599).astype(int)]))
        lo, hi = M.bootstrap_ci(fn, idx, np.zeros(600), n_boot=80, seed=5, groups=g)
        assert s[f"{key}_ci"] == pytest.approx([lo, hi], abs=1e-12)
        assert lo <= s[key] <= hi


def test_singular_covariances_give_inf_or_zero_without_warnings():
    x = np.array([[1.0, 2.0], [1.0, 2.0], [3.0, 0.0], [0.0, 1.0]])
    mean = np.array([[1.0, 2.0], [0.0, 2.0], [3.0, 0.0], [0.0, 0.0]])
    cov = np.zeros((4, 2, 2))
    cov[3] = [[1.0, 0.0], [0.0, 0.0]]  # rank one
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        d2 = M.mahalanobis_sq(x, mean, cov)
        nll = M.gaussian_nll(x, mean, cov)
        s = M.summarize_crossing(x, mean, cov)
    assert list(d2) == [0.0, math.inf, 0.0, math.inf]
    assert np.all(np.isfinite(nll))
    assert nll[1] > 1e10  # a certain prediction that missed by 1 m
    assert s["coverage_1sigma"] == 0.5 and s["median_d2"] == math.inf
    assert math.isfinite(s["mean_nll"])


def test_gaussian_nll_matches_scipy():
    stats = pytest.importorskip("scipy.stats")
    x, mean, cov = _gaussians(22, 50)
    floor = 1e-3
    got = M.gaussian_nll(x, mean, cov, cov_floor=floor)
    want = [-stats.multivariate_normal(m, c + floor**2 * np.eye(2)).logpdf(v)
            for v, m, c in zip(x, mean, cov, strict=True)]
    np.testing.assert_allclose(got, want, rtol=1e-9)
    # a singular covariance with the floor is still a proper Gaussian
    sing = np.array([[4.0, 2.0], [2.0, 1.0]])
    want = -stats.multivariate_normal(mean[0], sing + floor**2 * np.eye(2)).logpdf(x[0])
    assert M.gaussian_nll(x[:1], mean[:1], sing[None], cov_floor=floor)[0] == \
        pytest.approx(want, rel=1e-7)


# ----------------------------------------------------------------------------- validation

GOOD_P, GOOD_Y = [0.1, 0.7, 0.4], [0, 1, 1]


@pytest.mark.parametrize("fn", [M.reliability_table, M.expected_calibration_error,
                                M.brier_score, M.log_loss, M.auroc, M.brier_skill,
                                M.summarize_probabilities])
@pytest.mark.parametrize("p,y,name", [
    ([0.1, math.nan, 0.4], GOOD_Y, "p"),
    ([0.1, 1.2, 0.4], GOOD_Y, "p"),
    ([-0.1, 0.7, 0.4], GOOD_Y, "p"),
    ([[0.1, 0.7, 0.4]], GOOD_Y, "p"),
    ([], [], "p"),
    (GOOD_P, [0, 2, 1], "y"),
    (GOOD_P, [0, 0.5, 1], "y"),
    (GOOD_P, [0, math.nan, 1], "y"),
    (GOOD_P, [0, 1], "y"),
    (GOOD_P, ["a", "b", "c"], "y"),
])
def test_probability_inputs_are_validated(fn, p, y, name):
    with pytest.raises(ValueError, match=rf"^{name} "):
        fn(p, y)


@pytest.mark.parametrize("call,name", [
    (lambda: M.reliability_table(GOOD_P, GOOD_Y, n_bins=0), "n_bins"),
    (lambda: M.reliability_table(GOOD_P, GOOD_Y, n_bins=2.5), "n_bins"),
    (lambda: M.log_loss(GOOD_P, GOOD_Y, eps=0.0), "eps"),
    (lambda: M.log_loss(GOOD_P, GOOD_Y, eps=0.6), "eps"),
    (lambda: M.brier_skill(GOOD_P, GOOD_Y, p_ref=[0.5, 0.5]), "p_ref"),
    (lambda: M.brier_skill(GOOD_P, GOOD_Y, p_ref=1.5), "p_ref"),
    (lambda: M.bootstrap_ci(M.brier_score, GOOD_P, GOOD_Y, groups=[0, 1]), "groups"),
    (lambda: M.bootstrap_ci(M.brier_score, GOOD_P, GOOD_Y, groups=[0, math.nan, 1]),
     "groups"),
    (lambda: M.bootstrap_ci(M.brier_score, GOOD_P, GOOD_Y, n_boot=0), "n_boot"),
    (lambda: M.bootstrap_ci(M.brier_score, GOOD_P, GOOD_Y, seed=-1), "seed"),
    (lambda: M.bootstrap_ci("brier", GOOD_P, GOOD_Y), "metric_fn"),
    (lambda: M.summarize_probabilities(GOOD_P, GOOD_Y, min_count=0), "min_count"),
    (lambda: M.ellipse_coverage([1.0, math.nan]), "d2"),
    (lambda: M.ellipse_coverage([1.0, -0.5]), "d2"),
    (lambda: M.ellipse_coverage([[1.0]]), "d2"),
    (lambda: M.ellipse_coverage([1.0], levels=()), "levels"),
    (lambda: M.ellipse_coverage([1.0], levels=(1, -2)), "levels"),
    (lambda: M.expected_gaussian_coverage(0.0), "level"),
])
def test_parameters_are_validated(call, name):
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        call()


X1, M1, C1 = np.zeros((1, 2)), np.zeros((1, 2)), np.eye(2)[None]


@pytest.mark.parametrize("fn", [M.mahalanobis_sq, M.gaussian_nll, M.summarize_crossing])
@pytest.mark.parametrize("x,mean,cov,name", [
    (np.zeros(2), M1, C1, "x"),
    (np.zeros((1, 3)), M1, C1, "x"),
    ([[math.nan, 0.0]], M1, C1, "x"),
    (X1, np.zeros((2, 2)), C1, "mean"),
    (X1, [[0.0, math.inf]], C1, "mean"),
    (X1, M1, np.eye(3)[None], "cov"),
    (X1, M1, np.eye(2)[None].repeat(2, axis=0), "cov"),
    (X1, M1, [[[1.0, 0.5], [0.0, 1.0]]], "cov"),  # not symmetric
    (X1, M1, [[[1.0, 2.0], [2.0, 1.0]]], "cov"),  # indefinite
    (X1, M1, [[[-1.0, 0.0], [0.0, 1.0]]], "cov"),
    (X1, M1, [[[math.nan, 0.0], [0.0, 1.0]]], "cov"),
])
def test_crossing_inputs_are_validated(fn, x, mean, cov, name):
    with pytest.raises(ValueError, match=rf"^{name} "):
        fn(x, mean, cov)


@pytest.mark.parametrize("floor", [0.0, -1.0, math.nan, "1e-6"])
def test_cov_floor_is_validated(floor):
    with pytest.raises(ValueError, match=r"^cov_floor "):
        M.gaussian_nll(X1, M1, C1, cov_floor=floor)


# ----------------------------------------------------------------------------- plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _png_size(path):
    head = path.read_bytes()[:24]
    assert head[:8] == PNG_MAGIC and head[12:16] == b"IHDR"
    return struct.unpack(">II", head[16:24])


@pytest.fixture(scope="module")
def plots():
    pytest.importorskip("matplotlib")
    from hrnav_env.calibration import plots

    return plots


def test_reliability_diagram_writes_an_800x600_png(plots, tmp_path):
    p, y = _random_pairs(30, n=3000)
    curves = {"calibrated": M.reliability_table(p, y), "squared": M.reliability_table(p**2, y),
              "coarse": M.reliability_table(p, y, n_bins=4)}
    out = plots.reliability_diagram(curves, tmp_path / "rel.png", title="test")
    assert out == tmp_path / "rel.png"
    assert _png_size(out) == (800, 600)
    assert out.stat().st_size > 5000


def test_coverage_plot_writes_an_800x600_png(plots, tmp_path):
    x, mean, cov = _gaussians(31, 500)
    rows = {"ut": M.summarize_crossing(x, mean, cov),
            "mean only": M.summarize_crossing(x, mean, np.zeros((2, 2))),
            "no count": {"coverage_1sigma": 0.3, "coverage_2sigma": 0.8}}
    out = plots.coverage_plot(rows, str(tmp_path / "cov.png"))
    assert _png_size(tmp_path / "cov.png") == (800, 600)
    listed = [dict(r, method=k) for k, r in rows.items()]
    out2 = plots.coverage_plot(listed, tmp_path / "cov2.png")
    assert out.stat().st_size > 5000 and _png_size(out2) == (800, 600)


def test_plot_paths_and_inputs_are_checked(plots, tmp_path):
    p, y = _random_pairs(32, n=100)
    curves = {"a": M.reliability_table(p, y)}
    rows = {"a": {"coverage_1sigma": 0.4, "coverage_2sigma": 0.9}}
    for draw, good in ((plots.reliability_diagram, curves), (plots.coverage_plot, rows)):
        with pytest.raises(ValueError, match="does not exist"):
            draw(good, tmp_path / "missing" / "f.png")
        with pytest.raises(ValueError, match=r"\.png"):
            draw(good, tmp_path / "f.pdf")
        (tmp_path / "d.png").mkdir(exist_ok=True)
        with pytest.raises(ValueError, match="directory"):
            draw(good, tmp_path / "d.png")
    assert not list(tmp_path.glob("*.pdf")) and not (tmp_path / "missing").exists()
    with pytest.raises(ValueError, match="curves"):
        plots.reliability_diagram({}, tmp_path / "x.png")
    with pytest.raises(ValueError, match="curves"):
        plots.reliability_diagram({"a": {"count": [1]}}, tmp_path / "x.png")
    with pytest.raises(ValueError, match="rows"):
        plots.coverage_plot({"a": {"coverage_1sigma": 1.5, "coverage_2sigma": 0.9}},
                            tmp_path / "x.png")
    with pytest.raises(ValueError, match="rows"):
        plots.coverage_plot([{"coverage_1sigma": 0.4}], tmp_path / "x.png")


def test_package_imports_without_matplotlib():
    import subprocess
    import sys

    code = ("import sys; sys.modules['matplotlib'] = None; "
            "import hrnav_env.calibration.metrics, hrnav_env.calibration.plots")
    subprocess.run([sys.executable, "-c", code], check=True)
