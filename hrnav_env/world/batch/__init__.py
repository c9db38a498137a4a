"""The batched world: N envs x K pedestrians in one pymunk space (issue 10, layer 2).

Split by role:

* :mod:`.world` - :class:`BatchWorld`, the stepping loop and the bulk pymunk I/O;
* :mod:`.state` - the named state arrays (robots ``(N,)``, pedestrians ``(N, K)``);
* :mod:`.robots` - differential-drive kinematics;
* :mod:`.pedestrians` - pluggable pedestrian models (:class:`PedestrianModel`), with the
  pedestrian-pedestrian social force (:class:`CrowdWalker`);
* :mod:`.contacts` - World's contact response from bulk arbiter reads;
* :mod:`.layout` - tiling of the envs in the shared space (spacing and binade rules);
* :mod:`.streams` - per-env random streams (layout matching ``World``'s);
* :mod:`.crowd` - K-pedestrian episodes: the CrowdNav layouts, or the existing scenario
  sampler's pedestrian repeated around one robot.

Imports numpy and pymunk only, like the rest of :mod:`hrnav_env.world`.
"""

from .crowd import sample_crowd
from .layout import MAX_ENVS, TileLayout, tile_pitch
from .pedestrians import (
    CrowdWalker,
    ORCAWalker,
    OUWalker,
    PedestrianModel,
    RobotAvoidingWalker,
    RobotView,
    crowd_push,
    make_model,
)
from .state import PedestrianState, RobotState
from .world import MAX_PEDS, BatchWorld, reset_seeds

__all__ = [
    "MAX_ENVS",
    "MAX_PEDS",
    "BatchWorld",
    "CrowdWalker",
    "ORCAWalker",
    "OUWalker",
    "PedestrianModel",
    "PedestrianState",
    "RobotAvoidingWalker",
    "RobotState",
    "RobotView",
    "TileLayout",
    "crowd_push",
    "make_model",
    "reset_seeds",
    "sample_crowd",
    "tile_pitch",
]
