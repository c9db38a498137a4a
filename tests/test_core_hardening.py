"""Input hardening of the core (issue 12, defects 2, 3 and the core part of 10).

* sigma-point parameters: accurate over the whole accepted range (against an extended-precision
  evaluation of the same transformation), rejected with a ``ValueError`` outside it at every
  entry point, and never able to produce an indefinite covariance;
* string-choice arguments reject non-strings and unknown values with the allowed list;
* extreme finite numbers and huge integers are a ``ValueError`` naming the parameter at the
  boundary, and values at the limits compute without overflow.
"""

import warnings

import numpy as np
import pytest
from conftest import PAPER_X, heading_cov, random_geometry

from hrnav_env.core import estimate_crossing, sigma_points, sigma_weights, unscented_transform
from hrnav_env.core._checks import MAX_HEADING_STD, MAX_POSITION
from hrnav_env.core.fuzzy import TSCrossingModel, get_model
from hrnav_env.core.geometry import MIN_PARALLEL_TOL, crossing_jacobian, crossing_point
from hrnav_env.core.inverse import max_equal_heading_std, sigma_point_inverse
from hrnav_env.core.kalman import (
    AgentTracker,
    SigmaPointKalmanFilter,
    agent_fx,
    agent_process_noise,
    ukf_predict,
)
from hrnav_env.core.linearization import linearize
from hrnav_env.core.monte_carlo import monte_carlo_crossing
from hrnav_env.core.sigma_points import moments_around_centre, point_weights

PAPER_COV = heading_cov(0.02, 0.02)


def _crossing(x):
    """Crossing point of (..., 6) inputs in whatever float type ``x`` has."""
    cr, sr, ch, sh = np.cos(x[..., 0]), np.sin(x[..., 0]), np.cos(x[..., 1]), np.sin(x[..., 1])
    s_r = ((x[..., 4] - x[..., 2]) * sh - (x[..., 5] - x[..., 3]) * ch) / (cr * sh - sr * ch)
    return np.stack((x[..., 2] + s_r * cr, x[..., 3] + s_r * sr), axis=-1)


def _reference(x, stds, alpha, beta=2.0, kappa=0.0):
    """Eq 37-42 summed literally in long double for independent inputs with ``stds``."""
    ld = np.longdouble
    active = [i for i, s in enumerate(stds) if s > 0]
    n = len(active)
    a = ld(alpha)
    c = a * a * (n + ld(kappa))
    pts = np.tile(np.asarray(x, dtype=ld), (2 * n + 1, 1))
    for q, i in enumerate(active):
        step = np.sqrt(c) * ld(stds[i])
        pts[1 + q, i] += step
        pts[1 + n + q, i] -= step
    y = _crossing(pts)
    wm = np.full(2 * n + 1, 1 / (2 * c), dtype=ld)
    wc = wm.copy()
    wm[0] = (c - n) / c
    wc[0] = wm[0] + 1 - a * a + ld(beta)
    mean = wm @ y
    d = y - mean
    return mean.astype(float), ((d.T * wc) @ d).astype(float)


# ------------------------------------------------------------------ defect 2: alpha range


@pytest.mark.parametrize("alpha", [1e-4, 3e-4, 1e-3, 0.1, 1.0, 10.0, 40.0])
@pytest.mark.parametrize("stds", [(0.02, 0.02, 0, 0, 0, 0), (0.02, 0.03, 0.05, 0.05, 0.1, 0.1)])
def test_accepted_alpha_is_accurate(alpha, stds):
    # every accepted alpha gives the transformation to well within its output spread
    cov = np.diag(np.square(stds))
    ref_m, ref_c = _reference(PAPER_X, stds, alpha)
    ref_s = np.sqrt(np.diag(ref_c))
    runs = {
        "scalar": estimate_crossing(PAPER_X, cov, "sigma_point", alpha=alpha),
        "batched": estimate_crossing(PAPER_X[None], cov[None], "sigma_point", alpha=alpha),
    }
    generic = unscented_transform(_crossing, PAPER_X, cov, alpha=alpha)
    for name, (m, c) in {**{k: (e.mean, e.cov) for k, e in runs.items()},
                         "generic": generic}.items():
        m, c = np.reshape(m, 2), np.reshape(c, (2, 2))
        assert np.all(np.abs(m - ref_m) <= 1e-5 * ref_s), name
        np.testing.assert_allclose(np.sqrt(np.diag(c)), ref_s, rtol=1e-6, err_msg=name)


