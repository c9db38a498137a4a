"""The arrival-time collision-risk model, its event, and the shield that uses it."""

import itertools
import math

import gymnasium as gym
import numpy as np
import pytest

import hrnav_env  # noqa: F401
from hrnav_env.perception import ou_chord_variance, time_to_crossing
from hrnav_env.safety import (
    RiskConfig,
    SafetyShield,
    arrival_risk,
    conflict_event,
    conflict_probability,
    gap_posterior,
    passing_risk,
    robot_arrival,
)

CFG = RiskConfig()
RADII = 0.6  # robot + pedestrian radius (defaults)


def _risk(phi_r, phi_h, s_r, s_h, cov=(0.01, 0.0, 0.01), v_r=1.0, v_h=1.0, var_v=0.0,
          cfg=CFG, v0=None):
    """Risk of a crossing at the origin, each agent ``s`` before it along its heading."""
    u_r = (math.cos(phi_r), math.sin(phi_r))
    u_h = (math.cos(phi_h), math.sin(phi_h))
    return arrival_risk(0.0, 0.0, *cov, phi_r, -s_r * u_r[0], -s_r * u_r[1],
                        phi_h, -s_h * u_h[0], -s_h * u_h[1], v_r if v0 is None else v0, v_r,
                        v_h, var_v, RADII, 1.0, cfg)


def test_simultaneous_arrival_is_high_risk_and_decays_with_the_gap():
    # perpendicular paths, both 5 m from the crossing at 1 m/s: same arrival time
    res = _risk(0.0, math.pi / 2, 5.0, 5.0)
    assert res.risk > 0.99 and abs(res.mu) < 1e-12 and res.applies
    risks = [_risk(0.0, math.pi / 2, 5.0 + d, 5.0).risk for d in (0.0, 0.5, 1.0, 2.0, 4.0)]
    assert all(a >= b for a, b in itertools.pairwise(risks)) and risks[-1] < 1e-3


def test_window_is_the_exact_closest_approach_of_two_discs_on_lines():
    # oracle: move two points along their lines at constant speed and find the smallest
    # distance numerically; the conflict is |dt| < w exactly
    rng = np.random.default_rng(1)
    d = RADII + CFG.margin
    for _ in range(30):
        phi_r, phi_h = rng.uniform(-math.pi, math.pi, 2)
        if abs(math.sin(phi_h - phi_r)) < 0.2:
            continue
        v_r, v_h = rng.uniform(0.3, 1.5, 2)
        res = _risk(phi_r, phi_h, 6.0, 6.0, cov=(0.0, 0.0, 0.0), v_r=v_r, v_h=v_h)
        for gap in (0.98 * res.window, 1.02 * res.window):
            t = np.linspace(0.0, 30.0, 300_001)
            # robot reaches the origin at 6 / v_r, the pedestrian ``gap`` earlier
            t_r, t_h = 6.0 / v_r, 6.0 / v_r - gap
            pr = np.outer(t - t_r, [v_r * math.cos(phi_r), v_r * math.sin(phi_r)])
            ph = np.outer(t - t_h, [v_h * math.cos(phi_h), v_h * math.sin(phi_h)])
            closest = np.min(np.hypot(*(pr - ph).T))
            assert (closest < d) == (gap < res.window), (closest, d, gap, res.window)


