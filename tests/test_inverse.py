"""Inverse task (paper Section 4.2.3, 5.6): heading noise from a wanted crossing uncertainty."""

import numpy as np
import pytest
from conftest import PAPER_X, heading_cov, random_geometry
from hypothesis import given, settings
from hypothesis import strategies as st

from hrnav_env.core.geometry import _crossing_unchecked
from hrnav_env.core.inverse import (
    DEGENERATE,
    NEGATIVE_PHI_H,
    NEGATIVE_PHI_R,
    OK,
    PARALLEL,
    POSITION_NOISE,
    REASONS,
    inverse_map_transform,
    linearization_inverse,
    linearization_inverse_cov,
    linearization_inverse_eq28,
    max_equal_heading_std,
    sigma_point_inverse,
)
from hrnav_env.core.linearization import linearize, std_and_rho
from hrnav_env.core.sigma_points import unscented_transform


def _crossing(points):
    return _crossing_unchecked(points, 1e-6).point


def _geometries(seed, n):
    """Random crossings ahead at an angle, away from the mirror geometry sin(phi_R+phi_H)=0."""
    rng = np.random.default_rng(seed)
    x = random_geometry(rng, 4 * n)
    x = x[np.abs(np.sin(x[:, 0] + x[:, 1])) > 0.2][:n]
    assert len(x) == n
    return x, rng


def _heading_covs(std):
    cov = np.zeros((*std.shape[:-1], 6, 6))
    cov[..., 0, 0] = std[..., 0] ** 2
    cov[..., 1, 1] = std[..., 1] ** 2
    return cov


def _position_cov(std):
    return np.eye(4) * std**2


def _all_finite(result):
    for name, value in vars(result).items():
        if name == "reason":
            continue
        assert np.all(np.isfinite(np.asarray(value, dtype=np.float64))), name


# ------------------------------------------------------------------ round trips


def test_paper_scenario_round_trip():
    _, p = linearize(PAPER_X, heading_cov(0.02, 0.02))
    std, _ = std_and_rho(p)
    np.testing.assert_allclose(std, [0.145, 0.125], atol=1e-3)
    for inverse in (linearization_inverse, linearization_inverse_eq28):
        res = inverse(PAPER_X, std)
        assert res.feasible and res.code == OK and res.reason == "ok"
        np.testing.assert_allclose(res.input_std, [0.02, 0.02], rtol=1e-10)
    _, p_ut = unscented_transform(_crossing, PAPER_X, heading_cov(0.02, 0.02))
    std_ut, rho_ut = std_and_rho(p_ut)
    res = sigma_point_inverse(PAPER_X, std_ut)
    assert res.feasible and res.converged
    np.testing.assert_allclose(res.input_std, [0.02, 0.02], rtol=1e-8)
    np.testing.assert_allclose(res.rho, rho_ut, rtol=1e-8)


def test_linearization_round_trip_random():
    x, rng = _geometries(0, 200)
    std_in = rng.uniform(0.005, 0.2, (len(x), 2))
    _, p = linearize(x, _heading_covs(std_in))
    std_out, rho = std_and_rho(p)
    res = linearization_inverse(x, std_out)
    assert res.input_std.shape == (200, 2) and res.reason.shape == (200,)
    assert np.all(res.feasible)
    np.testing.assert_allclose(res.input_std, std_in, rtol=1e-6)
    np.testing.assert_allclose(res.rho, rho, atol=1e-9)


def test_sigma_point_round_trip_random():
    x, rng = _geometries(1, 60)
    std_in = rng.uniform(0.005, 0.2, (len(x), 2))
    _, p = unscented_transform(_crossing, x, _heading_covs(std_in))
    std_out, rho = std_and_rho(p)
    res = sigma_point_inverse(x, std_out)
    assert np.all(res.feasible) and np.all(res.converged)
    assert np.all(res.residual <= 1e-8)
    np.testing.assert_allclose(res.input_std, std_in, rtol=1e-6)
    np.testing.assert_allclose(res.output_std, std_out, rtol=1e-8)
    np.testing.assert_allclose(res.rho, rho, atol=1e-8)


def test_sigma_point_differs_from_linearization_for_large_noise():
    # the inverse is of the transformation actually used, not of the linearization
    _, p = unscented_transform(_crossing, PAPER_X, heading_cov(0.2, 0.2))
    std_out, _ = std_and_rho(p)
    sp = sigma_point_inverse(PAPER_X, std_out)
    lin = linearization_inverse(PAPER_X, std_out)
    np.testing.assert_allclose(sp.input_std, [0.2, 0.2], rtol=1e-8)
    assert np.max(np.abs(lin.input_std - 0.2)) > 1e-4


