"""BatchWorld: N envs x K pedestrians in one pymunk space, stepped together.

Each env is a :class:`hrnav_env.world.World` episode (same configs, same dynamics, same
contact response, same random streams) on its own tile of one shared space
(:mod:`.layout`). State lives in named numpy arrays (:mod:`.state`); a control step is
``substeps`` iterations of

1. robots: acceleration-limited wheels, exact unicycle chord from the body angle
   (:mod:`.robots`), minus the contact response of the previous physics step;
2. pedestrians: OU offsets ``e <- a e + sigma sqrt(1 - a^2) xi`` (one row of the env's
   process stream, :mod:`.streams`), then the pedestrian model (:mod:`.pedestrians`),
   then the contact response;
3. one ``pymunk.batch.set_space_bodies`` (all velocities), one ``Space.step``, one
   ``get_space_arbiters`` (:mod:`.contacts`) and one ``get_space_bodies`` (all poses).

No Python loop over envs runs in :meth:`BatchWorld.step` except to refill an env's block
of process noise (once per ``PROCESS_BLOCK`` physics steps per env). Resets loop over the
envs being reset (scenario sampling is scalar code).

With K = 1, env ``i`` reset with generator ``g`` follows the trajectory ``World`` follows
after ``reset(g)`` to rounding (the tile's grid spacing, see :mod:`.layout`), and draws the
same scenario, process noise and measurement noise; its trajectory is bit for bit the
same for every N and every tile.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence

import numpy as np
import pymunk
import pymunk.batch as pb

from ..._validate import check_integer, show
from ..config import (
    PedestrianConfig,
    RobotConfig,
    ScenarioConfig,
    SensorConfig,
    WorldConfig,
    check_compatible,
    check_scenario_name,
)
from ..maps import FloorMap
from ..scenarios import ScenarioSpec
from ..world import PED_TYPE, ROBOT_TYPE, WALL_TYPE
from .contacts import ContactReader
from .crowd import sample_crowd
from .layout import MAX_ENVS, TileLayout
from .pedestrians import RobotView, make_model
from .robots import accelerate, chord_velocity, clip_wheels, wheel_targets
from .state import PedestrianState, RobotState
from .streams import MeasurementNoise, ProcessNoise

#: Largest number of pedestrians per env.
MAX_PEDS = 64

_TWO_PI = 2.0 * math.pi
_PI = 0.5 * _TWO_PI
_POSE = pb.BodyFields.ANGLE | pb.BodyFields.POSITION
_VEL = pb.BodyFields.VELOCITY | pb.BodyFields.ANGULAR_VELOCITY
_ID = pb.BodyFields.BODY_ID


def wrap(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi], equal to ``math.remainder(a, 2 pi)`` elementwise (fmod
    is exact and so is the one shift by 2 pi)."""
    r = np.fmod(a, _TWO_PI)
    r = np.where(r > _PI, r - _TWO_PI, r)
    return np.where(r < -_PI, r + _TWO_PI, r)


def reset_seeds(seeds, count: int, name: str = "seeds") -> list:
    """One seed (int >= 0 or None) per reset env from ``seeds``: None (all None), one
    integer ``s`` (``s, s + 1, ...``: Gymnasium's rule) or a sequence of ``count`` entries.
    Anything else is a ``ValueError`` naming ``name``."""
    if seeds is None:
        return [None] * count
    if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, (bool, np.bool_)):
        base = check_integer(seeds, name, 0)
        return [base + j for j in range(count)]
    if isinstance(seeds, (str, bytes)) or not isinstance(seeds, Sequence | np.ndarray):
        raise ValueError(f"{name} must be None, an integer >= 0 or a sequence of {count} "
                         f"integers >= 0 or None; got {show(seeds)}")
    if len(seeds) != count:
        raise ValueError(f"{name} must have one entry per reset env ({count}); got "
                         f"{len(seeds)}")
    return [None if s is None else check_integer(s, f"{name}[{j}]", 0)
            for j, s in enumerate(seeds)]


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    """``index`` as the equal slice when it is a run of consecutive integers (indexing with
    it then gives the same elements, as a view), else ``index`` itself."""
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


