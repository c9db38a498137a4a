"""Crossing geometry (eq 3-5, 8): exact values, Jacobian, singular headings, validity."""

import numpy as np
import pytest
from conftest import PAPER_X, random_geometry
from hypothesis import given
from hypothesis import strategies as st

from hrnav_env.core import a_rh_matrix, crossing_jacobian, crossing_point


def test_paper_crossing_point():
    c = crossing_point(PAPER_X)
    np.testing.assert_allclose(c.point, [0.350, 7.770], atol=1e-3)
    assert c.valid
    # the point lies on both rays at the reported distances
    u_r = np.array([np.cos(1.78), np.sin(1.78)])
    u_h = np.array([np.cos(3.69), np.sin(3.69)])
    np.testing.assert_allclose(PAPER_X[2:4] + c.s_robot * u_r, c.point, atol=1e-12)
    np.testing.assert_allclose(PAPER_X[4:6] + c.s_human * u_h, c.point, atol=1e-12)


def test_tangent_form_agrees_where_it_exists():
    # the paper's eq 4 in tangents, written out independently
    rng = np.random.default_rng(3)
    x = random_geometry(rng, 50)
    tr, th = np.tan(x[:, 0]), np.tan(x[:, 1])
    g = tr - th
    xc = (x[:, 2] * tr - x[:, 3] - x[:, 4] * th + x[:, 5]) / g
    yc = (x[:, 2] * tr * th - x[:, 3] * th - x[:, 4] * tr * th + x[:, 5] * tr) / g
    expected = np.stack([xc, yc], -1)
    np.testing.assert_allclose(crossing_point(x).point, expected, rtol=1e-8, atol=1e-8)
    a = a_rh_matrix(x[:, 0], x[:, 1])
    np.testing.assert_allclose(np.einsum("nij,nj->ni", a, x[:, 2:]), np.stack([xc, yc], -1),
                               rtol=1e-8, atol=1e-8)


def test_heading_exactly_pi_over_2_is_exact():
    # robot drives straight up from the origin, human walks left along y = 5
    x = np.array([np.pi / 2, np.pi, 0.0, 0.0, 3.0, 5.0])
    c = crossing_point(x)
    np.testing.assert_allclose(c.point, [0.0, 5.0], atol=1e-14)
    assert c.valid and np.isclose(c.s_robot, 5.0) and np.isclose(c.s_human, 3.0)
    j = crossing_jacobian(x)
    assert np.all(np.isfinite(j))
    a = a_rh_matrix(np.pi / 2, np.pi)
    np.testing.assert_allclose(a @ x[2:], [0.0, 5.0], atol=1e-14)


def _fd_jacobian(x, eps=1e-6):
    cols = []
    for i in range(6):
        e = np.zeros(6)
        e[i] = eps
        cols.append((crossing_point(x + e).point - crossing_point(x - e).point) / (2 * eps))
    return np.stack(cols, -1)


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(0)
    for x in [PAPER_X, *random_geometry(rng, 30)]:
        np.testing.assert_allclose(crossing_jacobian(x), _fd_jacobian(x), rtol=1e-6, atol=1e-6)


def test_paper_jacobian_eq8_tangent_form():
    # eq 8 with x_RH = (2, 0, 4, 10)
    phr, phh = PAPER_X[0], PAPER_X[1]
    xrh = PAPER_X[2:]
    tr, th = np.tan(phr), np.tan(phh)
    g = tr - th
    j11 = np.array([-th, 1, th, -1]) @ xrh / (g**2 * np.cos(phr) ** 2)
    j12 = np.array([tr, -1, -tr, 1]) @ xrh / (g**2 * np.cos(phh) ** 2)
    expected = np.array([[j11, j12], [j11 * th, j12 * tr]])
    np.testing.assert_allclose(crossing_jacobian(PAPER_X)[:, :2], expected, rtol=1e-9)


def test_parallel_and_behind_are_flagged_not_errors():
    parallel = np.array([0.3, 0.3, 0.0, 0.0, 1.0, 1.0])
    anti = np.array([0.0, np.pi, 0.0, 0.0, 5.0, 0.0])
    behind = np.array([0.0, np.pi / 2, 0.0, 0.0, -3.0, -3.0])  # crossing at (-3, 0): behind robot
    for x in (parallel, anti, behind):
        c = crossing_point(x)
        assert not c.valid
        assert np.all(np.isfinite(c.point)) and np.isfinite(c.s_robot) and np.isfinite(c.s_human)
        assert np.all(np.isfinite(crossing_jacobian(x)))
    assert crossing_point(behind).s_robot < 0


@given(st.lists(st.floats(-10, 10), min_size=6, max_size=6))
def test_validity_consistent_with_signed_distances(vals):
    x = np.array(vals)
    c = crossing_point(x)
    assert np.all(np.isfinite(c.point))
    expected = (abs(c.sin_angle) >= 1e-6) and c.s_robot >= 0 and c.s_human >= 0
    assert bool(c.valid) == bool(expected)


def test_batching_equals_looping():
    rng = np.random.default_rng(1)
    x = rng.uniform(-4, 4, (3, 4, 6))
    c = crossing_point(x)
    j = crossing_jacobian(x)
    for idx in np.ndindex(3, 4):
        ci = crossing_point(x[idx])
        np.testing.assert_array_equal(c.point[idx], ci.point)
        assert c.valid[idx] == ci.valid
        np.testing.assert_array_equal(j[idx], crossing_jacobian(x[idx]))


@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros((2, 7)), [np.nan, 0, 0, 0, 0, 0]])
def test_bad_shapes_and_values(bad):
    with pytest.raises(ValueError, match="x must"):
        crossing_point(bad)


def test_bad_tolerance():
    with pytest.raises(ValueError, match="parallel_tol"):
        crossing_point(PAPER_X, parallel_tol=0.0)
