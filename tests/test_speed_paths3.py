"""The third round of speed paths (the vector env's per-step overhead) tied to the forms
they replace.

Each fast form skips work whose result is known or shares a pass between problems that
never meet, so every comparison here is exact (``array_equal``, signs of zero included
where they can differ): the float64 normalisation of the batch kernels against
``np.broadcast_arrays``, scalar parameters converted instead of broadcast, the in-place
Horner series, the tracker's row restart against ``initialize``, the column builder
against ``np.stack``, and the autoreset's single sensing pass against one pass per batch.
"""

from __future__ import annotations

import math
import types

import gymnasium as gym
import numpy as np
import pytest

import hrnav_env  # noqa: F401
from hrnav_env._gym import masked_info
from hrnav_env.core._checks import float64_broadcast
from hrnav_env.core.batched import block_factor
from hrnav_env.core.kalman import AgentTracker
from hrnav_env.envs.reward import step_reward
from hrnav_env.envs.vector import _columns, _copy_info, _overwrite_rows, _unmasked
from hrnav_env.perception import arrival
from hrnav_env.safety.risk import robot_path_end_batch


def _same(a, b) -> bool:
    """Equal bit for bit: values (NaN where NaN), signs of zero, dtype and shape."""
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    if a.dtype.kind != "f":
        return np.array_equal(a, b)
    return np.array_equal(a, b, equal_nan=True) and np.array_equal(np.signbit(a), np.signbit(b))


# ------------------------------------------------------------------ input normalisation
@pytest.mark.parametrize("args", [
    (np.arange(4.0), np.ones(4), np.zeros(4)),                 # the env's case
    (np.arange(4.0), 2.0, np.ones(4)),                          # a scalar
    (np.arange(6.0).reshape(2, 3), np.ones(3)),                 # broadcast rows
    (np.arange(4), np.ones(4)),                                 # an integer array
    ([1.0, 2.0], np.ones(2, dtype=np.float32)),                 # list and float32
    (np.ones(3), np.ones(3).astype(">f8")),                     # non-native byte order
    (np.float64(1.5), np.ones((2, 2))),                         # a numpy scalar first
    (np.ones(3)[::2], np.ones(2)),                              # a strided view
])
def test_float64_broadcast_is_broadcast_arrays_of_float64(args):
    got = float64_broadcast(*args)
    ref = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in args))
    assert len(got) == len(ref)
    for g, r in zip(got, ref, strict=True):
        assert _same(g, r)


def test_float64_broadcast_hands_back_float64_arrays_of_one_shape():
    args = tuple(np.random.default_rng(0).normal(size=(3, 5)) for _ in range(4))
    got = float64_broadcast(*args)
    assert all(g is a for g, a in zip(got, args, strict=True))
    # what broadcast_arrays does for them too (the fast path only skips its shape work)
    assert all(g is a for g, a in zip(np.broadcast_arrays(*args), args, strict=True))


def _broadcast_ou_chord(t, sigma, tau):
    """The previous ou_chord_variance_batch: every argument broadcast first."""
    t, sigma, tau = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64)
                                          for a in (t, sigma, tau)))
    x = t / tau
    series = arrival._series(arrival._SERIES, x)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ex = np.exp(-x)
        closed = 1.0 + 2.0 * (x - 1.0 + ex) / (x * x) - 2.0 * (1.0 - ex) / x
    f = np.where(x < arrival._SERIES_BELOW, series, closed)
    return np.where((t <= 0.0) | (sigma == 0.0), 0.0, sigma * sigma * f)


@pytest.mark.parametrize("shapes", [((7,), (), ()), ((), (7,), ()), ((), (), (7,)),
                                    ((2, 1), (1, 3), ()), ((), (), ())])
def test_ou_chord_variance_batch_without_broadcasting_is_the_broadcast_form(shapes):
    rng = np.random.default_rng(1)
    t = rng.uniform(-1.0, 6.0, shapes[0])
    sigma = rng.uniform(0.0, 0.5, shapes[1])
    tau = rng.uniform(0.5, 4.0, shapes[2])
    assert _same(arrival.ou_chord_variance_batch(t, sigma, tau),
                 _broadcast_ou_chord(t, sigma, tau))


