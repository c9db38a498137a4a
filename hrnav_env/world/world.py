"""The simulated world: a differential-drive robot and a pedestrian in a pymunk space.

Physics
-------
A zero-gravity pymunk space steps at ``WorldConfig.dt`` (0.04 s, the paper's step);
:meth:`World.step` runs ``substeps`` of them (one control period). Both agents are
*dynamic* discs whose velocities are set before every physics step; pymunk integrates
them and detects the contacts (robot-pedestrian, agents-walls), through collision
handlers that raise the ``collided``/``hit_wall`` flags and feed the contact response.

Contacts are rigid, frictionless and non-pushing. Overwriting a velocity every step also
overwrites pymunk's contact impulse, and an agent driven into a wall would sink in until
pymunk's position correction balanced the drive (18 cm at 1 m/s with pymunk's default
bias). So the contact response is taken from what pymunk detects: the ``pre_solve``
handlers record each contact's normal and depth, and the next step's drive velocity
loses its component *into* the touching shape and gains a push-out that removes any
overlap beyond ``WorldConfig.contact_slop`` within that step (split evenly between robot
and pedestrian). Agents slide along walls and around each other; the first-contact
overlap is at most one step of closing motion (<= 4 cm into a wall at 1 m/s). An overlap
as deep as the contact distance would put a centre past the other shape's centre line and
push the body through it, so the configs cap that motion per step at half the contact
distance (:func:`hrnav_env.world.config.check_step_motion`, which bounds ``dt``); beyond
resolving an overlap neither agent shoves the other (a pedestrian walking into the robot
slides round it, a robot driving into the pedestrian stops, its wheels slipping).
pymunk's own position correction is switched off (``collision_bias = 1``), so every
position is a function of the state this class holds, which is what makes pickled
copies step bit-identically even in mid-contact.

Robot (differential drive)
--------------------------
Commanded ``(v, omega)`` is clipped to ``max_v``/``max_omega`` and turned into rim speeds
``w_L = v - omega b/2``, ``w_R = v + omega b/2`` (``b`` = wheel base), each clipped to
``+-max_wheel_speed``. Every physics step each wheel moves towards its target by at most
``max_wheel_accel * dt``; then ``v = (w_L + w_R)/2``, ``omega = (w_R - w_L)/b``. pymunk moves
a body by ``p += velocity * dt``, ``angle += omega * dt``, so the velocity handed to it is
the *exact unicycle chord* of the step: speed ``v sinc(omega dt/2)`` along
``theta + omega dt/2``. Constant wheel speeds therefore trace the analytic arc to rounding
error instead of the O(dt) drift of a plain Euler step. :meth:`World.step_wheels` sets
the rim-speed targets directly (only the wheel limits apply).

Pedestrian
----------
It walks at its episode's preferred speed ``v_H`` along ``psi = goal direction + e``,
where ``e`` is an Ornstein-Uhlenbeck process with stationary std ``sigma`` and correlation
time ``tau``, advanced once per physics step with the *exact* discretisation

    e_{k+1} = a e_k + sigma sqrt(1 - a^2) xi_k,   a = exp(-dt / tau),  xi_k ~ N(0, 1),

and started from its stationary law ``e_0 ~ N(0, sigma^2)``: the std of ``e`` is ``sigma``
at every step and its lag-``k`` autocorrelation is ``a^k = exp(-k dt / tau)``, whatever
``dt``. Re-aiming at the goal every step keeps the walk goal-directed; within
``goal_tolerance`` of its goal the pedestrian stops for the rest of the episode.

``"social_force"`` adds a repulsive velocity from the robot (a velocity-level, quasi-
static social force):

    A = strength * exp(-gap / range) * front * closing
    v = v_H u(psi) + A (n + sidestep * s l)         then |v| capped at v_H

with ``n`` the unit vector robot -> pedestrian, ``gap`` the body-to-body distance,
``front = (1 - n.u(psi)) / 2`` (1 with the robot dead ahead, 0 right behind),
``closing = clip(closing speed / 0.5 m/s, 0, 1)`` (closing speed with the pedestrian's
undisturbed velocity), ``l`` the pedestrian's left normal and ``s = +-1`` pointing away
from the robot's side (for a robot exactly ahead the pedestrian steps to its right).
The push-back part slows the pedestrian, the lateral part makes it sidestep;
``strength = 0`` leaves the plain walker bit for bit (same noise draws). It reacts to
the robot's true state (it sees the robot; the robot is the one with the noisy sensor).

Sensing
-------
:meth:`World.measure_pedestrian` returns the pedestrian's walking direction (the
direction of its velocity; the last heading when standing) and position plus Gaussian
noise (``SensorConfig``); :meth:`World.robot_estimate` the robot's pose plus odometry
noise (``RobotConfig.odom_*``). Both are white (independent per call), as in the paper.

Randomness
----------
Only from the ``np.random.Generator`` given to :meth:`World.reset`, never a global RNG.
Two streams, both drawn in blocks of :data:`NOISE_BLOCK` normals so the hot path makes
no numpy call:

* *process noise* (the pedestrian's heading) comes from a private PCG64 generator
  re-seeded at every reset with three raw words of the reset generator. The pedestrian's
  path therefore depends only on the reset generator's state and on the robot's motion,
  not on how often anybody measures, and not on earlier episodes;
* *measurement noise* (:meth:`World.measure_pedestrian`, :meth:`World.robot_estimate`
  called with ``rng=None`` or with the reset generator itself) is drawn from the reset
  generator; any other generator passed in is used directly.

Speed
-----
The step loop uses plain floats and ``math``, one tuple unpack for all parameters, and
calls Chipmunk through pymunk's cffi ``lib`` directly (the same C functions
``Body.velocity`` / ``Space.step`` / ``Arbiter.normal`` call, minus their Python
wrappers). If a future pymunk lacks those internals, the public API is used instead
(also when :attr:`World.use_fast_path` is False); both give identical trajectories.
"""