def test_matches_monte_carlo_of_the_arrival_gap_with_speed_uncertainty():
    # oracle: sample the crossing point and the pedestrian's speed, compute each agent's
    # arrival time along its path
    rng = np.random.default_rng(0)
    # (first order in the speed: at a speed std of 0.05 m/s the skew of 1/v is negligible)
    phi_r, phi_h, v_r, v_h, var_v = 0.3, 2.0, 0.8, 1.3, 0.0025
    u_r = np.array([math.cos(phi_r), math.sin(phi_r)])
    u_h = np.array([math.cos(phi_h), math.sin(phi_h)])
    cov = np.array([[0.09, 0.03], [0.03, 0.05]])
    pts = rng.multivariate_normal([0.0, 0.0], cov, size=400_000)
    speeds = v_h + math.sqrt(var_v) * rng.standard_normal(len(pts))
    p_r, p_h = -4.0 * u_r, -5.5 * u_h
    dt = (pts - p_r) @ u_r / v_r - (pts - p_h) @ u_h / speeds
    # the smallest floor allowed (negligible against sigma); a flat prior over gaps: the
    # oracle samples the tracked gap itself
    cfg = RiskConfig(sigma_floor=1e-3, gap_prior=False)
    res = _risk(phi_r, phi_h, 4.0, 5.5, cov=(0.09, 0.03, 0.05), v_r=v_r, v_h=v_h,
                var_v=var_v, cfg=cfg)
    assert abs(res.mu - (4.0 / v_r - 5.5 / v_h)) < 1e-12
    assert abs(res.sigma - dt.std()) < 0.02 * dt.std()
    assert abs(res.risk - np.mean(np.abs(dt) < res.window)) < 0.01
    # the crossing covariance and the speed both widen the gap's distribution
    assert res.var_crossing > 0.0 and res.var_speed > 0.0


def test_gap_prior_posterior_matches_importance_weighted_prior_draws():
    # oracle: the Bayesian model the prior stands for -- a true gap D ~ N(0, s_p^2), the
    # tracked gap mu ~ N(D, sigma^2) -- sampled directly: prior draws of D weighted by the
    # likelihood of the tracked mu; P(|D| < w | mu) is the weighted share inside the window
    rng = np.random.default_rng(3)
    draws = 2.0 * rng.standard_normal(2_000_000)
    for mu, sigma, sp in ((0.8, 0.46, 2.0), (2.5, 1.2, 2.0), (-1.5, 2.0, 1.0), (0.3, 0.1, 2.0)):
        d = sp / 2.0 * draws
        lw = -0.5 * ((mu - d) / sigma) ** 2
        wts = np.exp(lw - lw.max())
        m, s = gap_posterior(mu, sigma, sp)
        assert abs(m - np.sum(wts * d) / wts.sum()) < 0.01 * (1.0 + abs(m))
        assert abs(s - math.sqrt(np.sum(wts * (d - m) ** 2) / wts.sum())) < 0.01 * s
        w = 0.9
        oracle = np.sum(wts * (np.abs(d) < w)) / wts.sum()
        assert abs(conflict_probability(m, s, w) - oracle) < 0.005, (mu, sigma, sp)


def test_gap_prior_pulls_uncertain_gaps_towards_a_conflict_and_off_is_flat():
    flat = RiskConfig(gap_prior=False)
    geo = (0.3, 2.0, 4.0, 5.5)
    # the flat prior is the tracked gap's Gaussian, bit for bit
    res = _risk(*geo, cov=(0.09, 0.03, 0.05), v_r=0.8, v_h=1.3, var_v=0.01, cfg=flat)
    assert res.risk == conflict_probability(res.mu, res.sigma, res.window)
    assert gap_posterior(0.7, 0.3, math.inf) == (0.7, 0.3)
    # a finite prior scores the posterior of the same recorded terms (mu, sigma unchanged)
    prior = RiskConfig(gap_prior_std=2.0)
    pos = _risk(*geo, cov=(0.09, 0.03, 0.05), v_r=0.8, v_h=1.3, var_v=0.01, cfg=prior)
    assert (pos.mu, pos.sigma, pos.window) == (res.mu, res.sigma, res.window)
    assert pos.risk == conflict_probability(*gap_posterior(res.mu, res.sigma, 2.0),
                                            res.window)
    # outside the window an uncertain gap is pulled in (more risk), a sure one barely moves
    wide = _risk(0.3, 2.0, 4.0, 9.0, cov=(0.5, 0.0, 0.5), v_r=0.8, v_h=1.3, var_v=0.04)
    wide_flat = _risk(0.3, 2.0, 4.0, 9.0, cov=(0.5, 0.0, 0.5), v_r=0.8, v_h=1.3, var_v=0.04,
                      cfg=flat)
    assert abs(wide.mu) > wide.window and wide.risk > wide_flat.risk + 0.01
    sure = _risk(0.3, 2.0, 4.0, 9.0, cov=(1e-4, 0.0, 1e-4), v_r=0.8, v_h=1.3, cfg=prior)
    sure_flat = _risk(0.3, 2.0, 4.0, 9.0, cov=(1e-4, 0.0, 1e-4), v_r=0.8, v_h=1.3, cfg=flat)
    assert abs(sure.risk - sure_flat.risk) < 1e-3




