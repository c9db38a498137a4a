"""The oracle bound (hrnav_env.calibration.oracle): its continuations are the simulator's
own future, re-seeding makes them independent draws of it, and its CLI refuses bad input."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest

from hrnav_env.calibration import oracle
from hrnav_env.calibration.study import (
    STEP_FIELDS,
    TEST_SEED_START,
    Condition,
    policy_action,
    rollout,
)

SEEDS = range(TEST_SEED_START, TEST_SEED_START + 3)
#: Every noise source of the world switched off: heading OU, odometry, pedestrian sensor.
NO_NOISE = {"robot": {"odom_heading_std": 0.0, "odom_position_std": 0.0},
            "sensor": {"heading_std": 0.0, "position_std": 0.0}}


def _env_at(steps: int, heading_std: float = 0.1, seed: int = TEST_SEED_START):
    env = gym.make("HRCrossing-v0", pedestrian={"heading_std": heading_std}).unwrapped
    obs, _ = env.reset(seed=seed)
    for _ in range(steps):
        obs, *_ = env.step(policy_action(obs, 1.0, True, env.config.robot.max_omega))
    return env


def _states(gens):
    return [g.bit_generator.state for g in gens]


@pytest.mark.parametrize("policy", ["go_to_goal", "straight"])
def test_unseeded_copies_replay_the_realised_future(policy):
    cond = Condition("crossing", 0.1, policy)
    r, s = oracle.oracle_rollout(cond, SEEDS, continuations=2, stride=3, reseed_copies=False)
    assert len(s["row"]) > 10
    # a copy that keeps the streams replays what happened: its event is the realised one
    np.testing.assert_array_equal(s["p_oracle"], r["event"][s["row"]].astype(float))
    assert (s["m_known"] == 2).all()
    # and taking the copies leaves the rollout itself as it was, bit for bit
    plain = rollout(cond, oracle.METHOD, SEEDS)
    for name in STEP_FIELDS:
        np.testing.assert_array_equal(r[name], plain[name], err_msg=name)


def test_reseed_covers_both_world_streams_and_spares_the_original():
    env = _env_at(10)
    w = env.world
    gens = oracle.generators(env)
    ids = {id(g) for g in gens}
    assert {id(env.np_random), id(w._rng), id(w._proc_gen)} <= ids
    before = _states(gens)
    clone = copy.deepcopy(env)
    assert oracle.reseed(clone, [1, 2, 3]) == len(oracle.generators(clone))
    after = _states(oracle.generators(clone))
    assert all(a["state"] != b["state"] for a, b in zip(after, before, strict=True))
    assert _states(oracle.generators(env)) == before  # the original untouched
    # the clone still shares one generator between the env and its world's measurements
    assert clone.np_random is clone.world._rng


def test_reseeded_copies_draw_different_futures_when_noisy():
    env = _env_at(5)

    def future(seed, env=env):
        clone = copy.deepcopy(env)
        if seed is not None:
            oracle.reseed(clone, seed)
        gaps, _ = oracle.continue_gaps(clone, "go_to_goal", 25)
        return gaps, (clone.world.ped_x, clone.world.ped_y)

    same_a, same_b = future([7, 1]), future([7, 1])
    assert same_a == same_b  # one seed, one future
    other = future([7, 2])
    assert other[1] != same_a[1] and other[0] != same_a[0]
    assert future(None) != same_a  # re-seeding is not a no-op
    # already the first step differs: the streams' pre-drawn blocks went with the old seed
    replay, fresh = copy.deepcopy(env), copy.deepcopy(env)
    oracle.reseed(fresh, [7, 1])
    oracle.continue_gaps(replay, "go_to_goal", 1)
    oracle.continue_gaps(fresh, "go_to_goal", 1)
    assert replay.world.ped_heading != fresh.world.ped_heading
    # the heading noise alone makes the futures differ: the pedestrians part
    env0 = _env_at(5, heading_std=0.0)
    a = copy.deepcopy(env0)
    b = copy.deepcopy(env0)
    oracle.reseed(a, 1)
    oracle.reseed(b, 2)
    oracle.continue_gaps(a, "go_to_goal", 25)
    oracle.continue_gaps(b, "go_to_goal", 25)
    # without heading noise the pedestrian's path does not depend on the draws
    assert (a.world.ped_x, a.world.ped_y) == (b.world.ped_x, b.world.ped_y)


def test_noisy_oracle_is_uncertain_somewhere():
    r, s = oracle.oracle_rollout(Condition("crossing", 0.3, "go_to_goal"), SEEDS,
                                 continuations=8, stride=2)
    p = s["p_oracle"]
    assert ((p > 0.0) & (p < 1.0)).any()
    assert ((p == 0.0) | (p == 1.0)).any()


@pytest.mark.parametrize("policy", ["go_to_goal", "go_to_goal_slow"])
def test_without_noise_the_oracle_is_the_event(policy):
    cond = Condition("crossing", 0.0, policy)
    r, s = oracle.oracle_rollout(cond, SEEDS, continuations=3, stride=4, env_kwargs=NO_NOISE)
    p = s["p_oracle"]
    assert set(np.unique(p)) <= {0.0, 1.0}
    np.testing.assert_array_equal(p, r["event"][s["row"]].astype(float))


def test_debiased_brier_is_unbiased_for_the_bayes_brier():
    rng = np.random.default_rng(0)
    n, m = 200_000, 4
    p = rng.uniform(0.0, 1.0, n)
    y = rng.random(n) < p
    p_hat = rng.binomial(m, p) / m
    raw = np.mean((p_hat - y) ** 2)
    fixed = np.mean(oracle.debiased_brier(p_hat, y, np.full(n, m)))
    bayes = np.mean(p * (1.0 - p))  # 1/6 for a uniform p
    assert raw > bayes + 0.03  # the M-draw noise inflates the naive score
    assert abs(fixed - bayes) < 0.004


def test_index_bootstrap_brackets_a_ratio():
    rng = np.random.default_rng(1)
    groups = np.repeat(np.arange(60), 20)
    a, b = rng.random(groups.size), rng.random(groups.size) + 1.0
    lo, hi = oracle._index_bootstrap(lambda rows: a[rows].mean() / b[rows].mean(), groups)
    assert lo < a.mean() / b.mean() < hi


@pytest.mark.parametrize("kwargs, name", [
    (dict(episodes=0, continuations=4, stride=1), "episodes"),
    (dict(episodes=1, continuations=1, stride=1), "continuations"),
    (dict(episodes=1, continuations=4, stride=0), "stride"),
    (dict(episodes=1, continuations=4, stride=1, workers=0), "workers"),
])
def test_run_oracle_rejects_bad_counts(kwargs, name):
    with pytest.raises(ValueError, match=name):
        oracle.run_oracle(**kwargs, log=lambda *_: None)


@pytest.mark.parametrize("args, word", [
    (["--episodes", "0"], "--episodes"),
    (["--episodes", "-3"], "--episodes"),
    (["--continuations", "1"], "--continuations"),
    (["--stride", "0"], "--stride"),
    (["--workers", "0"], "--workers"),
    (["--episodes", "two"], "--episodes"),
])
def test_cli_bad_counts_exit_2(args, word, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        oracle.main([*args, "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert word in capsys.readouterr().err


def test_cli_unwritable_out_exits_2(capsys, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    with pytest.raises(SystemExit) as exc:
        oracle.main(["--episodes", "1", "--out", str(blocker / "sub")])
    assert exc.value.code == 2
    assert "--out" in capsys.readouterr().err
    assert not (tmp_path / "a_file" / "sub").exists()


def test_cli_small_run_writes_report(tmp_path, capsys):
    out = tmp_path / "o"
    assert oracle.main(["--episodes", "2", "--continuations", "2", "--stride", "8",
                        "--out", str(out), "--json"]) == 0
    text = (out / "oracle.md").read_text()
    assert "oracle (debiased)" in text and "ratio to mean-only" in text
    import json

    res = json.loads((out / "oracle.json").read_text())
    assert res["n_steps"] > 0 and res["config"]["continuations"] == 2