def test_robot_path_end_batch_with_a_scalar_or_wider_tolerance_has_the_broadcast_shape():
    rng = np.random.default_rng(2)
    phi, x, y = rng.uniform(-3, 3, 5), rng.uniform(-5, 5, 5), rng.uniform(-5, 5, 5)
    gx, gy = rng.uniform(-5, 5, 5), rng.uniform(-5, 5, 5)
    tols = np.array([[0.1], [0.5], [2.0]])
    wide = robot_path_end_batch(phi, x, y, gx, gy, tols)
    assert wide.shape == (3, 5)
    for row, tol in zip(wide, tols[:, 0], strict=True):
        assert _same(row, robot_path_end_batch(phi, x, y, gx, gy, float(tol)))
    # the scalar tolerance is every row's own (the broadcast form, row by row)
    one = robot_path_end_batch(phi, x, y, gx, gy, 0.5)
    for i in range(5):
        assert _same(one[i], robot_path_end_batch(phi[i:i + 1], x[i:i + 1], y[i:i + 1],
                                                  gx[i:i + 1], gy[i:i + 1],
                                                  np.full(1, 0.5))[0])


# ------------------------------------------------------------------------ Horner series
def _horner(coeffs, x):
    """The previous series: ``f = x (c + f)`` from the last coefficient (the oracle)."""
    f = 0.0
    for c in reversed(coeffs):
        f = x * (c + f)
    return f


@pytest.mark.parametrize("coeffs", [arrival._SERIES, arrival._COND])
def test_in_place_series_is_the_two_operation_horner_rule(coeffs):
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.uniform(-1.0, 1.0, 2000), rng.normal(0.0, 50.0, 200),
                        [0.0, -0.0, 1e-300, -5e-324, math.inf, -math.inf, math.nan]])
    with np.errstate(all="ignore"):
        assert _same(arrival._series(coeffs, x), _horner(coeffs, x))
        for v in [*x[::37].tolist(), 0.0, -0.0, 0.49]:
            got, ref = arrival._series(coeffs, v), _horner(coeffs, v)
            assert type(got) is float
            assert (math.isnan(got) and math.isnan(ref)) or (
                got == ref and math.copysign(1.0, got) == math.copysign(1.0, ref))
    x2 = x[:60].reshape(3, 20).copy()
    before = x2.copy()
    arrival._series(coeffs, x2)
    assert _same(x2, before)  # the argument is never written


# -------------------------------------------------------------------- tracker restart
def _tracker():
    return AgentTracker(0.05, 0.08, heading_walk_std=0.3, speed_walk_std=0.2,
                        position_walk_std=0.05, speed_std0=0.4)


@pytest.mark.parametrize("with_p0", [False, True])
def test_reinitialize_rows_hold_what_initialize_gives_them(with_p0):
    rng = np.random.default_rng(4)
    m, rows = 9, np.array([7, 0, 4])
    z_all = np.column_stack([rng.uniform(-7, 7, m), rng.normal(0, 3, (m, 2))])
    z_new = np.column_stack([rng.uniform(-7, 7, 3), rng.normal(0, 3, (3, 2))])
    v0 = rng.uniform(0.0, 1.5, 3)
    p0 = None
    if with_p0:
        a = rng.normal(size=(3, 4, 4))
        p0 = a @ np.swapaxes(a, -1, -2) + 0.1 * np.eye(4)
        p0[:, 0, 1] += 1e-12  # within the symmetry tolerance: symmetrised on the way in
    trk = _tracker()
    trk.initialize(z_all, v0=0.3)
    trk.step(z_all + 0.01, 0.12)
    keep = trk.mean, trk.cov
    trk.reinitialize(rows, z_new, v0=v0, P0=p0)
    ref = _tracker()
    ref.initialize(z_new, v0=v0, P0=p0)
    assert _same(trk.mean[rows], ref.mean) and _same(trk.cov[rows], ref.cov)
    others = np.setdiff1d(np.arange(m), rows)
    assert _same(trk.mean[others], keep[0][others]) and _same(trk.cov[others], keep[1][others])