def test_rejected_alpha_was_inaccurate():
    # the lower bound sits where float64 stops being accurate: 100 times below it the mean
    # would already be off by a visible fraction of its spread (what the bound prevents)
    stds = (0.02, 0.02, 0, 0, 0, 0)
    ref_m, ref_c = _reference(PAPER_X, stds, 1e-6)
    pts, wm, wc = (np.asarray(v) for v in _float64_points(1e-6))
    m, _ = moments_around_centre(_crossing(pts), wm, wc)
    assert np.max(np.abs(m - ref_m) / np.sqrt(np.diag(ref_c))) > 1e-4


def _float64_points(alpha, n=2):
    # the weights formula without the range check, to show what a tiny alpha computes
    lam = alpha * alpha * n - n
    c = n + lam
    wm = np.full(2 * n + 1, 0.5 / c)
    wc = wm.copy()
    wm[0] = lam / c
    wc[0] = wm[0] + 1.0 - alpha * alpha + 2.0
    offsets = np.sqrt(c) * np.diag([0.02, 0.02])
    pts = np.tile(PAPER_X, (2 * n + 1, 1))
    pts[1:n + 1, :2] += offsets
    pts[n + 1:, :2] -= offsets
    return pts, wm, wc


BAD_SIGMA = [
    ({"alpha": 1e-5}, "alpha"),
    ({"alpha": 1e-8}, "alpha"),
    ({"alpha": 1e-9}, "alpha"),
    ({"alpha": 1e300}, "alpha"),
    ({"alpha": 1e3}, "alpha"),
    ({"alpha": 10**400}, "alpha"),
    ({"alpha": True}, "alpha"),
    ({"alpha": "0.5"}, "alpha"),
    ({"beta": -1e6}, "beta"),
    ({"beta": -1e-3}, "beta"),
    ({"beta": 1e300}, "beta"),
    ({"beta": 10**400}, "beta"),
    ({"kappa": -5.9999999999}, "kappa"),  # spread 1e-16 at n = 6, n + kappa < 0 below
    ({"kappa": 1e300}, "kappa"),
    ({"kind": "julier", "kappa": -0.5}, "kappa"),
    ({"kind": "julier", "kappa": 1e5}, "kappa"),
    ({"kind": ["merwe"]}, "kind must be one of"),
    ({"kind": None}, "kind must be one of"),
]


def _sigma_entry_points():
    """Every public way of handing sigma-point parameters to the core."""
    x, cov = PAPER_X, PAPER_COV
    model = get_model(7.5)
    return {
        "estimate_scalar": lambda p: estimate_crossing(x, cov, "sigma_point", **p),
        "estimate_batched": lambda p: estimate_crossing(x[None], cov[None], "sigma_point", **p),
        "estimate_empty": lambda p: estimate_crossing(np.empty((0, 6)), np.empty((0, 6, 6)),
                                                      "sigma_point", **p),
        "fuzzy_sigma_point": lambda p: estimate_crossing(x, cov, "fuzzy_sigma_point", **p),
        "unscented_transform": lambda p: unscented_transform(model.point, x, cov, **p),
        "sigma_points": lambda p: sigma_points(x, cov, **p),
        "sigma_weights": lambda p: sigma_weights(2, **p),
        "point_weights": lambda p: point_weights(2, **p),
        "sigma_point_inverse": lambda p: sigma_point_inverse(x, [0.2, 0.2], **p),
        "max_equal_heading_std": lambda p: max_equal_heading_std(x, 0.3, "sigma_point", **p),
    }


