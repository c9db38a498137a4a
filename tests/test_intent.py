"""The goal-direction estimate (perception.intent) and the chord heading it predicts
(perception.arrival), against Monte Carlo of the Ornstein-Uhlenbeck walk itself."""

import math

import numpy as np
import pytest

from hrnav_env.perception.arrival import (
    goal_chord_heading,
    goal_chord_heading_batch,
    goal_chord_variance,
    goal_chord_variance_batch,
    grown_heading_variances,
    grown_heading_variances_batch,
    ou_chord_variance,
)
from hrnav_env.perception.intent import (
    GoalDirection,
    GoalDirectionBatch,
    goal_estimate_variance,
)
from hrnav_env.safety.risk import RiskConfig

SIGMA, TAU = 0.15, 1.0


def _ou_paths(rng, n_paths, n_steps, dt, sigma=SIGMA, tau=TAU):
    """Exact discretisation of a stationary OU process: (n_paths, n_steps + 1)."""
    a = math.exp(-dt / tau)
    e = np.empty((n_paths, n_steps + 1))
    e[:, 0] = sigma * rng.standard_normal(n_paths)
    kick = sigma * math.sqrt(1.0 - a * a)
    for k in range(n_steps):
        e[:, k + 1] = a * e[:, k] + kick * rng.standard_normal(n_paths)
    return e


@pytest.mark.parametrize("duration", [0.0, 1.0, 3.0, 8.0])
def test_goal_estimate_error_has_the_variance_it_reports(duration):
    """Fed the headings g + e(s) of an OU walk over T seconds, the estimate is unbiased and
    its error's variance is the reported 2 sigma^2 / (2 + T / tau) (5 % MC tolerance)."""
    rng = np.random.default_rng(1)
    dt, n_paths = 0.02, 4000
    steps = round(duration / dt)
    g = rng.uniform(-math.pi, math.pi, n_paths)
    psi = g[:, None] + _ou_paths(rng, n_paths, steps, dt)
    est = GoalDirectionBatch(n_paths, SIGMA, TAU, dt)
    for k in range(steps + 1):
        g_hat, var = est.update(psi[:, k], np.ones(n_paths, bool))
    err = np.remainder(g_hat - g + math.pi, 2 * math.pi) - math.pi
    expected = goal_estimate_variance(duration, SIGMA, TAU)
    assert var == pytest.approx(expected)
    assert abs(err.mean()) < 4 * math.sqrt(expected / n_paths)
    assert err.var() == pytest.approx(expected, rel=0.05)
    # the record's BLUE is better than the last heading alone (sigma^2) once T > 0
    if duration > 0:
        assert err.var() < 0.95 * SIGMA ** 2


@pytest.mark.parametrize(("record", "lookahead"), [(0.0, 2.0), (2.0, 0.5), (2.0, 4.0),
                                                   (6.0, 3.0)])
def test_predicted_chord_heading_matches_monte_carlo_of_the_walk(record, lookahead):
    """Record T s of the walk, estimate g, predict the chord heading over the next t s:
    the realised chord heading (1/t) int_0^t psi is centred on the prediction with the
    variance :func:`goal_chord_variance` reports."""
    rng = np.random.default_rng(2)
    dt, n_paths = 0.02, 4000
    past, future = round(record / dt), round(lookahead / dt)
    g = rng.uniform(-math.pi, math.pi, n_paths)
    psi = g[:, None] + _ou_paths(rng, n_paths, past + future, dt)
    est = GoalDirectionBatch(n_paths, SIGMA, TAU, dt)
    for k in range(past + 1):
        g_hat, var_g = est.update(psi[:, k], np.ones(n_paths, bool))
    ahead = psi[:, past:]
    chord = dt * (ahead.sum(axis=1) - 0.5 * (ahead[:, 0] + ahead[:, -1])) / lookahead
    pred = goal_chord_heading_batch(lookahead, psi[:, past], g_hat, TAU)
    err = chord - pred
    expected = goal_chord_variance(lookahead, var_g[0], SIGMA, TAU)
    assert abs(err.mean()) < 4 * math.sqrt(expected / n_paths)
    assert err.var() == pytest.approx(expected, rel=0.06)
    # and the unconditioned model (straight on along psi(0)) is worse by what it says
    naive = chord - psi[:, past]
    assert naive.var() == pytest.approx(ou_chord_variance(lookahead, SIGMA, TAU), rel=0.06)
    if record > 0:
        assert err.var() < naive.var()


def test_no_record_gives_back_the_unconditioned_growth():
    """g_hat = psi(0) with the walk's variance is the model without a goal estimate."""
    for t in (1e-4, 0.05, 0.3, 0.499, 0.501, 1.0, 4.0, 30.0):
        assert goal_chord_variance(t, SIGMA ** 2, SIGMA, TAU) == pytest.approx(
            ou_chord_variance(t, SIGMA, TAU), rel=1e-12, abs=1e-18)
        assert goal_chord_heading(t, 0.7, 0.7, TAU) == 0.7
    assert grown_heading_variances(2.0, 0.01, 0.02, SIGMA, TAU, 0.0, SIGMA ** 2) == \
        pytest.approx(grown_heading_variances(2.0, 0.01, 0.02, SIGMA, TAU, 0.0))