def test_the_default_start_covariance_follows_speed_std0():
    z = np.zeros((2, 3))
    trk = _tracker()
    trk.initialize(z)
    trk.speed_std0 = 1.25  # a public attribute: the kept default must not go stale
    trk.reinitialize([1], z[:1])
    assert trk.cov[1, 3, 3] == 1.25 ** 2
    assert trk.cov[0, 3, 3] == 0.4 ** 2
    fresh = _tracker()
    fresh.speed_std0 = 1.25
    fresh.initialize(z)
    assert _same(trk.cov[1], fresh.cov[1])


# ------------------------------------------------------------------------- observation
def test_columns_is_stack_along_the_last_axis():
    rng = np.random.default_rng(5)
    cols = [rng.normal(size=6) for _ in range(4)]
    cols[1] = cols[1][::-1]  # a strided view
    cols[2] = np.array([0.0, -0.0, math.inf, -math.inf, math.nan, 1.0])
    assert _same(_columns(*cols), np.stack(cols, axis=-1))


# -------------------------------------------------------------- the autoreset's one pass
def _leaves(info: dict) -> list:
    """Every entry of a vector info, nested dicts and the final observations and infos
    included, in key order (scenario specs by their repr)."""
    out = []
    for key in sorted(info):
        value = info[key]
        if isinstance(value, dict):
            out += _leaves(value)
        elif value.dtype == object:
            for item in value.tolist():
                if isinstance(item, dict):
                    out += _leaves(item)
                elif isinstance(item, np.ndarray):
                    out.append(item)
                else:
                    out.append(np.array(repr(item)))
        else:
            out.append(value)
    return out


def _previous_step(self, actions):
    """The previous ``HRCrossingVectorEnv.step`` (the oracle): sense every env, score the
    step, then reset the ended envs in the world and sense them in a second pass."""
    a = self.check_actions(actions)
    w, rc = self.world, self.config.robot
    if self._k.unicycle:
        self._v_cmd = rc.max_v * 0.5 * (a[:, 0] + 1.0)
        w.step(self._v_cmd, rc.max_omega * a[:, 1])
    else:
        self._v_cmd = np.minimum(np.abs(0.5 * rc.max_wheel_speed * (a[:, 0] + a[:, 1])),
                                 rc.max_v)
        w.step_wheels(rc.max_wheel_speed * a[:, 0], rc.max_wheel_speed * a[:, 1])
    self._steps += 1
    if self._tracker is not None:
        self._tracker.step(w.measure_pedestrians().reshape(-1, 3), self.control_dt)
    self._sense(None)
    goal_dist = w.robot_goal_distance
    collided = w.robots.collided.copy()
    success = (goal_dist <= rc.goal_tolerance) & ~collided
    n = self.num_envs
    terms, reward = step_reward(
        self.config.reward, progress=self._prev_goal_dist - goal_dist, success=success,
        collision=collided, risk=self._env_risk(), wall=w.robots.hit_wall)
    self._prev_goal_dist = goal_dist
    self._success = success
    terminated = success | collided
    truncated = self._steps >= self.max_episode_steps
    obs = self._observe()
    everyone = np.ones(n, bool)
    info = self._info(terms, everyone)
    done = terminated | truncated
    if done.any():
        ids = np.flatnonzero(done)
        final_obs = np.full(n, None, dtype=object)
        for i in ids.tolist():
            final_obs[i] = obs[i].copy()
        final_info = masked_info(_unmasked(_copy_info(info)), done)
        info["final_obs"], info["_final_obs"] = final_obs, done.copy()
        info["final_info"], info["_final_info"] = final_info, done.copy()
        specs = self.world.reset(ids)
        self._start(ids, specs)
        obs[ids] = self._observe()[ids]
        _overwrite_rows(info, self._info(self._zero_terms(), everyone, reset=True), ids)
        info["scenario"] = self._specs.copy()
        info["_scenario"] = done.copy()
    return obs, reward, terminated, truncated, info


