"""The reward terms from one list (hrnav_env.envs.reward) and the envs that use it.

The rule is checked against its definition (weight x quantity, events as 0 or the
weight, the sum in the listed order), the array form against the scalar form row by row,
and every env's reported reward against its own ``info`` on seeded rollouts with every
weight non-zero.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from functools import reduce

import numpy as np
import pytest

from hrnav_env.envs import HRCrossingEnv, HRCrossingVectorEnv, HRCrowdEnv, HRCrowdVectorEnv
from hrnav_env.envs.config import RewardConfig
from hrnav_env.envs.reward import (
    EVENT,
    PER_STEP,
    QUANTITIES,
    REWARD_TERM_KINDS,
    REWARD_TERMS,
    SCALED,
    step_reward,
    zero_terms,
)

WEIGHTS = {"progress": 1.7, "success": 9.0, "collision": -7.5, "time": -0.03, "risk": -2.5,
           "wall": -0.4}


def _ordered_sum(terms):
    return reduce(lambda a, b: a + b, (terms[name] for name in REWARD_TERMS))


def test_every_weight_of_the_config_has_one_term():
    """RewardConfig's fields are the terms, in summation order: a new weight can not be
    added without saying what it multiplies."""
    assert tuple(f.name for f in dataclasses.fields(RewardConfig)) == REWARD_TERMS
    kinds = dict(REWARD_TERM_KINDS)
    assert set(kinds.values()) <= {SCALED, EVENT, PER_STEP}
    assert QUANTITIES == tuple(n for n in REWARD_TERMS if kinds[n] != PER_STEP)
    # the step's quantities are keyword-only, one per quantity: none can be left out
    params = list(inspect.signature(step_reward).parameters.values())
    assert [p.name for p in params[1:]] == list(QUANTITIES)
    assert all(p.kind is inspect.Parameter.KEYWORD_ONLY for p in params[1:])
    with pytest.raises(TypeError):
        step_reward(RewardConfig(), progress=0.1, success=False, collision=False, risk=0.0)


@pytest.mark.parametrize("seed", range(5))
def test_scalar_terms_are_weight_times_quantity_summed_in_order(seed):
    rng = np.random.default_rng(seed)
    rw = RewardConfig(**{k: float(v) for k, v in zip(REWARD_TERMS, rng.uniform(-5, 5, 6),
                                                     strict=True)})
    q = {"progress": float(rng.normal(0, 0.1)), "success": bool(rng.integers(2)),
         "collision": bool(rng.integers(2)), "risk": float(rng.uniform()),
         "wall": bool(rng.integers(2))}
    terms, reward = step_reward(rw, **q)
    assert tuple(terms) == REWARD_TERMS
    assert terms["progress"] == rw.progress * q["progress"]
    assert terms["risk"] == rw.risk * q["risk"]
    assert terms["time"] == rw.time
    for name in ("success", "collision", "wall"):
        assert terms[name] == (getattr(rw, name) if q[name] else 0.0)
        assert math.copysign(1.0, terms[name]) == 1.0 or q[name]  # never -0.0
    assert reward == _ordered_sum(terms)
    assert all(isinstance(v, float) for v in (*terms.values(), reward))


def test_array_terms_equal_the_scalar_terms_row_by_row():
    rng = np.random.default_rng(7)
    rw = RewardConfig(**WEIGHTS)
    n = 64
    q = {"progress": rng.normal(0, 0.1, n), "success": rng.integers(0, 2, n).astype(bool),
         "collision": rng.integers(0, 2, n).astype(bool), "risk": rng.uniform(size=n),
         "wall": rng.integers(0, 2, n).astype(bool)}
    terms, reward = step_reward(rw, **q)
    assert reward.shape == (n,) and all(v.shape == (n,) for v in terms.values())
    for i in range(n):
        row_terms, row_reward = step_reward(rw, **{k: v[i].item() for k, v in q.items()})
        assert reward[i].tobytes() == np.float64(row_reward).tobytes()
        for name in REWARD_TERMS:
            assert terms[name][i].tobytes() == np.float64(row_terms[name]).tobytes(), name


def test_zero_terms_are_every_term_at_zero():
    assert zero_terms() == dict.fromkeys(REWARD_TERMS, 0.0)
    arrays = zero_terms(3)
    assert tuple(arrays) == REWARD_TERMS
    assert all(np.array_equal(v, np.zeros(3)) for v in arrays.values())


def _check_single(info, reward, rw):
    t = info["rewards"]
    assert tuple(t) == REWARD_TERMS
    assert reward == _ordered_sum(t)
    assert t["time"] == rw.time
    assert t["risk"] == rw.risk * info["cost"]
    assert t["success"] == (rw.success if info["is_success"] else 0.0)
    assert t["collision"] == (rw.collision if info["collision"] else 0.0)
    assert t["wall"] in (0.0, rw.wall)


def _policy(rng, obs):
    """Toward the goal most of the time (successes and collisions happen)."""
    obs = np.asarray(obs, dtype=np.float64)
    a = rng.uniform(-1, 1, (*obs.shape[:-1], 2))
    go = rng.uniform(size=obs.shape[:-1]) < 0.8
    a[..., 0] = np.where(go, 1.0, a[..., 0])
    a[..., 1] = np.where(go, np.clip(3.0 * obs[..., 2], -1, 1), a[..., 1])
    return a


@pytest.mark.parametrize("env_class", [HRCrossingEnv, HRCrowdEnv])
def test_single_envs_report_the_rule_on_a_seeded_rollout(env_class):
    rw = RewardConfig(**WEIGHTS)
    env = env_class(reward=WEIGHTS)
    rng = np.random.default_rng(0)
    obs, info = env.reset(seed=1)
    assert all(float(np.asarray(v).reshape(-1)[0]) == 0.0 for v in info["rewards"].values())
    seen = set()
    for _ in range(300):
        obs, reward, term, trunc, info = env.step(_policy(rng, obs).astype(np.float32))
        flat = {k: float(np.asarray(v).reshape(-1)[0]) for k, v in info["rewards"].items()}
        inf = {"rewards": flat, "cost": float(np.asarray(info["cost"]).reshape(-1)[0]),
               "is_success": bool(np.asarray(info["is_success"]).reshape(-1)[0]),
               "collision": bool(np.asarray(info["collision"]).reshape(-1)[0])}
        _check_single(inf, float(reward), rw)
        seen |= {k for k, v in flat.items() if v != 0.0}
        if term or trunc:
            obs, info = env.reset()
    assert {"progress", "time", "risk"} <= seen


@pytest.mark.parametrize("env_class", [HRCrossingVectorEnv, HRCrowdVectorEnv])
def test_vector_envs_report_the_rule_on_a_seeded_rollout(env_class):
    rw = RewardConfig(**WEIGHTS)
    n = 4
    env = env_class(num_envs=n, max_episode_steps=60, reward=WEIGHTS)
    rng = np.random.default_rng(0)
    obs, info = env.reset(seed=2)
    ended = 0
    for _ in range(150):
        obs, reward, term, trunc, info = env.step(_policy(rng, obs))
        done = term | trunc
        for i in range(n):
            # an ended env's row is its new episode's; the step's own is in final_info
            src = info["final_info"] if done[i] else info
            t = {k: float(v[i]) for k, v in src["rewards"].items() if not k.startswith("_")}
            _check_single({"rewards": t, "cost": float(src["cost"][i]),
                           "is_success": bool(src["is_success"][i]),
                           "collision": bool(src["collision"][i])}, float(reward[i]), rw)
        ended += int(done.sum())
    assert ended > 0