def test_batch_broadcast_matches_loop():
    x, rng = _geometries(2, 4)
    xb = np.broadcast_to(x, (3, 4, 6))
    target = rng.uniform(0.05, 0.5, (4, 2))
    for fn in (linearization_inverse, linearization_inverse_eq28, sigma_point_inverse):
        res = fn(xb, target)
        assert res.input_std.shape == (3, 4, 2)
        assert res.feasible.shape == res.code.shape == res.reason.shape == (3, 4)
        for j in range(4):
            one = fn(x[j], target[j])
            np.testing.assert_allclose(res.input_std[1, j], one.input_std, rtol=1e-12)
            assert res.code[2, j] == one.code and res.reason[0, j] == one.reason


# ------------------------------------------------------------------ eq 28


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), s1=st.floats(0.01, 1.0), s2=st.floats(0.01, 1.0))
def test_eq28_agrees_with_linear_system(seed, s1, s2):
    x, _ = _geometries(seed, 1)
    a = linearization_inverse(x[0], [s1, s2])
    b = linearization_inverse_eq28(x[0], [s1, s2])
    assert a.code == b.code
    if a.feasible:
        np.testing.assert_allclose(b.input_std, a.input_std, rtol=1e-9)
        np.testing.assert_allclose(b.rho, a.rho, atol=1e-9)


def test_eq28_batch_covers_feasible_and_infeasible():
    x, rng = _geometries(3, 300)
    target = rng.uniform(0.01, 1.0, (len(x), 2))
    a = linearization_inverse(x, target)
    b = linearization_inverse_eq28(x, target)
    assert 0.1 < a.feasible.mean() < 0.9
    np.testing.assert_array_equal(a.code, b.code)
    f = a.feasible
    np.testing.assert_allclose(b.input_std[f], a.input_std[f], rtol=1e-9)
    np.testing.assert_allclose(b.rho[f], a.rho[f], atol=1e-9)
    assert np.all(b.input_std[~f] == 0.0) and np.all(b.rho[~f] == 0.0)


# ------------------------------------------------------------------ infeasible targets


def test_infeasible_target_is_flagged_not_nan():
    # std_xc large with std_yc tiny: the paper geometry couples them (rho ~ 0.6)
    target = [0.3, 0.01]
    for fn in (linearization_inverse, linearization_inverse_eq28, sigma_point_inverse):
        res = fn(PAPER_X, target)
        assert not res.feasible
        assert res.code in (NEGATIVE_PHI_R, NEGATIVE_PHI_H)
        assert isinstance(res.reason, str) and "negative variance" in res.reason
        _all_finite(res)
        assert np.all(res.input_std >= 0.0)
    lin = linearization_inverse(PAPER_X, target)
    assert np.sum(lin.input_std == 0.0) == 1  # nearest fit: one heading std 0


def test_infeasible_nearest_fit_is_the_best_nonnegative_fit():
    res = linearization_inverse(PAPER_X, [0.3, 0.01])
    _, p = linearize(PAPER_X, heading_cov(*res.input_std))
    best = np.sum((np.diag(p) - np.array([0.3, 0.01]) ** 2) ** 2)
    rng = np.random.default_rng(4)
    for v in rng.uniform(0.0, 0.05, (200, 2)) ** 2:
        _, q = linearize(PAPER_X, heading_cov(*np.sqrt(v)))
        assert np.sum((np.diag(q) - np.array([0.3, 0.01]) ** 2) ** 2) >= best - 1e-15


def test_mixed_batch_reasons():
    res = linearization_inverse(np.stack([PAPER_X, PAPER_X]), [[0.145, 0.125], [0.3, 0.01]])
    np.testing.assert_array_equal(res.feasible, [True, False])
    assert res.reason[0] == "ok" and res.reason[1] == REASONS[res.code[1]]


def test_parallel_and_degenerate_geometry():
    parallel = np.array([0.5, 0.5, 0.0, 0.0, 1.0, 3.0])
    # mirror geometry: phi_R + phi_H = pi, crossing at the origin ahead of both
    phi_r, phi_h = np.pi / 3, 2 * np.pi / 3
    mirror = np.array([phi_r, phi_h, -4 * np.cos(phi_r), -4 * np.sin(phi_r),
                       -6 * np.cos(phi_h), -6 * np.sin(phi_h)])
    for geom, code in ((parallel, PARALLEL), (mirror, DEGENERATE)):
        for fn in (linearization_inverse, linearization_inverse_eq28, sigma_point_inverse):
            res = fn(geom, [0.1, 0.1])
            assert not res.feasible and res.code == code
            assert np.all(res.input_std == 0.0)
            _all_finite(res)
    # the full covariance separates the headings even in the mirror geometry
    _, p = linearize(mirror, heading_cov(0.03, 0.01))
    fit = linearization_inverse_cov(mirror, p)
    assert fit.feasible and fit.exact
    np.testing.assert_allclose(fit.input_std, [0.03, 0.01], rtol=1e-8)
    assert linearization_inverse_cov(parallel, np.eye(2) * 0.01).code == PARALLEL


