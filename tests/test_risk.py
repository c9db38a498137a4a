"""The crossing-time collision-risk model and the shield that uses it."""

import itertools
import math

import gymnasium as gym
import numpy as np
import pytest

import hrnav_env  # noqa: F401
from hrnav_env.safety import RiskConfig, SafetyShield, collision_risk

CFG = RiskConfig()


def _geometry(phi_r, phi_h, s_r, s_h):
    """Signed distances and sin of a crossing at the origin."""
    return s_r, s_h, math.sin(phi_h - phi_r)


def test_simultaneous_arrival_is_high_risk_and_decays_with_the_gap():
    # perpendicular paths, both 5 m from the crossing at 1 m/s: same arrival time
    s_r, s_h, sin_a = _geometry(0.0, math.pi / 2, 5.0, 5.0)
    cov = (0.01, 0.0, 0.01)
    r_same, mu, sigma = collision_risk(s_r, s_h, sin_a, *cov, 0.0, math.pi / 2, 1.0, 1.0,
                                       0.6, CFG)
    assert r_same > 0.99 and abs(mu) < 1e-12
    risks = [collision_risk(s_r + d, s_h, sin_a, *cov, 0.0, math.pi / 2, 1.0, 1.0, 0.6, CFG)[0]
             for d in (0.0, 0.5, 1.0, 2.0, 4.0)]
    assert all(a >= b for a, b in itertools.pairwise(risks)) and risks[-1] < 1e-3


def test_matches_monte_carlo_of_the_arrival_gap():
    # oracle: sample the crossing point, compute each agent's arrival time along its path
    rng = np.random.default_rng(0)
    phi_r, phi_h, v_r, v_h = 0.3, 2.0, 0.8, 1.3
    u_r = np.array([math.cos(phi_r), math.sin(phi_r)])
    u_h = np.array([math.cos(phi_h), math.sin(phi_h)])
    p_r, p_h = -4.0 * u_r, -5.5 * u_h  # crossing at the origin
    cov = np.array([[0.09, 0.03], [0.03, 0.05]])
    pts = rng.multivariate_normal([0.0, 0.0], cov, size=400_000)
    dt = (pts - p_r) @ u_r / v_r - (pts - p_h) @ u_h / v_h
    cfg = RiskConfig(sigma_floor=1e-6)
    d = 0.6 + cfg.margin
    w = d * (1 / v_r + 1 / v_h)
    mc = np.mean(np.abs(dt) < w)
    risk, mu, sigma = collision_risk(4.0, 5.5, math.sin(phi_h - phi_r), cov[0, 0], cov[0, 1],
                                     cov[1, 1], phi_r, phi_h, v_r, v_h, 0.6, cfg)
    assert abs(mu - (4.0 / v_r - 5.5 / v_h)) < 1e-12
    assert abs(sigma - dt.std()) < 0.01 * dt.std()
    assert abs(risk - mc) < 0.005


def test_uncertainty_raises_risk_outside_the_window():
    args = (6.0, 3.0, 1.0, 0.0, math.pi / 2, 1.0, 1.0, 0.6, CFG)  # robot 3 s late
    low = collision_risk(args[0], args[1], args[2], 0.001, 0.0, 0.001, *args[3:])[0]
    high = collision_risk(args[0], args[1], args[2], 1.0, 0.0, 1.0, *args[3:])[0]
    assert high > low


@pytest.mark.parametrize(
    "s_r, s_h, sin_a, v_r",
    [
        (5.0, 5.0, 0.0, 1.0),  # parallel
        (-2.0, 5.0, 1.0, 1.0),  # robot has cleared the crossing
        (5.0, -2.0, 1.0, 1.0),  # pedestrian has cleared it
        (50.0, 40.0, 1.0, 1.0),  # beyond the 10 s horizon
    ],
)
def test_no_conflict_geometry_has_zero_risk(s_r, s_h, sin_a, v_r):
    r, mu, sigma = collision_risk(s_r, s_h, sin_a, 0.1, 0.0, 0.1, 0.0, math.pi / 2, v_r, 1.0,
                                  0.6, CFG)
    assert r == 0.0


def test_bad_risk_config():
    for kw in ({"margin": -1.0}, {"v_min": 0.0}, {"horizon": math.inf}, {"parallel_sin": 1.0}):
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
