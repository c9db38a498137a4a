"""Boundary hardening of HRCrossing-v0 (issue 12): config flags and ranges, physics step
length, actions, reset options, overrides, step order and wrapper arguments."""

import dataclasses
import math
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded

import hrnav_env  # noqa: F401 (registers HRCrossing-v0)
from hrnav_env.envs import HRCrossingConfig, HRCrossingEnv
from hrnav_env.safety import CostPenaltyReward, SafetyShield
from hrnav_env.world import World
from hrnav_env.world.config import (
    MAX_STEP_FRACTION,
    PedestrianConfig,
    RobotConfig,
    ScenarioConfig,
    WorldConfig,
)

EXTREMES = [1e200, 1e-308, 10**400, -1e200, math.nan, math.inf, -math.inf]
# RiskConfig (hrnav_env/safety/risk.py) gets its ranges separately; its fields join these
# sweeps once it has them
SKIP_SECTIONS: set = set()
# a dry-run draw checks that the scenario fits the floor: a ValueError, but one that names
# the section rather than the field (e.g. a robot too slow for any conflict timing)
FIT_MESSAGE = "does not fit"


def _fields(kind):
    """``(override key, field name, default)`` of every field of every section (and the
    top level) whose default is of ``kind``: "flag", "number" or "pair"."""
    base = HRCrossingConfig()
    out = []
    for f in dataclasses.fields(HRCrossingConfig):
        value = getattr(base, f.name)
        if dataclasses.is_dataclass(value):
            if f.name in SKIP_SECTIONS:
                continue
            items = [(f"{f.name}.{g.name}", g.name, getattr(value, g.name))
                     for g in dataclasses.fields(value)]
        else:
            items = [(f.name, f.name, value)]
        for key, name, default in items:
            if isinstance(default, bool):
                k = "flag"
            elif isinstance(default, (int, float)):
                k = "number"
            elif isinstance(default, tuple):
                k = "pair"
            else:
                continue
            if k == kind:
                out.append((key, name, default))
    return out