@pytest.mark.parametrize("params, match", BAD_SIGMA)
def test_bad_sigma_parameters_rejected_everywhere(params, match):
    for name, run in _sigma_entry_points().items():
        with pytest.raises(ValueError, match=match):
            run(params)
            pytest.fail(f"{name} accepted {params}")


@pytest.mark.parametrize("params, match", [p for p in BAD_SIGMA if "kind" not in p[0]])
def test_bad_filter_parameters_rejected(params, match):
    x, P, Q = np.zeros(4), np.eye(4) * 0.01, np.eye(4) * 1e-4
    for run in (
        lambda: ukf_predict(x, P, agent_fx, Q, **params),
        lambda: SigmaPointKalmanFilter(x, P, **params),
        lambda: AgentTracker(**params),
    ):
        with pytest.raises(ValueError, match=match):
            run()


def test_env_method_params_rejected_at_construction():
    from hrnav_env.envs.hr_crossing import HRCrossingEnv

    for alpha in (1e-9, 1e300):
        with pytest.raises(ValueError, match="alpha"):
            HRCrossingEnv(method_params={"alpha": alpha})


def test_default_weights_unchanged():
    # the paper's alpha = 1e-3: spread, point weight and covariance weight sum by the formulas
    c, w, wc_sum = point_weights(2)
    assert c == pytest.approx(1e-3 * 1e-3 * 2, rel=1e-9)
    assert w == 0.5 / c
    assert wc_sum == pytest.approx(2.0 + 2.0 - 1e-6, rel=1e-9)


# ------------------------------------------------------------------ defect 3: PSD output


def _odd_functions():
    """Nonlinear maps of the 6 inputs to 2 outputs, with and without symmetric curvature."""
    return [
        _crossing,
        lambda x: np.stack((x[..., 0] ** 2, x[..., 1] ** 2 + x[..., 0]), axis=-1),
        lambda x: np.stack((np.cosh(3 * x[..., 0]), np.exp(x[..., 1])), axis=-1),
    ]


@pytest.mark.parametrize("params", [
    {}, {"beta": 0.0}, {"alpha": 1.0, "beta": 0.0}, {"alpha": 0.5, "kappa": 2.0, "beta": -0.1},
    {"alpha": 1.0, "kappa": -1.0, "beta": 0.5}, {"kind": "julier"},
    {"kind": "julier", "kappa": 3.0},
    {"alpha": 40.0, "beta": 0.0},
])
def test_accepted_parameters_give_psd_covariance(params):
    rng = np.random.default_rng(3)
    for fn in _odd_functions():
        for x in random_geometry(rng, 4):
            a = rng.normal(size=(2, 2)) * 0.3
            cov = np.zeros((6, 6))
            cov[:2, :2] = a @ a.T + 1e-4 * np.eye(2)
            _, c = unscented_transform(fn, x, cov, **params)
            scale = max(np.max(np.abs(c)), 1e-300)
            assert np.min(np.linalg.eigvalsh(c)) >= -1e-12 * scale, (params, c)


