"""Statistical linearization and the sigma-point transformation (Sections 4-5)."""

import numpy as np
import pytest
from conftest import PAPER_X, heading_cov, random_geometry
from filterpy.kalman import JulierSigmaPoints, MerweScaledSigmaPoints
from filterpy.kalman import unscented_transform as fp_unscented_transform
from hypothesis import given
from hypothesis import strategies as st

from hrnav_env.core import (
    crossing_jacobian,
    crossing_point,
    linearize,
    sigma_points,
    std_and_rho,
    unscented_transform,
)
from hrnav_env.core.linearization import output_from_abc, paper_abc


def crossing_fn(x):
    return crossing_point(x).point


# --- the paper's numbers -------------------------------------------------------------

def test_paper_two_inputs_linearization():
    mean, cov = linearize(PAPER_X, heading_cov(0.02, 0.02))
    std, rho = std_and_rho(cov)
    np.testing.assert_allclose(mean, [0.350, 7.770], atol=1e-3)
    np.testing.assert_allclose(std, [0.145, 0.125], atol=1e-3)
    assert abs(rho - 0.605) < 1e-3


def test_paper_six_inputs_linearization():
    _, cov = linearize(PAPER_X, heading_cov(0.02, 0.02, pos_std=0.02))
    std, _ = std_and_rho(cov)
    np.testing.assert_allclose(std, [0.146, 0.127], atol=1e-3)


def test_paper_sigma_point_two_inputs_matches_table2():
    # Table 2, row "2 inputs": computed std 0.145 / 0.126, P = [[0.0213, 0.0114], [., 0.0159]]
    # (the printed P is 2-4 % above its own stds squared; we match the stds)
    _, cov = unscented_transform(crossing_fn, PAPER_X, heading_cov(0.02, 0.02))
    std, _ = std_and_rho(cov)
    np.testing.assert_allclose(std, [0.145, 0.126], atol=1.5e-3)
    np.testing.assert_allclose(cov, [[0.0213, 0.0114], [0.0114, 0.0159]], rtol=0.05)


def test_paper_abc_route_equals_covariance_route():
    # eq 16-24: invert J~, build A, B, C, read off stds and rho
    rng = np.random.default_rng(5)
    for x in [PAPER_X, *random_geometry(rng, 20)]:
        s1, s2 = rng.uniform(0.005, 0.1, 2)
        jt = crossing_jacobian(x)[:, :2]
        a, b, c = paper_abc(np.linalg.inv(jt), np.array([s1**2, s2**2]))
        std_abc, rho_abc = output_from_abc(a, b, c)
        std, rho = std_and_rho(linearize(x, heading_cov(s1, s2))[1])
        np.testing.assert_allclose(std_abc, std, rtol=1e-9)
        np.testing.assert_allclose(rho_abc, rho, atol=1e-9)


# --- oracles -------------------------------------------------------------------------