def _runs(env, steps=5, seeds=(0,)):
    """Reset and step ``env`` with warnings as errors; observations in the space."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for seed in seeds:
            obs, _ = env.reset(seed=seed)
            assert env.observation_space.contains(obs)
            for _ in range(steps):
                obs, r, term, _, info = env.step(np.array([0.5, 0.1], dtype=np.float32))
                assert env.observation_space.contains(obs)
                assert math.isfinite(r) and 0.0 <= info["cost"] <= 1.0
                if term:
                    break


def _accepted_or_named(key, name, value, steps=5, cross_field=False):
    """Either a ValueError naming ``name`` (or the scenario fit check; with ``cross_field``
    any ValueError, e.g. one naming the other field of a cross-field rule), or a working
    env."""
    try:
        env = HRCrossingEnv(**{key: value})
    except ValueError as exc:
        assert cross_field or name in str(exc) or FIT_MESSAGE in str(exc), (key, value,
                                                                            str(exc))
        return False
    _runs(env, steps)
    return True


# ------------------------------------------------------------------------- defect 1: flags


def test_there_are_flags_to_check():
    assert {k for k, _, _ in _fields("flag")} >= {"observation.observe_crossing",
                                                  "observation.crossing_covariance"}


@pytest.mark.parametrize("key, name, default", _fields("flag"))
def test_every_flag_field_accepts_only_bools(key, name, default):
    for bad in ("false", "true", "maybe", None, math.nan, {}, [1, 2], 0, 1, 1.0, "", ()):
        with pytest.raises(ValueError, match=re.escape(name)):
            HRCrossingEnv(**{key: bad})
    for good in (True, False, np.bool_(True), np.bool_(False)):
        cfg = HRCrossingConfig.from_kwargs(**{key: good})
        section, field = key.split(".")
        stored = getattr(getattr(cfg, section), field)
        assert type(stored) is bool and stored == bool(good)


def test_observation_size_follows_the_flags():
    full = HRCrossingEnv().observation_space.shape[0]
    naive = HRCrossingEnv(observe_crossing=np.bool_(False)).observation_space.shape[0]
    mean_only = HRCrossingEnv(crossing_covariance=False).observation_space.shape[0]
    assert naive < mean_only < full


# ---------------------------------------------------------------- defect 6: numeric ranges


def test_there_are_numbers_to_check():
    keys = {k for k, _, _ in _fields("number")} | {k for k, _, _ in _fields("pair")}
    for key in ("world.dt", "robot.odom_heading_std", "sensor.heading_std",
                "pedestrian.goal_tolerance", "pedestrian.speed_range",
                "estimator.tracker_heading_rate_std", "estimator.tracker_speed_rate_std",
                "observation.distance_scale", "reward.time", "scenario.max_attempts",
                "discomfort_distance"):
        assert key in keys


@pytest.mark.parametrize("key, name, default", _fields("number"))
def test_every_numeric_field_rejects_extremes_by_name_or_works(key, name, default):
    for value in [*EXTREMES, True, "1", None, 1 + 0j]:
        _accepted_or_named(key, name, value)
    # non-finite values and non-numbers are never accepted
    for value in (math.nan, math.inf, -math.inf, 10**400, True, "1", None, 1 + 0j):
        with pytest.raises(ValueError, match=re.escape(name)):
            HRCrossingEnv(**{key: value})


@pytest.mark.parametrize("key, name, default", _fields("pair"))
def test_every_pair_entry_rejects_extremes_by_name_or_works(key, name, default):
    for i in range(len(default)):
        for value in [*EXTREMES, True, "1", None]:
            pair = list(default)
            pair[i] = value
            _accepted_or_named(key, name, tuple(pair))


_RANGE = re.compile(r"must be (?:a finite real number|an integer) in ([\[(])([^,]+), "
                    r"([^\])]+)([\])])")


@pytest.mark.parametrize("key, name, default",
                         _fields("number") + [(k, n, d) for k, n, d in _fields("pair")])
def test_the_ends_of_every_documented_range_work(key, name, default):
    """Every range the error message states is a real range: its ends give a working env
    or a cross-field ValueError (such as ``max_v <= max_wheel_speed``), never a crash."""
    positions = [None] if not isinstance(default, tuple) else list(range(len(default)))
    for i in positions:
        def put(x, i=i):
            if i is None:
                return x
            pair = list(default)
            pair[i] = x
            return tuple(pair)

        with pytest.raises(ValueError) as exc:
            HRCrossingEnv(**{key: put(1e300)})
        m = _RANGE.search(str(exc.value))
        assert m, str(exc.value)  # every message states the range
        left, lo, hi, right = m[1], float(m[2]), float(m[3]), m[4]
        ends = [lo if left == "[" else lo + 1e-9 * max(1.0, abs(lo)),
                hi if right == "]" else hi - 1e-9 * max(1.0, abs(hi))]
        integer = isinstance(default, int) and not isinstance(default, bool)
        for x in ends:
            x = round(x) if integer else x
            if key == "scenario.max_attempts" and x == 1:
                continue  # a single attempt may give up on a draw: a documented RuntimeError
            _accepted_or_named(key, name, put(x), steps=30, cross_field=True)


# ------------------------------------------------------------ defect 4: physics step length


def _dt_limit(rc, pc, wc):
    cases = [(rc.max_wheel_speed + pc.speed_range[1], rc.radius + pc.radius),
             (rc.max_wheel_speed, rc.radius + wc.wall_radius),
             (pc.speed_range[1], pc.radius + wc.wall_radius)]
    return min(MAX_STEP_FRACTION * d / v for v, d in cases)


def test_a_physics_step_too_long_for_the_contacts_is_rejected():
    # the reproducer: the robot left the walled floor with dt = 0.5 s
    for kwargs in ({"world": WorldConfig(dt=0.5, substeps=1),
                    "scenario": ScenarioConfig(name="random")},
                   {"world": WorldConfig(dt=0.2, substeps=1, map="none")},
                   {"world": WorldConfig(dt=0.04), "robot": RobotConfig(radius=0.01)}):
        with pytest.raises(ValueError, match=r"WorldConfig\.dt"):
            World(**kwargs)
    with pytest.raises(ValueError, match=r"world.*dt|WorldConfig\.dt"):
        HRCrossingEnv(**{"world.dt": 0.5, "world.substeps": 1, "scenario": "random"})
    # the limit is the one documented: just below it is accepted
    dt = _dt_limit(RobotConfig(), PedestrianConfig(), WorldConfig())
    World(WorldConfig(dt=dt * (1 - 1e-9), substeps=1))
    with pytest.raises(ValueError, match=r"WorldConfig\.dt"):
        World(WorldConfig(dt=dt * (1 + 1e-6), substeps=1))


@pytest.mark.parametrize("map_name", ["open", "corridor"])
@pytest.mark.parametrize("speed_range", [(1.0, 1.5), (0.05, 0.1)])
def test_at_the_largest_allowed_dt_bodies_stay_on_the_floor(map_name, speed_range):
    """Soak at the largest dt the check allows (robot-pedestrian or robot-wall bound),
    driving at full speed into walls and at the pedestrian: no body centre ever leaves
    the free floor, and no overlap exceeds one physics step of closing motion."""
    rc, pc = RobotConfig(), PedestrianConfig(speed_range=speed_range,
                                             behaviour="social_force")
    wc = WorldConfig(dt=1.0, map=map_name)  # only to read wall_radius
    dt = _dt_limit(rc, pc, wc) * (1 - 1e-9)
    rng = np.random.default_rng(1)
    for scenario in ("random", "head_on"):
        w = World(WorldConfig(dt=dt, substeps=1, map=map_name), robot=rc, pedestrian=pc,
                  scenario=ScenarioConfig(name=scenario))
        w.reset(rng)
        for i in range(3000):
            if i % 500 == 499:
                w.reset(rng)
            if i % 2:
                w.step_wheels(*rng.choice([-rc.max_wheel_speed, rc.max_wheel_speed], 2))
            else:
                w.step(rc.max_v, 0.02)  # the action [1, 0.02], nearly straight
            assert w.floor.is_free(w.robot_x, w.robot_y, 0.0), (scenario, i)
            assert w.floor.is_free(w.ped_x, w.ped_y, 0.0), (scenario, i)
            if map_name == "open":  # a wall is entered by at most one step of motion
                assert w.floor.is_free(w.robot_x, w.robot_y,
                                       rc.radius - rc.max_wheel_speed * dt - 1e-9)
            assert w.separation >= -(rc.max_wheel_speed + speed_range[1]) * dt - 1e-9


# ------------------------------------------------------------------------ defect 7: actions

BAD_ACTIONS = [
    np.array([1 + 1j, 0]), np.array(["0.5", "0.1"]), np.array([None, None]),
    np.array([True, False]), [True, False], ["0.5", "0.1"], [10**400, 0], [0.5, None],
    np.zeros(3), np.zeros((2, 1)), np.zeros((1, 2)), np.zeros(()), np.float32(0.5), 0.5,
    {"v": 1.0, "w": 0.0}, "0.5 0.1", None, [[0.5], 0.1], [],
]


def _bad_action_ids():
    return [f"{type(a).__name__}-{i}" for i, a in enumerate(BAD_ACTIONS)]


@pytest.mark.parametrize("action", BAD_ACTIONS, ids=_bad_action_ids())
def test_bad_actions_raise_value_error_naming_the_action(action):
    env = HRCrossingEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)
    shielded = SafetyShield(HRCrossingEnv())
    shielded.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        shielded.step(action)


@pytest.mark.parametrize("action", [np.array([np.nan, 0.0]), [0.0, math.inf],
                                    np.array([-np.inf, 0.0], dtype=np.float32)])
def test_non_finite_actions_raise(action):
    env = HRCrossingEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action.*finite"):
        env.step(action)
    shielded = SafetyShield(HRCrossingEnv())
    shielded.reset(seed=0)
    with pytest.raises(ValueError, match=r"action.*finite"):
        shielded.step(action)


def test_good_action_forms_are_equivalent_and_out_of_range_is_clipped():
    forms = [np.array([0.5, -0.25], dtype=np.float32), np.array([0.5, -0.25]),
             [0.5, -0.25], (0.5, -0.25), np.array([0.5, -0.25], dtype=np.float16),
             np.array([0.5, -0.25], dtype=np.longdouble), [np.float64(0.5), -0.25]]
    runs = []
    for a in forms:
        env = HRCrossingEnv()
        env.reset(seed=4)
        runs.append([env.step(a)[0] for _ in range(5)])
    for r in runs[1:]:
        for x, y in zip(runs[0], r, strict=True):
            np.testing.assert_array_equal(x, y)
    # integers are real numbers; beyond [-1, 1] they clip like floats do
    a, b = HRCrossingEnv(), HRCrossingEnv()
    a.reset(seed=2)
    b.reset(seed=2)
    for _ in range(5):
        np.testing.assert_array_equal(a.step([3, -7])[0], b.step(np.array([1.0, -1.0]))[0])


# ---------------------------------------------------- defects 10 a-c and 11: API misuse


@pytest.mark.parametrize("options", [5, "not a dict", ["scenario"], 0.0, ("scenario",)])
def test_reset_options_must_be_a_dict(options):
    env = HRCrossingEnv()
    with pytest.raises(ValueError, match=r"options must be a dict") as exc:
        env.reset(seed=0, options=options)
    assert "'n'" not in str(exc.value)  # no single characters listed as options


def test_reset_options_none_empty_and_known_work():
    env = HRCrossingEnv()
    env.reset(seed=0, options=None)
    env.reset(seed=0, options={})
    _, info = env.reset(seed=0, options={"scenario": "paper"})
    assert info["scenario"].name == "paper"
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(seed=0, options={"scenario": "paper", 3: 1, "x": 2})


@pytest.mark.parametrize("overrides", ["x", 5, ["a", "b"], [("observe_crossing", False)]])
def test_overrides_must_be_a_dict(overrides):
    with pytest.raises(ValueError, match="overrides must be a dict"):
        gym.make("HRCrossing-v0", overrides=overrides)


def test_override_keys_and_section_values_are_checked():
    with pytest.raises(ValueError, match="keys must be strings"):
        gym.make("HRCrossing-v0", overrides={1: 2})
    with pytest.raises(ValueError, match="pedestrian must be a PedestrianConfig"):
        gym.make("HRCrossing-v0", overrides={"pedestrian": 5, "pedestrian.radius": 0.3})
    env = gym.make("HRCrossing-v0", overrides={"observe_crossing": False})
    assert env.observation_space.shape == (9,)


def test_stepping_the_raw_class_before_reset_says_so():
    env = HRCrossingEnv()
    with pytest.raises(ResetNeeded, match=r"reset\(\)"):
        env.step(np.zeros(2, dtype=np.float32))
    env.reset(seed=0)
    env.step(np.zeros(2, dtype=np.float32))


# ---------------------------------------------------------- defect 13: wrapper arguments


@pytest.mark.parametrize("threshold", [True, False, "0.2", None, math.nan, 0.0, 1.5, 10**400,
                                       np.bool_(True), [0.2]])
def test_shield_threshold_must_be_a_real_number_in_range(threshold):
    with pytest.raises(ValueError, match="threshold"):
        SafetyShield(HRCrossingEnv(), threshold=threshold)
    shield = SafetyShield(HRCrossingEnv())
    with pytest.raises(ValueError, match="threshold"):
        shield.threshold = threshold


@pytest.mark.parametrize("n_speeds", [True, 5.0, "5", None, 1, np.float64(5), 10**5])
def test_shield_n_speeds_must_be_an_integer_in_range(n_speeds):
    with pytest.raises(ValueError, match="n_speeds"):
        SafetyShield(HRCrossingEnv(), n_speeds=n_speeds)


@pytest.mark.parametrize("lam", [True, "1", None, -1.0, math.inf, math.nan, 10**400, [1.0]])
def test_cost_penalty_lam_must_be_a_real_number_in_range(lam):
    with pytest.raises(ValueError, match="lam"):
        CostPenaltyReward(HRCrossingEnv(), lam=lam)
    wrapped = CostPenaltyReward(HRCrossingEnv())
    with pytest.raises(ValueError, match="lam"):
        wrapped.lam = lam


def test_wrappers_accept_numpy_scalars():
    shield = SafetyShield(HRCrossingEnv(), threshold=np.float32(0.25), n_speeds=np.int64(5))
    assert type(shield.threshold) is float and shield.threshold == pytest.approx(0.25)
    shield.reset(seed=0)
    shield.step(np.array([1.0, 0.0], dtype=np.float32))
    pen = CostPenaltyReward(HRCrossingEnv(), lam=np.float64(2.0))
    pen.lam = np.int64(3)
    assert pen.lam == 3.0 and type(pen.lam) is float


@pytest.mark.parametrize("uncertainty, params, field", [
    ("sigma_point", {"alpha": 1e-9}, "alpha"),
    ("fuzzy_sigma_point", {"alpha": 1e-9}, "alpha"),
    ("fuzzy_sigma_point", {"beta": -1e6}, "beta"),
    ("fuzzy_linearization", {"sector_deg": 7}, "sector_deg"),
    ("fuzzy_linearization", {"membership": ["gaussian"]}, "membership"),
    ("linearization", {"parallel_tol": 1e-20}, "parallel_tol"),
    ("monte_carlo", {"n_samples": 10**9}, "n_samples"),
    ("monte_carlo", {"robust": "no"}, "robust"),
])
def test_method_params_are_checked_when_the_env_is_built(uncertainty, params, field):
    # before: the fuzzy and Monte-Carlo parameters failed only on the first step
    with pytest.raises(ValueError, match=rf"estimator\.method_params.*{field}"):
        gym.make("HRCrossing-v0", uncertainty=uncertainty, method_params=params)