def test_chord_heading_reverts_from_the_tracked_heading_to_the_goal():
    assert goal_chord_heading(0.0, 0.3, 0.1, TAU) == 0.3
    assert goal_chord_heading(1e-9, 0.3, 0.1, TAU) == pytest.approx(0.3)
    assert goal_chord_heading(1e6, 0.3, 0.1, TAU) == pytest.approx(0.1, abs=1e-6)
    # across the branch cut (tracked pi - 0.05, goal -pi + 0.05): the offset is -0.1 rad,
    # not 2 pi - 0.1
    x = 1.3
    h = (1 - math.exp(-x)) / x
    assert goal_chord_heading(x * TAU, math.pi - 0.05, -math.pi + 0.05, TAU) == \
        pytest.approx(-math.pi + 0.05 - 0.1 * h)
    assert goal_chord_variance(0.0, 0.5, SIGMA, TAU) == 0.0


def test_batch_kernels_equal_the_scalar_ones():
    rng = np.random.default_rng(3)
    t = np.concatenate([[0.0, 1e-6, 0.4999, 0.5, 0.5001], rng.uniform(0, 10, 500)])
    psi0, g = rng.uniform(-math.pi, math.pi, (2, len(t)))
    var_g = rng.uniform(0, 0.1, len(t))
    np.testing.assert_allclose(
        goal_chord_heading_batch(t, psi0, g, TAU),
        [goal_chord_heading(*a, TAU) for a in zip(t, psi0, g, strict=True)], rtol=0,
        atol=1e-12)
    np.testing.assert_allclose(
        goal_chord_variance_batch(t, var_g, SIGMA, TAU),
        [goal_chord_variance(a, b, SIGMA, TAU) for a, b in zip(t, var_g, strict=True)],
        rtol=1e-12, atol=1e-18)
    gr, gh = grown_heading_variances_batch(t, 0.01, 0.02, SIGMA, TAU, 0.001, var_g)
    for i in range(0, len(t), 37):
        assert (gr[i], gh[i]) == pytest.approx(
            grown_heading_variances(t[i], 0.01, 0.02, SIGMA, TAU, 0.001, var_g[i]),
            rel=1e-12)


def test_batch_record_equals_the_scalar_one_through_stops_and_turns():
    """One scalar estimator per row and the batch class see the same headings, including
    standing steps and a turn to a new goal (both restart the record)."""
    rng = np.random.default_rng(4)
    m, steps, dt = 5, 120, 0.1
    psi = rng.uniform(-3, 3, m)[:, None] + _ou_paths(rng, m, steps, dt)
    psi[2, 60:] += 2.0  # row 2 turns to a new goal
    psi = np.remainder(psi + math.pi, 2 * math.pi) - math.pi
    walking = np.ones((m, steps + 1), bool)
    walking[3, 30:40] = False  # row 3 stands for 1 s
    scalars = [GoalDirection(SIGMA, TAU, dt) for _ in range(m)]
    batch = GoalDirectionBatch(m, SIGMA, TAU, dt)
    for k in range(steps + 1):
        g_b, v_b = batch.update(psi[:, k], walking[:, k])
        for i in range(m):
            g_s, v_s = scalars[i].update(float(psi[i, k]), bool(walking[i, k]))
            assert math.cos(g_s - g_b[i]) == pytest.approx(1.0, abs=1e-20), (i, k)
            assert v_s == pytest.approx(v_b[i], rel=1e-12), (i, k)
    # the turn and the stop restarted those records: their variance is of a short record
    final = goal_estimate_variance(steps * dt, SIGMA, TAU)
    assert v_b[0] == pytest.approx(final)
    assert v_b[2] > final and v_b[3] > final
    # a restarted row only: rows in ``rows`` update, the others keep their record
    batch.restart(np.array([1]))
    g1, v1 = batch.update(psi[[1], -1], np.array([True]), np.array([1]))
    assert v1[0] == SIGMA ** 2 and g1[0] == psi[1, -1]


def test_goal_direction_needs_the_growth_to_arrival():
    with pytest.raises(ValueError, match=r"risk\.goal_direction needs risk\.grow_to_arrival"):
        RiskConfig(goal_direction=True, grow_to_arrival=False)
    with pytest.raises(ValueError, match=r"risk\.goal_direction"):
        RiskConfig(goal_direction="yes")