def test_robot_arrival_matches_integrating_the_speed_ramp():
    dt = 1e-4
    for v0, vc, s in ((0.0, 1.0, 0.2), (0.0, 1.0, 3.0), (1.0, 0.4, 0.1), (1.0, 0.4, 2.0),
                      (0.5, 0.5, 1.0)):
        t = x = 0.0
        v = v0
        while x < s:
            v = min(vc, v + dt) if vc > v else max(vc, v - dt)
            x += v * dt
            t += dt
        t_model, v_model = robot_arrival(s, v0, vc, 1.0, 0.05)
        assert t_model == pytest.approx(t, abs=2e-3) and v_model == pytest.approx(v, abs=2e-3)


def test_ou_chord_variance_matches_simulated_walks():
    # oracle: the world's exact OU discretisation; chord heading = mean heading over [0, t]
    rng = np.random.default_rng(3)
    sigma, tau, dt, n = 0.2, 1.0, 0.0025, 20_000
    a = math.exp(-dt / tau)
    e = sigma * rng.standard_normal(n)
    e0 = e.copy()
    total = np.zeros(n)
    for k in range(1, 1601):
        e_next = a * e + sigma * math.sqrt(1 - a * a) * rng.standard_normal(n)
        total += 0.5 * (e + e_next) * dt  # trapezoid rule
        e = e_next
        if k in (80, 400, 1600):
            t = k * dt
            err = total / t - e0
            assert ou_chord_variance(t, sigma, tau) == pytest.approx(err.var(), rel=0.06), t
    # limits: zero at t = 0, random-walk chord for short look-aheads, sigma^2 for long ones
    assert ou_chord_variance(0.0, sigma, tau) == 0.0
    assert ou_chord_variance(1e-5, sigma, tau) == pytest.approx(2 * sigma**2 * 1e-5 / 3,
                                                                rel=1e-3)
    assert ou_chord_variance(1e4, sigma, tau) == pytest.approx(sigma**2, rel=1e-3)
    # the series and the closed form agree where they meet (x = 0.5), and the series keeps
    # full precision where the closed form cancels: an exact-rational reference at x = 0.01
    assert ou_chord_variance(0.5 - 1e-9, 1.0, 1.0) == pytest.approx(
        ou_chord_variance(0.5 + 1e-9, 1.0, 1.0), rel=1e-8)
    from fractions import Fraction

    x = Fraction(1, 100)
    ex = sum((-x) ** n / math.factorial(n) for n in range(40))
    exact = 1 + 2 * (x - 1 + ex) / (x * x) - 2 * (1 - ex) / x
    assert ou_chord_variance(0.01, 1.0, 1.0) == pytest.approx(float(exact), rel=1e-14)


def test_time_to_crossing_is_the_pedestrians_distance_over_its_speed():
    # robot along +x from the origin, pedestrian 3 m below the x axis at x = 2 heading up
    assert time_to_crossing(0.0, 0.0, 0.0, math.pi / 2, 2.0, -3.0, 1.5, 0.05) == \
        pytest.approx(2.0)
    assert time_to_crossing(0.0, 0.0, 0.0, -math.pi / 2, 2.0, -3.0, 1.5, 0.05) == 0.0  # behind
    assert time_to_crossing(0.0, 0.0, 0.0, 0.0, 2.0, -3.0, 1.5, 0.05) == 0.0  # parallel


def test_conflict_event_looks_at_this_and_later_steps_within_the_window():
    gaps = [1.0, 1.0, 0.1, 1.0, 1.0, 1.0, 0.1]
    assert conflict_event(gaps, 0.2) == [True] * 7
    assert conflict_event(gaps, 0.2, 2) == [True, True, True, False, True, True, True]
    assert conflict_event(gaps, 0.2, 0) == [False, False, True, False, False, False, True]
    assert conflict_event([1.0, 0.5], 0.2) == [False, False]