def test_agent_on_crossing_and_crossing_behind():
    on = PAPER_X.copy()
    on[2:4] = _crossing(PAPER_X)  # the robot's heading no longer moves the crossing
    for fn in (linearization_inverse, linearization_inverse_eq28, sigma_point_inverse):
        assert fn(on, [0.1, 0.1]).code == DEGENERATE
    # a crossing behind the robot: the inverse still holds, only crossing_valid says so
    behind = PAPER_X.copy()
    behind[0] += np.pi
    cov = heading_cov(0.03, 0.01)
    _, p = linearize(behind, cov)
    res = linearization_inverse(behind, np.sqrt(np.diag(p)))
    assert res.feasible and not res.crossing_valid
    np.testing.assert_allclose(res.input_std, [0.03, 0.01], rtol=1e-9)
    mean, q = inverse_map_transform(behind, unscented_transform(_crossing, behind, cov)[1])
    np.testing.assert_allclose(mean, behind[:2], atol=1e-3)  # branch of the mean heading
    np.testing.assert_allclose(np.sqrt(np.diag(q)), [0.03, 0.01], rtol=1e-3)


# ------------------------------------------------------------------ full covariance


def test_covariance_fit_exact_and_least_squares():
    x, rng = _geometries(5, 50)
    std_in = rng.uniform(0.005, 0.2, (len(x), 2))
    _, p = linearize(x, _heading_covs(std_in))
    fit = linearization_inverse_cov(x, p)
    assert np.all(fit.feasible) and np.all(fit.exact)
    np.testing.assert_allclose(fit.input_std, std_in, rtol=1e-7)
    # perturb the correlation: not reachable, least-squares fit with a residual
    q = p.copy()
    q[:, 0, 1] *= 0.7
    q[:, 1, 0] *= 0.7
    fit = linearization_inverse_cov(x, q)
    assert not np.any(fit.exact) and np.all(fit.residual > 0.0)
    _all_finite(fit)
    for k in range(5):
        if not fit.feasible[k]:
            continue
        for dv in rng.normal(0.0, 1e-3, (20, 2)) * fit.input_std[k] ** 2:
            v = np.maximum(fit.input_std[k] ** 2 + dv, 0.0)
            _, pk = linearize(x[k], heading_cov(*np.sqrt(v)))
            assert np.linalg.norm(q[k] - pk) >= fit.residual[k] - 1e-15


# ------------------------------------------------------------------ paper's eq 59 route


def test_inverse_map_transform():
    _, p = linearize(PAPER_X, heading_cov(0.02, 0.02))
    mean, q = inverse_map_transform(PAPER_X, p, method="linearization")
    np.testing.assert_allclose(mean, PAPER_X[:2])
    np.testing.assert_allclose(q, np.diag([4e-4, 4e-4]), atol=1e-15)
    _, p_ut = unscented_transform(_crossing, PAPER_X, heading_cov(0.02, 0.02))
    mean, q = inverse_map_transform(PAPER_X, p_ut)
    np.testing.assert_allclose(mean, PAPER_X[:2], atol=1e-3)
    np.testing.assert_allclose(np.sqrt(np.diag(q)), [0.02, 0.02], rtol=1e-3)
    # a covariance that no uncorrelated heading noise gives maps to correlated headings
    _, q = inverse_map_transform(PAPER_X, np.array([[0.0234, 0.0133], [0.0133, 0.0151]]))
    assert abs(q[0, 1]) > 1e-6


# ------------------------------------------------------------------ practical form


def _criterion_value(p, criterion):
    if criterion == "max_axis":
        return np.sqrt(np.max(np.diagonal(p, axis1=-2, axis2=-1), axis=-1))
    return np.sqrt(np.linalg.eigvalsh(p)[..., -1])


def _forward(x, sigma, pos_std, method):
    cov = _heading_covs(np.stack([sigma, sigma], axis=-1))
    cov[..., 2:, 2:] = _position_cov(pos_std)
    if method == "linearization":
        return linearize(x, cov)[1]
    return unscented_transform(_crossing, x, cov)[1]


