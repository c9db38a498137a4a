"""The batched risk and arrival kernels equal their scalar twins, input by input.

Each kernel runs once on >= 10,000 random problems drawn so that every branch of the
scalar function is taken many times (checked), and every output field is compared with
a loop over the scalar function to 1e-12.
"""

import dataclasses
import math

import numpy as np
import pytest

from hrnav_env.envs.observation import crossing_features, crossing_features_batch
from hrnav_env.perception import (
    grown_heading_variances,
    grown_heading_variances_batch,
    ou_chord_variance,
    ou_chord_variance_batch,
    time_to_crossing,
    time_to_crossing_batch,
)
from hrnav_env.safety import (
    RiskConfig,
    arrival_risk,
    arrival_risk_batch,
    conflict_probability,
    conflict_probability_batch,
    conflict_risk,
    conflict_risk_batch,
    gap_posterior,
    gap_posterior_batch,
    passing_risk,
    passing_risk_batch,
    robot_arrival,
    robot_arrival_batch,
    robot_path_end,
    robot_path_end_batch,
)

M = 12_000
TOL = 1e-12
CFG = RiskConfig()


def _close(batch, scalar, name):
    batch = np.asarray(batch, dtype=np.float64)
    scalar = np.asarray(scalar, dtype=np.float64)
    np.testing.assert_allclose(batch, scalar, rtol=TOL, atol=TOL, err_msg=name)


def _pick(rng, *choices):
    """Per problem, one of the given (M,) arrays chosen at random."""
    idx = rng.integers(0, len(choices), M)
    return np.choose(idx, choices)


def test_robot_arrival_batch_equals_scalar_on_every_branch():
    rng = np.random.default_rng(0)
    s = _pick(rng, rng.uniform(-5, 0, M), rng.uniform(0, 0.3, M), rng.uniform(0, 10, M),
              np.zeros(M))
    v0 = _pick(rng, rng.uniform(-0.2, 1.5, M), np.zeros(M), rng.uniform(0, 0.05, M))
    vc = _pick(rng, rng.uniform(0, 1.5, M), np.zeros(M), v0 + 0.01)
    accel, v_min = 1.0, 0.1
    t, v = robot_arrival_batch(s, v0, vc, accel, v_min)
    ref = [robot_arrival(a, b, c, accel, v_min) for a, b, c in zip(s, v0, vc, strict=True)]
    _close(t, [r[0] for r in ref], "t")
    _close(v, [r[1] for r in ref], "v")
    # branch coverage: behind, cruising, speeding up, slowing down at arrival
    vcf = np.where(vc > v_min, vc, v_min)
    v0p = np.maximum(v0, 0.0)
    d_ramp = np.abs(vcf**2 - v0p**2) / (2 * accel)
    ahead = s > 0
    for mask in (~ahead, ahead & (s >= d_ramp), ahead & (s < d_ramp) & (vcf > v0p),
                 ahead & (s < d_ramp) & (vcf < v0p)):
        assert mask.sum() > 100


def test_gap_posterior_batch_equals_scalar():
    rng = np.random.default_rng(4)
    mu = rng.normal(0, 3, M)
    sigma = rng.uniform(1e-3, 5, M)
    for sp in (0.5, 2.0, 30.0, math.inf):
        ref = np.array([gap_posterior(a, b, sp) for a, b in zip(mu, sigma, strict=True)])
        m, s = gap_posterior_batch(mu, sigma, sp)
        _close(m, ref[:, 0], "m")
        _close(s, ref[:, 1], "s")
        w = np.linspace(0.1, 3.0, M)
        p = [conflict_probability(a, b, c, sp) for a, b, c in zip(mu, sigma, w, strict=True)]
        _close(conflict_probability_batch(mu, sigma, w, sp), p, "p")


def test_conflict_probability_batch_equals_scalar():
    rng = np.random.default_rng(1)
    mu = rng.normal(0, 3, M)
    sigma = rng.uniform(1e-3, 5, M)
    w = rng.uniform(0, 4, M)
    ref = [conflict_probability(a, b, c) for a, b, c in zip(mu, sigma, w, strict=True)]
    _close(conflict_probability_batch(mu, sigma, w), ref, "p")


