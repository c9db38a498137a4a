"""Monte Carlo reference of the crossing point ("measured" in the paper's Section 6)."""

import numpy as np
import pytest
from conftest import PAPER_X, heading_cov, random_geometry

from hrnav_env.core._checks import psd_cholesky
from hrnav_env.core.geometry import crossing_jacobian, crossing_point
from hrnav_env.core.monte_carlo import (
    MAD_TO_STD,
    MonteCarloResult,
    monte_carlo_crossing,
    robust_moments,
    sample_moments,
)

FIELDS = ("mean", "cov", "std", "rho", "mean_se", "cov_se", "std_se", "valid_fraction",
          "n_used", "parallel_margin", "robust_location", "robust_std", "robust_rho",
          "robust_cov", "robust_location_se", "robust_std_se")


def linearized(mean, cov):
    j = crossing_jacobian(mean)
    p = j @ cov @ j.T
    std = np.sqrt(np.diag(p))
    return p, std, p[0, 1] / (std[0] * std[1])


def _std_rho(cov):
    std = np.sqrt(np.diag(cov))
    return std, cov[0, 1] / (std[0] * std[1])


# ----------------------------------------------------------------------------- paper scenario


@pytest.mark.parametrize("pos_std", [0.0, 0.02])
def test_paper_scenario_agrees_with_linearization(pos_std):
    cov = heading_cov(0.02, 0.02, pos_std)
    res = monte_carlo_crossing(PAPER_X, cov, 100_000, seed=1)
    _, std_lin, rho_lin = linearized(PAPER_X, cov)
    assert res.valid_fraction == 1.0 and res.n_used == 100_000
    assert res.parallel_margin > 40  # far from parallel: plain statistics are meaningful
    # plain and robust stds within 4 standard errors of J S J^T
    assert np.all(np.abs(res.std - std_lin) < 4 * res.std_se), (res.std, std_lin, res.std_se)
    assert np.all(np.abs(res.robust_std - std_lin) < 4 * res.robust_std_se)
    # correlation: se(rho) ~ (1 - rho^2) / sqrt(N) for the plain one; robust GK ~3x noisier
    se_rho = (1 - rho_lin**2) / np.sqrt(res.n_used)
    assert abs(res.rho - rho_lin) < 4 * se_rho
    assert abs(res.robust_rho - rho_lin) < 12 * se_rho
    # the mean (and median) sit on the crossing of the mean paths
    xc = crossing_point(PAPER_X).point
    assert np.all(np.abs(res.mean - xc) < 4 * res.mean_se + 1e-3)
    if pos_std == 0.0:  # the paper's 2-input numbers (Section 6, Table 2)
        np.testing.assert_allclose(res.std, [0.145, 0.125], atol=0.002)
        np.testing.assert_allclose(res.rho, 0.605, atol=0.01)
        np.testing.assert_allclose(res.robust_std, [0.145, 0.125], atol=0.002)


def test_linear_case_is_exact_within_standard_errors():
    # known headings, noisy correlated positions: the crossing is linear in the positions
    # (eq 5, x_c = A_RH x_RH), so J S J^T is the exact covariance and x_c(mean) the exact mean
    rng = np.random.default_rng(0)
    a = rng.standard_normal((4, 4))
    s_pos = 0.05 * (a @ a.T / 4 + 0.3 * np.eye(4))
    cov = np.zeros((6, 6))
    cov[2:, 2:] = s_pos
    exact, std_exact, rho_exact = linearized(PAPER_X, cov)
    res = monte_carlo_crossing(PAPER_X, cov, 50_000, seed=3)
    xc = crossing_point(PAPER_X).point
    assert np.all(np.abs(res.mean - xc) < 4 * res.mean_se)
    assert np.all(np.abs(res.cov - exact) < 4 * res.cov_se), (res.cov, exact, res.cov_se)
    assert np.all(np.abs(res.cov - exact) < 1.5 * res.cov_se)  # typically ~1 se
    # robust estimates of a Gaussian sample agree as well
    assert np.all(np.abs(res.robust_std - std_exact) < 4 * res.robust_std_se)
    assert np.all(np.abs(res.robust_location - xc) < 4 * res.robust_location_se)
    assert abs(res.robust_rho - rho_exact) < 12 * (1 - rho_exact**2) / np.sqrt(res.n_used)


def test_zero_variance_inputs_stay_fixed():
    res = monte_carlo_crossing(PAPER_X, np.zeros((6, 6)), 1000, seed=0)
    xc = crossing_point(PAPER_X).point
    # every draw is exactly the crossing of the mean (the median is exact, the mean is a sum)
    np.testing.assert_array_equal(res.robust_location, xc)
    np.testing.assert_allclose(res.mean, xc, rtol=1e-13)
    assert np.all(np.abs(res.cov) < 1e-24)
    np.testing.assert_array_equal(res.robust_std, [0.0, 0.0])
    assert res.robust_rho == 0.0 and np.isinf(res.parallel_margin)