def _staggered_run(env_id, n, kw, separate: bool, steps=90):
    """Everything a vector env returns over staggered autoresets; ``separate`` runs the
    previous step (:func:`_previous_step`), which senses the new episodes in a pass of
    their own after the ending step has been scored."""
    env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    base = env.unwrapped if hasattr(env, "unwrapped") else env
    if separate:
        base.step = types.MethodType(_previous_step, base)
    calls = {"pair": 0}
    pair = base._kernels_pair

    def counted(first, second):
        calls["pair"] += 1
        return pair(first, second)
    base._kernels_pair = counted
    rng = np.random.default_rng(6)
    out = []
    obs, _ = env.reset(seed=21)
    out.append(obs)
    limit = kw["max_episode_steps"]
    for t in range(steps):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, (n, 2)).astype(np.float32))
        out += [obs, r, term, trunc, *_leaves(info)]
        out.append(base.predicted_risk(rng.uniform(0.0, 1.5, n)))
        if t < limit:  # stagger the episodes: env i restarted at step i * limit / n
            m = (np.arange(n) * limit) // n == t
            if m.any():
                obs, _ = env.reset(options={"reset_mask": m})
                out.append(obs)
    return out, calls["pair"]


@pytest.mark.parametrize("env_id,n,kw", [
    ("HRCrossing-v0", 6, {"max_episode_steps": 20}),
    ("HRCrossing-v0", 5, {"max_episode_steps": 15, "risk.heading_nodes": 3,
                          "risk.goal_direction": True}),
    ("HRCrossing-v0", 4, {"max_episode_steps": 12, "estimator.tracker": "none",
                          "uncertainty": "linearization"}),
    ("HRCrossing-v0", 3, {"max_episode_steps": 10, "uncertainty": "fuzzy_linearization"}),
    ("HRCrowd-v0", 3, {"max_episode_steps": 15, "risk.heading_nodes": 3}),
])
def test_autoreset_in_one_sensing_pass_equals_the_previous_step(env_id, n, kw):
    one, pairs = _staggered_run(env_id, n, kw, separate=False)
    two, unused = _staggered_run(env_id, n, kw, separate=True)
    assert pairs > 5 and unused == 0  # the shared pass was taken, and only by the new step
    assert len(one) == len(two)
    for a, b in zip(one, two, strict=True):
        assert _same(a, b)


def test_estimate_of_two_batches_falls_back_to_two_calls_off_the_block_kernel():
    env = gym.make_vec("HRCrossing-v0", num_envs=3, vectorization_mode="vector_entry_point")
    base = env.unwrapped
    rng = np.random.default_rng(7)
    m = tuple(rng.normal(0, 2, 6) for _ in range(6))
    hv = rng.uniform(0.01, 0.1, 6)
    a = rng.normal(size=(6, 3, 3))
    ph = a @ np.swapaxes(a, -1, -2) + 0.05 * np.eye(3)
    ph[4] = np.diag([0.0, 0.04, 0.04])  # a known heading: no block kernel for that batch
    assert block_factor(hv[:3], 0.01, ph[:3]) is not None
    assert block_factor(hv, 0.01, ph) is None
    got = base._estimate(m, hv, 0.01, ph, split=3)
    first = base._estimate(tuple(x[:3] for x in m), hv[:3], 0.01, ph[:3])
    second = base._estimate(tuple(x[3:] for x in m), hv[3:], 0.01, ph[3:])
    for g, f, s in zip(got, first, second, strict=True):
        assert _same(g, np.concatenate((f, s)))


def test_frozen_world_keeps_the_state_it_was_taken_in():
    env = gym.make_vec("HRCrossing-v0", num_envs=3, vectorization_mode="vector_entry_point")
    base = env.unwrapped
    env.reset(seed=3)
    for _ in range(5):
        env.step(np.full((3, 2), 0.5, dtype=np.float32))
    w = base.world
    twin = w.frozen()
    before = (w.separation.copy(), w.robot_theta.copy(), w.ped_heading.copy(),
              w.robots.x.copy(), w.peds.vx.copy())
    w.reset(np.array([0, 2]))
    w.step(np.ones(3), np.zeros(3))
    after = (twin.separation, twin.robot_theta, twin.ped_heading, twin.robots.x,
             twin.peds.vx)
    for a, b in zip(before, after, strict=True):
        assert _same(a, b)
    assert not np.array_equal(w.robots.x, twin.robots.x)