def test_linearization_equals_finite_difference_propagation():
    rng = np.random.default_rng(2)
    for x in random_geometry(rng, 20):
        a = rng.normal(size=(6, 6)) * 0.03
        cov = a @ a.T
        steps = np.eye(6) * 1e-6
        jf = np.stack([(crossing_fn(x + e) - crossing_fn(x - e)) / 2e-6 for e in steps], -1)
        np.testing.assert_allclose(linearize(x, cov)[1], jf @ cov @ jf.T, rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize("alpha", [0.1, 0.3, 1.0])
def test_sigma_points_equal_filterpy(alpha):
    rng = np.random.default_rng(int(alpha * 10))
    for x in random_geometry(rng, 10):
        a = rng.normal(size=(6, 6)) * 0.05
        cov = a @ a.T + 1e-4 * np.eye(6)
        sp = MerweScaledSigmaPoints(6, alpha=alpha, beta=2.0, kappa=0.0)
        pts = sp.sigma_points(x, cov)
        ours, wm, wc = sigma_points(x, cov, alpha=alpha)
        np.testing.assert_allclose(ours, pts, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(wm, sp.Wm, rtol=1e-12)
        np.testing.assert_allclose(wc, sp.Wc, rtol=1e-12)
        fm, fcov = fp_unscented_transform(crossing_fn(pts), sp.Wm, sp.Wc)
        m, c = unscented_transform(crossing_fn, x, cov, alpha=alpha)
        np.testing.assert_allclose(m, fm, rtol=0, atol=1e-9)
        np.testing.assert_allclose(c, fcov, rtol=0, atol=1e-9)


def test_julier_points_equal_filterpy():
    rng = np.random.default_rng(11)
    for x in random_geometry(rng, 5):
        cov = np.diag(rng.uniform(1e-4, 4e-3, 6))
        sp = JulierSigmaPoints(6, kappa=1.0)
        fm, fcov = fp_unscented_transform(crossing_fn(sp.sigma_points(x, cov)), sp.Wm, sp.Wc)
        m, c = unscented_transform(crossing_fn, x, cov, kind="julier", kappa=1.0)
        np.testing.assert_allclose(m, fm, atol=1e-9)
        np.testing.assert_allclose(c, fcov, atol=1e-9)


def test_small_alpha_is_stable():
    # alpha = 1e-3 (the paper's) against the same eq 42 summed in extended precision:
    # the centred accumulation stays within 1e-9 while a float64 naive sum drifts.
    x = PAPER_X
    cov = heading_cov(0.02, 0.02, 0.02)
    pts, wm, wc = sigma_points(x, cov, alpha=1e-3)
    y = crossing_fn(pts).astype(np.longdouble)
    wm_l, wc_l = wm.astype(np.longdouble), wc.astype(np.longdouble)
    ref_m = wm_l @ y
    d = y - ref_m
    ref_c = (d.T * wc_l) @ d
    m, c = unscented_transform(crossing_fn, x, cov, alpha=1e-3)
    np.testing.assert_allclose(m, ref_m.astype(float), atol=1e-9)
    np.testing.assert_allclose(c, ref_c.astype(float), atol=1e-9)


def test_zero_variance_inputs_use_fewer_points():
    # 2 uncertain inputs -> 5 points with the weights of n = 2 (filterpy on the 2-D problem)
    x = PAPER_X
    calls = []

    def fn(p):
        calls.append(p.shape[-2])
        return crossing_fn(p)

    _, c6 = unscented_transform(fn, x, heading_cov(0.02, 0.03), alpha=0.5)
    assert calls == [5]
    sp = MerweScaledSigmaPoints(2, alpha=0.5, beta=2.0, kappa=0.0)
    pts2 = sp.sigma_points(x[:2], np.diag([0.02**2, 0.03**2]))
    full = np.tile(x, (5, 1))
    full[:, :2] = pts2
    _, fcov = fp_unscented_transform(crossing_fn(full), sp.Wm, sp.Wc)
    np.testing.assert_allclose(c6, fcov, atol=1e-12)
    calls.clear()
    unscented_transform(fn, x, heading_cov(0.02, 0.03, 0.01))
    assert calls == [13]


def test_methods_agree_with_monte_carlo_for_small_noise():
    rng = np.random.default_rng(7)
    n = 200_000
    for x in [PAPER_X, *random_geometry(rng, 3)]:
        cov = heading_cov(0.01, 0.01, 0.01)
        samples = rng.multivariate_normal(x, cov, size=n)
        pts = crossing_fn(samples)
        mc_cov = np.cov(pts.T)
        # standard error of a sample variance ~ var * sqrt(2/n); allow 5 of them
        se = np.sqrt(2.0 / n) * np.sqrt(np.outer(np.diag(mc_cov), np.diag(mc_cov)))
        for est in (linearize(x, cov)[1], unscented_transform(crossing_fn, x, cov)[1]):
            assert np.all(np.abs(est - mc_cov) <= 5 * se + 0.02 * np.abs(mc_cov)), (est, mc_cov)


# --- invariants ----------------------------------------------------------------------

finite = st.floats(-8, 8, allow_nan=False)


@given(
    st.lists(finite, min_size=6, max_size=6),
    st.lists(st.floats(0.0, 0.1), min_size=6, max_size=6),
    st.floats(-0.9, 0.9),
)
def test_output_covariance_symmetric_psd_and_finite(x, stds, corr):
    x = np.array(x)
    stds = np.array(stds)
    cov = np.diag(stds**2)
    cov[0, 1] = cov[1, 0] = corr * stds[0] * stds[1]
    for fn in (lambda: linearize(x, cov), lambda: unscented_transform(crossing_fn, x, cov)):
        m, c = fn()
        assert np.all(np.isfinite(m)) and np.all(np.isfinite(c))
        np.testing.assert_array_equal(c, c.T)
        assert np.linalg.eigvalsh(c).min() >= -1e-9 * max(1.0, np.abs(c).max())


def test_batching_equals_looping_with_mixed_known_inputs():
    rng = np.random.default_rng(9)
    x = random_geometry(rng, 6).reshape(2, 3, 6)
    covs = np.zeros((2, 3, 6, 6))
    for idx in np.ndindex(2, 3):
        stds = rng.uniform(0.005, 0.05, 6)
        stds[rng.random(6) < 0.4] = 0.0  # different known inputs per problem
        covs[idx] = np.diag(stds**2)
    m, c = unscented_transform(crossing_fn, x, covs)
    _ml, cl = linearize(x, covs)
    for idx in np.ndindex(2, 3):
        mi, ci = unscented_transform(crossing_fn, x[idx], covs[idx])
        np.testing.assert_allclose(m[idx], mi, atol=1e-12)
        np.testing.assert_allclose(c[idx], ci, atol=1e-15)
        _mli, cli = linearize(x[idx], covs[idx])
        np.testing.assert_allclose(cl[idx], cli, atol=1e-15)


@pytest.mark.parametrize(
    "cov, match",
    [
        (np.diag([-1e-4, 1, 1, 1, 1, 1]), "non-negative"),
        (np.full((6, 6), np.nan), "finite"),
        (np.eye(5), "shape"),
        (np.eye(6) + np.triu(np.ones((6, 6)), 1) * 0.1, "symmetric"),
        (np.eye(6) + 2.0 * (np.eye(6, k=1) + np.eye(6, k=-1)), "positive semi-definite"),
        (np.diag([0, 1, 1, 1, 1, 1.0]) + 0.5 * (np.eye(6, k=1) + np.eye(6, k=-1)),
         "positive semi-definite"),
    ],
)
def test_bad_covariance(cov, match):
    with pytest.raises(ValueError, match=match):
        linearize(PAPER_X, cov)
    with pytest.raises(ValueError, match=match):
        unscented_transform(crossing_fn, PAPER_X, cov)


def test_bad_alpha_and_kind():
    with pytest.raises(ValueError, match="alpha"):
        unscented_transform(crossing_fn, PAPER_X, heading_cov(0.02, 0.02), alpha=0.0)
    with pytest.raises(ValueError, match="kind"):
        unscented_transform(crossing_fn, PAPER_X, heading_cov(0.02, 0.02), kind="cubature")