from __future__ import annotations

import math
from math import atan2, cos, exp, hypot, sin, sqrt

import numpy as np
import pymunk

from .config import (
    PedestrianConfig,
    RobotConfig,
    ScenarioConfig,
    SensorConfig,
    WorldConfig,
    check_compatible,
    check_scenario_name,
)
from .maps import FloorMap
from .orca import OrcaCrowd
from .scenarios import ScenarioSpec, sample_scenario

try:  # pymunk's cffi bindings: the C calls behind Body/Space properties
    from pymunk._chipmunk_cffi import lib as _cp

    _FAST_OK = all(hasattr(_cp, f) for f in (
        "cpBodyGetPosition", "cpBodyGetAngle", "cpBodySetVelocity",
        "cpBodySetAngularVelocity", "cpSpaceStep", "cpBodySetPosition", "cpBodySetAngle",
        "cpArbiterGetNormal", "cpArbiterGetDepth"))
except ImportError:  # pragma: no cover - depends on the installed pymunk
    _cp = None
    _FAST_OK = False

#: Collision types of the shapes.
ROBOT_TYPE, PED_TYPE, WALL_TYPE = 1, 2, 3
#: Normals drawn per refill of the noise buffer.
NOISE_BLOCK = 64
#: Closing speed at which the social reaction is at full strength (m/s).
SOCIAL_CLOSING_REF = 0.5

_TWO_PI = 2.0 * math.pi
_remainder = math.remainder


# public-API fallbacks with the same call signatures as the cffi functions
def _get_pos(body):
    return body.position


def _get_angle(body):
    return body.angle


def _set_vel(body, vel):
    body.velocity = vel


def _set_pos(body, pos):
    body.position = pos


def _set_angle(body, a):
    body.angle = a


def _set_angvel(body, w):
    body.angular_velocity = w


def _space_step(space, dt):
    space.step(dt)


def _contact_public(arbiter):
    """``(n_x, n_y, depth)`` of an arbiter's contact; depth < 0 is overlap (m)."""
    cps = arbiter.contact_point_set
    return (cps.normal.x, cps.normal.y, cps.points[0].distance)


def _contact_fast(arbiter):
    a = arbiter._arbiter
    n = _cp.cpArbiterGetNormal(a)
    return (n.x, n.y, _cp.cpArbiterGetDepth(a, 0))


