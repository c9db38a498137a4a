"""Sigma-point Kalman filter and agent tracker (eq 37-48).

Oracles: filterpy's UnscentedKalmanFilter with MerweScaledSigmaPoints (same model, noise and
parameters), the closed-form Kalman filter on a linear-Gaussian model, and the chi-square
consistency (NEES) of the tracker on simulated walkers with the true noise.
"""

import numpy as np
import pytest
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter
from hypothesis import given
from hypothesis import strategies as st

from hrnav_env.core.kalman import (
    DEFAULT_FILTER_ALPHA,
    AgentTracker,
    SigmaPointKalmanFilter,
    agent_fx,
    agent_hx,
    agent_process_noise,
    ukf_predict,
    ukf_update,
    wrap_angle,
)

NOISE = dict(heading_walk_std=0.2, speed_walk_std=0.3, position_walk_std=0.05)
MEAS = dict(heading_std_meas=0.05, position_std_meas=0.08)


def simulate_walker(rng, x0, n_steps, dt, *, turn_rate=0.0, noise=NOISE, meas=MEAS):
    """True states (n_steps+1, ..., 4) and measurements (n_steps, ..., 3) of walkers.

    The truth follows the tracker's own discrete model: ``x_{k+1} = f(x_k, dt) + w_k`` with
    ``w_k ~ N(0, Q(dt))`` (plus an optional deterministic turn), ``z_k = h(x_k) + v_k``.
    """
    x = np.array(x0, dtype=float)
    q = np.sqrt(np.diag(agent_process_noise(dt, **noise)))
    r = np.array([meas["heading_std_meas"], meas["position_std_meas"],
                  meas["position_std_meas"]])
    xs, zs = [x.copy()], []
    for _ in range(n_steps):
        x = agent_fx(x, dt) + q * rng.standard_normal(x.shape)
        x[..., 0] = wrap_angle(x[..., 0] + turn_rate * dt)
        z = x[..., :3] + r * rng.standard_normal(x[..., :3].shape)
        z[..., 0] = wrap_angle(z[..., 0])
        xs.append(x.copy())
        zs.append(z)
    return np.array(xs), np.array(zs)


def _wrap_residual(a, b):
    d = np.subtract(a, b)
    d[0] = wrap_angle(d[0])
    return d


def _tangent_mean(sigmas, wm):
    """Circular mean in the tangent space at the centre point (the module's definition)."""
    d = sigmas[1:] - sigmas[0]
    d[:, 0] = wrap_angle(d[:, 0])
    m = sigmas[0] + wm[1:] @ d
    m[0] = wrap_angle(m[0])
    return m


def _state_add(x, dx):
    out = x + dx
    out[0] = wrap_angle(out[0])
    return out


def make_filterpy(dt, x0, P0, alpha, beta, kappa, *, wrap=False):
    pts = MerweScaledSigmaPoints(4, alpha=alpha, beta=beta, kappa=kappa)
    kw = {}
    if wrap:
        kw = dict(residual_x=_wrap_residual, residual_z=_wrap_residual,
                  x_mean_fn=_tangent_mean, z_mean_fn=_tangent_mean, state_add=_state_add)
    f = UnscentedKalmanFilter(dim_x=4, dim_z=3, dt=dt, hx=agent_hx, fx=agent_fx, points=pts,
                              **kw)
    f.x = np.array(x0, dtype=float)
    f.P = np.array(P0, dtype=float)
    f.Q = agent_process_noise(dt, **NOISE)
    f.R = np.diag([MEAS["heading_std_meas"] ** 2] + [MEAS["position_std_meas"] ** 2] * 2)
    return f


# ----------------------------------------------------------------------------- angles


def test_wrap_angle_range_and_scalar_array_agree():
    a = np.array([0.0, np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 2 * np.pi, 7.0, -7.0, 1e-17])
    w = wrap_angle(a)
    assert np.all(w > -np.pi) and np.all(w <= np.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-12)
    assert wrap_angle(np.pi) == np.pi and wrap_angle(-np.pi) == np.pi
    for v in a:
        assert wrap_angle(float(v)) == pytest.approx(float(wrap_angle(np.array(v))), abs=1e-15)


# ----------------------------------------------------------------------------- filterpy oracle