def test_ou_and_grown_variances_batch_equal_scalar():
    rng = np.random.default_rng(2)
    # t from 0 (and negative) through the series range (t / tau < 1e-3) to long look-aheads
    t = _pick(rng, np.zeros(M), -rng.uniform(0, 1, M), rng.uniform(0, 2e-3, M),
              rng.uniform(0, 20, M))
    sigma = _pick(rng, rng.uniform(0, 1, M), np.zeros(M))
    tau = rng.uniform(0.5, 5, M)
    ref = [ou_chord_variance(a, b, c) for a, b, c in zip(t, sigma, tau, strict=True)]
    _close(ou_chord_variance_batch(t, sigma, tau), ref, "ou")
    assert np.sum((t > 0) & (t / tau < 1e-3) & (sigma > 0)) > 100
    rv, hv = rng.uniform(0, 0.1, M), rng.uniform(0, 0.1, M)
    gr, gh = grown_heading_variances_batch(t, rv, hv, 0.3, 2.0, 0.05)
    ref = [grown_heading_variances(a, b, c, 0.3, 2.0, 0.05)
           for a, b, c in zip(t, rv, hv, strict=True)]
    _close(gr, [r[0] for r in ref], "robot")
    _close(gh, [r[1] for r in ref], "human")


def _poses(rng):
    phr = rng.uniform(-math.pi, math.pi, M)
    # some nearly parallel or anti-parallel paths, some exactly parallel
    phh = _pick(rng, rng.uniform(-math.pi, math.pi, M), phr + rng.normal(0, 0.03, M),
                phr + math.pi + rng.normal(0, 0.03, M), phr.copy())
    xr, yr = rng.uniform(-8, 8, M), rng.uniform(-8, 8, M)
    xh, yh = rng.uniform(-8, 8, M), rng.uniform(-8, 8, M)
    return phr, xr, yr, phh, xh, yh


def test_time_to_crossing_batch_equals_scalar():
    rng = np.random.default_rng(3)
    phr, xr, yr, phh, xh, yh = _poses(rng)
    vh = rng.uniform(0.1, 2, M)
    out = time_to_crossing_batch(phr, xr, yr, phh, xh, yh, vh, CFG.parallel_sin)
    ref = [time_to_crossing(*args, CFG.parallel_sin)
           for args in zip(phr, xr, yr, phh, xh, yh, vh, strict=True)]
    _close(out, ref, "t")
    assert np.sum(out > 0) > 1000 and np.sum(out == 0) > 1000


def _compare_risk(batch, ref):
    for name in batch._fields:
        values = [getattr(r, name) for r in ref]
        if name in ("applies", "passing"):
            np.testing.assert_array_equal(batch.__getattribute__(name), values, err_msg=name)
        else:
            _close(getattr(batch, name), values, name)


@pytest.mark.parametrize("cfg", [CFG, dataclasses.replace(CFG, horizon=3.0, margin=0.0)])
def test_arrival_risk_batch_equals_scalar(cfg):
    rng = np.random.default_rng(4)
    phr, _, _, phh, _, _ = _poses(rng)
    # agents placed s_R, s_H before a crossing (xc, yc) of their paths: ahead of both, one
    # behind it (s < -d) or far off (an arrival beyond the horizon)
    xc, yc = rng.uniform(-8, 8, (2, M))
    s_r = _pick(rng, rng.uniform(-2, 8, M), rng.uniform(20, 40, M))
    s_h = _pick(rng, rng.uniform(-2, 8, M), rng.uniform(0, 3, M))
    # the crossing estimate need not lie exactly on the mean paths
    xr = xc - s_r * np.cos(phr) + rng.normal(0, 0.05, M)
    yr = yc - s_r * np.sin(phr) + rng.normal(0, 0.05, M)
    xh = xc - s_h * np.cos(phh) + rng.normal(0, 0.05, M)
    yh = yc - s_h * np.sin(phh) + rng.normal(0, 0.05, M)
    a, b = rng.normal(0, 0.3, M), rng.normal(0, 0.3, M)
    cxx, cyy = a * a + 0.01, b * b + 0.01
    cxy = 0.5 * a * b
    v0 = rng.uniform(0, 1.2, M)
    vc = _pick(rng, rng.uniform(0, 1.2, M), np.zeros(M))
    vh = _pick(rng, rng.uniform(0.3, 1.8, M), rng.uniform(0, 0.1, M))
    var_v = rng.uniform(0, 0.05, M)
    args = (xc, yc, cxx, cxy, cyy, phr, xr, yr, phh, xh, yh, v0, vc, vh, var_v)
    batch = arrival_risk_batch(*args, 0.6, 1.0, cfg)
    ref = [arrival_risk(*row, 0.6, 1.0, cfg) for row in zip(*args, strict=True)]
    _compare_risk(batch, ref)
    assert batch.applies.sum() > 1000 and (~batch.applies).sum() > 1000
    assert (batch.risk > 0.5).sum() > 20 and not batch.passing.any()