def test_psd_bound_is_tight():
    # y = x^2 in one dimension reaches the Cauchy-Schwarz bound: every accepted beta gives a
    # variance >= 0 (to rounding), and a beta a little below the bound a negative one
    fn = lambda x: np.asarray(x) ** 2  # noqa: E731
    for alpha, kappa in ((1e-4, 0.0), (1e-3, 0.0), (0.1, 0.0), (0.5, 2.0), (1.0, -0.5)):
        bound = -alpha * alpha * kappa / 1
        for beta in (bound, bound + 1e-9, bound + 1e-6, bound + 1e-3):
            try:
                c, wm, wc = sigma_weights(1, alpha=alpha, beta=beta, kappa=kappa)
            except ValueError as err:
                assert "beta" in str(err)
                continue
            pts = np.array([[0.0], [np.sqrt(c)], [-np.sqrt(c)]])
            y = fn(pts)
            terms = wm[1] * np.sum((y[1:] - y[0]) ** 2)
            # on the bound itself rounding may leave up to 1e-4 of the terms below 0
            assert moments_around_centre(y, wm, wc)[1][0, 0] >= -1.1e-4 * terms, (alpha, beta)
        c, wm, wc = sigma_weights(1, alpha=alpha, beta=bound + 1e-3, kappa=kappa)
        wc_below = wc.copy()
        wc_below[0] -= 0.1
        y = fn(np.array([[0.0], [np.sqrt(c)], [-np.sqrt(c)]]))
        assert moments_around_centre(y, wm, wc_below)[1][0, 0] < 0.0
        with pytest.raises(ValueError, match="beta"):
            sigma_weights(1, alpha=alpha, beta=bound - 0.1, kappa=kappa)


def test_beta_minus_1e6_rejected_not_indefinite():
    with pytest.raises(ValueError, match="beta"):
        estimate_crossing(PAPER_X, PAPER_COV, "sigma_point", beta=-1e6)


# ------------------------------------------------------------------ defect 10: choices


@pytest.mark.parametrize("bad", [["sigma_point"], ("sigma_point",), {"a": 1}, None, 3,
                                 "Sigma_Point"])
def test_string_choices_reject_non_strings(bad):
    x, cov = PAPER_X, PAPER_COV
    runs = [
        ("method", lambda: estimate_crossing(x, cov, bad)),
        ("method", lambda: estimate_crossing(x[None], cov[None], bad)),
        ("kind", lambda: estimate_crossing(x, cov, "sigma_point", kind=bad)),
        ("membership", lambda: estimate_crossing(x, cov, "fuzzy_linearization", membership=bad)),
        ("membership", lambda: get_model(7.5, bad)),
        ("membership", lambda: TSCrossingModel(7.5, bad)),
        ("parallel_rules", lambda: get_model(7.5, parallel_rules=bad)),
        ("parallel_rules", lambda: TSCrossingModel(7.5, parallel_rules=bad)),
        ("method", lambda: max_equal_heading_std(x, 0.3, bad)),
        ("criterion", lambda: max_equal_heading_std(x, 0.3, criterion=bad)),
        ("robust", lambda: estimate_crossing(x, cov, "monte_carlo", n_samples=10, robust=bad)),
        ("fast", lambda: AgentTracker(fast=bad)),
    ]
    for name, run in runs:
        with pytest.raises(ValueError, match=name):
            run()


def test_choice_error_lists_allowed_values():
    with pytest.raises(ValueError, match=r"method must be one of \[.*'sigma_point'.*\]"):
        estimate_crossing(PAPER_X, PAPER_COV, ["sigma_point"])


# ------------------------------------------------------------------ defect 10: extreme numbers


@pytest.mark.parametrize("method", ["linearization", "sigma_point", "fuzzy_linearization",
                                    "fuzzy_sigma_point", "monte_carlo"])
@pytest.mark.parametrize("batched", [False, True])
def test_extreme_inputs_rejected(method, batched):
    cases = []
    for heading_var in (1e200, 1e300, 1.01 * MAX_HEADING_STD ** 2):
        cases.append((PAPER_X, np.diag([heading_var, 1e-4, 0, 0, 0, 0]), "cov heading"))
    for pos_var in (1e200, 1.01 * MAX_POSITION ** 2):
        cases.append((PAPER_X, np.diag([1e-4, 1e-4, pos_var, 0, 0, 0]), "cov position"))
    for pos in (1e200, -1e300, 1.01 * MAX_POSITION):
        m = PAPER_X.copy()
        m[4] = pos
        cases.append((m, PAPER_COV, "mean positions"))
    extra = {"n_samples": 100} if method == "monte_carlo" else {}
    for m, c, match in cases:
        if batched:
            m, c = m[None], c[None]
        with pytest.raises(ValueError, match=match):
            estimate_crossing(m, c, method, **extra)