def test_matches_manual_sampling_and_definitions():
    # an independent re-implementation of the sampling and of every estimator's definition
    mean = PAPER_X
    cov = heading_cov(0.25, 0.2, 0.1)
    cov[0, 1] = cov[1, 0] = 0.01
    n = 20_000
    for valid_only in (False, True):
        res = monte_carlo_crossing(mean, cov, n, seed=9, valid_only=valid_only)
        z = np.random.default_rng(9).standard_normal((n, 6))
        x = mean + z @ psd_cholesky(cov)[0].T
        cr = crossing_point(x)
        assert res.valid_fraction == pytest.approx(cr.valid.mean(), abs=0)
        p = cr.point[cr.valid] if valid_only else cr.point
        assert res.n_used == len(p)
        np.testing.assert_allclose(res.mean, p.mean(axis=0), rtol=1e-12)
        np.testing.assert_allclose(res.cov, np.cov(p.T), rtol=1e-10)
        med = np.median(p, axis=0)
        s = MAD_TO_STD * np.median(np.abs(p - med), axis=0)
        u = (p - med) / s
        sp = MAD_TO_STD * np.median(np.abs(u.sum(1) - np.median(u.sum(1))))
        sm = MAD_TO_STD * np.median(np.abs((u[:, 0] - u[:, 1])
                                           - np.median(u[:, 0] - u[:, 1])))
        np.testing.assert_allclose(res.robust_location, med, rtol=1e-12)
        np.testing.assert_allclose(res.robust_std, s, rtol=1e-12)
        np.testing.assert_allclose(res.robust_rho, (sp**2 - sm**2) / (sp**2 + sm**2),
                                   rtol=1e-10)
        d = p - p.mean(0)
        se00 = np.sqrt((np.mean(d[:, 0] ** 4) - np.mean(d[:, 0] ** 2) ** 2) / len(p))
        np.testing.assert_allclose(res.cov_se[0, 0], se00, rtol=1e-8)
    assert 0.5 < res.valid_fraction < 1.0  # the case has invalid draws


# ----------------------------------------------------------------------------- seeds


def test_same_seed_same_numbers_different_seeds_differ():
    cov = heading_cov(0.05, 0.05, 0.02)
    a = monte_carlo_crossing(PAPER_X, cov, 5000, seed=42)
    b = monte_carlo_crossing(PAPER_X, cov, 5000, seed=42)
    c = monte_carlo_crossing(PAPER_X, cov, 5000, seed=43)
    g = monte_carlo_crossing(PAPER_X, cov, 5000, seed=np.random.default_rng(42))
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
        np.testing.assert_array_equal(getattr(a, f), getattr(g, f))
    assert not np.array_equal(a.mean, c.mean) and not np.array_equal(a.cov, c.cov)
    assert not np.array_equal(a.robust_std, c.robust_std)


# ----------------------------------------------------------------------------- robustness


def test_robust_equals_plain_for_gaussian_samples():
    rng = np.random.default_rng(1)
    n, rho, std = 200_000, 0.6, np.array([0.15, 0.12])
    c = np.array([[1.0, rho], [rho, 1.0]]) * np.outer(std, std)
    pts = np.array([0.3, 7.7]) + rng.standard_normal((n, 2)) @ np.linalg.cholesky(c).T
    loc, r_std, r_rho, r_cov, cnt = robust_moments(pts)
    mu, cov, _, _ = sample_moments(pts)
    p_std, p_rho = _std_rho(cov)
    se_std = 1.1664 * std / np.sqrt(n)
    assert cnt == n
    assert np.all(np.abs(r_std - p_std) < 4 * se_std)
    assert np.all(np.abs(r_std - std) < 4 * se_std)
    assert abs(r_rho - p_rho) < 12 * (1 - rho**2) / np.sqrt(n)
    assert np.all(np.abs(loc - mu) < 4 * 1.2533 * std / np.sqrt(n))
    np.testing.assert_allclose(r_cov, [[r_std[0] ** 2, r_rho * r_std[0] * r_std[1]],
                                       [r_rho * r_std[0] * r_std[1], r_std[1] ** 2]])
    assert np.linalg.eigvalsh(r_cov).min() >= 0.0