@pytest.mark.parametrize(("alpha", "beta", "kappa"),
                         [(DEFAULT_FILTER_ALPHA, 2.0, 0.0), (0.3, 2.0, 0.0), (0.8, 1.0, 1.0)])
def test_matches_filterpy_away_from_pi(alpha, beta, kappa):
    rng = np.random.default_rng(11)
    dt = 0.1
    x_true, zs = simulate_walker(rng, [0.6, 0.0, 0.0, 1.2], 40, dt)
    assert np.all(np.abs(x_true[:, 0]) < 2.5)  # far from the wrap
    x0 = np.array([*zs[0], 1.0])
    P0 = np.diag([0.05**2, 0.08**2, 0.08**2, 0.5**2])
    fp = make_filterpy(dt, x0, P0, alpha, beta, kappa)
    ours = SigmaPointKalmanFilter(x0, P0, angles=(0,), alpha=alpha, beta=beta, kappa=kappa)
    trk = AgentTracker(**MEAS, **NOISE, alpha=alpha, beta=beta, kappa=kappa)
    trk.initialize(zs[0], v0=1.0, P0=P0)
    Q, R = fp.Q.copy(), fp.R.copy()
    for z in zs[1:]:
        fp.predict()
        ours.predict(agent_fx, Q, dt)
        np.testing.assert_allclose(ours.mean, fp.x, rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(ours.cov, fp.P, rtol=1e-8, atol=1e-11)
        fp.update(z)
        ours.update(z, agent_hx, R, z_angles=(0,))
        trk.step(z, dt)
        np.testing.assert_allclose(ours.mean, fp.x, rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(ours.cov, fp.P, rtol=1e-8, atol=1e-11)
        np.testing.assert_allclose(trk.mean, fp.x, rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(trk.cov, fp.P, rtol=1e-8, atol=1e-11)
        np.testing.assert_allclose(ours.last_update.innovation_cov, fp.S, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(ours.last_update.gain, fp.K, rtol=1e-8, atol=1e-10)


def test_matches_filterpy_with_wrapping_across_pi():
    # filterpy given wrapping residuals, the same tangent-space circular mean, wrapping add
    rng = np.random.default_rng(5)
    dt = 0.1
    x_true, zs = simulate_walker(rng, [np.pi - 0.25, 0.0, 0.0, 1.0], 60, dt, turn_rate=0.15)
    assert np.any(x_true[:, 0] > 2.8) and np.any(x_true[:, 0] < -2.8)  # crosses +-pi
    x0 = np.array([*zs[0], 1.0])
    P0 = np.diag([0.05**2, 0.08**2, 0.08**2, 0.5**2])
    fp = make_filterpy(dt, x0, P0, 1.0, 2.0, 0.0, wrap=True)
    trk = AgentTracker(**MEAS, **NOISE)
    trk_np = AgentTracker(**MEAS, **NOISE, fast=False)
    trk.initialize(zs[0], v0=1.0, P0=P0)
    trk_np.initialize(zs[0], v0=1.0, P0=P0)
    for z in zs[1:]:
        fp.predict()
        fp.update(z)
        trk.step(z, dt)
        trk_np.step(z, dt)
        for t in (trk, trk_np):
            err = t.mean - fp.x
            err[0] = wrap_angle(err[0])
            np.testing.assert_allclose(err, 0.0, atol=1e-9)
            np.testing.assert_allclose(t.cov, fp.P, rtol=1e-8, atol=1e-11)


# ----------------------------------------------------------------------------- linear oracle


def kalman_filter(x, P, F, Q, H, R, zs):
    """Closed-form Kalman filter; yields (prior mean, prior cov, post mean, post cov)."""
    for z in zs:
        x = F @ x
        P = F @ P @ F.T + Q
        xp, Pp = x.copy(), P.copy()
        S = H @ P @ H.T + R
        K = np.linalg.solve(S, H @ P).T
        x = x + K @ (z - H @ x)
        P = P - K @ S @ K.T
        yield xp, Pp, x, P


def _random_spd(rng, n, scale):
    a = rng.standard_normal((n, n))
    return scale * (a @ a.T / n + 0.2 * np.eye(n))


@pytest.mark.parametrize(("alpha", "kappa"), [(1e-3, 0.0), (0.1, 0.0), (1.0, 0.0), (0.5, 2.0)])
def test_linear_gaussian_equals_kalman_filter(alpha, kappa):
    rng = np.random.default_rng(2)
    n, m, dt = 4, 3, 0.2
    F = np.eye(n) + 0.3 * rng.standard_normal((n, n))
    H = rng.standard_normal((m, n))
    Q, R = _random_spd(rng, n, 0.05), _random_spd(rng, m, 0.1)
    x0, P0 = rng.standard_normal(n), _random_spd(rng, n, 0.5)
    zs = rng.standard_normal((25, m))

    def fx(points, dt_):
        assert dt_ == dt
        return points @ F.T

    def hx(points):
        return points @ H.T

    # The sigma-point mean y_0 + W sum (y_j - y_0) amplifies the round-off of the images by
    # n / c = 1 / alpha^2 (any sigma-point mean does); with alpha = 1e-3 that is ~1e-10 per
    # step on O(1) states, so the mean gets a looser bound there. The covariance is centred
    # and stays at 1e-9 for every alpha.
    mean_tol = 1e-7 if alpha < 0.01 else 1e-9
    x, P = x0, P0
    oracle = kalman_filter(x0, P0, F, Q, H, R, zs)
    for z, (xp_ref, Pp_ref, x_ref, P_ref) in zip(zs, oracle, strict=True):
        x, P = ukf_predict(x, P, fx, Q, dt, alpha=alpha, kappa=kappa)
        np.testing.assert_allclose(x, xp_ref, rtol=mean_tol, atol=mean_tol)
        np.testing.assert_allclose(P, Pp_ref, rtol=1e-9, atol=1e-9)
        res = ukf_update(x, P, z, hx, R, alpha=alpha, kappa=kappa)
        x, P = res.mean, res.cov
        np.testing.assert_allclose(x, x_ref, rtol=mean_tol, atol=mean_tol)
        np.testing.assert_allclose(P, P_ref, rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(P, P.T)


# ----------------------------------------------------------------------------- consistency


def test_tracker_nees_is_chi_square_consistent():
    rng = np.random.default_rng(7)
    runs, steps, dt = 300, 60, 0.1
    m0 = np.array([0.4, 0.0, 0.0, 1.0])
    P0 = np.diag([0.05**2, 0.08**2, 0.08**2, 0.4**2])
    x0 = m0 + rng.standard_normal((runs, 4)) @ np.linalg.cholesky(P0).T
    xs, zs = simulate_walker(rng, x0, steps, dt)
    trk = AgentTracker(**MEAS, **NOISE)
    trk.initialize(np.broadcast_to(m0[:3], (runs, 3)), v0=m0[3], P0=P0)
    nees, nis = [], []
    for k in range(steps):
        trk.step(zs[k], dt)
        e = xs[k + 1] - trk.mean
        e[:, 0] = wrap_angle(e[:, 0])
        nees.append(np.einsum("ri,ri->r", e, np.linalg.solve(trk.cov, e[..., None])[..., 0]))
        up = trk._filter.last_update
        nu = up.innovation
        nis.append(np.einsum("ri,ri->r", nu, np.linalg.solve(up.innovation_cov,
                                                            nu[..., None])[..., 0]))
    nees, nis = np.array(nees), np.array(nis)
    n = 4
    assert 0.5 * n <= nees.mean() <= 2.0 * n
    # tighter: the average over 18000 (correlated) draws is close to its expectation
    assert abs(nees.mean() - n) < 0.4, nees.mean()
    assert abs(nis.mean() - 3) < 0.3, nis.mean()
    # consistent at every time, not just on average (per-step mean over 300 runs)
    per_step = nees.mean(axis=1)
    assert np.all((per_step > 0.5 * n) & (per_step < 2.0 * n))


def test_heading_wrap_is_tracked_without_a_jump():
    rng = np.random.default_rng(3)
    dt = 0.05
    xs, zs = simulate_walker(rng, [np.pi - 0.3, 1.0, 2.0, 1.0], 200, dt, turn_rate=0.12)
    assert np.any(xs[:, 0] > 3.0) and np.any(xs[:, 0] < -3.0)
    for fast in (True, False):
        trk = AgentTracker(**MEAS, **NOISE, fast=fast)
        trk.initialize(zs[0], v0=1.0)
        prev = trk.mean[0]
        crossed = False
        for k in range(1, len(zs)):
            trk.step(zs[k], dt)
            phi = trk.mean[0]
            assert -np.pi < phi <= np.pi
            # a filter averaging pi - e and -pi + e jumps by ~pi (towards 0); normal steps
            # here are a few hundredths of a radian
            assert abs(wrap_angle(phi - prev)) < 0.3
            crossed |= (prev > 2.5) and (phi < -2.5)
            err = trk.mean - xs[k]
            err[0] = wrap_angle(err[0])
            sd = np.sqrt(np.diag(trk.cov))
            assert np.all(np.abs(err[:3]) < 5 * sd[:3] + 1e-9), (k, err, sd)
            prev = phi
        assert crossed


# ----------------------------------------------------------------------------- fast path


def test_fast_path_equals_numpy_filter():
    rng = np.random.default_rng(21)
    _, zs = simulate_walker(rng, [-2.9, 0.0, 0.0, 0.8], 150, 0.05, turn_rate=-0.2)
    fast = AgentTracker(**MEAS, **NOISE, speed_std0=0.7)
    slow = AgentTracker(**MEAS, **NOISE, speed_std0=0.7, fast=False)
    fast.initialize(zs[0], v0=0.5)
    slow.initialize(zs[0], v0=0.5)
    dts = rng.uniform(0.01, 0.2, len(zs))
    for k in range(1, len(zs)):
        z = None if k % 7 == 0 else zs[k]  # some steps without a measurement
        fast.step(z, dts[k])
        slow.step(z, dts[k])
        np.testing.assert_allclose(fast.mean, slow.mean, rtol=0, atol=1e-9)
        np.testing.assert_allclose(fast.cov, slow.cov, rtol=0, atol=1e-9)
        mf, cf = fast.heading_position_cov()
        ms, cs = slow.heading_position_cov()
        np.testing.assert_allclose(mf, ms, atol=1e-9)
        np.testing.assert_allclose(cf, cs, atol=1e-9)
        mt, ct = fast.heading_position_cov_tuple()
        np.testing.assert_array_equal(np.array(mt), mf)
        np.testing.assert_array_equal(np.array(ct), cf)
        np.testing.assert_array_equal(np.array(fast.state_tuple()), fast.mean)
        np.testing.assert_array_equal(np.array(slow.state_tuple()), slow.mean)
        np.testing.assert_array_equal(np.array(slow.heading_position_cov_tuple()[1]), cs)
    assert fast.batch_shape == () and slow.batch_shape == ()


def test_fast_path_with_singular_initial_covariance():
    # a known (zero-variance) speed: both paths use the semi-definite Cholesky factor
    P0 = np.diag([0.05**2, 0.08**2, 0.08**2, 0.0])
    fast, slow = AgentTracker(**MEAS, **NOISE), AgentTracker(**MEAS, **NOISE, fast=False)
    for t in (fast, slow):
        t.initialize([0.3, 1.0, 1.0], v0=1.2, P0=P0)
        t.step([0.31, 1.1, 1.03], 0.1)
    np.testing.assert_allclose(fast.mean, slow.mean, atol=1e-12)
    np.testing.assert_allclose(fast.cov, slow.cov, atol=1e-12)


def test_heading_position_cov_is_the_marginal():
    trk = AgentTracker(**MEAS, **NOISE)
    trk.initialize([1.0, 2.0, 3.0], v0=1.0)
    trk.step([1.02, 2.1, 3.05], 0.1)
    m, c = trk.heading_position_cov()
    assert m.shape == (3,) and c.shape == (3, 3)
    np.testing.assert_array_equal(m, trk.mean[:3])
    np.testing.assert_array_equal(c, trk.cov[:3, :3])
    batch = AgentTracker(**MEAS, **NOISE)
    batch.initialize(np.zeros((2, 5, 3)), v0=np.ones((2, 5)))
    batch.step(np.full((2, 5, 3), 0.01), 0.1)
    m, c = batch.heading_position_cov()
    assert m.shape == (2, 5, 3) and c.shape == (2, 5, 3, 3)
    assert batch.mean.shape == (2, 5, 4) and batch.cov.shape == (2, 5, 4, 4)
    for single_only in (batch.state_tuple, batch.heading_position_cov_tuple):
        with pytest.raises(ValueError, match="single agent"):
            single_only()


# ----------------------------------------------------------------------------- batching


def test_batching_equals_looping():
    rng = np.random.default_rng(4)
    runs, dt = 5, 0.1
    x0 = np.column_stack([rng.uniform(-np.pi, np.pi, runs), rng.normal(size=(runs, 2)),
                          rng.uniform(0.5, 1.5, runs)])
    _, zs = simulate_walker(rng, x0, 30, dt)
    batch = AgentTracker(**MEAS, **NOISE)
    batch.initialize(zs[0], v0=x0[:, 3])
    singles = [AgentTracker(**MEAS, **NOISE, fast=f) for f in (True, False) for _ in range(runs)]
    for i, t in enumerate(singles):
        t.initialize(zs[0][i % runs], v0=x0[i % runs, 3])
    for z in zs[1:]:
        batch.step(z, dt)
        for i, t in enumerate(singles):
            t.step(z[i % runs], dt)
        for i, t in enumerate(singles):
            tol = 1e-9 if t.fast else 1e-12
            np.testing.assert_allclose(batch.mean[i % runs], t.mean, rtol=0, atol=tol)
            np.testing.assert_allclose(batch.cov[i % runs], t.cov, rtol=0, atol=tol)


def test_generic_functions_batch_equals_loop():
    rng = np.random.default_rng(8)
    means = np.column_stack([rng.uniform(-3, 3, 6), rng.normal(size=(6, 3))]).reshape(2, 3, 4)
    covs = np.stack([_random_spd(rng, 4, 0.1) for _ in range(6)]).reshape(2, 3, 4, 4)
    Q = agent_process_noise(0.1, **NOISE)
    R = np.diag([0.01, 0.02, 0.03])
    z = rng.normal(size=(2, 3, 3))
    xb, Pb = ukf_predict(means, covs, agent_fx, Q, 0.1, angles=(0,))
    ub = ukf_update(xb, Pb, z, agent_hx, R, angles=(0,), z_angles=(0,))
    for i in range(2):
        for j in range(3):
            x, P = ukf_predict(means[i, j], covs[i, j], agent_fx, Q, 0.1, angles=(0,))
            np.testing.assert_allclose(xb[i, j], x, atol=1e-13)
            np.testing.assert_allclose(Pb[i, j], P, atol=1e-13)
            u = ukf_update(x, P, z[i, j], agent_hx, R, angles=(0,), z_angles=(0,))
            for a, b in zip(ub, u, strict=True):
                np.testing.assert_allclose(a[i, j], b, atol=1e-12)


# ----------------------------------------------------------------------------- PD


@given(st.floats(0.01, 1.0), st.floats(0.005, 0.5), st.floats(0.0, 1.0), st.floats(0.0, 1.0),
       st.floats(0.0, 0.3), st.floats(0.01, 0.5), st.integers(0, 2**31 - 1))
def test_covariance_stays_symmetric_positive_definite(h_meas, p_meas, h_walk, v_walk,
                                                      p_walk, dt, seed):
    rng = np.random.default_rng(seed)
    trk = AgentTracker(h_meas, p_meas, heading_walk_std=h_walk, speed_walk_std=v_walk,
                       position_walk_std=p_walk)
    z = np.array([rng.uniform(-np.pi, np.pi), *rng.normal(size=2)])
    trk.initialize(z, v0=rng.uniform(0, 2))
    for _ in range(30):
        z = z + rng.normal(scale=[0.3, 0.2, 0.2])
        z[0] = wrap_angle(z[0])
        trk.step(z if rng.random() > 0.2 else None, dt)
        P = trk.cov
        np.testing.assert_array_equal(P, P.T)
        assert np.linalg.eigvalsh(P).min() > 0.0
        assert np.all(np.isfinite(trk.mean))


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(("kwargs", "name"), [
    (dict(heading_std_meas=-0.1), "heading_std_meas"),
    (dict(heading_std_meas=0.0), "heading_std_meas"),
    (dict(position_std_meas=float("nan")), "position_std_meas"),
    (dict(heading_walk_std=-1.0), "heading_walk_std"),
    (dict(speed_walk_std=float("inf")), "speed_walk_std"),
    (dict(position_walk_std=-0.01), "position_walk_std"),
    (dict(speed_std0=0.0), "speed_std0"),
    (dict(alpha=0.0), "alpha"),
    (dict(kappa=-4.0), "kappa"),
])
def test_tracker_rejects_bad_parameters(kwargs, name):
    with pytest.raises(ValueError, match=name):
        AgentTracker(**kwargs)


@pytest.mark.parametrize("fast", [True, False])
def test_tracker_rejects_bad_measurements(fast):
    trk = AgentTracker(fast=fast)
    with pytest.raises(ValueError, match="not initialised"):
        trk.step([0.0, 0.0, 0.0], 0.1)
    with pytest.raises(ValueError, match="z0"):
        trk.initialize([0.0, 0.0])
    with pytest.raises(ValueError, match="z0"):
        trk.initialize([0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match="P0"):
        trk.initialize([0.0, 0.0, 0.0], P0=-np.eye(4))
    trk.initialize([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="z"):
        trk.step([0.0, 0.0], 0.1)
    with pytest.raises(ValueError, match="z"):
        trk.step([0.0, np.nan, 0.0], 0.1)
    with pytest.raises(ValueError, match="z"):
        trk.update(np.zeros((2, 3)))
    for dt in (0.0, -0.1, np.nan, "x"):
        with pytest.raises(ValueError, match="dt"):
            trk.step([0.0, 0.0, 0.0], dt)


def test_generic_functions_reject_bad_input():
    x, P = np.zeros(4), np.eye(4)
    Q, R = np.eye(4) * 0.01, np.eye(3) * 0.01
    with pytest.raises(ValueError, match="mean"):
        ukf_predict(np.array([0.0, np.nan, 0, 0]), P, agent_fx, Q, 0.1)
    with pytest.raises(ValueError, match="cov"):
        ukf_predict(x, np.eye(3), agent_fx, Q, 0.1)
    with pytest.raises(ValueError, match="cov"):
        ukf_predict(x, np.diag([1.0, 1.0, 1.0, -1.0]), agent_fx, Q, 0.1)
    with pytest.raises(ValueError, match="Q"):
        ukf_predict(x, P, agent_fx, -Q, 0.1)
    with pytest.raises(ValueError, match="dt"):
        ukf_predict(x, P, agent_fx, Q, -1.0)
    with pytest.raises(ValueError, match="angles"):
        ukf_predict(x, P, agent_fx, Q, 0.1, angles=(4,))
    with pytest.raises(ValueError, match="fx"):
        ukf_predict(x, P, lambda p, dt: p[..., :3], Q, 0.1)
    with pytest.raises(ValueError, match="fx"):
        ukf_predict(x, P, lambda p, dt: p * np.nan, Q, 0.1)
    with pytest.raises(ValueError, match="z"):
        ukf_update(x, P, np.zeros(2), agent_hx, R)
    with pytest.raises(ValueError, match="R"):
        ukf_update(x, P, np.zeros(3), agent_hx, -R)
    with pytest.raises(ValueError, match="R"):
        # zero measurement noise on an exactly known component: S singular
        ukf_update(x, np.diag([0.0, 1, 1, 1]), np.zeros(3), agent_hx, np.diag([0.0, 1, 1]))
    with pytest.raises(ValueError, match="z_angles"):
        ukf_update(x, P, np.zeros(3), agent_hx, R, z_angles=("a",))
    with pytest.raises(ValueError, match="alpha"):
        ukf_update(x, P, np.zeros(3), agent_hx, R, alpha=-1.0)


def _batch_after_steps(m=6, steps=4, seed=0):
    rng = np.random.default_rng(seed)
    trk = AgentTracker(**MEAS, **NOISE)
    trk.initialize(rng.normal(0.0, 1.0, (m, 3)), v0=rng.uniform(0.5, 1.5, m))
    for _ in range(steps):
        trk.step(trk.mean[:, :3] + rng.normal(0.0, 0.05, (m, 3)), 0.1)
    return trk, rng


@pytest.mark.parametrize("with_p0", [False, True])
def test_reinitialize_restarts_only_the_given_rows(with_p0):
    trk, rng = _batch_after_steps()
    mean0, cov0 = trk.mean, trk.cov
    rows = np.array([4, 1])  # out of order: z0 row j goes to agent rows[j]
    z0 = np.array([[3.5, 1.0, -2.0], [-0.2, 4.0, 0.5]])  # 3.5 rad: wrapped like initialize
    v0 = np.array([0.9, 1.3])
    P0 = None
    if with_p0:
        a = rng.normal(size=(2, 4, 4))
        P0 = a @ np.swapaxes(a, -1, -2) * 0.01 + np.eye(4) * 1e-3
    trk.reinitialize(rows, z0, v0=v0, P0=P0)
    fresh = AgentTracker(**MEAS, **NOISE)
    fresh.initialize(z0, v0=v0, P0=P0)
    np.testing.assert_array_equal(trk.mean[rows], fresh.mean)
    np.testing.assert_array_equal(trk.cov[rows], fresh.cov)
    others = np.setdiff1d(np.arange(6), rows)
    np.testing.assert_array_equal(trk.mean[others], mean0[others])
    np.testing.assert_array_equal(trk.cov[others], cov0[others])
    # the restarted rows then filter as the fresh tracker does
    z = trk.mean[:, :3] + 0.01
    trk.step(z, 0.1)
    fresh.step(z[rows], 0.1)
    np.testing.assert_allclose(trk.mean[rows], fresh.mean, rtol=0, atol=1e-12)
    np.testing.assert_allclose(trk.cov[rows], fresh.cov, rtol=0, atol=1e-12)


def test_reinitialize_broadcasts_one_measurement_and_accepts_no_rows():
    trk, _ = _batch_after_steps()
    mean0 = trk.mean
    trk.reinitialize([], np.zeros(3))
    np.testing.assert_array_equal(trk.mean, mean0)
    trk.reinitialize(np.array([0, 5]), [0.1, 2.0, 3.0], v0=1.0)
    fresh = AgentTracker(**MEAS, **NOISE)
    fresh.initialize(np.tile([0.1, 2.0, 3.0], (2, 1)), v0=1.0)
    np.testing.assert_array_equal(trk.mean[[0, 5]], fresh.mean)
    np.testing.assert_array_equal(trk.cov[[0, 5]], fresh.cov)


def test_reinitialize_rejects_bad_input():
    trk, _ = _batch_after_steps()
    before = trk.mean, trk.cov
    for bad in ([6], [-1], [1, 1], [0.0], [True, False], [[0]], 2, "0", None):
        with pytest.raises(ValueError, match=r"rows must be a sequence of distinct integers "
                                             r"in \[0, 5\]"):
            trk.reinitialize(bad, np.zeros(3))
    with pytest.raises(ValueError, match=r"z0 must have shape \(3,\) or \(2, 3\)"):
        trk.reinitialize([0, 1], np.zeros((3, 3)))
    with pytest.raises(ValueError, match="z0 must be finite"):
        trk.reinitialize([0], [0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match=r"v0 must be a scalar or have shape \(2,\)"):
        trk.reinitialize([0, 1], np.zeros(3), v0=np.ones(3))
    with pytest.raises(ValueError, match=r"P0 must be None or have shape"):
        trk.reinitialize([0, 1], np.zeros(3), P0=np.eye(3))
    with pytest.raises(ValueError, match="P0"):
        trk.reinitialize([0], np.zeros(3), P0=-np.eye(4))
    with pytest.raises(ValueError, match="v0 must be finite"):
        trk.reinitialize([0], np.zeros(3), v0=np.nan)
    # nothing changed by the rejected calls
    np.testing.assert_array_equal(trk.mean, before[0])
    np.testing.assert_array_equal(trk.cov, before[1])
    single = AgentTracker(**MEAS, **NOISE)
    with pytest.raises(ValueError, match="not initialised"):
        single.reinitialize([0], np.zeros(3))
    single.initialize(np.zeros(3))
    with pytest.raises(ValueError, match="1-D batch"):
        single.reinitialize([0], np.zeros(3))
    grid = AgentTracker(**MEAS, **NOISE)
    grid.initialize(np.zeros((2, 3, 3)))
    with pytest.raises(ValueError, match="1-D batch"):
        grid.reinitialize([0], np.zeros(3))
