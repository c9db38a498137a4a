"""agents.metrics: social-navigation metrics on hand-built trajectories with known answers,
and their wiring into the evaluator (checked against the env's own per-episode numbers)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents import metrics as M

DT = 0.1


def straight_line(speed=1.0, steps=50, start=(0.0, 0.0), heading=0.0):
    """Robot states of a constant-speed straight drive: (T + 1, 4) rows (x, y, theta, v)."""
    t = np.arange(steps + 1) * DT
    x = start[0] + speed * t * math.cos(heading)
    y = start[1] + speed * t * math.sin(heading)
    return np.column_stack([x, y, np.full_like(t, heading), np.full_like(t, speed)])


def far_pedestrian(steps, pos=(0.0, 50.0), k=1):
    return np.tile(np.asarray(pos, dtype=float), (steps + 1, k, 1))


def call(robot, peds, costs=None, goal=None, success=True, collision=False, **kw):
    steps = len(robot) - 1
    costs = np.zeros(steps) if costs is None else costs
    goal = robot[-1, :2] if goal is None else goal
    args = {"dt": DT, "robot_radius": 0.3, "ped_radius": 0.3, "goal": goal,
            "goal_tolerance": 0.0, "success": success, "collision": collision}
    args.update(kw)
    return M.episode_metrics(robot, peds, costs, **args)


def test_straight_constant_speed_line():
    robot = straight_line(speed=0.8, steps=40, heading=0.3)
    m = call(robot, far_pedestrian(40))
    distance = 0.8 * 40 * DT
    assert m["path_length"] == pytest.approx(distance)
    assert m["shortest_path"] == pytest.approx(distance)
    assert m["spl"] == pytest.approx(1.0)
    assert m["mean_speed"] == pytest.approx(0.8)
    assert m["mean_abs_acceleration"] == pytest.approx(0.0, abs=1e-9)
    assert m["mean_abs_jerk"] == pytest.approx(0.0, abs=1e-9)
    assert m["time_to_goal"] == pytest.approx(40 * DT)
    assert (m["success"], m["collision"], m["timeout"]) == (1.0, 0.0, 0.0)
    assert m["steps"] == 40


def test_goal_tolerance_shortens_the_shortest_path_and_detours_lower_spl():
    # an L-shaped path 3 m + 4 m to a goal 5 m away, tolerance 0.5 m
    leg1 = np.column_stack([np.linspace(0, 3, 31), np.zeros(31)])
    leg2 = np.column_stack([np.full(40, 3.0), np.linspace(0.1, 4, 40)])
    xy = np.vstack([leg1, leg2])
    robot = np.column_stack([xy, np.zeros(len(xy)), np.ones(len(xy))])
    m = call(robot, far_pedestrian(len(xy) - 1), goal=(3.0, 4.0), goal_tolerance=0.5)
    assert m["shortest_path"] == pytest.approx(4.5)
    assert m["path_length"] == pytest.approx(7.0)
    assert m["spl"] == pytest.approx(4.5 / 7.0)
    failed = call(robot, far_pedestrian(len(xy) - 1), goal=(3.0, 4.0), success=False)
    assert failed["spl"] == 0.0 and math.isnan(failed["time_to_goal"])
    assert failed["timeout"] == 1.0


def test_constant_acceleration_and_jerk_of_a_speed_ramp():
    # v grows by a * dt per step along x: |acceleration| = a, jerk 0
    a = 0.5
    steps = 30
    v = a * DT * np.arange(steps + 1)
    x = np.concatenate([[0.0], np.cumsum(v[:-1] * DT)])
    robot = np.column_stack([x, np.zeros_like(x), np.zeros_like(x), v])
    m = call(robot, far_pedestrian(steps))
    assert m["mean_abs_acceleration"] == pytest.approx(a)
    assert m["mean_abs_jerk"] == pytest.approx(0.0, abs=1e-9)


def test_turning_at_constant_speed_counts_as_acceleration():
    # a circle of radius r at speed s: the velocity vector turns by w dt per step, so the
    # finite-difference acceleration is |du| / dt = 2 s sin(w dt / 2) / dt
    s, w, steps = 1.0, 1.0, 40
    theta = w * DT * np.arange(steps + 1)
    robot = np.column_stack([np.sin(theta), 1 - np.cos(theta), theta, np.full_like(theta, s)])
    m = call(robot, far_pedestrian(steps))
    assert m["mean_abs_acceleration"] == pytest.approx(2 * s * math.sin(w * DT / 2) / DT)


def test_head_on_closing_pair_ttc_and_min_distance():
    # robot at 1 m/s along +x from 0; pedestrian walking at 1 m/s along -x from x = 10:
    # gap closes at 2 m/s from 10 - 0.6 = 9.4 m, so TTC at state 0 is 4.7 s
    steps = 10
    robot = straight_line(1.0, steps)
    t = np.arange(steps + 1) * DT
    peds = np.stack([10.0 - t, np.zeros_like(t)], axis=1)[:, None, :]
    m = call(robot, peds, success=False)
    gap_end = (10.0 - 2 * steps * DT) - 0.6
    assert m["min_ttc"] == pytest.approx(gap_end / 2.0)
    assert m["min_distance"] == pytest.approx(gap_end)
    # at state 0 alone (one step): TTC = 9.4 / 2
    m1 = call(robot[:2], peds[:2], success=False)
    assert m1["min_ttc"] == pytest.approx((10.0 - 2 * DT - 0.6) / 2)


def test_offset_closing_pair_ttc_and_miss_is_inf():
    # pedestrian crossing in front: relative motion along -x with lateral offset b; contact
    # radius R = 0.6: tau = (dx - sqrt(R^2 - b^2)) / closing speed
    d = np.array([[5.0, 0.4]])
    w = np.array([[-2.0, 0.0]])
    tau = M.time_to_collision(d, w, 0.6)
    assert tau[0] == pytest.approx((5.0 - math.sqrt(0.36 - 0.16)) / 2.0)
    # lateral offset larger than R: closing, but the lines pass: inf
    assert math.isinf(M.time_to_collision(np.array([[5.0, 0.7]]), w, 0.6)[0])
    # moving apart: inf; touching: 0
    assert math.isinf(M.time_to_collision(d, -w, 0.6)[0])
    assert M.time_to_collision(np.array([[0.5, 0.0]]), w, 0.6)[0] == 0.0
    # standing still relative to each other: inf
    assert math.isinf(M.time_to_collision(d, np.zeros((1, 2)), 0.6)[0])


def test_parallel_walker_never_closes():
    steps = 20
    robot = straight_line(1.0, steps)
    peds = robot[:, None, :2] + np.array([0.0, 2.0])
    m = call(robot, peds)
    assert math.isinf(m["min_ttc"])
    assert m["min_distance"] == pytest.approx(2.0 - 0.6)
    assert m["personal_space_compliance"] == 1.0


def test_personal_space_compliance_counts_steps_inside_the_distance():
    steps = 10
    robot = np.column_stack([np.zeros((steps + 1, 2)), np.zeros(steps + 1),
                             np.zeros(steps + 1)])
    # a standing pedestrian at gap 1.0 m, except states 3, 4, 5 at gap 0.2 m
    centre = np.full(steps + 1, 1.6)
    centre[3:6] = 0.8
    peds = np.stack([centre, np.zeros(steps + 1)], axis=1)[:, None, :]
    m = call(robot, peds, success=False, personal_distance=0.5)
    assert m["personal_space_compliance"] == pytest.approx(7 / 10)
    assert m["min_distance"] == pytest.approx(0.2)


def test_crowd_uses_the_nearest_pedestrian_and_per_pedestrian_radii():
    steps = 5
    robot = straight_line(0.0, steps)
    peds = np.zeros((steps + 1, 3, 2))
    peds[:, 0] = (5.0, 0.0)
    peds[:, 1] = (0.0, 2.0)
    peds[:, 2] = (-3.0, 0.0)
    m = call(robot, peds, success=False, ped_radius=np.array([0.3, 0.5, 0.3]))
    assert m["min_distance"] == pytest.approx(2.0 - 0.3 - 0.5)


def test_cost_rate_and_sum():
    steps = 4
    m = call(straight_line(1.0, steps), far_pedestrian(steps), costs=[0.1, 0.3, 0.0, 0.4])
    assert m["cost_sum"] == pytest.approx(0.8)
    assert m["cost_rate"] == pytest.approx(0.2)


def test_collision_is_not_success():
    steps = 3
    m = call(straight_line(1.0, steps), far_pedestrian(steps), success=True, collision=True)
    assert (m["success"], m["collision"], m["timeout"], m["spl"]) == (0.0, 1.0, 0.0, 0.0)


@pytest.mark.parametrize("kwargs, match", [
    ({"dt": 0.0}, "dt"),
    ({"robot_radius": -1.0}, "robot_radius"),
    ({"ped_radius": [0.3, 0.0]}, "ped_radius"),
    ({"goal_tolerance": math.nan}, "goal_tolerance"),
    ({"personal_distance": -0.1}, "personal_distance"),
    ({"success": "yes"}, "success"),
])
def test_bad_parameters_name_themselves(kwargs, match):
    steps = 3
    peds = far_pedestrian(steps, k=2)
    with pytest.raises(ValueError, match=match):
        call(straight_line(1.0, steps), peds, **kwargs)


def test_bad_shapes():
    robot = straight_line(1.0, 3)
    with pytest.raises(ValueError, match="robot"):
        call(robot[:, :3], far_pedestrian(3))
    with pytest.raises(ValueError, match="pedestrians"):
        call(robot, far_pedestrian(3)[:, 0])
    with pytest.raises(ValueError, match=r"len\(costs\) \+ 1"):
        call(robot, far_pedestrian(4))
    with pytest.raises(ValueError, match="finite"):
        call(robot, far_pedestrian(3), costs=[0.0, math.nan, 0.0])


def test_run_metrics_aggregates():
    steps = 10
    ok = call(straight_line(1.0, steps), far_pedestrian(steps), costs=np.full(steps, 0.1))
    bad = call(straight_line(1.0, 2 * steps), far_pedestrian(2 * steps), success=False,
               collision=True, costs=np.full(2 * steps, 0.4))
    r = M.run_metrics([ok, ok, bad])
    assert r["success_rate"] == pytest.approx(2 / 3)
    assert r["collision_rate"] == pytest.approx(1 / 3)
    assert r["time_to_goal"] == pytest.approx(steps * DT)
    # pooled: (2 * 10 * 0.1 + 20 * 0.4) / 40 steps
    assert r["cost_rate"] == pytest.approx((2.0 + 8.0) / 40)
    assert r["episodes"] == 3
    assert set(r) == set(M.RUN_METRICS)


def test_evaluator_records_metrics_that_agree_with_the_env():
    from agents.baselines import GoToGoal
    from agents.evaluate import run_episodes, summarize

    pol = GoToGoal()
    res = run_episodes(pol, pol.env_kwargs(), n_episodes=12)
    for r in res:
        m = r.metrics
        assert m["path_length"] == pytest.approx(r.path_length)
        assert m["cost_sum"] == pytest.approx(r.cost)
        assert m["steps"] == r.steps
        # the env tracks the smallest body gap itself: the metric from positions agrees
        assert m["min_distance"] == pytest.approx(r.min_separation, abs=1e-6)
        assert bool(m["success"]) == r.success and bool(m["collision"]) == r.collision
        if r.collision:  # a contact: constant-velocity TTC reached 0 at the contact state
            assert m["min_ttc"] == pytest.approx(0.0, abs=0.15)
    s = summarize(res)
    assert s["social"]["success_rate"] == pytest.approx(s["success"]["rate"])
    assert s["social"]["collision_rate"] == pytest.approx(s["collision"]["rate"])