def test_conflict_probability_is_a_gaussian_interval():
    assert conflict_probability(0.0, 1.0, 1.0) == pytest.approx(0.6826894921, abs=1e-9)
    assert conflict_probability(5.0, 0.1, 1.0) == 0.0
    assert conflict_probability(0.0, 1e-9, 1.0) == 1.0


@pytest.mark.parametrize(
    "phi_h, s_r, s_h",
    [
        (0.01, 5.0, 5.0),  # (nearly) parallel
        (math.pi / 2, -2.0, 5.0),  # robot has cleared the crossing
        (math.pi / 2, 5.0, -2.0),  # pedestrian has cleared it
        (math.pi / 2, 50.0, 40.0),  # beyond the 10 s horizon
    ],
)
def test_no_conflict_geometry_has_zero_risk(phi_h, s_r, s_h):
    res = _risk(0.0, phi_h, s_r, s_h)
    assert res.risk == 0.0 and not res.applies


def test_bad_risk_config():
    for kw in ({"margin": -1.0}, {"v_min": 0.0}, {"horizon": math.inf}, {"parallel_sin": 1.0},
               {"sigma_floor": 1e-200}, {"sigma_floor": 0.0}, {"horizon": 1e300},
               {"robot_heading_rate": -1.0}, {"margin": 10**400}, {"grow_to_arrival": "yes"}):
        with pytest.raises(ValueError, match=r"risk\."):
            RiskConfig(**kw)


def test_env_cost_separates_conflict_from_no_conflict_episodes():
    env = gym.make("HRCrossing-v0", uncertainty="linearization")
    conflict, free = [], []
    for seed in range(80):
        obs, info = env.reset(seed=seed)
        peak = 0.0
        for _ in range(25):  # drive straight at cruise speed for 3 s
            obs, _, term, _, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
            peak = max(peak, info["cost"])
            if term:
                break
        (conflict if env.unwrapped.scenario_spec.conflict else free).append(peak)
    assert len(free) >= 5 and len(conflict) >= 30
    assert np.median(free) < 0.05 < np.median(conflict)


def test_risk_ordering_consistent_across_methods():
    peaks = {}
    for method in ("linearization", "sigma_point", "fuzzy_linearization", "fuzzy_sigma_point"):
        env = gym.make("HRCrossing-v0", uncertainty=method)
        vals = []
        for seed in range(12):
            env.reset(seed=seed)
            _, _, _, _, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
            vals.append(info["cost"])
        peaks[method] = np.array(vals)
    for method, vals in peaks.items():
        # the methods agree on which encounters are risky
        assert np.corrcoef(vals, peaks["linearization"])[0, 1] > 0.9, (method, vals)


def _go_to_goal(obs):
    return np.array([1.0, max(-1.0, min(1.0, 2.0 * math.atan2(obs[2], obs[1])))],
                    dtype=np.float32)


def test_shield_acts_only_when_risky_and_prevents_collisions():
    plain = gym.make("HRCrossing-v0")
    shielded = SafetyShield(gym.make("HRCrossing-v0"), threshold=0.2)
    collisions = {"plain": 0, "shielded": 0}
    n_active = 0
    for seed in range(40):
        for name, env in (("plain", plain), ("shielded", shielded)):
            obs, _ = env.reset(seed=7000 + seed)
            for _ in range(250):
                obs, _, term, trunc, info = env.step(_go_to_goal(obs))
                if name == "shielded":
                    rec = info["shield"]
                    if rec["active"]:
                        n_active += 1
                        assert rec["v_after"] != rec["v_before"]
                        assert rec["risk_after"] <= 0.2 or rec["risk_after"] < rec["risk_before"]
                    else:
                        assert rec["v_after"] == rec["v_before"]
                if term or trunc:
                    break
            collisions[name] += info["collision"]
    assert n_active > 0
    assert collisions["shielded"] <= 0.5 * collisions["plain"], collisions
    with pytest.raises(ValueError, match="threshold"):
        SafetyShield(gym.make("HRCrossing-v0"), threshold=0.0)


