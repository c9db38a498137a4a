"""The second round of speed paths tied to the slower forms they replace.

Each fast form is compared with a reference: the previous formula, kept here as the
oracle (the dense sigma-point loop, the broadcast pair terms, the stacked crowd
observation, the 6x6 covariance through the general batch kernel), or the library's own
slower entry point (``predict`` then ``update``, ``ndarray.clip``, ``block_entries``).
The fast forms only skip work whose result is known (a structural zero, an unchanged
input) or reorder copies, so most comparisons are exact; the sigma-point kernel is
compared to 1e-12 (skipping ``x + 0.0`` can only flip the sign of a zero).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrnav_env.core import batched, crossing_estimator, fastpath
from hrnav_env.core.fastpath import rotated_pair
from hrnav_env.core.kalman import AgentTracker
from hrnav_env.core.registry import ALL_INPUTS
from hrnav_env.core.sigma_points import point_weights

TRACKER = dict(heading_std_meas=0.05, position_std_meas=0.08, heading_walk_std=0.3,
               speed_walk_std=0.3, position_walk_std=0.05, speed_std0=0.4)


# --------------------------------------------------------------------- observation clip
def test_unit_float32_equals_clipping_the_float32_array():
    from hrnav_env.envs.observation import unit_float32

    rng = np.random.default_rng(0)
    one = [1.0, -1.0, math.nextafter(1.0, 2.0), math.nextafter(-1.0, -2.0),
           math.nextafter(1.0, 0.0), 1.0 + 1e-9, -1.0 - 1e-9, 1.0 + 2.0 ** -25]
    vals = (rng.normal(0.0, 2.0, 200).tolist() + one + [math.inf, -math.inf, math.nan,
                                                         0.0, -0.0, 1e300, -1e-300])
    got = unit_float32(vals)
    with np.errstate(over="ignore"):  # 1e300 becomes inf as float32, then 1
        ref = np.array(vals, dtype=np.float32).clip(-1.0, 1.0)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, ref)
    assert np.isnan(got[-5]) and not np.isnan(got[:-5]).any()


def test_single_env_observations_equal_the_clipped_float32_array(monkeypatch):
    import gymnasium as gym

    import hrnav_env  # noqa: F401
    from hrnav_env.envs import hr_crossing

    def run():
        env = gym.make("HRCrossing-v0", uncertainty="linearization").unwrapped
        rng = np.random.default_rng(3)
        out = [env.reset(seed=5)[0]]
        for _ in range(150):
            obs, _, term, _, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
            out.append(obs)
            if term:
                out.append(env.reset()[0])
        return np.array(out)

    fast = run()
    monkeypatch.setattr(hr_crossing, "unit_float32",
                        lambda vals: np.array(vals, dtype=np.float32).clip(-1.0, 1.0))
    np.testing.assert_array_equal(fast, run())


# --------------------------------------------------------------------- tracker
def _measurements(rng, n):
    z = np.column_stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(-5, 5, (n, 2))])
    z[:, 0] = np.where(rng.random(n) < 0.3, np.pi - 1e-3, z[:, 0])  # near the wrap
    return z


def test_scalar_tracker_step_equals_predict_then_update():
    rng = np.random.default_rng(2)
    z = _measurements(rng, 60)
    a, b = AgentTracker(**TRACKER), AgentTracker(**TRACKER)
    a.initialize(z[0], v0=0.8)
    b.initialize(z[0], v0=0.8)
    for j, zj in enumerate(z[1:]):
        # the measurement forms the sensor, agents and users hand over
        form = (tuple(zj.tolist()), zj, zj.tolist(), (0, *zj[1:].tolist()))[j % 4]
        dt = (0.12, 0.05, 1)[j % 3]
        a.step(form, dt)
        b.predict(dt)
        b.update(form)
        assert a._x == b._x and a._P == b._P
    a.step(None, 0.1)  # predict only
    b.predict(0.1)
    assert a._x == b._x and a._P == b._P


def test_scalar_tracker_step_keeps_the_checks():
    trk = AgentTracker(**TRACKER)
    with pytest.raises(ValueError, match="not initialised"):
        trk.step((0.0, 0.0, 0.0), 0.1)
    trk.initialize((0.1, 1.0, 2.0), v0=1.0)
    for dt in (0.0, -0.1, math.nan, math.inf, "0.1", True):
        with pytest.raises(ValueError, match="dt must be a finite number > 0"):
            trk.step((0.1, 1.0, 2.0), dt)
    with pytest.raises(ValueError, match="z must be finite"):
        trk.step((0.1, math.nan, 2.0), 0.1)
    with pytest.raises(ValueError, match=r"z must have shape \(3,\)"):
        trk.step((0.1, 1.0), 0.1)
    with pytest.raises(ValueError, match="z must be 3 numbers"):
        trk.step(("a", 1.0, 2.0), 0.1)


def test_batch_speed_and_variance_are_copies_of_the_speed_entries():
    rng = np.random.default_rng(5)
    trk = AgentTracker(**TRACKER)
    trk.initialize(_measurements(rng, 12).reshape(3, 4, 3), v0=rng.uniform(0.2, 1.5, (3, 4)))
    trk.step(_measurements(rng, 12).reshape(3, 4, 3), 0.12)
    v, var = trk.speed_and_variance()
    np.testing.assert_array_equal(v, trk.mean[..., 3])
    np.testing.assert_array_equal(var, trk.cov[..., 3, 3])
    v[:] = 99.0
    var[:] = 99.0
    assert not (trk.mean[..., 3] == 99.0).any() and not (trk.cov[..., 3, 3] == 99.0).any()
    one = AgentTracker(**TRACKER)
    one.initialize((0.1, 1.0, 2.0), v0=0.7)
    assert one.speed_and_variance() == (0.7, 0.4 ** 2)


# --------------------------------------------------------------------- crossing kernels
def _blocks(rng, m):
    """Robot variances and pedestrian blocks as the envs build them."""
    hv = rng.uniform(1e-4, 0.05, m)
    pv = float(rng.uniform(1e-4, 0.01))
    a = rng.normal(0.0, 0.1, (m, 3, 3))
    ph = a @ np.swapaxes(a, 1, 2) + 1e-3 * np.eye(3)
    ph = 0.5 * (ph + np.swapaxes(ph, 1, 2))  # exactly symmetric
    means = [rng.uniform(-np.pi, np.pi, m), rng.uniform(-np.pi, np.pi, m),
             *rng.uniform(-5, 5, (4, m))]
    return means, hv, pv, ph


def _dense(entries: dict, like: np.ndarray) -> dict:
    """The factor or entry dict with its structural zeros filled in (the old layout)."""
    zero = np.zeros_like(like)
    return {(i, j): entries.get((i, j), zero) for i in range(6) for j in range(i + 1)}


def _sigma_point_dense(m, L, active, c_spread, wc_sum, w, tol):
    """The previous sigma-point kernel (every factor entry used, zeros included): the
    oracle for the one that skips structural zeros and reuses the centre's pieces."""
    cr, sr, ch, sh = np.cos(m[0]), np.sin(m[0]), np.cos(m[1]), np.sin(m[1])
    x0, y0, s_r, s_h, s_ang, _ = batched._crossing(cr, sr, ch, sh, m[2], m[3], m[4], m[5],
                                                   tol)
    valid = (np.abs(s_ang) >= tol) & (s_r >= 0.0) & (s_h >= 0.0)
    k = len(active)
    sdx, sdy, sxx, sxy, syy = (np.zeros_like(x0) for _ in range(5))
    root = math.sqrt(c_spread)
    for q in range(k):
        off = {active[r]: root * L[(r, q)] for r in range(q, k)}
        if 0 in off:
            crp, srp, crm, srm = rotated_pair(cr, sr, np.cos(off[0]), np.sin(off[0]))
        else:
            crp = crm = cr
            srp = srm = sr
        if 1 in off:
            chp, shp, chm, shm = rotated_pair(ch, sh, np.cos(off[1]), np.sin(off[1]))
        else:
            chp = chm = ch
            shp = shm = sh
        pos = [off.get(i) for i in range(2, 6)]
        plus = [m[i + 2] if p is None else m[i + 2] + p for i, p in enumerate(pos)]
        minus = [m[i + 2] if p is None else m[i + 2] - p for i, p in enumerate(pos)]
        ax, ay = batched._crossing(crp, srp, chp, shp, *plus, tol)[:2]
        bx, by = batched._crossing(crm, srm, chm, shm, *minus, tol)[:2]
        ax, ay, bx, by = ax - x0, ay - y0, bx - x0, by - y0
        sdx += ax + bx
        sdy += ay + by
        sxx += ax * ax + bx * bx
        sxy += ax * ay + bx * by
        syy += ay * ay + by * by
    dx, dy = w * sdx, w * sdy
    g = wc_sum - 2.0
    return (x0 + dx, y0 + dy, w * sxx + g * dx * dx, w * sxy + g * dx * dy,
            w * syy + g * dy * dy, s_r, s_h, s_ang, valid)