def test_robust_estimate_is_stable_where_the_plain_std_explodes():
    # 0.3 rad heading noise: near-parallel draws give a Cauchy-like tail (no finite variance)
    cov = heading_cov(0.3, 0.3)
    runs = [monte_carlo_crossing(PAPER_X, cov, 20_000, seed=s) for s in range(8)]
    assert runs[0].parallel_margin < 5
    plain = np.array([r.std for r in runs])
    robust = np.array([r.robust_std for r in runs])
    rrho = np.array([r.robust_rho for r in runs])
    # the plain sample std is dominated by the most extreme draws and varies wildly ...
    assert np.all(plain.max(axis=0) / plain.min(axis=0) > 1.5), plain
    assert np.all(plain.min(axis=0) > 2 * robust.max(axis=0))
    # ... while the robust scale and correlation agree to their sampling error (~1 %)
    assert np.all(robust.max(axis=0) / robust.min(axis=0) < 1.05), robust
    assert np.ptp(rrho) < 0.05
    rel_se = runs[0].robust_std_se / runs[0].robust_std
    assert np.all(robust.std(axis=0) / robust.mean(axis=0) < 2 * rel_se)


def test_valid_only_conditions_on_valid_crossings():
    cov = heading_cov(0.3, 0.3)
    a = monte_carlo_crossing(PAPER_X, cov, 20_000, seed=2)
    v = monte_carlo_crossing(PAPER_X, cov, 20_000, seed=2, valid_only=True)
    assert v.valid_only and not a.valid_only
    assert v.valid_fraction == a.valid_fraction < 1.0
    assert v.n_used == round(a.valid_fraction * 20_000) < a.n_used
    # all parallel paths: nothing valid, statistics undefined (NaN), fraction 0
    par = PAPER_X.copy()
    par[1] = par[0]
    e = monte_carlo_crossing(par, np.zeros((6, 6)), 100, seed=0, valid_only=True)
    assert e.valid_fraction == 0.0 and e.n_used == 0
    assert np.all(np.isnan(e.mean)) and np.all(np.isnan(e.robust_std))


# ----------------------------------------------------------------------------- batching


def test_batching_equals_looping_and_chunking():
    rng = np.random.default_rng(6)
    means = random_geometry(rng, 6)
    covs = np.stack([heading_cov(*rng.uniform(0.01, 0.1, 2), p) for p in
                     (0.0, 0.05, 0.0, 0.1, 0.02, 0.0)])
    n = 3000
    batch = monte_carlo_crossing(means.reshape(2, 3, 6), covs.reshape(2, 3, 6, 6), n, seed=5)
    small = monte_carlo_crossing(means.reshape(2, 3, 6), covs.reshape(2, 3, 6, 6), n, seed=5,
                                 chunk_size=1000)  # several problem chunks and sample blocks
    assert batch.mean.shape == (2, 3, 2) and batch.cov.shape == (2, 3, 2, 2)
    assert batch.rho.shape == (2, 3) and batch.robust_cov.shape == (2, 3, 2, 2)
    for i in range(6):
        one = monte_carlo_crossing(means[i], covs[i], n, seed=5)
        for f in FIELDS:
            for b in (batch, small):
                got = getattr(b, f).reshape(6, *np.shape(getattr(one, f)))[i]
                np.testing.assert_allclose(got, getattr(one, f), rtol=1e-12, atol=1e-15)
    # one covariance broadcast over many means
    shared = monte_carlo_crossing(means, covs[1], n, seed=5, robust=False)
    assert shared.robust_std is None and shared.mean.shape == (6, 2)
    np.testing.assert_allclose(shared.cov[1], batch.cov[0, 1], rtol=1e-12)


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(("kwargs", "name"), [
    (dict(mean=np.zeros(5)), "mean"),
    (dict(mean=np.array([0.0, np.nan, 0, 0, 1, 1])), "mean"),
    (dict(cov=np.eye(5)), "cov"),
    (dict(cov=-np.eye(6)), "cov"),
    (dict(cov=np.full((6, 6), np.inf)), "cov"),
    (dict(n_samples=1), "n_samples"),
    (dict(n_samples=10.5), "n_samples"),
    (dict(seed=-1), "seed"),
    (dict(seed="abc"), "seed"),
    (dict(robust="yes"), "robust"),
    (dict(valid_only=1), "valid_only"),
    (dict(parallel_tol=0.0), "parallel_tol"),
    (dict(chunk_size=0), "chunk_size"),
])
def test_bad_input_raises(kwargs, name):
    args = dict(mean=PAPER_X, cov=heading_cov(0.02, 0.02), n_samples=100)
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        monte_carlo_crossing(args.pop("mean"), args.pop("cov"), **args)


def test_result_type():
    res = monte_carlo_crossing(PAPER_X, heading_cov(0.02, 0.02), 100, robust=False)
    assert isinstance(res, MonteCarloResult) and res.n_samples == 100
    assert res.robust_location is None
    assert np.ndim(res.rho) == 0 and np.ndim(res.valid_fraction) == 0
