"""The entry point estimate_crossing: dispatch, scalar fast path, result object, bad input."""

import numpy as np
import pytest
from conftest import PAPER_X, heading_cov, random_geometry

from hrnav_env import estimate_crossing
from hrnav_env.core import linearize, std_and_rho, unscented_transform
from hrnav_env.core.geometry import crossing_point


def crossing_fn(x):
    return crossing_point(x).point


@pytest.mark.parametrize("method", ["linearization", "sigma_point"])
def test_scalar_fast_path_equals_batched(method):
    rng = np.random.default_rng(4)
    xs = random_geometry(rng, 15)
    for i, x in enumerate(xs):
        if i % 3 == 0:
            cov = heading_cov(*rng.uniform(0.005, 0.05, 2))
        elif i % 3 == 1:
            cov = heading_cov(*rng.uniform(0.005, 0.05, 2), pos_std=0.03)
        else:
            a = rng.normal(size=(6, 6)) * 0.03
            cov = a @ a.T
        single = estimate_crossing(x, cov, method)
        batch = estimate_crossing(x[None], cov[None], method)
        np.testing.assert_allclose(single.mean, batch.mean[0], atol=1e-9)
        # alpha = 1e-3 amplifies rounding of the images by ~1/alpha^2: ~1e-10 absolute
        np.testing.assert_allclose(single.cov, batch.cov[0], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(single.std, batch.std[0], rtol=1e-9)
        np.testing.assert_allclose(single.rho, batch.rho[0], atol=1e-9)
        assert bool(single.valid) == bool(batch.valid[0])
        np.testing.assert_allclose(single.s_robot, batch.s_robot[0], rtol=1e-12)


def test_scalar_path_with_correlated_headings_and_zero_positions():
    cov = heading_cov(0.03, 0.02)
    cov[0, 1] = cov[1, 0] = 0.5 * 0.03 * 0.02
    for method, ref in (("linearization", linearize(PAPER_X, cov)[1]),
                        ("sigma_point", unscented_transform(crossing_fn, PAPER_X, cov)[1])):
        np.testing.assert_allclose(estimate_crossing(PAPER_X, cov, method).cov, ref, atol=1e-12)


def test_result_fields_and_paper_values():
    est = estimate_crossing(PAPER_X, heading_cov(0.02, 0.02), "linearization")
    np.testing.assert_allclose(est.mean, [0.350, 7.770], atol=1e-3)
    np.testing.assert_allclose(est.std, [0.145, 0.125], atol=1e-3)
    assert abs(est.rho - 0.605) < 1e-3
    assert est.valid and est.method == "linearization"
    t_r, t_h = est.times(1.0, 2.0)
    assert np.isclose(t_r, est.s_robot) and np.isclose(t_h, est.s_human / 2.0)
    std, _rho = std_and_rho(est.cov)
    np.testing.assert_allclose(std, est.std)


def test_no_crossing_is_a_flag_with_finite_numbers():
    parallel = np.array([0.5, 0.5, 0.0, 0.0, 0.0, 2.0])
    for method in ("linearization", "sigma_point"):
        for x in (parallel, parallel[None]):
            est = estimate_crossing(x, heading_cov(0.02, 0.02), method)
            assert not np.any(est.valid)
            for v in (est.mean, est.cov, est.std, est.rho, est.s_robot, est.s_human):
                assert np.all(np.isfinite(v))


def test_known_inputs_give_zero_covariance():
    est = estimate_crossing(PAPER_X, np.zeros((6, 6)), "sigma_point")
    np.testing.assert_array_equal(est.cov, np.zeros((2, 2)))
    np.testing.assert_allclose(est.mean, crossing_point(PAPER_X).point)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"method": "kalman"}, "method must be one of"),
        ({"method": "sigma_point", "alpha": -1.0}, "alpha"),
        ({"method": "sigma_point", "alpha": 0.0}, "alpha"),
        ({"method": "linearization", "alpha": 0.5}, "unknown parameter"),
        ({"method": "sigma_point", "kind": "spherical"}, "kind"),
    ],
)
def test_bad_method_and_params(kwargs, match):
    with pytest.raises(ValueError, match=match):
        estimate_crossing(PAPER_X, heading_cov(0.02, 0.02), **kwargs)


@pytest.mark.parametrize("method", ["linearization", "sigma_point"])
@pytest.mark.parametrize("batched", [False, True])
def test_bad_inputs_name_the_parameter(method, batched):
    def run(mean, cov):
        if batched:
            mean, cov = np.asarray(mean)[None], np.asarray(cov)[None]
        return estimate_crossing(mean, cov, method)

    good = heading_cov(0.02, 0.02)
    with pytest.raises(ValueError, match="mean"):
        run(np.r_[PAPER_X[:5], np.nan], good)
    with pytest.raises(ValueError, match="mean"):
        run(PAPER_X[:4], good)
    with pytest.raises(ValueError, match="cov"):
        run(PAPER_X, good[:2, :2])
    bad = good.copy()
    bad[0, 0] = np.inf
    with pytest.raises(ValueError, match="cov must be finite"):
        run(PAPER_X, bad)
    bad = good.copy()
    bad[1, 1] = -1e-3
    with pytest.raises(ValueError, match="non-negative"):
        run(PAPER_X, bad)
    bad = good.copy()
    bad[0, 1] = 1e-3
    with pytest.raises(ValueError, match="symmetric"):
        run(PAPER_X, bad)
    bad = good.copy()
    bad[0, 1] = bad[1, 0] = 1e-3  # |rho| = 2.5
    with pytest.raises(ValueError, match="positive semi-definite"):
        run(PAPER_X, bad)


@pytest.mark.parametrize("method", ["linearization", "sigma_point", "fuzzy_linearization",
                                    "fuzzy_sigma_point"])
def test_empty_batch_gives_empty_results(method):
    est = estimate_crossing(np.zeros((0, 6)), np.zeros((0, 6, 6)), method)
    assert est.mean.shape == (0, 2) and est.cov.shape == (0, 2, 2)
    assert est.valid.shape == (0,) and est.std.shape == (0, 2)


def test_parallel_tol_reaches_the_fuzzy_model():
    from hrnav_env.core.fuzzy import get_model

    cov = heading_cov(0.02, 0.02)
    model = get_model(30.0, "gaussian", parallel_tol=0.5)
    expected = {
        "fuzzy_linearization": model.linearize(PAPER_X, cov),
        "fuzzy_sigma_point": unscented_transform(model.point, PAPER_X, cov),
    }
    for method, (mean, out_cov) in expected.items():
        est = estimate_crossing(PAPER_X, cov, method, sector_deg=30, parallel_tol=0.5)
        assert np.allclose(est.mean, mean, rtol=0, atol=1e-12)
        assert np.allclose(est.cov, out_cov, rtol=1e-9, atol=1e-15)
        # a different tolerance is a different model, so the answer moves
        default = estimate_crossing(PAPER_X, cov, method, sector_deg=30)
        assert not np.allclose(est.mean, default.mean, rtol=0, atol=1e-6)