def _assert_tuples_close(got, ref, rtol=1e-12, atol=1e-15):
    for a, b in zip(got, ref, strict=True):
        if np.asarray(b).dtype == bool:
            np.testing.assert_array_equal(a, b)
        else:
            np.testing.assert_allclose(a, b, rtol=rtol, atol=atol)


def test_sigma_points_without_structural_zeros_equal_the_dense_kernel():
    rng = np.random.default_rng(11)
    means, hv, pv, ph = _blocks(rng, 2000)
    means[1][:50] = means[0][:50]  # parallel paths: the clamped sine
    s, L = batched.block_factor(hv, pv, ph)
    assert len(L) == 9  # only the written-out factor's nonzeros
    c, w, wc_sum = point_weights(6)
    ref = _sigma_point_dense(means, _dense(L, hv), ALL_INPUTS, c, wc_sum, w, 1e-9)
    _assert_tuples_close(batched.sigma_point(means, L, ALL_INPUTS, c, wc_sum, w, 1e-9), ref)
    # a full factor (the general path's) takes every column as before
    _assert_tuples_close(batched.sigma_point(means, _dense(L, hv), ALL_INPUTS, c, wc_sum, w,
                                             1e-9), ref, rtol=0.0, atol=0.0)


def test_linearize_without_structural_zeros_equals_the_dense_sum():
    rng = np.random.default_rng(12)
    means, hv, pv, ph = _blocks(rng, 2000)
    s, _ = batched.block_factor(hv, pv, ph)
    got = batched.linearize(means, s, ALL_INPUTS, 1e-9)
    ref = batched.linearize(means, _dense(s, hv), ALL_INPUTS, 1e-9)
    _assert_tuples_close(got, ref, rtol=0.0, atol=0.0)


