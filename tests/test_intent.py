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
