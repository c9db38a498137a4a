"""Where each env's floor sits in the one shared pymunk space (tiling).

Env ``i`` occupies tile ``(i % TILE_COLUMNS, i // TILE_COLUMNS)`` of a fixed grid, the same
for every ``n_envs``, and its bodies and walls are its local (``World``) coordinates plus
the tile's integer *origin*. Two rules fix the grid:

* **Spacing.** Tiles are ``pitch`` metres apart with

      pitch = ceil(floor_size + 4 wall_radius + 2 expansion + TILE_GAP),
      expansion = 0.1 (2 r_max) + 0.1 v_max,

  ``r_max`` the larger body radius and ``v_max`` the faster body's top speed. A wall
  segment's bounding box reaches ``2 wall_radius`` past the floor outline, and Chipmunk's
  bounding-box tree pads a moving shape's box by 10 % of its size and by 0.1 s of its
  velocity; so on a walled map, where every body stays inside its floor, the padded
  boxes of two tiles are always ``TILE_GAP`` apart and the broadphase never pairs two
  envs. On the ``"none"`` map nothing keeps a body on its tile; the contact reader
  discards any pair of bodies from different envs (:mod:`.contacts`), so envs still do
  not interact.
* **One binade.** Every tile lies in ``[2**m, 2**(m + 1))`` in x and in y, and origins are
  integers. Doubles in one binade sit on one evenly spaced grid, and adding an integer
  (an even multiple of that spacing) moves a value along the grid without changing how it
  rounds; pymunk's arithmetic on bodies and walls is differences and sums of such values.
  So an episode runs bit for bit the same in every tile: env ``i``'s trajectory depends
  only on its seed, not on ``i`` or ``n_envs``. The price is the grid spacing,
  ``2**(m - 52)`` (4.5e-13 m on the default 14 m floor) instead of the ~1e-15 m a lone
  ``World`` near the origin has; trajectories agree with ``World``'s to rounding.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import PedestrianConfig, RobotConfig, WorldConfig

#: Tiles per row of the grid; the grid has as many rows, so it holds MAX_ENVS envs.
TILE_COLUMNS = 64
#: Largest number of envs in one space (the grid's size; fixes the binade for every N).
MAX_ENVS = TILE_COLUMNS * TILE_COLUMNS
#: Free space between the padded bounding boxes of neighbouring tiles (m).
TILE_GAP = 1.0


def tile_pitch(world: WorldConfig, robot: RobotConfig, pedestrian: PedestrianConfig) -> int:
    """Distance between neighbouring tile origins (m, an integer); see the module docstring."""
    r_max = max(robot.radius, pedestrian.radius)
    v_max = max(robot.max_wheel_speed, pedestrian.speed_range[1])
    expansion = 0.1 * (2.0 * r_max) + 0.1 * v_max
    return math.ceil(world.floor_size + 4.0 * world.wall_radius + 2.0 * expansion + TILE_GAP)


class TileLayout:
    """Integer origins of ``n_envs`` tiles (m), shape ``(n_envs, 2)``, and the grid facts.

    ``absolute = origin[i] + local``; ``local = absolute - origin[i]`` is exact for any
    point inside tile ``i`` (both are on the binade's grid).
    """

    def __init__(self, n_envs: int, world: WorldConfig, robot: RobotConfig,
                 pedestrian: PedestrianConfig):
        self.pitch = tile_pitch(world, robot, pedestrian)
        # one pitch of margin below the first tile and above the last one
        self.exponent = math.ceil(math.log2((TILE_COLUMNS + 2) * self.pitch))
        base = 2.0 ** self.exponent + self.pitch
        idx = np.arange(n_envs)
        col, row = idx % TILE_COLUMNS, idx // TILE_COLUMNS
        cx, cy = (float(c) for c in world.floor_center)
        centre_x = base + (col + 0.5) * self.pitch
        centre_y = base + (row + 0.5) * self.pitch
        self.origins = np.stack([np.round(centre_x - cx), np.round(centre_y - cy)], axis=1)
        self.spacing = 2.0 ** (self.exponent - 52)

    @property
    def n_envs(self) -> int:
        return len(self.origins)