class World:
    """Robot + pedestrian + walls, stepped by pymunk. See the module docstring.

    State is read through properties returning plain Python floats (m, rad, s, m/s,
    rad/s). Call :meth:`reset` (or :meth:`reset_to`) to start an episode; the
    constructor already places a deterministic default episode.
    """

    #: Use pymunk's cffi functions directly in the step loop (set False to force the
    #: public pymunk API, e.g. to check that both give the same trajectories).
    use_fast_path: bool = True

    def __init__(self, world: WorldConfig | None = None, robot: RobotConfig | None = None,
                 pedestrian: PedestrianConfig | None = None,
                 sensor: SensorConfig | None = None,
                 scenario: ScenarioConfig | None = None):
        world = WorldConfig() if world is None else world
        robot = RobotConfig() if robot is None else robot
        pedestrian = PedestrianConfig() if pedestrian is None else pedestrian
        sensor = SensorConfig() if sensor is None else sensor
        scenario = ScenarioConfig() if scenario is None else scenario
        check_compatible(world, robot, pedestrian, sensor, scenario)
        self._setup(world, robot, pedestrian, sensor, scenario)
        # dry run with a private generator: a floor too small for the scenario's ranges
        # fails here, with the config at hand, rather than in the middle of training
        try:
            spec = sample_scenario(np.random.default_rng(0), scenario.name, scenario,
                                   robot, pedestrian, self._floor)
        except RuntimeError as exc:
            raise ValueError(f"ScenarioConfig does not fit WorldConfig: {exc}") from None
        self.reset_to(spec, np.random.default_rng(0))

    # ---------------------------------------------------------------- construction

    def _setup(self, world, robot, pedestrian, sensor, scenario) -> None:
        self.world_config = world
        self.robot_config = robot
        self.pedestrian_config = pedestrian
        self.sensor_config = sensor
        self.scenario_config = scenario
        self._floor = FloorMap(world)
        self._proc_gen = np.random.Generator(np.random.PCG64(0))
        self._proc_state = self._proc_gen.bit_generator.state  # template dict, reused
        dt = float(world.dt)
        a = exp(-dt / pedestrian.heading_tau)
        social = pedestrian.behaviour == "social_force" and pedestrian.social_strength > 0.0
        # everything the step loop needs, unpacked with one tuple assignment
        self._p = (
            dt, int(world.substeps), 0.5 * dt,
            1.0 / robot.wheel_base,
            robot.max_wheel_accel * dt,                    # wheel speed change per step
            a, pedestrian.heading_std * sqrt(1.0 - a * a),  # exact OU coefficients
            pedestrian.goal_tolerance ** 2,
            social, float(pedestrian.social_strength), 1.0 / pedestrian.social_range,
            float(pedestrian.social_sidestep), robot.radius + pedestrian.radius,
        )
        self._max_v = float(robot.max_v)
        self._max_om = float(robot.max_omega)
        self._max_w = float(robot.max_wheel_speed)
        self._half_b = 0.5 * robot.wheel_base
        self._r_sum = robot.radius + pedestrian.radius
        self._control_dt = dt * world.substeps
        # "orca": RVO2's velocities for this one env (hrnav_env.world.orca)
        self._orca = (OrcaCrowd(1, 1, pedestrian, robot.radius, self._control_dt,
                                self._floor.outline())
                      if pedestrian.behaviour == "orca" else None)
        self._build_space()

    def _build_space(self) -> None:
        wc, rc, pc = self.world_config, self.robot_config, self.pedestrian_config
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.damping = 1.0
        # the contact response is done here (see the module docstring): no pymunk
        # position correction (it would be hidden, unpicklable state), and the impulse
        # solver's result is overwritten by the next drive anyway, so one iteration
        space.collision_bias = 1.0
        space.iterations = 1

        rb = pymunk.Body(rc.mass, pymunk.moment_for_circle(rc.mass, 0.0, rc.radius))
        rs = pymunk.Circle(rb, rc.radius)
        # a pedestrian is pushed, not spun: infinite moment keeps its body upright
        pb = pymunk.Body(pc.mass, math.inf)
        ps = pymunk.Circle(pb, pc.radius)
        rs.collision_type, ps.collision_type = ROBOT_TYPE, PED_TYPE
        for s in (rs, ps):
            s.friction = 0.0  # sliding contacts: no torque on the robot from a graze
            s.elasticity = 0.0
        space.add(rb, rs, pb, ps)
        for a, b in self._floor.walls:
            w = pymunk.Segment(space.static_body, a, b, wc.wall_radius)
            w.collision_type = WALL_TYPE
            w.friction = 0.0
            w.elasticity = 0.0
            space.add(w)
        # pre_solve runs on every physics step in which the shapes touch, so "touched
        # during this control period" needs no begin/separate bookkeeping across resets
        space.on_collision(ROBOT_TYPE, PED_TYPE, pre_solve=self._on_ped_contact)
        space.on_collision(ROBOT_TYPE, WALL_TYPE, pre_solve=self._on_wall_contact)
        space.on_collision(PED_TYPE, WALL_TYPE, pre_solve=self._on_ped_wall_contact)
        self._space, self._rbody, self._pbody = space, rb, pb
        self._rshape, self._pshape = rs, ps
        if self.use_fast_path and _FAST_OK:
            self._f = (_cp.cpBodyGetPosition, _cp.cpBodyGetAngle, _cp.cpBodySetVelocity,
                       _cp.cpBodySetAngularVelocity, _cp.cpSpaceStep,
                       rb._body, pb._body, space._space)
            self._f_place = (_cp.cpBodySetPosition, _cp.cpBodySetAngle)
            self._contact = _contact_fast
        else:
            self._f = (_get_pos, _get_angle, _set_vel, _set_angvel, _space_step,
                       rb, pb, space)
            self._f_place = (_set_pos, _set_angle)
            self._contact = _contact_public
        self._push_rate = 1.0 / wc.dt  # overlap (m) -> push-out speed (m/s), one step

    # The handlers' shape order is (robot, pedestrian) / (robot, wall) / (pedestrian,
    # wall) and pymunk's normal points from the first shape to the second: the
    # direction the first body must not move in during the next physics step. Each
    # record is (n_x, n_y, push-out speed along -n in m/s).
    def _push(self, depth: float) -> float:
        over = -depth - self.world_config.contact_slop
        return over * self._push_rate if over > 0.0 else 0.0

    def _on_ped_contact(self, arbiter, space, data) -> None:
        self._collided = True
        nx, ny, depth = self._contact(arbiter)
        push = 0.5 * self._push(depth)
        self._rn.append((nx, ny, push))
        self._pn.append((-nx, -ny, push))

    def _on_wall_contact(self, arbiter, space, data) -> None:
        self._hit_wall = True
        nx, ny, depth = self._contact(arbiter)
        self._rn.append((nx, ny, self._push(depth)))

    def _on_ped_wall_contact(self, arbiter, space, data) -> None:
        nx, ny, depth = self._contact(arbiter)
        self._pn.append((nx, ny, self._push(depth)))

    # ---------------------------------------------------------------- episodes

    def reset(self, rng: np.random.Generator, scenario: str | None = None) -> ScenarioSpec:
        """Draw an episode of ``scenario`` (default ``ScenarioConfig.name``) from ``rng``,
        place both agents and return its :class:`ScenarioSpec`.

        ``rng`` seeds the episode's process noise and is kept for its measurement noise
        (see the module docstring).
        """
        name = self.scenario_config.name if scenario is None else scenario
        check_scenario_name(name, self.world_config, self.pedestrian_config)
        spec = sample_scenario(rng, name, self.scenario_config, self.robot_config,
                               self.pedestrian_config, self._floor)
        self.reset_to(spec, rng)
        return spec

    def reset_to(self, spec: ScenarioSpec, rng: np.random.Generator) -> None:
        """Start an episode from a given spec (e.g. a replayed or hand-made one).

        The robot starts at rest at ``spec.robot_start``; the pedestrian at
        ``spec.ped_start`` already walking at ``spec.ped_speed`` towards ``spec.ped_goal``,
        its heading offset drawn from the OU process' stationary law. Only the poses,
        goals and speed of ``spec`` are used; placing bodies in walls or on top of each
        other is the caller's business.
        """
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator; got {type(rng).__name__}")
        if not spec.ped_speed >= 0.0:
            raise ValueError(f"spec.ped_speed must be >= 0 m/s; got {spec.ped_speed!r}")
        self._rng = rng
        # re-seed the private process-noise stream from the reset generator: three raw
        # 64-bit words give a 128-bit state and an (odd) stream increment
        w0, w1, w2 = rng.bit_generator.random_raw(3).tolist()
        st = self._proc_state
        st["state"]["state"] = (w0 << 64) | w1
        st["state"]["inc"] = (w2 << 1) | 1
        self._proc_gen.bit_generator.state = st
        self.discard_drawn_noise()
        rx, ry, rth = (float(c) for c in spec.robot_start)
        px, py = (float(c) for c in spec.ped_start)
        self._robot_goal = (float(spec.robot_goal[0]), float(spec.robot_goal[1]))
        self._ped_goal = (float(spec.ped_goal[0]), float(spec.ped_goal[1]))
        self._spec = spec

        _, _, set_vel, set_angvel, _, rb, pb, _ = self._f
        set_pos, set_angle = self._f_place
        # no forces are ever applied and pymunk refreshes the dynamic bodies' bounding
        # boxes in every step, so placing = position, angle and velocities
        set_pos(rb, (rx, ry))
        set_angle(rb, rth)
        set_vel(rb, (0.0, 0.0))
        set_angvel(rb, 0.0)
        self._wl = self._wr = self._v = self._om = 0.0

        self._v_pref = float(spec.ped_speed)
        self._e = self.pedestrian_config.heading_std * self._noise[0]
        self._ni = 1
        gx, gy = self._ped_goal
        dx, dy = gx - px, gy - py
        self._ped_at_goal = dx * dx + dy * dy <= self._p[7]
        psi = atan2(dy, dx) + self._e
        if self._ped_at_goal:
            pvx = pvy = 0.0
        else:
            pvx, pvy = self._v_pref * cos(psi), self._v_pref * sin(psi)
        set_pos(pb, (px, py))
        set_vel(pb, (pvx, pvy))
        self._ped_vx, self._ped_vy = pvx, pvy
        self._ped_heading = psi
        self._rx, self._ry, self._rth = rx, ry, rth
        self._px, self._py = px, py
        self._nsteps = 0
        self._collided = False
        self._hit_wall = False
        # contacts of the last physics step, for the robot and the pedestrian, as
        # (unit normal into the touching shape, push-out speed); see the handlers
        self._rn: list[tuple[float, float, float]] = []
        self._pn: list[tuple[float, float, float]] = []

    def discard_drawn_noise(self) -> None:
        """Forget the pre-drawn blocks of both noise streams, so that the next draws come
        from the generators as they are now (after a reset, or after a caller re-seeded
        them: the calibration oracle's continuations)."""
        self._refill()
        self._mnoise = []
        self._mi = NOISE_BLOCK  # measurement block drawn on first use

    def _refill(self) -> list:
        self._noise = self._proc_gen.standard_normal(NOISE_BLOCK).tolist()
        self._ni = 0
        return self._noise

    # ---------------------------------------------------------------- stepping

    def step(self, v_cmd: float, omega_cmd: float) -> None:
        """Advance one control period (``substeps`` physics steps) under the command
        ``(v_cmd`` m/s, ``omega_cmd`` rad/s); see the module docstring for the limits."""
        v = float(v_cmd)
        w = float(omega_cmd)
        if not (v == v and w == w):
            raise ValueError(f"step() got a NaN command: v={v_cmd!r}, omega={omega_cmd!r}")
        mv, mo, mw = self._max_v, self._max_om, self._max_w
        v = mv if v > mv else (-mv if v < -mv else v)
        w = mo if w > mo else (-mo if w < -mo else w)
        h = w * self._half_b
        wl, wr = v - h, v + h
        self._advance(mw if wl > mw else (-mw if wl < -mw else wl),
                      mw if wr > mw else (-mw if wr < -mw else wr))

    def step_wheels(self, w_left: float, w_right: float) -> None:
        """Advance one control period with rim-speed targets (m/s) for the left and right
        wheel; only the wheel-speed and wheel-acceleration limits apply."""
        wl = float(w_left)
        wr = float(w_right)
        if not (wl == wl and wr == wr):
            raise ValueError(f"step_wheels() got NaN: w_left={w_left!r}, w_right={w_right!r}")
        mw = self._max_w
        self._advance(mw if wl > mw else (-mw if wl < -mw else wl),
                      mw if wr > mw else (-mw if wr < -mw else wr))

    def _advance(self, wl_t: float, wr_t: float) -> None:
        (dt, n, half_dt, inv_b, dws, a_ou, b_ou, tol2, social, k_soc, inv_range, side,
         r_sum) = self._p
        get_pos, get_angle, set_vel, set_angvel, space_step, rb, pb, sp = self._f
        wl, wr, e = self._wl, self._wr, self._e
        v_pref = self._v_pref
        gx, gy = self._ped_goal
        at_goal = self._ped_at_goal
        noise, ni = self._noise, self._ni
        hd = self._ped_heading
        pvx, pvy = self._ped_vx, self._ped_vy
        # ORCA's current velocity: the one walked in the last control step, as the batched
        # world's model reads it (PedestrianState.vx, vy)
        orca = self._orca
        walked = (((pvx,),), ((pvy,),)) if orca is not None else None
        held = None  # ORCA's velocity, decided in the first physics step (ORCAWalker)
        rn, pn = self._rn, self._pn
        self._collided = False
        self._hit_wall = False
        v = om = 0.0
        for _ in range(n):
            # --- robot: acceleration-limited wheels -> exact unicycle chord
            d = wl_t - wl
            wl += dws if d > dws else (-dws if d < -dws else d)
            d = wr_t - wr
            wr += dws if d > dws else (-dws if d < -dws else d)
            v = 0.5 * (wl + wr)
            om = (wr - wl) * inv_b
            hh = om * half_dt
            k = v * sin(hh) / hh if hh != 0.0 else v
            hm = get_angle(rb) + hh
            rvx = k * cos(hm)
            rvy = k * sin(hm)
            if rn:  # touching something: no drive into it, push out of any deep overlap
                if len(rn) > 1:
                    rn.sort()  # pymunk's arbiter order is history-dependent; ours is not
                for cx, cy, push in rn:
                    dd = rvx * cx + rvy * cy
                    if dd > 0.0:
                        rvx -= dd * cx
                        rvy -= dd * cy
                    rvx -= push * cx
                    rvy -= push * cy
                rn.clear()
            set_vel(rb, (rvx, rvy))
            set_angvel(rb, om)
            # --- pedestrian: exact OU heading offset, re-aimed at the goal every step
            if ni == NOISE_BLOCK:
                noise = self._refill()
                ni = 0
            e = a_ou * e + b_ou * noise[ni]
            ni += 1
            if at_goal:
                pvx = pvy = 0.0
            else:
                p = get_pos(pb)
                dx = gx - p.x
                dy = gy - p.y
                if dx * dx + dy * dy <= tol2:
                    at_goal = True
                    pvx = pvy = 0.0
                else:
                    hd = atan2(dy, dx) + e
                    ex = cos(hd)
                    ey = sin(hd)
                    pvx = v_pref * ex
                    pvy = v_pref * ey
                    if orca is not None:
                        if held is None:
                            q = get_pos(rb)
                            (ovx,), (ovy,) = orca.velocities(
                                ((p.x,),), ((p.y,),), *walked, ((pvx,),), ((pvy,),),
                                ((v_pref,),), (q.x,), (q.y,), (rvx,), (rvy,))
                            held = (ovx[0], ovy[0])
                        pvx, pvy = held
                        if pvx * pvx + pvy * pvy > 1e-18:
                            hd = atan2(pvy, pvx)
                    elif social:
                        q = get_pos(rb)
                        nx = p.x - q.x
                        ny = p.y - q.y
                        dist = hypot(nx, ny)
                        if dist > 1e-9:
                            nx /= dist
                            ny /= dist
                            ne = nx * ex + ny * ey
                            closing = (nx * rvx + ny * rvy - v_pref * ne) / SOCIAL_CLOSING_REF
                            if closing > 0.0 and ne < 1.0:
                                gap = dist - r_sum
                                amp = (k_soc * exp(-(gap if gap > 0.0 else 0.0) * inv_range)
                                       * 0.5 * (1.0 - ne) * (closing if closing < 1.0 else 1.0))
                                # left normal l = (-ey, ex); step away from the robot's side
                                s = side if (ex * ny - ey * nx) > 0.0 else -side
                                pvx += amp * (nx - s * ey)
                                pvy += amp * (ny + s * ex)
                                sp2 = pvx * pvx + pvy * pvy
                                if sp2 > v_pref * v_pref:
                                    c = v_pref / sqrt(sp2)
                                    pvx *= c
                                    pvy *= c
                                if sp2 > 1e-18:
                                    hd = atan2(pvy, pvx)
            if pn:
                if len(pn) > 1:
                    pn.sort()
                for cx, cy, push in pn:
                    dd = pvx * cx + pvy * cy
                    if dd > 0.0:
                        pvx -= dd * cx
                        pvy -= dd * cy
                    pvx -= push * cx
                    pvy -= push * cy
                pn.clear()
                if not at_goal and pvx * pvx + pvy * pvy > 1e-12:
                    hd = atan2(pvy, pvx)  # deflected: the walking direction changed
            set_vel(pb, (pvx, pvy))
            space_step(sp, dt)
        self._wl, self._wr, self._e = wl, wr, e
        self._v, self._om = v, om
        self._ni = ni
        self._ped_at_goal = at_goal
        self._ped_heading = hd
        self._ped_vx, self._ped_vy = pvx, pvy
        self._nsteps += n
        p = get_pos(rb)
        self._rx, self._ry = p.x, p.y
        self._rth = get_angle(rb)
        p = get_pos(pb)
        self._px, self._py = p.x, p.y

    # ---------------------------------------------------------------- sensing

    def _normals3(self, rng):
        if rng is None or rng is self._rng:
            mi = self._mi
            if mi + 3 > NOISE_BLOCK:
                self._mnoise = self._rng.standard_normal(NOISE_BLOCK).tolist()
                mi = 0
            self._mi = mi + 3
            return self._mnoise[mi:mi + 3]
        return rng.standard_normal(3).tolist()

    def measure_pedestrian(self, rng: np.random.Generator | None = None
                           ) -> tuple[float, float, float]:
        """Noisy ``(phi_H, x_H, y_H)`` (rad, m, m): the pedestrian's walking direction
        and position plus Gaussian noise of ``SensorConfig`` stds; ``phi_H`` in [-pi, pi].

        ``rng`` None (or the episode's generator) draws from the episode's noise stream.
        """
        a, b, c = self._normals3(rng)
        sc = self.sensor_config
        return (_remainder(self._ped_heading + sc.heading_std * a, _TWO_PI),
                self._px + sc.position_std * b, self._py + sc.position_std * c)

    def robot_estimate(self, rng: np.random.Generator | None = None
                       ) -> tuple[float, float, float]:
        """Noisy odometry ``(phi_R, x_R, y_R)`` (rad, m, m): the true pose plus Gaussian
        noise with the stds of :attr:`robot_estimate_std`; ``phi_R`` in [-pi, pi]."""
        a, b, c = self._normals3(rng)
        rc = self.robot_config
        return (_remainder(self._rth + rc.odom_heading_std * a, _TWO_PI),
                self._rx + rc.odom_position_std * b, self._ry + rc.odom_position_std * c)

    @property
    def robot_estimate_std(self) -> tuple[float, float, float]:
        """Stds of :meth:`robot_estimate` ``(phi_R, x_R, y_R)`` (rad, m, m)."""
        rc = self.robot_config
        return (rc.odom_heading_std, rc.odom_position_std, rc.odom_position_std)

    @property
    def measurement_std(self) -> tuple[float, float, float]:
        """Stds of :meth:`measure_pedestrian` ``(phi_H, x_H, y_H)`` (rad, m, m)."""
        sc = self.sensor_config
        return (sc.heading_std, sc.position_std, sc.position_std)

    # ---------------------------------------------------------------- state (read-only)

    @property
    def robot_x(self) -> float:
        """Robot centre x (m)."""
        return self._rx

    @property
    def robot_y(self) -> float:
        """Robot centre y (m)."""
        return self._ry

    @property
    def robot_theta(self) -> float:
        """Robot heading (rad, in [-pi, pi])."""
        return _remainder(self._rth, _TWO_PI)

    @property
    def robot_v(self) -> float:
        """Forward speed from the wheels, ``(w_L + w_R)/2`` (m/s)."""
        return self._v

    @property
    def robot_omega(self) -> float:
        """Turn rate from the wheels, ``(w_R - w_L)/b`` (rad/s)."""
        return self._om

    @property
    def robot_wheels(self) -> tuple[float, float]:
        """Current rim speeds ``(w_L, w_R)`` (m/s)."""
        return (self._wl, self._wr)

    @property
    def robot_goal(self) -> tuple[float, float]:
        """Robot goal (m)."""
        return self._robot_goal

    @property
    def robot_goal_distance(self) -> float:
        """Distance from the robot centre to its goal (m)."""
        return hypot(self._robot_goal[0] - self._rx, self._robot_goal[1] - self._ry)

    @property
    def robot_at_goal(self) -> bool:
        """Within ``RobotConfig.goal_tolerance`` of the goal."""
        return self.robot_goal_distance <= self.robot_config.goal_tolerance

    @property
    def ped_x(self) -> float:
        """Pedestrian centre x (m)."""
        return self._px

    @property
    def ped_y(self) -> float:
        """Pedestrian centre y (m)."""
        return self._py

    @property
    def ped_heading(self) -> float:
        """True walking direction (rad, in [-pi, pi]): direction of the velocity, or the
        last one while standing."""
        return _remainder(self._ped_heading, _TWO_PI)

    @property
    def ped_speed(self) -> float:
        """Current walking speed (m/s); 0 once at the goal."""
        return hypot(self._ped_vx, self._ped_vy)

    @property
    def ped_preferred_speed(self) -> float:
        """This episode's preferred walking speed (m/s)."""
        return self._v_pref

    @property
    def ped_vx(self) -> float:
        """Pedestrian walking velocity x (m/s)."""
        return self._ped_vx

    @property
    def ped_vy(self) -> float:
        """Pedestrian walking velocity y (m/s)."""
        return self._ped_vy

    @property
    def ped_goal(self) -> tuple[float, float]:
        """Pedestrian goal (m)."""
        return self._ped_goal

    @property
    def ped_at_goal(self) -> bool:
        """The pedestrian reached its goal and stopped."""
        return self._ped_at_goal

    @property
    def collided(self) -> bool:
        """pymunk reported robot-pedestrian contact in some physics step of the last
        :meth:`step` (reset at every step)."""
        return self._collided

    @property
    def hit_wall(self) -> bool:
        """pymunk reported robot-wall contact during the last :meth:`step`."""
        return self._hit_wall

    @property
    def separation(self) -> float:
        """Centre distance minus both radii (m); negative while overlapping."""
        return hypot(self._rx - self._px, self._ry - self._py) - self._r_sum

    @property
    def time(self) -> float:
        """Simulated time since the episode's reset (s)."""
        return self._nsteps * self._p[0]

    @property
    def control_dt(self) -> float:
        """Duration of one :meth:`step` (s)."""
        return self._control_dt

    @property
    def spec(self) -> ScenarioSpec:
        """The current episode's spec."""
        return self._spec

    @property
    def floor(self) -> FloorMap:
        """The map geometry (walls, free-space test)."""
        return self._floor

    @property
    def space(self) -> pymunk.Space:
        """The pymunk space (for rendering or inspection; do not modify)."""
        return self._space

    # ---------------------------------------------------------------- pickling

    _STATE = ("_rng", "_proc_gen", "_noise", "_ni", "_mnoise", "_mi", "_robot_goal",
              "_ped_goal", "_spec", "_wl", "_wr", "_v", "_om", "_v_pref", "_e",
              "_ped_at_goal", "_ped_vx", "_ped_vy", "_ped_heading", "_rx", "_ry", "_rth",
              "_px", "_py", "_nsteps", "_collided", "_hit_wall", "_rn", "_pn")

    def __getstate__(self) -> dict:
        # the pymunk space holds bound-method callbacks and cffi handles: store the plain
        # state and rebuild the space on load instead of pickling it
        rb, pb = self._rbody, self._pbody
        state = {k: getattr(self, k) for k in self._STATE}
        state["_configs"] = (self.world_config, self.robot_config, self.pedestrian_config,
                             self.sensor_config, self.scenario_config)
        state["_bodies"] = (tuple(rb.position), rb.angle, tuple(rb.velocity),
                            rb.angular_velocity, tuple(pb.position), tuple(pb.velocity))
        state["_noise"], state["_mnoise"] = list(self._noise), list(self._mnoise)
        state["_rn"], state["_pn"] = list(self._rn), list(self._pn)
        return state

    def __setstate__(self, state: dict) -> None:
        self._setup(*state.pop("_configs"))
        rpos, rang, rvel, rw, ppos, pvel = state.pop("_bodies")
        for k, v in state.items():
            setattr(self, k, v)
        rb, pb = self._rbody, self._pbody
        rb.position, rb.angle, rb.velocity, rb.angular_velocity = rpos, rang, rvel, rw
        pb.position, pb.velocity = ppos, pvel
        self._space.reindex_shapes_for_body(rb)
        self._space.reindex_shapes_for_body(pb)