@pytest.mark.parametrize("env_id", ["HRCrossing-v0", "HRCrowd-v0"])
def test_envs_with_the_goal_direction_pass_the_checker_and_change_the_cost(env_id):
    """Both envs accept risk.goal_direction (Gymnasium's checker, which also replays seeds),
    and it changes what the robot predicts, not what happens."""
    import warnings

    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, risk={"goal_direction": True})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    plain = gym.make(env_id)
    costs = {True: [], False: []}
    for e, key in ((env, True), (plain, False)):
        e.reset(seed=5)
        e.action_space.seed(5)
        for _ in range(40):
            obs, _, term, trunc, info = e.step(e.action_space.sample())
            assert e.observation_space.contains(obs) and 0.0 <= info["cost"] <= 1.0
            costs[key].append((info["cost"], info["separation"]))
            if term or trunc:
                break
    # the same world (separations), other predictions (costs)
    np.testing.assert_allclose([s for _, s in costs[True]], [s for _, s in costs[False]])
    assert any(abs(a[0] - b[0]) > 1e-6 for a, b in zip(costs[True], costs[False], strict=True))


def test_heading_quadrature_integrates_gaussian_moments_exactly():
    from hrnav_env.perception.arrival import heading_quadrature

    for n in (2, 3, 7, 21):
        z, w = heading_quadrature(n)
        assert len(z) == len(w) == n and sum(w) == pytest.approx(1.0)
        for k in range(2 * n):  # E[Z^k] of a standard normal: (k - 1)!! for even k
            exact = 0.0 if k % 2 else float(np.prod(np.arange(k - 1, 0, -2, dtype=float)))
            # rounding scales with the terms' size (z ~ 7 at 21 nodes)
            scale = max(1.0, sum(wi * abs(zi) ** k for zi, wi in zip(z, w, strict=True)))
            got = sum(wi * zi ** k for zi, wi in zip(z, w, strict=True))
            assert abs(got - exact) <= 1e-9 * scale, (n, k, got, exact)


def test_quadrature_risk_is_the_expectation_over_the_chord_heading():
    """risk.heading_nodes scores E[risk(psi)] over psi ~ N(psi_bar, grown - present): at many
    nodes it equals a Monte Carlo average of the same per-heading risk (the crossing from
    the tracker's present covariance, no growth), and it differs from the default's
    Gaussian treatment of the same spread."""
    import gymnasium as gym

    from hrnav_env.core.fastpath import heading_trig
    from hrnav_env.perception.arrival import heading_quadrature
    from hrnav_env.safety.risk import conflict_risk

    env = gym.make("HRCrossing-v0", risk={"heading_nodes": 21}).unwrapped
    plain = gym.make("HRCrossing-v0").unwrapped
    rng = np.random.default_rng(0)
    checked, differences = 0, []
    for seed in range(40):
        env.reset(seed=seed)
        plain.reset(seed=seed)
        for _ in range(15):
            a = np.array([0.6, 0.0], np.float32)
            env.step(a)
            plain.step(a)
        e = env.estimate()
        if not (e.conflict.applies and 0.05 < e.conflict.risk < 0.95):
            continue
        phr, xr, yr = e.robot_pose
        phh, xh, yh = e.pedestrian_pose
        present = e.pedestrian_cov
        # the env's nodes sit at psi_bar + s z_j; s is the growth's std, the grown heading
        # variance minus the tracker's present one
        z = heading_quadrature(21)[0]
        psi_nodes = [node[0] for node in env._nodes]
        spread = (psi_nodes[-1] - psi_nodes[0]) / (z[-1] - z[0])
        s_expected = math.sqrt(ou_chord_variance(e.lookahead, *env._k.walk))
        assert spread == pytest.approx(s_expected, rel=1e-9)
        assert psi_nodes[10] == pytest.approx(phh)
        hv, pv = env._k.odom_var
        vals = []
        for psi in phh + spread * rng.standard_normal(4000):
            m = (phr, psi, xr, yr, xh, yh)
            xc, yc, pxx, pxy, pyy, *_ = env._estimator.scalar(m, hv, pv, present,
                                                              heading_trig(m))
            vals.append(conflict_risk(xc, yc, pxx, pxy, pyy, phr, xr, yr, hv, pv, psi, xh, yh,
                                      present, e.robot_speed, e.commanded_speed,
                                      e.pedestrian_speed, e.pedestrian_speed_var,
                                      env._k.radius_sum, env._accel, env._min_ped_speed, 0.0,
                                      1.0, env.config.risk, path_end=e.path_end).risk)
        assert e.conflict.risk == pytest.approx(np.mean(vals), abs=4 * np.std(vals) / 63 + 1e-3)
        differences.append(abs(e.conflict.risk - plain.estimate().conflict.risk))
        checked += 1
    assert checked >= 5
    assert max(differences) > 0.01, differences


def test_heading_nodes_are_validated():
    for bad in (1, 22, -1, 2.5, True, "7"):
        with pytest.raises(ValueError, match=r"risk\.heading_nodes"):
            RiskConfig(heading_nodes=bad)
    assert RiskConfig(heading_nodes=7).heading_nodes == 7
