"""ORCA for the pedestrians: the collision-free velocities of Optimal Reciprocal Collision
Avoidance, from the RVO2 library (``pyrvo``, an optional dependency: ``pip install
'hrnav[orca]'``).

ORCA (J. van den Berg, S. J. Guy, M. Lin and D. Manocha, "Reciprocal n-body collision
avoidance", ISRR 2009) gives each agent the velocity nearest its preferred one that keeps
it clear of every neighbour for a time horizon ``tau``, assuming that each neighbour
takes half of the avoidance. It is CrowdNav's pedestrian policy; the defaults of
:class:`~hrnav_env.world.config.PedestrianConfig` (``orca_*``) are CrowdNav's.

:class:`OrcaCrowd` holds one RVO2 simulator per env, so pedestrians only ever see their
own env and the coordinates stay those of the env's own frame (RVO2 computes in single
precision, which a tiling of all envs in one plane would strain). Each env's simulator
has its ``K`` pedestrians as agents ``0 .. K-1`` and the robot as agent ``K``, and the
floor's outline as a bounding obstacle. The robot is seen moving at its commanded velocity
but is not steered by ORCA (its ORCA velocity is ignored); as in CrowdNav, the pedestrians
then take half of the avoidance the robot does not take, and the contact response does the
rest. The world asks once per control step (CrowdNav's pedestrians decide once per env
step) and holds the velocity over its physics steps. Every call sets all the agents'
positions, velocities and preferred velocities, so
a simulator holds no state between calls: the same inputs give the same velocities, and
an env's episode does not depend on the episodes before it.
"""

from __future__ import annotations

from collections.abc import Sequence

from .config import PedestrianConfig

#: The robot's speed bound in ORCA: its own ORCA velocity is never used.
_ROBOT_MAX_SPEED = 100.0


def import_pyrvo():
    """The ``pyrvo`` module; ImportError saying how to install it when it is missing."""
    try:
        import pyrvo
    except ImportError as exc:
        raise ImportError("pedestrian behaviour 'orca' needs the RVO2 library's Python "
                          "bindings: pip install 'hrnav[orca]' (or pip install pyrvo)") \
            from exc
    return pyrvo


class OrcaCrowd:
    """ORCA velocities for ``n_envs`` envs of ``n_peds`` pedestrians and one robot each.

    ``outline``: the free space's counter-clockwise outline (m; empty: no walls), which
    becomes each simulator's bounding obstacle. ``dt``: how long a velocity is walked
    before ORCA decides again (s; the control period), ORCA's time step (its rule for
    agents that already overlap resolves the overlap within it).
    """

    def __init__(self, n_envs: int, n_peds: int, pedestrian: PedestrianConfig,
                 robot_radius: float, dt: float, outline: Sequence[tuple[float, float]]):
        rvo = import_pyrvo()
        pc = pedestrian
        self.n_envs, self.n_peds = int(n_envs), int(n_peds)
        margin = float(pc.orca_safety)
        args = (float(pc.orca_neighbor_dist), self.n_peds, float(pc.orca_time_horizon),
                float(pc.orca_time_horizon_obst))
        bound = [tuple(p) for p in reversed(outline)]  # clockwise: agents stay inside
        self._sims = []
        for _ in range(self.n_envs):
            sim = rvo.RVOSimulator()
            sim.set_time_step(float(dt))
            for _ in range(self.n_peds):
                sim.add_agent((0.0, 0.0), *args, pc.radius + margin, 0.0, (0.0, 0.0))
            sim.add_agent((0.0, 0.0), *args, float(robot_radius) + margin,
                          _ROBOT_MAX_SPEED, (0.0, 0.0))
            if len(bound) >= 2:
                sim.add_obstacle(bound)
                sim.process_obstacles()
            self._sims.append(sim)
        cls = rvo.RVOSimulator
        self._calls = (cls.set_agent_position, cls.set_agent_velocity,
                       cls.set_agent_pref_velocity, cls.set_agent_max_speed, cls.do_step,
                       cls.get_agent_velocity)
        #: each agent's speed bound as last handed to RVO2 (set again only on a change)
        self._max_speed = [[None] * self.n_peds for _ in range(self.n_envs)]

    def velocities(self, x, y, vx, vy, pref_x, pref_y, max_speed, rx, ry, rvx, rvy
                   ) -> tuple[list[list[float]], list[list[float]]]:
        """One ORCA step of every env: the new velocities ``(vx, vy)`` of the pedestrians
        as nested lists ``[env][pedestrian]`` (m/s).

        Pedestrian arguments are nested sequences ``[env][pedestrian]``: positions in the
        env's frame, current velocities, preferred velocities and speed bounds (m, m/s);
        the robot's are sequences ``[env]``: position and the velocity it is commanded.
        """
        set_pos, set_vel, set_pref, set_max, step, get_vel = self._calls
        k = self.n_peds
        out_x: list[list[float]] = []
        out_y: list[list[float]] = []
        for e, sim in enumerate(self._sims):
            xe, ye, vxe, vye, pxe, pye, me = (x[e], y[e], vx[e], vy[e], pref_x[e], pref_y[e],
                                              max_speed[e])
            cached = self._max_speed[e]
            for j in range(k):
                set_pos(sim, j, (xe[j], ye[j]))
                set_vel(sim, j, (vxe[j], vye[j]))
                set_pref(sim, j, (pxe[j], pye[j]))
                if cached[j] != me[j]:
                    set_max(sim, j, me[j])
                    cached[j] = me[j]
            robot_v = (rvx[e], rvy[e])
            set_pos(sim, k, (rx[e], ry[e]))
            set_vel(sim, k, robot_v)
            set_pref(sim, k, robot_v)
            step(sim)
            row_x, row_y = [], []
            for j in range(k):
                v = get_vel(sim, j)
                row_x.append(v.x)
                row_y.append(v.y)
            out_x.append(row_x)
            out_y.append(row_y)
        return out_x, out_y