def test_passing_risk_batch_equals_scalar():
    rng = np.random.default_rng(5)
    phr, xr, yr, phh, xh, yh = _poses(rng)
    # close pairs so that touching (still) and moving-apart branches occur
    near = rng.random(M) < 0.3
    xh = np.where(near, xr + rng.normal(0, 0.5, M), xh)
    yh = np.where(near, yr + rng.normal(0, 0.5, M), yh)
    vc = _pick(rng, rng.uniform(0, 1.2, M), np.zeros(M))
    vh = _pick(rng, rng.uniform(0.3, 1.8, M), np.zeros(M))
    a, b = rng.normal(0, 0.2, (2, M))
    cov = np.empty((M, 2, 2))
    cov[:, 0, 0], cov[:, 1, 1] = a * a + 0.01, b * b + 0.01
    cov[:, 0, 1] = cov[:, 1, 0] = 0.5 * a * b
    hv, pv, vph = rng.uniform(0, 0.01, (3, M))
    batch = passing_risk_batch(phr, xr, yr, hv, pv, phh, xh, yh, cov, vph, vc, vh, 0.6, 0.3,
                               2.0, CFG)
    ref = [passing_risk(phr[i], xr[i], yr[i], hv[i], pv[i], phh[i], xh[i], yh[i],
                        ((cov[i, 0, 0], cov[i, 0, 1]), (cov[i, 1, 0], cov[i, 1, 1])), vph[i],
                        vc[i], vh[i], 0.6, 0.3, 2.0, CFG) for i in range(M)]
    _compare_risk(batch, ref)
    still = (vc == 0) & (vh == 0)
    touching = still & (np.hypot(xh - xr, yh - yr) < 0.6 + CFG.margin)
    assert touching.sum() > 20 and (still & ~touching).sum() > 20
    assert batch.applies.sum() > 1000 and (~batch.applies & ~still).sum() > 1000


