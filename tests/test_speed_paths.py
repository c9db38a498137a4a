"""The speed paths tied to the code they replace: each fast form against a slow reference
kept here or in the library (the generic unscented filter, the general covariance and
Cholesky, the per-call formulas).

Tolerances: the fast forms re-associate floating-point sums only, so they agree with the
references to ~1e-15 relative; the tests allow 1e-9 (the issue's bound for seeded
episodes), 1e-12 where the same operations run in the same order.
"""

from __future__ import annotations

import numpy as np
import pytest

from hrnav_env.core.kalman import AgentTracker

TRACKER = dict(heading_std_meas=0.05, position_std_meas=0.08, heading_walk_std=0.3,
               speed_walk_std=0.3, position_walk_std=0.05, speed_std0=0.4)


def _walkers(rng, m):
    """Initial measurements of ``m`` walkers, some with headings next to +-pi."""
    z0 = np.column_stack([rng.uniform(-np.pi, np.pi, m), rng.uniform(-5, 5, m),
                          rng.uniform(-5, 5, m)])
    z0[: m // 4, 0] = np.pi - rng.uniform(0.0, 0.02, m // 4) * rng.choice([-1, 1], m // 4)
    return z0


def test_batch_tracker_equals_the_unscented_filter_and_the_scalar_path():
    """The 1-D batch closed forms (linear update of the predicted moments, heading
    residual wrapped) against the generic numpy UKF with sigma points through
    ``agent_hx`` (the oracle) and against the single-agent fast path, row by row."""
    rng = np.random.default_rng(4)
    m, steps, dt = 64, 40, 0.12
    z0 = _walkers(rng, m)
    v0 = rng.uniform(0.2, 1.6, m)
    fast, slow = AgentTracker(**TRACKER), AgentTracker(**TRACKER, fast=False)
    fast.initialize(z0, v0=v0)
    slow.initialize(z0, v0=v0)
    singles = [AgentTracker(**TRACKER) for _ in range(m)]
    for j, t in enumerate(singles):
        t.initialize(z0[j], v0=v0[j])
    assert fast._batch_fast and not slow._batch_fast
    truth = np.column_stack([z0, v0])
    for _ in range(steps):
        truth[:, 0] += rng.normal(0.0, 0.1, m)
        truth[:, 1] += truth[:, 3] * np.cos(truth[:, 0]) * dt
        truth[:, 2] += truth[:, 3] * np.sin(truth[:, 0]) * dt
        z = truth[:, :3] + rng.normal(0.0, [0.05, 0.08, 0.08], (m, 3))
        z[:, 0] = (z[:, 0] + np.pi) % (2 * np.pi) - np.pi
        fast.step(z, dt)
        slow.step(z, dt)
        for j, t in enumerate(singles):
            t.step(z[j], dt)
        d = fast.mean - slow.mean
        d[:, 0] = (d[:, 0] + np.pi) % (2 * np.pi) - np.pi  # the heading is wrapped
        assert np.abs(d).max() < 1e-9
        np.testing.assert_allclose(fast.cov, slow.cov, rtol=1e-9, atol=1e-15)
        single_mean = np.array([t.state_tuple() for t in singles])
        np.testing.assert_allclose(fast.mean, single_mean, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(fast.cov, np.array([t.cov for t in singles]), rtol=1e-12,
                                   atol=1e-15)
    up_f, up_s = fast._filter.last_update, slow._filter.last_update
    np.testing.assert_allclose(up_f.innovation_cov, up_s.innovation_cov, rtol=1e-9)
    np.testing.assert_allclose(up_f.gain, up_s.gain, rtol=1e-9, atol=1e-13)


def test_batch_tracker_keeps_the_checks_and_restarts():
    trk = AgentTracker(**TRACKER)
    trk.initialize(np.zeros((3, 3)), v0=1.0)
    with pytest.raises(ValueError, match="z must be finite"):
        trk.update(np.array([[0.0, 0.0, np.nan]] * 3))
    with pytest.raises(ValueError, match=r"z must have shape \(3, 3\)"):
        trk.update(np.zeros((2, 3)))
    trk.step(np.ones((3, 3)), 0.1)
    before = trk.mean
    trk.reinitialize([1], np.array([0.5, 2.0, 3.0]), v0=0.7)
    fresh = AgentTracker(**TRACKER)
    fresh.initialize(np.array([0.5, 2.0, 3.0]), v0=0.7)
    np.testing.assert_array_equal(trk.mean[1], fresh.mean)
    np.testing.assert_array_equal(trk.mean[[0, 2]], before[[0, 2]])


def _env_like_batch(rng, m):
    """Means and block-structured covariances as the env builds them (robot odometry,
    tracker block of the pedestrian, heading variance grown)."""
    mean = np.column_stack([rng.uniform(-np.pi, np.pi, m), rng.uniform(-np.pi, np.pi, m),
                            rng.uniform(-5, 5, (m, 4))])
    cov = np.zeros((m, 6, 6))
    cov[:, 0, 0] = rng.uniform(1e-4, 0.05, m)
    cov[:, 2, 2] = cov[:, 3, 3] = rng.uniform(1e-4, 0.01, m)
    a = rng.normal(0.0, 0.1, (m, 3, 3))
    ph = a @ np.swapaxes(a, 1, 2) + 1e-3 * np.eye(3)
    idx = [1, 4, 5]
    cov[:, [[1], [4], [5]], idx] = ph
    return mean, cov


@pytest.mark.parametrize("method", ["linearization", "sigma_point"])
def test_block_batch_estimate_equals_the_general_batch_path(method):
    from hrnav_env.core import estimate_crossing
    from hrnav_env.core.estimate import estimate_blocks_batch

    mean, cov = _env_like_batch(np.random.default_rng(9), 300)
    fast = estimate_blocks_batch(mean, cov, method, {})
    ref = estimate_crossing(mean, cov, method)
    xc, yc, pxx, pxy, pyy, s_r, s_h, s_ang, valid = fast
    np.testing.assert_allclose(np.column_stack([xc, yc]), ref.mean, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.stack([pxx, pxy, pxy, pyy], -1).reshape(-1, 2, 2),
                               ref.cov, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(s_r, ref.s_robot, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(s_h, ref.s_human, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(valid, ref.valid)


def test_block_batch_estimate_declines_other_structures():
    from hrnav_env.core.estimate import estimate_blocks_batch

    mean, cov = _env_like_batch(np.random.default_rng(1), 5)
    for i, j in ((0, 1), (2, 3), (0, 4)):  # a correlation across or inside the robot block
        c = cov.copy()
        c[2, i, j] = c[2, j, i] = 1e-4
        assert estimate_blocks_batch(mean, c, "sigma_point", {}) is None
    c = cov.copy()
    c[0, 3, 3] *= 2.0  # unequal robot position variances
    assert estimate_blocks_batch(mean, c, "linearization", {}) is None
    c = cov.copy()
    c[4, 1, 1] = 0.0  # a known input: the general path handles zero variances
    c[4, 1, [4, 5]] = c[4, [4, 5], 1] = 0.0
    assert estimate_blocks_batch(mean, c, "sigma_point", {}) is None


def _slow_env_class():
    """HRCrossingEnv whose crossing estimate takes the general path: the full 6x6
    covariance through :func:`estimate_crossing` (validation, general Cholesky, its own
    cosines and sines): the reference for the env's block-structured fast path."""
    from hrnav_env.core import estimate_crossing
    from hrnav_env.core.fastpath import block_cov
    from hrnav_env.envs.hr_crossing import HRCrossingEnv

    class SlowEstimate(HRCrossingEnv):
        def _estimate(self, m, hv, pv, ph, trig):
            est = estimate_crossing(np.array(m), np.array(block_cov(hv, pv, ph)),
                                    self._method, **self._method_params)
            return (float(est.mean[0]), float(est.mean[1]), float(est.cov[0, 0]),
                    float(est.cov[0, 1]), float(est.cov[1, 1]), float(est.s_robot),
                    float(est.s_human), float(est.sin_angle), bool(est.valid))

    return HRCrossingEnv, SlowEstimate


@pytest.mark.parametrize("method", ["linearization", "sigma_point"])
def test_seeded_episodes_equal_the_general_estimate(method):
    fast_cls, slow_cls = _slow_env_class()
    fast, slow = fast_cls(uncertainty=method), slow_cls(uncertainty=method)
    rng = np.random.default_rng(2)
    for seed in (0, 1, 2):
        fast.reset(seed=seed)
        slow.reset(seed=seed)
        for _ in range(250):
            a = rng.uniform(-1, 1, 2).astype(np.float32)
            of, rf, tf, _, inf_f = fast.step(a)
            os_, rs, ts, _, inf_s = slow.step(a)
            np.testing.assert_allclose(of, os_, atol=1e-6)  # float32 observations
            assert rf == pytest.approx(rs, abs=1e-9) and tf == ts
            assert inf_f["cost"] == pytest.approx(inf_s["cost"], abs=1e-9)
            cf, cs = inf_f["crossing"], inf_s["crossing"]
            np.testing.assert_allclose(cf["mean"], cs["mean"], rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(cf["cov"], cs["cov"], rtol=1e-9, atol=1e-12)
            assert cf["valid"] == cs["valid"]
            if tf:
                break
