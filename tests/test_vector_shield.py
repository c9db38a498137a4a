"""VectorSafetyShield: the SafetyShield rule on every env of the native vector env, checked
against SafetyShield on single envs, its effect on GoToGoal's collisions, its info arrays,
and bad input (including the vector env's predicted_risk with env_ids)."""

import gymnasium as gym
import numpy as np
import pytest

import hrnav_env  # noqa: F401
from hrnav_env.calibration.study import policy_action
from hrnav_env.safety import SafetyShield, VectorSafetyShield
from hrnav_env.safety.shield import choose_speeds

SHIELD_KEYS = ("active", "v_before", "v_after", "risk_before", "risk_after")


def _vec(n, **kw):
    return gym.make_vec("HRCrossing-v0", num_envs=n, vectorization_mode="vector_entry_point",
                        **kw)


def _go_to_goal(obs, max_omega):
    return np.stack([policy_action(o, 1.0, True, max_omega) for o in obs])


@pytest.mark.parametrize("kw", [{}, {"risk": {"heading_nodes": 5}}],
                         ids=["default", "heading-nodes"])
def test_decisions_equal_safety_shield_on_single_envs(kw):
    """Env i under VectorSafetyShield takes SafetyShield's decisions on the single env reset
    with seed s + i (then reset() at each end), step by step over two episodes each."""
    n, seed = 6, 7000
    vec = VectorSafetyShield(_vec(n, **kw), threshold=0.2)
    singles = [SafetyShield(gym.make("HRCrossing-v0", **kw), threshold=0.2)
               for _ in range(n)]
    max_omega = vec.unwrapped.config.robot.max_omega
    obs, _ = vec.reset(seed=seed)
    ref = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_allclose(obs, ref, rtol=0, atol=1e-6)
    ended = np.zeros(n, int)
    active = 0
    for t in range(2000):
        a = _go_to_goal(obs, max_omega)
        obs, _, term, trunc, info = vec.step(a)
        for i, env in enumerate(singles):
            o2, _, te2, tr2, i2 = env.step(a[i])
            where = f"env {i}, episode {ended[i]}, step {t}"
            rec = i2["shield"]
            # the decision exactly; its risks to the gap between the batched and scalar
            # sigma-point crossing estimates (a few 1e-9, see test_vector_env)
            for key in ("active", "v_before", "v_after"):
                assert info["shield"][key][i] == rec[key], (where, key)
            for key in ("risk_before", "risk_after"):
                assert abs(info["shield"][key][i] - rec[key]) < 1e-8, (where, key)
            assert (term[i], trunc[i]) == (te2, tr2), where
            if te2 or tr2:
                np.testing.assert_allclose(info["final_obs"][i], o2, rtol=0, atol=1e-6,
                                           err_msg=where)
                o2, _ = env.reset()
            np.testing.assert_allclose(obs[i], o2, rtol=0, atol=1e-6, err_msg=where)
            active += rec["active"]
        ended += term | trunc
        if ended.min() >= 2:
            break
    else:
        pytest.fail(f"episodes ended per env: {ended}")
    print(f"shielded steps: {active}")
    assert active > 0  # the shield acted: its replacement path is compared too


def _first_episodes(env, n, seed):
    """Collisions of every env's first episode, and the shield records seen in them."""
    max_omega = env.unwrapped.config.robot.max_omega
    obs, _ = env.reset(seed=seed)
    running = np.ones(n, bool)
    collisions = np.zeros(n, bool)
    records = []
    while running.any():
        obs, _, term, trunc, info = env.step(_go_to_goal(obs, max_omega))
        if "shield" in info:
            records.append({k: info["shield"][k][running] for k in SHIELD_KEYS})
        done = (term | trunc) & running
        if done.any():
            collisions[done] = info["final_info"]["collision"][done]
        running &= ~done
    return collisions, records


def test_shield_cuts_go_to_goals_collisions():
    n, seed = 60, 7000
    plain, _ = _first_episodes(_vec(n), n, seed)
    shielded, records = _first_episodes(VectorSafetyShield(_vec(n), threshold=0.2), n, seed)
    assert plain.sum() >= 10  # enough collisions to cut
    print(f"collisions: plain {plain.sum()}, shielded {shielded.sum()} of {n}")
    assert shielded.sum() <= 0.5 * plain.sum(), (shielded.sum(), plain.sum())
    active = np.concatenate([r["active"] for r in records])
    assert active.any() and not active.all()
    for r in records:
        on, off = r["active"], ~r["active"]
        assert (r["v_after"][on] != r["v_before"][on]).all()
        assert ((r["risk_after"][on] <= 0.2) | (r["risk_after"][on] < r["risk_before"][on])).all()
        np.testing.assert_array_equal(r["v_after"][off], r["v_before"][off])