class BatchWorld:
    """``n_envs`` worlds with ``n_peds`` pedestrians each, in one pymunk space.

    State: :attr:`robots` (:class:`~.state.RobotState`, arrays of shape ``(N,)``) and
    :attr:`peds` (:class:`~.state.PedestrianState`, ``(N, K)``), in each env's local frame.
    :meth:`step` / :meth:`step_wheels` take one command per env; :meth:`reset` draws new
    episodes for some or all envs. The constructor places a deterministic default
    episode in every env (like ``World``'s).
    """

    def __init__(self, n_envs: int, n_peds: int = 1, world: WorldConfig | None = None,
                 robot: RobotConfig | None = None, pedestrian: PedestrianConfig | None = None,
                 sensor: SensorConfig | None = None, scenario: ScenarioConfig | None = None):
        n = check_integer(n_envs, "n_envs", 1, MAX_ENVS)
        k = check_integer(n_peds, "n_peds", 1, MAX_PEDS)
        world = WorldConfig() if world is None else world
        robot = RobotConfig() if robot is None else robot
        pedestrian = PedestrianConfig() if pedestrian is None else pedestrian
        sensor = SensorConfig() if sensor is None else sensor
        scenario = ScenarioConfig() if scenario is None else scenario
        check_compatible(world, robot, pedestrian, sensor, scenario)
        self.n_envs, self.n_peds = n, k
        self.world_config, self.robot_config = world, robot
        self.pedestrian_config, self.sensor_config = pedestrian, sensor
        self.scenario_config = scenario
        self.floor = FloorMap(world)
        self.layout = TileLayout(n, world, robot, pedestrian)
        self._check_scenario(scenario.name)
        # dry run with a private generator, as World does: a floor too small for the
        # scenario (or for K pedestrians) fails here, with the configs at hand
        try:
            specs = self._draw(np.random.default_rng(0), scenario.name)
        except RuntimeError as exc:
            raise ValueError(f"ScenarioConfig does not fit WorldConfig: {exc}") from None

        dt = float(world.dt)
        a = math.exp(-dt / pedestrian.heading_tau)
        self._dt, self._substeps, self._half_dt = dt, int(world.substeps), 0.5 * dt
        self._inv_b = 1.0 / robot.wheel_base
        self._dws = robot.max_wheel_accel * dt
        self._ou = (a, pedestrian.heading_std * math.sqrt(1.0 - a * a))
        self._model = make_model(pedestrian, robot.radius, world)
        self.robots = RobotState.zeros(n)
        self.peds = PedestrianState.zeros(n, k)
        self._proc = ProcessNoise(n, k)
        self._meas = MeasurementNoise(n, 3 * k)
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._seeded = np.zeros(n, bool)
        self._specs: list[tuple[ScenarioSpec, ...]] = [specs] * n
        self._build_space()
        for i in range(n):
            self._place(i, specs, np.random.default_rng(0))
        self._read_poses()

    # ---------------------------------------------------------------- construction

    def _check_scenario(self, name: str) -> None:
        check_scenario_name(name, self.world_config, self.pedestrian_config)
        if name == "paper" and self.n_peds > 1:
            raise ValueError("scenario 'paper' has a single fixed pedestrian: it needs "
                             f"n_peds = 1; got n_peds = {self.n_peds}")

    def _draw(self, rng: np.random.Generator, name: str) -> tuple[ScenarioSpec, ...]:
        return sample_crowd(rng, name, self.n_peds, self.scenario_config, self.robot_config,
                            self.pedestrian_config, self.floor)

    def _build_space(self) -> None:
        wc, rc, pc = self.world_config, self.robot_config, self.pedestrian_config
        n, k = self.n_envs, self.n_peds
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.damping = 1.0
        # World's settings: no hidden position correction, one solver iteration (the
        # solver's velocities are overwritten before the next step anyway)
        space.collision_bias = 1.0
        space.iterations = 1
        # separated pairs leave the arbiter cache at once: after a step the cache holds
        # exactly the pairs that touched in it (pymunk's impulse warm start, the only
        # other user of the cache, only changes velocities that are overwritten)
        space.collision_persistence = 1
        moment = pymunk.moment_for_circle(rc.mass, 0.0, rc.radius)
        bodies, shapes = [], []
        for _ in range(n):
            b = pymunk.Body(rc.mass, moment)
            s = pymunk.Circle(b, rc.radius)
            s.collision_type = ROBOT_TYPE
            bodies.append(b)
            shapes.append(s)
        for _ in range(n * k):
            # a pedestrian is pushed, not spun: infinite moment keeps its body upright
            b = pymunk.Body(pc.mass, math.inf)
            s = pymunk.Circle(b, pc.radius)
            s.collision_type = PED_TYPE
            bodies.append(b)
            shapes.append(s)
        for i in range(n):
            ox, oy = self.layout.origins[i].tolist()
            for (ax, ay), (bx, by) in self.floor.walls:
                shapes.append(pymunk.Segment(space.static_body, (ox + ax, oy + ay),
                                             (ox + bx, oy + by), wc.wall_radius))
                shapes[-1].collision_type = WALL_TYPE
        for s in shapes:
            s.friction = 0.0  # sliding contacts, as in World
            s.elasticity = 0.0
        space.add(*bodies, *shapes)
        self.space, self._bodies = space, bodies

        # pymunk.batch reads and writes bodies in the space's own order: map it once
        buf = pb.Buffer()
        pb.get_space_bodies(space, _ID, buf)
        native = np.frombuffer(buf.int_buf(), dtype=np.uintp).astype(np.uint64)
        row_of_id = {b.id: r for r, b in enumerate(bodies)}
        rec_rows = np.array([row_of_id.get(int(i), -1) for i in native])
        self._rec_of_row = np.empty(len(bodies), np.int64)
        self._rec_of_row[rec_rows[rec_rows >= 0]] = np.flatnonzero(rec_rows >= 0)
        # as slices where the records are in row order (bodies added in one call and never
        # removed keep it): basic indexing, no gather or scatter per physics step
        self._rec_robot = _as_slice(self._rec_of_row[:n])
        self._rec_ped = _as_slice(self._rec_of_row[n:])
        self._rec_of_row = _as_slice(self._rec_of_row)
        origins = self.layout.origins
        self._origin_rows = np.concatenate([origins, np.repeat(origins, k, axis=0)])
        pose = pb.get_body_layout(_POSE)
        self._pose_buf = pb.Buffer()
        self._pose_cols = (pose[pb.BodyFields.ANGLE][0], pose[pb.BodyFields.POSITION][0])
        self._pose_stride = pose.float_stride
        vel = pb.get_body_layout(_VEL)
        self._vel = np.zeros((len(native), vel.float_stride))  # static body rows stay 0
        self._vel_cols = (vel[pb.BodyFields.VELOCITY][0],
                          vel[pb.BodyFields.ANGULAR_VELOCITY][0])
        self._vel_buf = pb.Buffer()
        self._vel_buf.set_float_buf(self._vel.reshape(-1))
        self._contacts = ContactReader(space, n, k, [b.id for b in bodies],
                                       space.static_body.id, wc.contact_slop, wc.dt)

    # ---------------------------------------------------------------- episodes

    def _env_ids(self, env_ids) -> np.ndarray:
        if env_ids is None:
            return np.arange(self.n_envs)
        try:
            ids = np.asarray(env_ids)
        except (TypeError, ValueError):
            ids = None
        if (ids is None or ids.ndim != 1 or (ids.size and ids.dtype.kind not in "iu")
                or (ids.size and (ids.min() < 0 or ids.max() >= self.n_envs))
                or len(np.unique(ids)) != ids.size):
            raise ValueError(f"env_ids must be a sequence of distinct integers in [0, "
                             f"{self.n_envs - 1}]; got {show(env_ids)}")
        return ids.astype(np.int64)

    def _seeds(self, seeds, count: int) -> list:
        return reset_seeds(seeds, count)

    def reset(self, env_ids=None, seeds=None, scenario: str | None = None
              ) -> list[tuple[ScenarioSpec, ...]]:
        """Draw new episodes for ``env_ids`` (default: all envs); returns their specs (one
        tuple of K :class:`~hrnav_env.world.ScenarioSpec` per env, all with the same robot).

        ``seeds``: None, one integer (env ``env_ids[j]`` gets ``seed + j``) or one entry per
        reset env. A seed makes the env's episode generator ``np.random.default_rng(seed)``
        (what ``World.reset`` would be handed); None continues the env's generator (fresh
        entropy if it was never seeded). ``scenario`` defaults to ``ScenarioConfig.name``.
        """
        ids = self._env_ids(env_ids)
        seeds = self._seeds(seeds, len(ids))
        name = self.scenario_config.name if scenario is None else scenario
        self._check_scenario(name)
        out = []
        for i, seed in zip(ids.tolist(), seeds, strict=True):
            if seed is not None:
                rng = np.random.default_rng(seed)
                self._seeded[i] = True
            elif self._seeded[i]:
                rng = self._rngs[i]
            else:
                rng = np.random.default_rng()
                self._seeded[i] = True
            specs = self._draw(rng, name)
            self._place(i, specs, rng)
            out.append(specs)
        self._after_reset(ids)
        return out

    def reset_to(self, env_ids, specs, rngs) -> None:
        """Start given episodes: ``specs[j]`` (K specs sharing the robot, or one spec when
        K = 1) in env ``env_ids[j]``, with episode generator ``rngs[j]`` (process and
        measurement noise), as ``World.reset_to`` does for one env."""
        ids = self._env_ids(env_ids)
        if len(specs) != len(ids) or len(rngs) != len(ids):
            raise ValueError(f"specs and rngs must have one entry per env in env_ids "
                             f"({len(ids)}); got {len(specs)} and {len(rngs)}")
        for j, (i, sp, rng) in enumerate(zip(ids.tolist(), specs, rngs, strict=True)):
            sp = (sp,) if isinstance(sp, ScenarioSpec) else tuple(sp)
            if len(sp) != self.n_peds or not all(isinstance(s, ScenarioSpec) for s in sp):
                raise ValueError(f"specs[{j}] must be {self.n_peds} ScenarioSpec(s); got "
                                 f"{show(specs[j])}")
            if not isinstance(rng, np.random.Generator):
                raise ValueError(f"rngs[{j}] must be a numpy.random.Generator; got "
                                 f"{type(rng).__name__}")
            for s in sp:
                if not s.ped_speed >= 0.0:
                    raise ValueError(f"specs[{j}] ped_speed must be >= 0 m/s; got "
                                     f"{s.ped_speed!r}")
            self._place(i, sp, rng)
            self._seeded[i] = True
        self._after_reset(ids)

    def _after_reset(self, ids: np.ndarray) -> None:
        mask = np.zeros(self.n_envs, bool)
        mask[ids] = True
        self._contacts.forget(mask)
        self._read_poses()

    def _place(self, i: int, specs: tuple[ScenarioSpec, ...], rng: np.random.Generator) -> None:
        """Env ``i``'s bodies and state for an episode; World.reset_to's rules."""
        self._rngs[i] = rng
        self._specs[i] = specs
        e0 = self._proc.reseed(i, rng).tolist()
        self._meas.restart(i, rng)
        ox, oy = self.layout.origins[i].tolist()
        R, P, n, k = self.robots, self.peds, self.n_envs, self.n_peds
        rx, ry, rth = (float(c) for c in specs[0].robot_start)
        rb = self._bodies[i]
        rb.position = (ox + rx, oy + ry)
        rb.angle = rth
        rb.velocity = (0.0, 0.0)
        rb.angular_velocity = 0.0
        R.goal_x[i], R.goal_y[i] = (float(c) for c in specs[0].robot_goal)
        R.wheel_left[i] = R.wheel_right[i] = R.v[i] = R.omega[i] = 0.0
        R.collided[i] = R.hit_wall[i] = False
        R.steps[i] = 0
        std = self.pedestrian_config.heading_std
        tol2 = self.pedestrian_config.goal_tolerance ** 2
        for j, s in enumerate(specs):
            pb_ = self._bodies[n + i * k + j]
            pb_.position = (ox + float(s.ped_start[0]), oy + float(s.ped_start[1]))
            # local coordinates as pymunk holds them (on the tile's grid)
            px, py = pb_.position.x - ox, pb_.position.y - oy
            gx, gy = float(s.ped_goal[0]), float(s.ped_goal[1])
            e = std * e0[j]
            dx, dy = gx - px, gy - py
            at_goal = dx * dx + dy * dy <= tol2
            psi = math.atan2(dy, dx) + e
            vp = float(s.ped_speed)
            pvx, pvy = (0.0, 0.0) if at_goal else (vp * math.cos(psi), vp * math.sin(psi))
            pb_.velocity = (pvx, pvy)
            P.offset[i, j], P.heading[i, j], P.preferred_speed[i, j] = e, psi, vp
            P.goal_x[i, j], P.goal_y[i, j] = gx, gy
            P.vx[i, j], P.vy[i, j] = pvx, pvy
            P.at_goal[i, j] = at_goal

    # ---------------------------------------------------------------- stepping

    def _commands(self, values, name: str) -> np.ndarray:
        try:
            arr = np.asarray(values)
        except (TypeError, ValueError):
            arr = None
        if arr is None or arr.shape != (self.n_envs,) or arr.dtype.kind not in "iuf":
            what = "?" if arr is None else f"dtype {arr.dtype}, shape {arr.shape}"
            raise ValueError(f"{name} must be an array of {self.n_envs} real numbers (one per "
                             f"env, shape ({self.n_envs},)); got {what}")
        arr = arr.astype(np.float64)
        bad = np.isnan(arr)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{name}[{i}] (env {i}) is NaN; commands must be numbers")
        return arr

    def step(self, v_cmd, omega_cmd) -> None:
        """Advance every env one control period under ``(v_cmd, omega_cmd)`` (m/s, rad/s;
        arrays of shape (N,)), with World's command and wheel limits."""
        v = self._commands(v_cmd, "v_cmd")
        w = self._commands(omega_cmd, "omega_cmd")
        self._advance(*wheel_targets(v, w, self.robot_config))

    def step_wheels(self, w_left, w_right) -> None:
        """Advance every env one control period with rim-speed targets (m/s, shape (N,));
        only the wheel-speed and wheel-acceleration limits apply."""
        wl = self._commands(w_left, "w_left")
        wr = self._commands(w_right, "w_right")
        rc = self.robot_config
        self._advance(clip_wheels(wl, rc), clip_wheels(wr, rc))

    def _read_poses(self) -> None:
        buf = self._pose_buf
        buf.clear()
        pb.get_space_bodies(self.space, _POSE, buf)
        rec = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, self._pose_stride)
        rec = rec[self._rec_of_row]
        ia, ip = self._pose_cols
        xy = rec[:, ip:ip + 2] - self._origin_rows
        n, k = self.n_envs, self.n_peds
        R, P = self.robots, self.peds
        R.angle[:] = rec[:n, ia]
        R.x[:], R.y[:] = xy[:n, 0], xy[:n, 1]
        P.x[:], P.y[:] = xy[n:, 0].reshape(n, k), xy[n:, 1].reshape(n, k)

    def _advance(self, wl_t: np.ndarray, wr_t: np.ndarray) -> None:
        R, P = self.robots, self.peds
        a_ou, b_ou = self._ou
        dt, half_dt, inv_b, dws = self._dt, self._half_dt, self._inv_b, self._dws
        contacts, model, space = self._contacts, self._model, self.space
        vel, (ivx, iw) = self._vel, self._vel_cols
        rr, rp = self._rec_robot, self._rec_ped
        R.collided[:] = False
        R.hit_wall[:] = False
        v = om = pvx = pvy = None
        model.begin_control_step()
        for _ in range(self._substeps):
            # robots: acceleration-limited wheels -> exact chord, minus contact response
            accelerate(R.wheel_left, wl_t, dws)
            accelerate(R.wheel_right, wr_t, dws)
            v = 0.5 * (R.wheel_left + R.wheel_right)
            om = (R.wheel_right - R.wheel_left) * inv_b
            rvx, rvy = chord_velocity(v, om, R.angle, half_dt)
            contacts.robot.apply(rvx, rvy)
            # pedestrians: exact OU step, the model's velocity, then contact response
            P.offset *= a_ou
            P.offset += b_ou * self._proc.take()
            pvx, pvy = model.velocity(P, RobotView(R.x[:, None], R.y[:, None],
                                                   rvx[:, None], rvy[:, None]))
            fx, fy = pvx.reshape(-1), pvy.reshape(-1)
            touched = contacts.ped.apply(fx, fy)
            if len(touched):
                ux, uy = fx[touched], fy[touched]
                turn = ~P.at_goal.reshape(-1)[touched] & (ux * ux + uy * uy > 1e-12)
                hd = P.heading.reshape(-1)
                hd[touched[turn]] = np.arctan2(uy[turn], ux[turn])
            vel[rr, ivx] = rvx
            vel[rr, ivx + 1] = rvy
            vel[rr, iw] = om
            vel[rp, ivx] = fx
            vel[rp, ivx + 1] = fy
            pb.set_space_bodies(space, _VEL, self._vel_buf)
            space.step(dt)
            contacts.collect(R.collided, R.hit_wall)
            self._read_poses()
        R.v[:] = v
        R.omega[:] = om
        P.vx[:] = pvx
        P.vy[:] = pvy
        R.steps += self._substeps

    # ---------------------------------------------------------------- sensing

    def _normals(self, count: int, rngs, env_ids) -> tuple[np.ndarray, np.ndarray | None]:
        """``count`` normals per sensed env and the sensed env ids (None: all envs)."""
        ids = None if env_ids is None else self._env_ids(env_ids)
        if rngs is None:
            return self._meas.take(count, ids), ids
        n = self.n_envs if ids is None else len(ids)
        if (isinstance(rngs, (str, bytes)) or not isinstance(rngs, Sequence | np.ndarray)
                or len(rngs) != n
                or not all(isinstance(g, np.random.Generator) for g in rngs)):
            which = "one per env" if ids is None else "one per env in env_ids"
            raise ValueError(f"rngs must be None or {n} numpy.random.Generator objects "
                             f"({which}); got {show(rngs)}")
        if n == 0:
            return np.empty((0, count)), ids
        return np.stack([g.standard_normal(count) for g in rngs]).reshape(n, count), ids

    def measure_pedestrians(self, rngs=None, env_ids=None) -> np.ndarray:
        """Noisy ``(phi_H, x_H, y_H)`` of every pedestrian, shape ``(N, K, 3)`` (rad, m, m):
        walking direction (wrapped to [-pi, pi]) and position plus Gaussian noise of
        ``SensorConfig`` stds. ``rngs`` None draws from each env's episode stream (World's
        ``rng=None``); otherwise one generator per env, drawn from directly.

        ``env_ids`` (distinct env indices; default all) senses only those envs: the result
        has one row per listed env, in that order, ``rngs`` (if given) one generator per
        listed env, and the other envs' streams are not drawn from, so each env's noise is
        the lone ``World``'s whichever envs are sensed together.
        """
        k = self.n_peds
        z, ids = self._normals(3 * k, rngs, env_ids)
        z = z.reshape(-1, k, 3)
        sc, P = self.sensor_config, self.peds
        heading, x, y = ((P.heading, P.x, P.y) if ids is None else
                         (P.heading[ids], P.x[ids], P.y[ids]))
        out = np.empty(z.shape)
        out[..., 0] = wrap(heading + sc.heading_std * z[..., 0])
        out[..., 1] = x + sc.position_std * z[..., 1]
        out[..., 2] = y + sc.position_std * z[..., 2]
        return out

    def robot_estimate(self, rngs=None, env_ids=None) -> np.ndarray:
        """Noisy odometry ``(phi_R, x_R, y_R)`` of every robot, shape ``(N, 3)``: true pose
        plus Gaussian noise of the ``RobotConfig.odom_*`` stds; ``rngs`` and ``env_ids`` as
        in :meth:`measure_pedestrians` (one row per listed env)."""
        z, ids = self._normals(3, rngs, env_ids)
        rc, R = self.robot_config, self.robots
        angle, x, y = (R.angle, R.x, R.y) if ids is None else (R.angle[ids], R.x[ids], R.y[ids])
        out = np.empty(z.shape)
        out[:, 0] = wrap(angle + rc.odom_heading_std * z[:, 0])
        out[:, 1] = x + rc.odom_position_std * z[:, 1]
        out[:, 2] = y + rc.odom_position_std * z[:, 2]
        return out

    # ---------------------------------------------------------------- derived state

    def frozen(self) -> BatchWorld:
        """A read-only twin of this world holding copies of the present robot and
        pedestrian arrays: its state and derived state (``separation``, ``robot_theta``,
        ...) keep today's values when this world is reset or stepped. Only for reading
        (it shares the pymunk space and the random streams)."""
        twin = copy.copy(self)
        twin.robots = self.robots.copy()
        twin.peds = self.peds.copy()
        return twin

    @property
    def robot_theta(self) -> np.ndarray:
        """Robot headings wrapped to [-pi, pi] (rad), shape (N,)."""
        return wrap(self.robots.angle)

    @property
    def robot_goal_distance(self) -> np.ndarray:
        """Distance from each robot centre to its goal (m), shape (N,)."""
        R = self.robots
        return np.hypot(R.goal_x - R.x, R.goal_y - R.y)

    @property
    def robot_at_goal(self) -> np.ndarray:
        """Within ``RobotConfig.goal_tolerance`` of the goal, shape (N,)."""
        return self.robot_goal_distance <= self.robot_config.goal_tolerance

    @property
    def ped_heading(self) -> np.ndarray:
        """True walking directions wrapped to [-pi, pi] (rad), shape (N, K)."""
        return wrap(self.peds.heading)

    @property
    def separation(self) -> np.ndarray:
        """Centre distance minus both radii, robot to each pedestrian (m), shape (N, K)."""
        R, P = self.robots, self.peds
        r = self.robot_config.radius + self.pedestrian_config.radius
        return np.hypot(R.x[:, None] - P.x, R.y[:, None] - P.y) - r

    @property
    def time(self) -> np.ndarray:
        """Simulated time since each env's reset (s), shape (N,)."""
        return self.robots.steps * self._dt

    @property
    def control_dt(self) -> float:
        """Duration of one :meth:`step` (s)."""
        return self._dt * self._substeps

    @property
    def specs(self) -> list[tuple[ScenarioSpec, ...]]:
        """Each env's current episode specs."""
        return list(self._specs)