def test_block_factor_equals_block_entries_of_the_6x6_covariance():
    rng = np.random.default_rng(13)
    _, hv, pv, ph = _blocks(rng, 300)
    C = batched.block_cov(hv, pv, ph)
    for j in range(0, 300, 37):
        np.testing.assert_array_equal(C[j], fastpath.block_cov(hv[j], pv, ph[j].tolist()))
    got, ref = batched.block_factor(hv, pv, ph), batched.block_entries(C)
    for a, b in zip(got, ref, strict=True):
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])
    # declined under the same conditions
    for bad in ("asym", "pivot", "hv"):
        h, p = hv.copy(), ph.copy()
        if bad == "asym":
            p[7, 0, 1] += 1e-6
        elif bad == "pivot":
            p[3, 0, :] = p[3, :, 0] = 0.0
        else:
            h[0] = 0.0
        assert batched.block_factor(h, pv, p) is None
        assert batched.block_entries(batched.block_cov(h, pv, p)) is None


@pytest.mark.parametrize("method", ["linearization", "sigma_point", "fuzzy_linearization"])
def test_batch_blocks_equals_batch_of_the_6x6_covariance(method):
    rng = np.random.default_rng(14)
    m = 6 if method.startswith("fuzzy") else 400
    means, hv, pv, ph = _blocks(rng, m)
    ph[1, 0, :] = ph[1, :, 0] = 0.0  # one known heading: the general path's case
    est = crossing_estimator(method)
    got = est.batch_blocks(means, hv, pv, ph)
    ref = est.batch(np.stack(means, axis=-1), batched.block_cov(hv, pv, ph))
    _assert_tuples_close(got, ref, rtol=0.0, atol=0.0)


# --------------------------------------------------------------------- crowd push
def _crowd_push_broadcast(x, y, ex, ey, moving, pc):
    """The previous pair terms: broadcast differences and ``sum(axis=0)`` (the oracle)."""
    dx = x[None, :, :] - x.T[:, :, None]
    dy = y[None, :, :] - y.T[:, :, None]
    d = np.sqrt(dx * dx + dy * dy)
    inv = 1.0 / np.maximum(d, 1e-9)
    lam = float(pc.crowd_anisotropy)
    c1 = -0.5 * (1.0 - lam)
    w = (dx * (c1 * ex) + dy * (c1 * ey)) * inv + 0.5 * (1.0 + lam)
    g = np.exp(np.minimum((2.0 * pc.radius - d) * (1.0 / pc.crowd_range), 0.0))
    amp = g * w * inv * pc.crowd_strength
    return (np.where(moving, (dx * amp).sum(axis=0), 0.0),
            np.where(moving, (dy * amp).sum(axis=0), 0.0))


