"""Layer 2, the simulated world: a differential-drive robot and a pedestrian in pymunk.

Imports numpy and pymunk only (no gymnasium, no pygame). The environment builds a
:class:`World` from the five config dataclasses, calls :meth:`World.reset` with its
``np_random`` and :meth:`World.step` once per action. :mod:`hrnav_env.world.batch` steps N
such worlds with K pedestrians each (crowds: :func:`sample_crowd_layout` for the CrowdNav
layouts of :data:`CROWD_SCENARIOS`).
"""

from .config import (
    BEHAVIOURS,
    CROWD_SCENARIOS,
    MAPS,
    SCENARIOS,
    PedestrianConfig,
    RobotConfig,
    ScenarioConfig,
    SensorConfig,
    WorldConfig,
    check_compatible,
)
from .maps import FloorMap
from .scenarios import (
    PAPER_HUMAN,
    PAPER_ROBOT,
    ScenarioSpec,
    robot_arrival_time,
    sample_crowd_layout,
    sample_scenario,
)
from .world import World

__all__ = [
    "BEHAVIOURS",
    "CROWD_SCENARIOS",
    "MAPS",
    "PAPER_HUMAN",
    "PAPER_ROBOT",
    "SCENARIOS",
    "FloorMap",
    "PedestrianConfig",
    "RobotConfig",
    "ScenarioConfig",
    "ScenarioSpec",
    "SensorConfig",
    "World",
    "WorldConfig",
    "check_compatible",
    "robot_arrival_time",
    "sample_crowd_layout",
    "sample_scenario",
]