def test_conflict_risk_batch_dispatches_as_the_scalar():
    # crossing, standing and (anti-)parallel problems through the one dispatcher each
    rng = np.random.default_rng(6)
    phr, xr, yr, phh, xh, yh = _poses(rng)
    xc, yc = (xr + xh) / 2 + rng.normal(0, 1, M), (yr + yh) / 2 + rng.normal(0, 1, M)
    a, b = rng.normal(0, 0.3, (2, M))
    cxx, cyy, cxy = a * a + 0.01, b * b + 0.01, 0.5 * a * b
    ch = np.zeros((M, 3, 3))
    ch[:, 0, 0] = rng.uniform(1e-4, 1e-2, M)
    ch[:, 1, 1], ch[:, 2, 2] = rng.uniform(1e-4, 1e-2, (2, M))
    v0 = rng.uniform(0, 1.2, M)
    vc = _pick(rng, rng.uniform(0, 1.2, M), rng.uniform(0, 0.1, M))  # stopping robots too
    vh = _pick(rng, rng.uniform(0.3, 1.8, M), rng.uniform(0, 0.09, M))
    var_v = rng.uniform(0, 0.05, M)
    # where the robot's episode ends: never, before, or somewhere along the way
    end = _pick(rng, np.full(M, np.inf), rng.uniform(0, 1, M), rng.uniform(0, 8, M))
    batch = conflict_risk_batch(xc, yc, cxx, cxy, cyy, phr, xr, yr, 4e-4, 4e-4, phh, xh, yh,
                                ch, v0, vc, vh, var_v, 0.6, 1.0, 0.1, 0.1, 1.0, CFG,
                                path_end=end)
    ref = [conflict_risk(xc[i], yc[i], cxx[i], cxy[i], cyy[i], phr[i], xr[i], yr[i], 4e-4,
                         4e-4, phh[i], xh[i], yh[i], ch[i].tolist(), v0[i], vc[i], vh[i],
                         var_v[i], 0.6, 1.0, 0.1, 0.1, 1.0, CFG, path_end=float(end[i]))
           for i in range(M)]
    _compare_risk(batch, ref)
    assert batch.passing.sum() > 1000 and (batch.applies & ~batch.passing).sum() > 150
    assert (batch.applies & (vc < CFG.v_min)).sum() > 300
    # the goal cut some risks that the same problems have without it
    free = conflict_risk_batch(xc, yc, cxx, cxy, cyy, phr, xr, yr, 4e-4, 4e-4, phh, xh, yh,
                               ch, v0, vc, vh, var_v, 0.6, 1.0, 0.1, 0.1, 1.0, CFG)
    assert (free.applies & ~batch.applies).sum() > 100


def test_robot_path_end_batch_equals_scalar():
    rng = np.random.default_rng(8)
    phi = rng.uniform(-math.pi, math.pi, M)
    x, y = rng.uniform(-5, 5, (2, M))
    # goals ahead on the line, beside it, behind, and the robot already inside the disc
    ahead = rng.uniform(0, 8, M)
    off = _pick(rng, rng.uniform(-0.2, 0.2, M), rng.uniform(-3, 3, M))
    gx = x + ahead * np.cos(phi) - off * np.sin(phi)
    gy = y + ahead * np.sin(phi) + off * np.cos(phi)
    gx = _pick(rng, gx, 2 * x - gx, x + 0.05)
    batch = robot_path_end_batch(phi, x, y, gx, gy, 0.3)
    ref = [robot_path_end(phi[i], x[i], y[i], gx[i], gy[i], 0.3) for i in range(M)]
    np.testing.assert_array_equal(np.isinf(batch), np.isinf(ref))
    fin = np.isfinite(batch)
    _close(batch[fin], np.asarray(ref)[fin], "path_end")
    assert fin.sum() > 1000 and (~fin).sum() > 1000 and (batch[fin] == 0).sum() > 100


@pytest.mark.parametrize("with_cov", [True, False])
def test_crossing_features_batch_equals_scalar(with_cov):
    rng = np.random.default_rng(6)
    valid = rng.random(M) < 0.7
    xc, yc, rx, ry = rng.uniform(-20, 20, (4, M))
    a, b = rng.normal(0, 1, (2, M))
    pxx = _pick(rng, a * a + 1e-4, np.zeros(M))
    pyy = b * b + 1e-4
    pxy = np.where(pxx > 0, 0.7 * np.sqrt(pxx * pyy) * rng.uniform(-1, 1, M), 0.0)
    s_r, s_h, t_r, t_h = rng.uniform(-20, 20, (4, M))
    risk = rng.random(M)
    phr = rng.uniform(-math.pi, math.pi, M)
    c, s = np.cos(phr), np.sin(phr)
    out = crossing_features_batch(valid, xc, yc, pxx, pxy, pyy, s_r, s_h, t_r, t_h, risk, rx,
                                  ry, c, s, 1 / 15, 0.1, 0.5, with_cov)
    ref = [crossing_features(bool(valid[i]), xc[i], yc[i], pxx[i], pxy[i], pyy[i], s_r[i],
                             s_h[i], t_r[i], t_h[i], risk[i], rx[i], ry[i], c[i], s[i], 1 / 15,
                             0.1, 0.5, with_cov) for i in range(M)]
    assert out.shape == (M, 11 if with_cov else 7)
    _close(out, ref, "features")