def test_safety_gymnasium_and_cost_penalty_wrappers():
    from hrnav_env.safety import CostPenaltyReward, SafetyGymnasiumWrapper

    env = SafetyGymnasiumWrapper(gym.make("HRCrossing-v0", scenario="paper"))
    env.reset(seed=0)
    out = env.step(np.array([1.0, 0.0], dtype=np.float32))
    assert len(out) == 6 and out[2] == out[5]["cost"]
    pen = CostPenaltyReward(gym.make("HRCrossing-v0", scenario="paper"), lam=5.0)
    pen.reset(seed=0)
    for _ in range(20):
        _, r, _, _, info = pen.step(np.array([1.0, 0.0], dtype=np.float32))
        assert r == pytest.approx(info["task_reward"] - 5.0 * info["cost"])
    with pytest.raises(ValueError, match="lam"):
        pen.lam = -1.0


def _passing(phi_h, x_h, y_h, v_h, cov=((0.01, 0.0), (0.0, 0.01)), var_phi_h=0.0, v_r=1.0,
             cfg=CFG, sigma_walk=0.0):
    # robot at the origin heading +x
    return passing_risk(0.0, 0.0, 0.0, 0.0, 0.0, phi_h, x_h, y_h, cov, var_phi_h, v_r, v_h,
                        RADII, sigma_walk, 1.0, cfg)


def test_head_on_and_parallel_lanes():
    head_on = _passing(math.pi, 6.0, 0.0, 1.2)
    assert head_on.risk > 0.99 and head_on.passing
    assert head_on.t_robot == pytest.approx(6.0 / 2.2)
    assert _passing(math.pi, 6.0, 2.5, 1.2).risk < 1e-3  # opposite lanes 2.5 m apart
    # walking away ahead, slower than the robot: it is caught up with
    assert _passing(0.0, 3.0, 0.0, 0.5).risk > 0.99
    assert _passing(0.0, 3.0, 0.0, 1.5).risk == 0.0  # faster than the robot: never reached
    assert _passing(math.pi, -3.0, 0.0, 1.2).risk == 0.0  # behind and moving apart


def test_standing_pedestrian_matches_monte_carlo_of_its_position():
    # oracle: sample the standing body's position, drive the robot straight along +x: a
    # conflict when the body is within d of the path
    rng = np.random.default_rng(5)
    cov = np.array([[0.04, 0.01], [0.01, 0.09]])
    pts = rng.multivariate_normal([4.0, 0.5], cov, size=400_000)
    d = RADII + CFG.margin
    mc = np.mean(np.abs(pts[:, 1]) < d)
    res = _passing(0.3, 4.0, 0.5, 0.0, cov=cov.tolist(), cfg=RiskConfig(sigma_floor=1e-3))
    assert res.passing and res.risk == pytest.approx(mc, abs=0.005)
    assert _passing(0.0, 4.0, 3.0, 0.0).risk < 1e-6  # well to the side


def test_env_gives_a_head_on_course_a_high_risk():
    env = gym.make("HRCrossing-v0", scenario="head_on")
    peaks = []
    for seed in range(10):
        obs, info = env.reset(seed=seed)
        peak = 0.0
        for _ in range(15):
            obs, _, term, _, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
            peak = max(peak, info["cost"])
            if term:
                break
        peaks.append(peak)
    # before: parallel paths had no risk at all, on a collision course
    assert np.median(peaks) > 0.8, peaks


def _first_contact(p_r, u_r, v_r, p_h, u_h, v_h, d, t_max):
    """Oracle: first time (s) two points on straight lines come within ``d``, sampled
    finely up to ``t_max``; also their smallest distance. None when they never do."""
    t = np.linspace(0.0, t_max, 200_001)
    dx = (p_h[0] - p_r[0]) + t * (v_h * u_h[0] - v_r * u_r[0])
    dy = (p_h[1] - p_r[1]) + t * (v_h * u_h[1] - v_r * u_r[1])
    dist = np.hypot(dx, dy)
    inside = np.flatnonzero(dist < d)
    return (t[inside[0]] if len(inside) else None), float(dist.min())