@pytest.mark.parametrize("method", ["linearization", "sigma_point"])
@pytest.mark.parametrize("criterion", ["max_axis", "major_axis"])
@pytest.mark.parametrize("pos_std", [0.0, 0.02])
def test_max_equal_heading_std(method, criterion, pos_std):
    x, rng = _geometries(6, 12)
    bound = rng.uniform(0.1, 0.5, len(x))
    pos = _position_cov(pos_std) if pos_std else None
    res = max_equal_heading_std(x, bound, method, pos, criterion=criterion)
    assert np.all(res.feasible) and np.all(res.std > 0.0)
    np.testing.assert_allclose(res.output_std, bound, rtol=1e-8)
    at = _criterion_value(_forward(x, res.std, pos_std, method), criterion)
    np.testing.assert_allclose(at, bound, rtol=1e-8)
    previous = np.zeros(len(x))
    for f in (0.3, 0.6, 0.9, 0.999):  # smaller sigma: below the bound, increasing
        val = _criterion_value(_forward(x, f * res.std, pos_std, method), criterion)
        assert np.all(val < bound) and np.all(val > previous)
        previous = val
    above = _criterion_value(_forward(x, 1.001 * res.std, pos_std, method), criterion)
    assert np.all(above > bound)


def test_max_equal_heading_std_paper_and_infeasible():
    lin = max_equal_heading_std(PAPER_X, 0.145)
    sp = max_equal_heading_std(PAPER_X, 0.145, "sigma_point")
    assert lin.feasible and sp.feasible
    np.testing.assert_allclose(lin.std, 0.02, rtol=2e-3)  # std_xc = 0.145 at 0.02 rad
    np.testing.assert_allclose(sp.std, lin.std, rtol=1e-4)
    # position noise alone exceeds the bound
    for method in ("linearization", "sigma_point"):
        for criterion in ("max_axis", "major_axis"):
            res = max_equal_heading_std(PAPER_X, 0.05, method, _position_cov(0.5),
                                        criterion=criterion)
            assert not res.feasible and res.code == POSITION_NOISE and res.std == 0.0
            assert "position noise" in res.reason
            _all_finite(res)
    res = max_equal_heading_std(np.stack([PAPER_X, PAPER_X]), [0.05, 10.0], "linearization",
                                _position_cov(0.5))
    np.testing.assert_array_equal(res.feasible, [False, True])
    parallel = np.array([0.5, 0.5, 0.0, 0.0, 1.0, 3.0])
    for method in ("linearization", "sigma_point"):
        res = max_equal_heading_std(parallel, 0.1, method)
        assert not res.feasible and res.code == PARALLEL and res.std == 0.0
        _all_finite(res)


# ------------------------------------------------------------------ validation


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: linearization_inverse(PAPER_X[:5], [0.1, 0.1]), "x"),
        (lambda: linearization_inverse([np.nan, *PAPER_X[1:]], [0.1, 0.1]), "x"),
        (lambda: linearization_inverse(PAPER_X, [0.1, 0.0]), "output_std"),
        (lambda: linearization_inverse(PAPER_X, [0.1, -1.0]), "output_std"),
        (lambda: linearization_inverse(PAPER_X, [0.1, np.inf]), "output_std"),
        (lambda: linearization_inverse(PAPER_X, [0.1, 0.1, 0.1]), "output_std"),
        (lambda: linearization_inverse_eq28(PAPER_X, [np.nan, 0.1]), "output_std"),
        (lambda: linearization_inverse(np.zeros((3, 6)) + PAPER_X, np.ones((2, 2))),
         "output_std"),
        (lambda: linearization_inverse_cov(PAPER_X, [[0.01, 0.02], [0.0, 0.01]]), "output_cov"),
        (lambda: linearization_inverse_cov(PAPER_X, np.zeros((2, 2))), "output_cov"),
        (lambda: sigma_point_inverse(PAPER_X, [0.1, 0.1], max_iter=0), "max_iter"),
        (lambda: sigma_point_inverse(PAPER_X, [0.1, 0.1], kind="foo"), "kind"),
        (lambda: sigma_point_inverse(PAPER_X, [0.1, 0.1], rtol=0.0), "rtol"),
        (lambda: max_equal_heading_std(PAPER_X, 0.1, "newton"), "method"),
        (lambda: max_equal_heading_std(PAPER_X, 0.1, criterion="minor"), "criterion"),
        (lambda: max_equal_heading_std(PAPER_X, 0.0), "max_output_std"),
        (lambda: max_equal_heading_std(PAPER_X, np.nan), "max_output_std"),
        (lambda: max_equal_heading_std(PAPER_X, 0.1, position_cov=np.eye(6)), "position_cov"),
        (lambda: inverse_map_transform(PAPER_X, np.eye(2), method="exact"), "method"),
    ],
)
def test_bad_input_raises(call, name):
    with pytest.raises(ValueError, match=name):
        call()
