"""Tests for the Takagi-Sugeno crossing model (hrnav_env.core.fuzzy)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrnav_env.core.fuzzy import MEMBERSHIPS, TSCrossingModel, get_model, wrap_angle
from hrnav_env.core.geometry import a_rh_matrix, crossing_jacobian, crossing_point

PAPER_X = np.array([1.78, 3.69, 2.0, 0.0, 4.0, 10.0])
PAPER_COV = np.diag([0.02**2, 0.02**2, 0.0, 0.0, 0.0, 0.0])
SECTORS = (60.0, 30.0, 15.0, 7.5)

FAST = settings(max_examples=40, deadline=None)


def _random_geometries(rng, count, min_angle_deg=30.0, max_angle_deg=150.0):
    """Scenes whose crossing angle is well away from parallel."""
    x = np.empty((count, 6))
    x[:, 0] = rng.uniform(-math.pi, 3 * math.pi, count)
    angle = np.radians(rng.uniform(min_angle_deg, max_angle_deg, count))
    x[:, 1] = x[:, 0] + angle * rng.choice([-1.0, 1.0], count)
    x[:, 2:] = rng.uniform(-10.0, 10.0, (count, 4))
    return x


def _exact_linearization(x, cov):
    jac = crossing_jacobian(x)
    return jac @ cov @ np.swapaxes(jac, -1, -2)


def _assert_psd_2x2(c):
    assert np.all(np.isfinite(c))
    np.testing.assert_array_equal(c, np.swapaxes(c, -1, -2))
    a, b, off = c[..., 0, 0], c[..., 1, 1], c[..., 0, 1]
    assert np.all(a >= 0.0) and np.all(b >= 0.0)
    # 2x2 PSD <=> non-negative diagonal and off^2 <= a b; compared in scaled form so that
    # huge variances cannot overflow the check itself.
    scale = np.sqrt(a) * np.sqrt(b)
    assert np.all(np.abs(off) <= scale * (1.0 + 1e-12) + 1e-300)


def _decreasing(errors, slack=1.1):
    return all(later <= slack * earlier for earlier, later in itertools.pairwise(errors))


# --------------------------------------------------------------------- memberships


@pytest.mark.parametrize("membership", MEMBERSHIPS)
@pytest.mark.parametrize("sector", [7.5, 30.0])
def test_axis_weights_are_normalised_bounded_and_periodic(membership, sector):
    model = get_model(sector, membership)
    phi = np.random.default_rng(1).uniform(-10.0, 10.0, 200)
    w = model.axis_weights(phi)
    assert w.shape == (200, model.n_sets)
    assert np.all((w >= 0.0) & (w <= 1.0))
    np.testing.assert_allclose(w.sum(axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(model.axis_weights(phi + 2 * math.pi), w, atol=1e-9)
    np.testing.assert_allclose(model.axis_weights(phi - 4 * math.pi), w, atol=1e-9)


@pytest.mark.parametrize("membership", MEMBERSHIPS)
def test_active_weights_are_normalised_bounded_and_periodic(membership):
    model = get_model(7.5, membership)
    phi = np.random.default_rng(2).uniform(-10.0, 10.0, 200)
    idx, w = model.active_weights(phi)
    assert idx.shape == w.shape == (200, model.sets_per_axis)
    assert np.all((idx >= 0) & (idx < model.n_sets))
    assert np.all((w >= 0.0) & (w <= 1.0))
    np.testing.assert_allclose(w.sum(axis=-1), 1.0, atol=1e-12)

    # phi a hair off a sub-area switch may select differently after adding 2 pi, so
    # compare the weights scattered onto the full axis.
    def scatter(i, v):
        full = np.zeros((len(phi), model.n_sets))
        np.put_along_axis(full, i, v, axis=-1)
        return full

    i2, w2 = model.active_weights(phi + 2 * math.pi)
    np.testing.assert_allclose(scatter(i2, w2), scatter(idx, w), atol=1e-6)


@pytest.mark.parametrize("membership", MEMBERSHIPS)
def test_membership_wraps_across_zero(membership):
    # 359 deg is next to 1 deg: the weights at -eps mirror those at +eps about centre 0.
    model = get_model(7.5, membership)
    eps = np.radians([0.3, 1.0, 2.9])
    w_plus = model.axis_weights(eps)
    w_minus = model.axis_weights(math.radians(360.0) - eps)
    mirror = (-np.arange(model.n_sets)) % model.n_sets
    np.testing.assert_allclose(w_minus, w_plus[:, mirror], atol=1e-12)
    assert np.all(np.argmax(w_minus, axis=-1) == 0)


def test_wrap_angle_range():
    a = np.array([-3 * math.pi, -math.pi, 0.0, math.pi, 7.0, 1e3])
    w = wrap_angle(a)
    assert np.all((w > -math.pi) & (w <= math.pi))
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-9)


# --------------------------------------------------------------------- rule tables


@pytest.mark.parametrize("sector", [30.0, 7.5])
def test_tables_match_exact_geometry_at_rule_centres(sector):
    model = get_model(sector)
    rng = np.random.default_rng(3)
    c = model.centres
    n = model.n_sets
    np.testing.assert_allclose(model.a_table, a_rh_matrix(c[:, None], c[None, :]), rtol=1e-12)
    tensor, j_pos = model.jacobian_tables
    for _ in range(20):
        i, j = rng.integers(0, n, 2)
        if model.parallel_table[i, j]:
            continue
        xrh = rng.uniform(-10.0, 10.0, 4)
        x = np.concatenate(([c[i], c[j]], xrh))
        jac = np.concatenate((tensor[i, j] @ xrh, j_pos[i, j]), axis=-1)
        np.testing.assert_allclose(jac, crossing_jacobian(x), rtol=1e-9, atol=1e-9)


def test_parallel_table_marks_exactly_the_parallel_centres():
    model = get_model(15.0)
    n = model.n_sets
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    expected = ((j - i) % (n // 2)) == 0
    np.testing.assert_array_equal(model.parallel_table, expected)


def test_triangular_model_is_exact_at_rule_centres():
    # Triangular sets put all weight on one rule at a centre, so the TS model reproduces
    # the exact crossing and its exact 6-input linearization there.
    model = get_model(15.0, "triangular")
    rng = np.random.default_rng(4)
    c = model.centres
    for _ in range(20):
        i, j = rng.integers(0, model.n_sets, 2)
        if model.parallel_table[i, j]:
            continue
        x = np.concatenate(([c[i], c[j]], rng.uniform(-10.0, 10.0, 4)))
        root = rng.normal(size=(6, 6)) * 0.05
        cov = root @ root.T
        mean, out = model.linearize(x, cov)
        np.testing.assert_allclose(mean, crossing_point(x).point, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(out, _exact_linearization(x, cov), rtol=1e-8, atol=1e-12)


# --------------------------------------------------------------------- accuracy vs sector


@pytest.mark.parametrize("membership", MEMBERSHIPS)
def test_point_error_shrinks_with_sector_on_paper_scenario(membership):
    exact = crossing_point(PAPER_X).point
    errors = [np.linalg.norm(get_model(s, membership).point(PAPER_X) - exact) for s in SECTORS]
    assert errors[-1] < 0.1 * errors[0]
    assert _decreasing(errors), errors


@pytest.mark.parametrize("membership", MEMBERSHIPS)
def test_point_error_shrinks_with_sector_on_random_geometries(membership):
    x = _random_geometries(np.random.default_rng(5), 300)
    exact = crossing_point(x).point
    reach = np.linalg.norm(exact - x[:, 2:4], axis=-1)
    medians = []
    for s in SECTORS:
        err = np.linalg.norm(get_model(s, membership).point(x) - exact, axis=-1)
        medians.append(float(np.median(err / np.maximum(reach, 1e-3))))
    assert medians[-1] < 0.1 * medians[0]
    assert _decreasing(medians), medians


@pytest.mark.parametrize("membership", MEMBERSHIPS)
def test_linearization_error_shrinks_with_sector_on_paper_scenario(membership):
    exact = _exact_linearization(PAPER_X, PAPER_COV)
    errors = []
    for s in SECTORS:
        _, out = get_model(s, membership).linearize(PAPER_X, PAPER_COV)
        errors.append(np.linalg.norm(out - exact) / np.linalg.norm(exact))
    assert errors[-1] < 0.1 * errors[0]
    assert _decreasing(errors), errors


@pytest.mark.parametrize("membership", MEMBERSHIPS)
def test_fine_sector_linearization_is_close_to_exact(membership):
    # Table 1 at 7.5 deg: fuzzy and analytic standard deviations agree to ~0.01.
    exact = _exact_linearization(PAPER_X, PAPER_COV)
    _, out = get_model(7.5, membership).linearize(PAPER_X, PAPER_COV)
    std, std_exact = np.sqrt(np.diag(out)), np.sqrt(np.diag(exact))
    np.testing.assert_allclose(std, std_exact, rtol=0.05)
    rho = out[0, 1] / (std[0] * std[1])
    rho_exact = exact[0, 1] / (std_exact[0] * std_exact[1])
    assert abs(rho - rho_exact) < 0.05


@pytest.mark.parametrize("membership", MEMBERSHIPS)
@pytest.mark.parametrize("parallel_rules", ["drop", "clamp"])
def test_parallel_rules_do_not_collapse_the_blended_variance(membership, parallel_rules):
    # A parallel rule's rank-1 P_ij has zero variance across the paths; were its 1/var
    # blended in, it would drive that standard deviation to ~0 (the heavy-tailed bell
    # reaches such rules even at 7.5 deg). Every sector must stay the right size.
    exact = np.sqrt(np.diag(_exact_linearization(PAPER_X, PAPER_COV)))
    for s in SECTORS:
        model = TSCrossingModel(s, membership, parallel_rules=parallel_rules)
        std = np.sqrt(np.diag(model.linearize(PAPER_X, PAPER_COV)[1]))
        assert np.all(std > 0.5 * exact) and np.all(std < 2.0 * exact), (s, std)


def test_clamped_parallel_rules_wreck_coarse_grids_and_dropping_fixes_it():
    # At 60 deg the paper scenario's sub-area contains the parallel rule (60, 240) deg.
    exact = crossing_point(PAPER_X).point
    clamped = TSCrossingModel(60.0, parallel_rules="clamp").point(PAPER_X)
    dropped = TSCrossingModel(60.0, parallel_rules="drop").point(PAPER_X)
    reach = np.linalg.norm(exact - PAPER_X[2:4])
    assert np.linalg.norm(clamped - exact) > 100.0 * reach
    assert np.linalg.norm(dropped - exact) < reach


# --------------------------------------------------------------------- sub-area selection


def test_active_rule_counts_are_small():
    gauss = get_model(7.5, "gaussian")
    tri = get_model(7.5, "triangular")
    assert gauss.n_rules == tri.n_rules == 48 * 48
    assert tri.active_rules == 4 and tri.neglected_mass == 0.0
    assert gauss.active_rules <= 36
    assert gauss.active_rules == gauss.sets_per_axis**2
    assert 0.0 < gauss.neglected_mass <= 1e-6
    flat, w = gauss.rule_weights(_random_geometries(np.random.default_rng(6), 7))
    assert flat.shape == w.shape == (7, gauss.active_rules)


def _full_table_weights(model, x):
    """Joint weights over all n*n rules (eq 7 without a sub-area), parallel rules dropped."""
    wr = model.axis_weights(x[..., 0])
    wh = model.axis_weights(x[..., 1])
    joint = wr[..., :, None] * wh[..., None, :]
    if model.parallel_rules == "drop":
        joint = np.where(model.parallel_table, 0.0, joint)
        joint /= joint.sum(axis=(-2, -1), keepdims=True)
    return joint.reshape(*joint.shape[:-2], -1)


@pytest.mark.parametrize("membership", MEMBERSHIPS)
@pytest.mark.parametrize("sector", [15.0, 7.5])
def test_sub_area_matches_full_rule_table(membership, sector):
    model = get_model(sector, membership)
    x = _random_geometries(np.random.default_rng(7), 50, 45.0, 135.0)
    eps = model.neglected_mass

    # Unit joint weights over the whole table, without the parallel-rule renormalisation:
    # their L1 distance is at most 2 * eps per axis.
    raw = TSCrossingModel(sector, membership, parallel_rules="clamp")
    flat, w_sub = raw.rule_weights(x)
    scattered = np.zeros((len(x), raw.n_rules))
    np.put_along_axis(scattered, flat, w_sub, axis=-1)
    full = _full_table_weights(raw, x)
    assert np.all(np.abs(scattered - full).sum(axis=-1) <= 4.0 * eps + 1e-12)

    # Eq 7 over all rules, against the sub-area point: renormalising after dropping the
    # parallel rules at most doubles the L1 distance (their full mass is below 1/2 here).
    full = _full_table_weights(model, x)
    values = np.einsum("rab,...b->...ra", model.a_table.reshape(-1, 2, 4), x[:, 2:])
    point_full = np.einsum("...r,...ra->...a", full, values)
    bound = (
        16.0
        * eps
        * np.max(np.linalg.norm(values[:, ~model.parallel_table.reshape(-1)], axis=-1), axis=-1)
    )
    diff = np.linalg.norm(model.point(x) - point_full, axis=-1)
    assert np.all(diff <= bound + 1e-9)


# --------------------------------------------------------------------- batching


@pytest.mark.parametrize("membership", MEMBERSHIPS)
@pytest.mark.parametrize("shape", [(3,), (2, 4)])
def test_batching_equals_looping(membership, shape):
    model = get_model(15.0, membership)
    rng = np.random.default_rng(8)
    count = math.prod(shape)
    x = _random_geometries(rng, count, 5.0, 175.0).reshape(*shape, 6)
    roots = rng.normal(size=(count, 6, 6)) * 0.03
    cov = (roots @ np.swapaxes(roots, -1, -2)).reshape(*shape, 6, 6)

    point = model.point(x)
    mean, out = model.linearize(x, cov)
    assert point.shape == mean.shape == (*shape, 2)
    assert out.shape == (*shape, 2, 2)
    for index in np.ndindex(*shape):
        np.testing.assert_allclose(point[index], model.point(x[index]), rtol=1e-12, atol=1e-12)
        m1, c1 = model.linearize(x[index], cov[index])
        np.testing.assert_allclose(mean[index], m1, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(out[index], c1, rtol=1e-12, atol=1e-15)

    # one covariance shared by the whole batch, and one query against many covariances
    _, shared = model.linearize(x, cov[(0,) * len(shape)])
    for index in np.ndindex(*shape):
        _, c1 = model.linearize(x[index], cov[(0,) * len(shape)])
        np.testing.assert_allclose(shared[index], c1, rtol=1e-12, atol=1e-15)
    m_many, c_many = model.linearize(x[(0,) * len(shape)], cov)
    assert m_many.shape == (*shape, 2) and c_many.shape == (*shape, 2, 2)


def test_point_accepts_sigma_point_batches():
    # (2n + 1) sigma points of the 6-input problem, plus an outer batch of scenes
    model = get_model()
    sig = PAPER_X + 0.01 * np.random.default_rng(9).normal(size=(5, 13, 6))
    assert model.point(sig).shape == (5, 13, 2)
    assert model.point(PAPER_X).shape == (2,)


# --------------------------------------------------------------------- invariances


@FAST
@given(
    m=st.integers(-48, 48),
    seed=st.integers(0, 2**31 - 1),
    membership=st.sampled_from(MEMBERSHIPS),
)
def test_rotation_by_whole_sectors_rotates_the_result(m, seed, membership):
    model = get_model(7.5, membership)
    x = _random_geometries(np.random.default_rng(seed), 1, 20.0, 160.0)[0]
    alpha = m * math.radians(7.5)
    rot = np.array([[math.cos(alpha), -math.sin(alpha)], [math.sin(alpha), math.cos(alpha)]])
    xr = np.concatenate((x[:2] + alpha, rot @ x[2:4], rot @ x[4:6]))
    cov = np.diag([4e-4, 9e-4, 0.01, 0.02, 0.03, 0.01])
    big = np.eye(6)
    big[2:4, 2:4] = rot
    big[4:6, 4:6] = rot
    mean, out = model.linearize(x, cov)
    mean_r, out_r = model.linearize(xr, big @ cov @ big.T)
    scale = 1.0 + np.linalg.norm(mean)
    np.testing.assert_allclose(mean_r, rot @ mean, atol=1e-8 * scale)
    np.testing.assert_allclose(model.point(xr), rot @ model.point(x), atol=1e-8 * scale)
    # the variance blend works per axis, so only its rotation by quarter turns is exact
    if m % 12 == 0:
        np.testing.assert_allclose(out_r, rot @ out @ rot.T, rtol=1e-7, atol=1e-12)


@FAST
@given(
    shift=st.tuples(st.floats(-50, 50), st.floats(-50, 50)),
    seed=st.integers(0, 2**31 - 1),
    membership=st.sampled_from(MEMBERSHIPS),
)
def test_translating_both_agents_translates_the_crossing(shift, seed, membership):
    model = get_model(15.0, membership)
    x = _random_geometries(np.random.default_rng(seed), 1, 20.0, 160.0)[0]
    t = np.array(shift)
    xt = x.copy()
    xt[2:4] += t
    xt[4:6] += t
    scale = 1.0 + np.linalg.norm(x[2:]) + np.linalg.norm(t)
    np.testing.assert_allclose(model.point(xt), model.point(x) + t, atol=1e-9 * scale)
    _, out = model.linearize(x, PAPER_COV)
    _, out_t = model.linearize(xt, PAPER_COV)
    np.testing.assert_allclose(out_t, out, rtol=1e-7, atol=1e-12)


# --------------------------------------------------------------------- robustness


def _awkward_inputs():
    phi = 0.7
    rows = [
        [phi, phi, 0.0, 0.0, 3.0, 4.0],  # exactly parallel, same direction
        [phi, phi + math.pi, 0.0, 0.0, 3.0, 4.0],  # exactly parallel, opposite
        [phi, phi + 1e-9, 0.0, 0.0, 3.0, 4.0],  # near parallel
        [phi, phi + math.pi - 1e-7, 1.0, 2.0, -3.0, 4.0],
        [0.0, 0.0, 0.0, 0.0, 5.0, 0.0],  # parallel on the grid, axis aligned
        [0.0, math.pi, 0.0, 0.0, 5.0, 0.0],
        [math.pi / 2, math.pi / 2, 0.0, 0.0, 0.0, 5.0],
        [0.3, 1.9, 1.0, 1.0, 1.0, 1.0],  # both agents at one spot
        [0.3, 1.9, 1e4, -1e4, -1e4, 1e4],  # far away
    ]
    return np.array(rows)


@pytest.mark.parametrize("membership", MEMBERSHIPS)
@pytest.mark.parametrize("parallel_rules", ["drop", "clamp"])
@pytest.mark.parametrize("sector", [60.0, 7.5])
def test_covariance_is_symmetric_psd_and_finite_on_awkward_inputs(
    membership, parallel_rules, sector
):
    model = TSCrossingModel(sector, membership, parallel_rules=parallel_rules)
    x = _awkward_inputs()
    full = np.diag([4e-4, 4e-4, 0.01, 0.01, 0.01, 0.01])
    for cov in (PAPER_COV, full, np.zeros((6, 6))):
        mean, out = model.linearize(x, cov)
        assert np.all(np.isfinite(mean))
        _assert_psd_2x2(out)
    assert np.all(np.isfinite(model.point(x)))


@FAST
@given(
    seed=st.integers(0, 2**31 - 1),
    membership=st.sampled_from(MEMBERSHIPS),
    sector=st.sampled_from(SECTORS),
    gap=st.sampled_from([0.0, 1e-12, 1e-6, 1e-3, 0.3, 1.0]),
)
def test_covariance_is_symmetric_psd_and_finite_on_random_inputs(seed, membership, sector, gap):
    rng = np.random.default_rng(seed)
    x = np.empty((8, 6))
    x[:, 0] = rng.uniform(-7.0, 7.0, 8)
    x[:, 1] = x[:, 0] + rng.choice([0.0, math.pi], 8) + gap * rng.choice([-1.0, 1.0], 8)
    x[:, 2:] = rng.uniform(-20.0, 20.0, (8, 4))
    root = rng.normal(size=(8, 6, 6)) * rng.uniform(0.0, 0.2)
    cov = root @ np.swapaxes(root, -1, -2)
    mean, out = get_model(sector, membership).linearize(x, cov)
    assert np.all(np.isfinite(mean))
    _assert_psd_2x2(out)


def test_tables_are_read_only_and_models_are_cached():
    model = get_model(7.5, "gaussian")
    assert get_model(7.5, "gaussian") is model
    assert get_model(7.5, "bell") is not model
    with pytest.raises(ValueError):
        model.a_table[0, 1, 0, 0] = 1.0
    with pytest.raises(ValueError):
        model.centres[0] = 1.0


# --------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"sector_deg": 7.0}, "sector_deg"),
        ({"sector_deg": -15.0}, "sector_deg"),
        ({"sector_deg": 0.0}, "sector_deg"),
        ({"sector_deg": float("nan")}, "sector_deg"),
        ({"sector_deg": 180.0}, "sector_deg"),
        ({"sector_deg": "wide"}, "sector_deg"),
        ({"membership": "cauchy"}, "membership"),
        ({"width": -1.0}, "width"),
        ({"width": 0.0}, "width"),
        ({"membership": "triangular", "width": 3.0}, "width"),
        ({"bell_slope": 0.0}, "bell_slope"),
        ({"mass_tol": -1e-6}, "mass_tol"),
        ({"parallel_tol": 2.0}, "parallel_tol"),
        ({"parallel_rules": "ignore"}, "parallel_rules"),
    ],
)
def test_bad_configuration_raises_naming_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        TSCrossingModel(**kwargs)


def test_sector_sizes_that_divide_360_are_accepted():
    for sector in (7.5, 15, 22.5, 120.0, 1.0):
        assert TSCrossingModel(sector, "triangular").n_sets == round(360 / sector)


@pytest.mark.parametrize(
    "bad_x",
    [
        np.zeros(5),
        np.zeros((3, 7)),
        np.array(2.0),
        np.array([np.nan, 0, 0, 0, 1, 1]),
        np.array([0.1, 1.0, np.inf, 0, 1, 1]),
    ],
)
def test_bad_x_raises_naming_x(bad_x):
    model = get_model()
    with pytest.raises(ValueError, match="x"):
        model.point(bad_x)
    with pytest.raises(ValueError, match="x"):
        model.linearize(bad_x, PAPER_COV)


@pytest.mark.parametrize(
    "bad_cov",
    [np.eye(2), np.zeros((6, 5)), np.full((6, 6), np.nan), -np.eye(6)],
)
def test_bad_cov_raises_naming_cov(bad_cov):
    with pytest.raises(ValueError, match="cov"):
        get_model().linearize(PAPER_X, bad_cov)


def test_bad_angles_raise():
    with pytest.raises(ValueError, match="phi"):
        get_model().axis_weights([0.0, np.nan])