@pytest.mark.parametrize("k", [2, 3, 5, 9])
def test_crowd_push_equals_the_broadcast_pair_terms(k):
    from hrnav_env.world.batch.pedestrians import crowd_push
    from hrnav_env.world.config import PedestrianConfig

    rng = np.random.default_rng(k)
    n = 64
    x, y = rng.uniform(-3, 3, (2, n, k))
    x[0, 1], y[0, 1] = x[0, 0], y[0, 0]  # two pedestrians on the same spot
    psi = rng.uniform(-np.pi, np.pi, (n, k))
    moving = rng.random((n, k)) < 0.8
    pc = PedestrianConfig(crowd_strength=0.7)
    got = crowd_push(x, y, np.cos(psi), np.sin(psi), moving, pc)
    ref = _crowd_push_broadcast(x, y, np.cos(psi), np.sin(psi), moving, pc)
    for a, b in zip(got, ref, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("k", [1, 2, 3, 17, 64])
def test_sum_leading_is_sum_over_axis_0_bit_for_bit(k):
    from hrnav_env.world.batch.pedestrians import _sum_leading

    rng = np.random.default_rng(k)
    a = rng.normal(size=(k, 33, 7)) * 10.0 ** rng.integers(-12, 12, (k, 33, 7))
    np.testing.assert_array_equal(_sum_leading(a), a.sum(axis=0))


# --------------------------------------------------------------------- noise streams
def test_noise_blocks_drawn_in_place_are_the_generators_draws():
    from hrnav_env.world.batch.streams import MeasurementNoise, ProcessNoise, process_generator

    seeds = [3, 8, 21]
    meas = MeasurementNoise(len(seeds), per_call=15)
    for i, s in enumerate(seeds):
        meas.restart(i, np.random.default_rng(s))
    ref_rngs = [np.random.default_rng(s) for s in seeds]
    ref_blocks = [np.zeros(0) for _ in seeds]
    ref_idx = [0 for _ in seeds]
    for call in range(30):
        count = (15, 3)[call % 2]
        got = meas.take(count)
        for i, g in enumerate(ref_rngs):
            if ref_idx[i] + count > len(ref_blocks[i]):  # a fresh block (the stream's rule)
                ref_blocks[i] = g.standard_normal(meas.block)
                ref_idx[i] = 0
            np.testing.assert_array_equal(got[i], ref_blocks[i][ref_idx[i]:ref_idx[i] + count])
            ref_idx[i] += count

    proc = ProcessNoise(len(seeds), 4, block=8)
    gens = []
    for i, s in enumerate(seeds):
        proc.reseed(i, np.random.default_rng(s))
        gens.append(process_generator(np.random.default_rng(s)))
    rows = [g.standard_normal((8, 4)) for g in gens]
    for step in range(1, 20):
        got = proc.take()
        for i, g in enumerate(gens):
            if step % 8 == 0:
                rows[i] = g.standard_normal((8, 4))
            np.testing.assert_array_equal(got[i], rows[i][step % 8])


# --------------------------------------------------------------------- observations
@pytest.mark.parametrize("with_cov", [True, False])
def test_crossing_features_into_a_column_block_equal_the_default(with_cov):
    from hrnav_env.envs.observation import crossing_features_batch

    rng = np.random.default_rng(15)
    m = 500
    valid = rng.random(m) < 0.6
    pxx, pxy, pyy = rng.uniform(0, 1, (3, m)) * [[1.0], [0.1], [1.0]]
    args = [valid, *rng.uniform(-10, 10, (2, m)), pxx, pxy, pyy,
            *rng.uniform(-10, 10, (4, m)), rng.random(m), *rng.uniform(-10, 10, (2, m))]
    phr = rng.uniform(-np.pi, np.pi, m)
    tail = (np.cos(phr), np.sin(phr), 1 / 15, 0.1, 0.5, with_cov)
    ref = crossing_features_batch(*args, *tail)
    big = np.full((m, 3 + ref.shape[1] + 2), 7.0)
    out = crossing_features_batch(*args, *tail, out=big[:, 3:3 + ref.shape[1]])
    np.testing.assert_array_equal(out, ref)
    np.testing.assert_array_equal(big[:, 3:3 + ref.shape[1]], ref)
    assert (big[:, :3] == 7.0).all() and (big[:, 3 + ref.shape[1]:] == 7.0).all()


def _crowd_observation_stacked(env):
    """The previous HRCrowd-v0 observation: stacked rows, concatenated features,
    take_along_axis into zeroed slots (the oracle)."""
    from hrnav_env.envs.observation import crossing_features_batch

    s = env._s
    n, k, n_slots = env.num_envs, env.n_peds, env.n_slots
    oc = env.config.observation
    c, sn, head = env._robot_block()
    if oc.observe_crossing and oc.crossing_covariance:
        head.append(env._env_risk())
    head = np.stack(head, axis=-1)
    cr, sr = np.repeat(c, k), np.repeat(sn, k)
    rows = np.stack([np.ones(n * k),
                     *env._pedestrian_block(cr, sr, np.repeat(env.world.robots.v, k))], axis=-1)
    if oc.observe_crossing:
        feats = crossing_features_batch(
            s["valid"], s["xc"], s["yc"], s["pxx"], s["pxy"], s["pyy"], s["s_r"], s["s_h"],
            s["t_r"], s["t_h"], s["risk"], s["xr"], s["yr"], cr, sr, env._k.inv_d,
            env._k.inv_t, oc.std_scale, oc.crossing_covariance)
        rows = np.concatenate([rows, feats], axis=-1)
    rows = rows.reshape(n, k, -1)
    order = env._order()
    used = min(k, n_slots)
    slots = np.zeros((n, n_slots, rows.shape[-1]))
    slots[:, :used] = np.take_along_axis(rows, order[:, :used, None], axis=1)
    obs = np.concatenate([head, slots.reshape(n, -1)], axis=-1).astype(np.float32)
    return obs.clip(-1.0, 1.0, out=obs), order[:, :used]


@pytest.mark.parametrize("kwargs", [
    {"n_peds": 5},
    {"n_peds": 4, "n_slots": 2, "crossing_covariance": False},
    {"n_peds": 2, "n_slots": 5, "observe_crossing": False},
    {"n_peds": 1},
])
def test_crowd_observation_equals_the_stacked_rows(kwargs):
    from hrnav_env.envs import HRCrowdVectorEnv

    env = HRCrowdVectorEnv(12, **kwargs)
    env.reset(seed=4)
    rng = np.random.default_rng(4)
    for t in range(40):
        obs = env.step(rng.uniform(-1, 1, (12, 2)).astype(np.float32))[0] if t else None
        got = env._observe()
        ref, order = _crowd_observation_stacked(env)
        np.testing.assert_array_equal(got, ref)
        if obs is not None:
            np.testing.assert_array_equal(obs, ref)
        np.testing.assert_array_equal(env._slots[:, :order.shape[1]], order)
        assert (env._slots[:, order.shape[1]:] == -1).all()


# --------------------------------------------------------------------- vector estimate
@pytest.mark.parametrize("cls_kwargs", [("vector", {}), ("crowd", {"n_peds": 4}),
                                        ("crowd", {"n_peds": 3, "uncertainty": "linearization"})])
def test_vector_estimates_equal_the_6x6_batch_path(cls_kwargs, monkeypatch):
    """Seeded vector episodes with the block inputs handed to ``batch_blocks`` equal those
    whose estimate builds the full 6x6 covariance for ``CrossingEstimator.batch``."""
    from hrnav_env.envs import HRCrossingVectorEnv, HRCrowdVectorEnv

    name, kwargs = cls_kwargs
    cls = HRCrossingVectorEnv if name == "vector" else HRCrowdVectorEnv

    def run():
        env = cls(8, **kwargs)
        rng = np.random.default_rng(1)
        obs, info = env.reset(seed=9)
        out = [obs]
        for _ in range(60):
            obs, rew, term, trunc, info = env.step(rng.uniform(-1, 1, (8, 2)).astype(np.float32))
            out += [obs, rew, info["cost"], info["crossing"]["cov"].reshape(8, -1)]
        return out

    fast = run()

    def slow(self, m, hv, pv, ph, split=None):  # the 6x6 path is elementwise
        C = np.zeros((len(ph), 6, 6))
        C[:, 0, 0] = hv
        C[:, 2, 2] = C[:, 3, 3] = pv
        C[:, [[1], [4], [5]], [1, 4, 5]] = ph
        xc, yc, pxx, pxy, pyy, s_r, s_h, _, valid = self._estimator.batch(
            np.stack(m, axis=-1), C)
        return xc, yc, pxx, pxy, pyy, s_r, s_h, valid

    monkeypatch.setattr(HRCrossingVectorEnv, "_estimate", slow)
    for a, b in zip(fast, run(), strict=True):
        np.testing.assert_array_equal(a, b)