@pytest.mark.parametrize("call, match", [
    (lambda: estimate_crossing(PAPER_X, PAPER_COV, "monte_carlo", n_samples=10**400), "n_samples"),
    (lambda: monte_carlo_crossing(PAPER_X, PAPER_COV, 10**9), "n_samples"),
    (lambda: monte_carlo_crossing(PAPER_X, PAPER_COV, 100, chunk_size=10**400), "chunk_size"),
    (lambda: estimate_crossing(PAPER_X, PAPER_COV, "fuzzy_linearization", sector_deg=10**400),
     "sector_deg"),
    (lambda: get_model(7.5, width=10**400), "width"),
    (lambda: get_model(7.5, "bell", bell_slope=10**400), "bell_slope"),
    (lambda: get_model(7.5, mass_tol=10**400), "mass_tol"),
    (lambda: get_model(True), "sector_deg"),
    (lambda: estimate_crossing(PAPER_X, PAPER_COV, "linearization", parallel_tol=10**400),
     "parallel_tol"),
    (lambda: estimate_crossing(PAPER_X, PAPER_COV, "sigma_point", parallel_tol=1e-300),
     "parallel_tol"),
    (lambda: crossing_point(PAPER_X, parallel_tol=1e-300), "parallel_tol"),
    (lambda: crossing_point(np.array([0, 0, 1e200, 0, 0, 1.0])), "positions"),
    (lambda: crossing_jacobian(np.array([0, 0, 1e200, 0, 0, 1.0])), "positions"),
    (lambda: linearize(PAPER_X, np.diag([1e300, 0, 0, 0, 0, 0])), "heading variances"),
    (lambda: get_model(7.5).linearize(PAPER_X, np.diag([1e300, 0, 0, 0, 0, 0])), "heading"),
    (lambda: sigma_weights(2.5), "n must be an integer"),
    (lambda: point_weights(-1), "n must be an integer"),
])
def test_extreme_parameters_rejected(call, match):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=match):
            call()


@pytest.mark.parametrize("name", ["heading_std_meas", "position_std_meas", "heading_walk_std",
                                  "speed_walk_std", "position_walk_std", "speed_std0"])
@pytest.mark.parametrize("value", [1e200, 10**400, 1e308])
def test_tracker_extreme_stds_rejected(name, value):
    with pytest.raises(ValueError, match=name):
        AgentTracker(**{name: value})


def test_process_noise_extreme_std_rejected():
    with pytest.raises(ValueError, match="heading_walk_std"):
        agent_process_noise(0.1, 1e200, 0.1, 0.1)


@pytest.mark.parametrize("method", ["linearization", "sigma_point", "fuzzy_linearization",
                                    "fuzzy_sigma_point", "monte_carlo"])
def test_limits_compute_without_overflow(method):
    # the largest accepted scale, near-parallel headings and the smallest parallel_tol:
    # the bounds are enough to keep every result finite and warning-free
    m = np.array([0.3, 0.3 + 1e-13, -MAX_POSITION, MAX_POSITION, MAX_POSITION, -MAX_POSITION])
    c = np.diag([MAX_HEADING_STD ** 2, MAX_HEADING_STD ** 2] + [MAX_POSITION ** 2] * 4)
    extra = {"n_samples": 200} if method == "monte_carlo" else {}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for batched in (False, True):
            mm, cc = (m[None], c[None]) if batched else (m, c)
            est = estimate_crossing(mm, cc, method, parallel_tol=MIN_PARALLEL_TOL, **extra)
            assert np.all(np.isfinite(est.mean)) and np.all(np.isfinite(est.cov))