def test_conflict_risk_agrees_with_straight_motions_at_every_angle_and_goal():
    # oracle: with (almost) no uncertainty the risk is 1 exactly when straight motions at
    # constant speed bring the bodies within d before the robot's episode ends at its goal
    # -- at any crossing angle, with the lines crossing ahead of, or behind, either agent
    from hrnav_env.safety import conflict_risk, robot_path_end

    rng = np.random.default_rng(11)
    cfg = RiskConfig(sigma_floor=1e-3, horizon=1000.0)
    d = RADII + cfg.margin
    zero_cov = [[0.0] * 3 for _ in range(3)]
    checked = {"shallow": 0, "goal_cut": 0, "contact": 0, "clear": 0}
    for _ in range(600):
        phi_r = rng.uniform(-math.pi, math.pi)
        # shallow (head-on or following) courses half of the time
        phi_h = (phi_r + rng.choice([0.0, math.pi]) + rng.uniform(-0.3, 0.3)
                 if rng.random() < 0.5 else rng.uniform(-math.pi, math.pi))
        p_r = np.array([0.0, 0.0])
        v_r, v_h = rng.uniform(0.4, 1.4, 2)
        u_r = np.array([math.cos(phi_r), math.sin(phi_r)])
        u_h = np.array([math.cos(phi_h), math.sin(phi_h)])
        # the pedestrian aimed at where the robot is after a few seconds, give or take
        meet = rng.uniform(1.0, 8.0)
        p_h = p_r + (v_r * u_r - v_h * u_h) * meet + rng.normal(0, 1.0, 2)
        if np.hypot(*p_h) < d + 0.5:
            continue
        den = u_h[0] * u_r[1] - u_h[1] * u_r[0]
        if abs(den) < 1e-9:
            continue
        # the exact crossing of the two lines
        s_h = ((p_r[0] - p_h[0]) * u_r[1] - (p_r[1] - p_h[1]) * u_r[0]) / den
        xc, yc = p_h + s_h * u_h
        goal = p_r + rng.uniform(0.5, 12) * u_r + rng.normal(0, 0.2, 2)
        end = robot_path_end(phi_r, 0.0, 0.0, goal[0], goal[1], 0.3)
        t_end = end / v_r
        t_free, _ = _first_contact(p_r, u_r, v_r, p_h, u_h, v_h, d, 40.0)
        t_cut, dmin = _first_contact(p_r, u_r, v_r, p_h, u_h, v_h, d, min(40.0, t_end))
        if abs(dmin - d) < 0.05 * d:
            continue  # grazing: a sampled oracle cannot tell
        res = conflict_risk(xc, yc, 0.0, 0.0, 0.0, phi_r, 0.0, 0.0, 0.0, 0.0, phi_h,
                            p_h[0], p_h[1], zero_cov, v_r, v_r, v_h, 0.0, RADII, 1.0, 0.1,
                            0.0, 1.0, cfg, path_end=end)
        if t_free is not None and t_cut is None and t_end < t_free - 0.2:
            assert res.risk < 1e-6, (phi_r, phi_h, p_h, v_r, v_h, end)  # goal first
            checked["goal_cut"] += 1
        elif t_cut is not None:  # they touch before the goal
            assert res.risk > 1 - 1e-6, (phi_r, phi_h, p_h, v_r, v_h)
            checked["contact"] += 1
            checked["shallow"] += abs(math.sin(phi_h - phi_r)) < 0.3
        elif t_free is None:
            assert res.risk < 1e-6, (phi_r, phi_h, p_h, v_r, v_h)
            checked["clear"] += 1
    assert min(checked.values()) >= 15, checked