def test_info_holds_arrays_with_masks_and_final_info_rows():
    n = 8
    env = VectorSafetyShield(_vec(n))
    max_omega = env.unwrapped.config.robot.max_omega
    obs, info = env.reset(seed=3)
    assert "shield" not in info
    seen_end = False
    for _ in range(400):
        obs, _, term, trunc, info = env.step(_go_to_goal(obs, max_omega))
        sh = info["shield"]
        assert info["_shield"].all()
        for key in SHIELD_KEYS:
            assert sh[key].shape == (n,) and sh[f"_{key}"].all()
        assert sh["active"].dtype == np.bool_
        done = term | trunc
        if done.any():
            fs = info["final_info"]["shield"]
            np.testing.assert_array_equal(info["final_info"]["_shield"], done)
            for key in SHIELD_KEYS:
                np.testing.assert_array_equal(fs[key][done], sh[key][done])
                np.testing.assert_array_equal(fs[f"_{key}"], done)
            seen_end = True
            break
    assert seen_end


def test_choose_speeds_rule():
    speeds = np.array([0.0, 0.5, 1.0])
    # columns: safe 1.0 closest to 0.9; none safe -> least risky, tie to the slower;
    # only the command's own speed best -> unchanged; NaN risks never win
    v = np.array([0.9, 0.5, 1.0, 0.0])
    risk = np.array([[0.1, 0.6, 0.9, np.nan],
                     [0.1, 0.5, 0.8, np.nan],
                     [0.1, 0.5, 0.1, 0.7]])
    best_v, best_r, changed = choose_speeds(v, speeds, risk, 0.2)
    np.testing.assert_array_equal(best_v, [1.0, 0.5, 1.0, 1.0])
    np.testing.assert_array_equal(best_r, [0.1, 0.5, 0.1, 0.7])
    np.testing.assert_array_equal(changed, [True, False, False, True])
    _, _, changed = choose_speeds([0.3], speeds, np.full((3, 1), np.nan), 0.2)
    assert not changed[0]


def test_predicted_risk_for_some_envs_equals_the_full_call():
    n = 5
    env = _vec(n)
    env.reset(seed=11)
    for _ in range(10):
        env.step(np.tile(np.float32([0.6, 0.0]), (n, 1)))
    base = env.unwrapped
    for speed in (0.0, 0.4, 1.0):
        full = base.predicted_risk(np.full(n, speed))
        ids = np.array([3, 0, 3, 4])
        np.testing.assert_array_equal(base.predicted_risk(np.full(4, speed), env_ids=ids),
                                      full[ids])
    assert base.predicted_risk(np.zeros(0), env_ids=[]).shape == (0,)
    for bad in ([5], [-1], [0.5], [[0]], "1", [True]):
        with pytest.raises(ValueError, match=r"env_ids must be None or a sequence of "
                                             r"integers in \[0, 4\]"):
            base.predicted_risk(np.zeros(1), env_ids=bad)
    for bad in (np.zeros(4), np.array([0.0, np.nan, 0, 0, 0]), ["a"] * 5, None):
        with pytest.raises(ValueError, match=r"v_robot must be 5 finite speeds"):
            base.predicted_risk(bad)
    with pytest.raises(ValueError, match=r"v_robot must be 2 finite speeds .*env_ids"):
        base.predicted_risk(np.zeros(3), env_ids=[0, 1])


def test_bad_arguments_and_actions():
    for threshold in (0.0, 1.5, True, "0.2", np.nan):
        with pytest.raises(ValueError, match="threshold"):
            VectorSafetyShield(_vec(2), threshold=threshold)
    for n_speeds in (1, 5.0, True, 10**5):
        with pytest.raises(ValueError, match="n_speeds"):
            VectorSafetyShield(_vec(2), n_speeds=n_speeds)
    with pytest.raises(ValueError, match="action_mode='unicycle'"):
        VectorSafetyShield(_vec(2, action_mode="wheels"))
    sync = gym.vector.SyncVectorEnv([lambda: gym.make("HRCrossing-v0")] * 2)
    with pytest.raises(ValueError, match="native HRCrossing-v0 vector env"):
        VectorSafetyShield(sync)
    env = VectorSafetyShield(_vec(3), threshold=np.float32(0.25), n_speeds=np.int64(5))
    assert type(env.threshold) is float
    with pytest.raises(ValueError, match="threshold"):
        env.threshold = 0.0
    env.reset(seed=0)
    a = np.zeros((3, 2), np.float32)
    a[2, 0] = np.nan
    with pytest.raises(ValueError, match=r"env 2\b"):
        env.step(a)
    with pytest.raises(ValueError, match="actions"):
        env.step(np.zeros((2, 2)))