def _first_contact_braking(p_r, u_r, v0, accel, p_h, u_h, v_h, d, t_max):
    """Oracle for a stopping robot: it brakes from ``v0`` at ``accel`` to rest and stands;
    the pedestrian walks straight. First time within ``d`` (None if never), the smallest
    distance, and the smallest distance while the robot still moves."""
    t = np.linspace(0.0, t_max, 200_001)
    t_stop = v0 / accel
    s = np.where(t < t_stop, v0 * t - 0.5 * accel * t * t, v0 * v0 / (2 * accel))
    dx = p_h[0] + t * v_h * u_h[0] - (p_r[0] + s * u_r[0])
    dy = p_h[1] + t * v_h * u_h[1] - (p_r[1] + s * u_r[1])
    dist = np.hypot(dx, dy)
    inside = np.flatnonzero(dist < d)
    braking = dist[t < t_stop]
    return ((t[inside[0]] if len(inside) else None), float(dist.min()),
            float(braking.min()) if len(braking) else math.inf)


def test_a_stopping_robot_is_scored_standing_at_its_stopping_point():
    # oracle: a robot commanded below v_min brakes to rest and stands; with (almost) no
    # uncertainty the risk is 1 exactly when the walking pedestrian comes within d of it.
    # Before, the speed floor had it creep onto every crossing ahead (a waiting robot was
    # charged for conflicts that never came).
    from hrnav_env.safety import conflict_risk, conflict_risk_batch

    rng = np.random.default_rng(13)
    cfg = RiskConfig(sigma_floor=1e-3, horizon=1000.0)
    d = RADII + cfg.margin
    accel = 1.0
    zero_cov = [[0.0] * 3 for _ in range(3)]
    checked = {"ahead_clear": 0, "contact": 0, "clear": 0, "moving": 0}
    rows = []
    for _ in range(500):
        phi_r = rng.uniform(-math.pi, math.pi)
        u_r = np.array([math.cos(phi_r), math.sin(phi_r)])
        v0 = 0.0 if rng.random() < 0.4 else rng.uniform(0.1, 1.2)
        v_cmd = rng.uniform(0.0, 0.099)
        v_h = rng.uniform(0.4, 1.4)
        stop = v0 * v0 / (2 * accel) * u_r
        # the pedestrian aims at the stopping point, give or take, or crosses the robot's
        # path a little ahead of it (out of reach of a robot that stands)
        if rng.random() < 0.5:
            target = stop + rng.normal(0, 0.8, 2)
        else:
            target = stop + rng.uniform(d + 0.3, 4.0) * u_r
        phi_h = rng.uniform(-math.pi, math.pi)
        u_h = np.array([math.cos(phi_h), math.sin(phi_h)])
        p_h = target - v_h * rng.uniform(2.0, 8.0) * u_h
        if np.hypot(*p_h) < d + 0.5:
            continue
        den = u_h[0] * u_r[1] - u_h[1] * u_r[0]
        if abs(den) < 1e-6:
            continue
        s_h = ((0.0 - p_h[0]) * u_r[1] - (0.0 - p_h[1]) * u_r[0]) / den
        xc, yc = p_h + s_h * u_h
        t_first, dmin, dmin_braking = _first_contact_braking(
            np.zeros(2), u_r, v0, accel, p_h, u_h, v_h, d, 40.0)
        if abs(dmin - d) < 0.05 * d or dmin_braking < d + 0.05:
            continue  # grazing, or close while still braking (the model's approximation)
        res = conflict_risk(xc, yc, 0.0, 0.0, 0.0, phi_r, 0.0, 0.0, 0.0, 0.0, phi_h,
                            p_h[0], p_h[1], zero_cov, v0, v_cmd, v_h, 0.0, RADII, accel,
                            0.1, 0.0, 1.0, cfg)
        if t_first is not None:
            assert res.risk > 1 - 1e-6, (phi_r, phi_h, p_h, v0, v_h)
            checked["contact"] += 1
        else:
            assert res.risk < 1e-6, (phi_r, phi_h, p_h, v0, v_h)
            checked["clear"] += 1
            # crossing the robot's line ahead of where it stands, within the horizon
            checked["ahead_clear"] += bool(s_h > 0 and np.hypot(xc, yc) > d)
        checked["moving"] += v0 > 0
        rows.append((xc, yc, phi_r, phi_h, p_h[0], p_h[1], v0, v_cmd, v_h, res.risk))
    assert min(checked.values()) >= 20, checked
    # the batch kernel stands the same robots at the same points
    xc, yc, phr, phh, xh, yh, v0, vc, vh, risk = map(np.array, zip(*rows, strict=True))
    n = len(rows)
    batch = conflict_risk_batch(xc, yc, 0.0, 0.0, 0.0, phr, 0.0, 0.0, 0.0, 0.0, phh, xh, yh,
                                np.zeros((n, 3, 3)), v0, vc, vh, 0.0, RADII, accel, 0.1, 0.0,
                                1.0, cfg)
    np.testing.assert_allclose(batch.risk, risk, rtol=0, atol=1e-12)
    assert batch.passing[batch.applies].all() and batch.applies.sum() >= 20


def test_a_stopping_robot_reaches_its_goal_only_within_its_braking_distance():
    from hrnav_env.safety import halted_robot

    # 1 m/s at 1 m/s^2: it stops 0.5 m on, at (0.5, 0) facing +x
    assert halted_robot(0.0, 0.0, 0.0, 1.0, 1.0, 0.3) == (0.5, 0.0, 0.0, 0.3)
    x, y, v, end = halted_robot(0.0, 0.0, 0.0, 1.0, 1.0, 0.8)
    assert (x, y, v) == (0.5, 0.0, 0.0) and end == math.inf
    assert halted_robot(math.pi / 2, 1.0, 2.0, -0.3, 1.0, 0.0) == (1.0, 2.0, 0.0, 0.0)


def test_robot_path_end_is_where_the_straight_path_enters_the_goal_disc():
    # oracle: walk the heading line in 1 mm steps and find the first point within the
    # goal tolerance; inf when no point of the forward ray is
    from hrnav_env.safety import robot_path_end

    rng = np.random.default_rng(12)
    s = np.arange(0.0, 20.0, 1e-3)
    kinds = {"ahead": 0, "inside": 0, "miss": 0}
    for _ in range(300):
        phi = rng.uniform(-math.pi, math.pi)
        x, y = rng.uniform(-3, 3, 2)
        goal = np.array([x, y]) + rng.uniform(-8, 8, 2)
        u = rng.random()
        if u < 0.3:  # goals on the heading line
            goal = np.array([x, y]) + rng.uniform(-2, 8) * np.array([math.cos(phi),
                                                                    math.sin(phi)])
        elif u < 0.4:  # the robot already at its goal
            goal = np.array([x, y]) + rng.uniform(-0.2, 0.2, 2)
        dist = np.hypot(x + s * math.cos(phi) - goal[0], y + s * math.sin(phi) - goal[1])
        inside = np.flatnonzero(dist <= 0.3)
        end = robot_path_end(phi, x, y, goal[0], goal[1], 0.3)
        if len(inside) == 0:
            assert end == math.inf
            kinds["miss"] += 1
        else:
            assert end == pytest.approx(s[inside[0]], abs=2e-3)
            kinds["inside" if inside[0] == 0 else "ahead"] += 1
    assert min(kinds.values()) >= 10, kinds


def test_event_known_marks_the_steps_no_continuation_can_change():
    # oracle: continue a cut episode in many random ways; a step is known exactly when its
    # conflict_event is the same in every continuation (dt, horizon exact in binary)
    from hrnav_env.safety import event_known

    rng = np.random.default_rng(13)
    dt, horizon, margin = 0.25, 2.0, 0.2
    window = math.ceil(horizon / dt)
    for n in (3, 8, 9, 20):
        gaps = rng.uniform(0.1, 1.0, n + 1).tolist()  # reset + n steps, some below margin
        outcomes = [conflict_event(gaps + rng.uniform(0.0, 1.0, 12).tolist(), margin,
                                   window)[1:n + 1] for _ in range(300)]
        fixed = np.all(np.array(outcomes) == outcomes[0], axis=0)
        known = event_known(n, dt, horizon)
        assert known.shape == (n,)
        # a known step never changes; an unknown one changes in some continuation unless
        # its own window already holds a conflict
        assert np.all(fixed[known])
        ahead = np.array(outcomes[0])
        assert np.all(fixed[~known] <= ahead[~known])
        assert known.sum() == max(0, n - window)
