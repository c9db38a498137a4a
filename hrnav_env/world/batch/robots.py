"""Differential-drive kinematics of N robots at once (the rules of
:mod:`hrnav_env.world.world`, vectorised): command limits, rim speeds, the per-step wheel
acceleration limit and the exact unicycle chord handed to pymunk."""

from __future__ import annotations

import numpy as np

from ..config import RobotConfig


def wheel_targets(v_cmd: np.ndarray, omega_cmd: np.ndarray, robot: RobotConfig):
    """Rim-speed targets ``(w_L, w_R)`` (m/s) of commands ``(v, omega)`` (arrays, shape (N,)):
    ``v``/``omega`` clipped to ``max_v``/``max_omega``, rims to ``max_wheel_speed``."""
    v = np.clip(v_cmd, -robot.max_v, robot.max_v)
    w = np.clip(omega_cmd, -robot.max_omega, robot.max_omega)
    h = w * (0.5 * robot.wheel_base)
    return clip_wheels(v - h, robot), clip_wheels(v + h, robot)


def clip_wheels(w: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """Rim speeds clipped to ``+-max_wheel_speed`` (m/s)."""
    mw = robot.max_wheel_speed
    return np.clip(w, -mw, mw)


def accelerate(wheel: np.ndarray, target: np.ndarray, max_change: float) -> None:
    """Move ``wheel`` (in place) towards ``target`` by at most ``max_change``."""
    wheel += np.clip(target - wheel, -max_change, max_change)


def chord_velocity(v: np.ndarray, omega: np.ndarray, angle: np.ndarray, half_dt: float):
    """Velocity ``(vx, vy)`` that moves a body along the unicycle arc of one step:
    speed ``v sinc(omega dt/2)`` along ``angle + omega dt/2``."""
    hh = omega * half_dt
    turning = hh != 0.0
    k = v.copy()
    if turning.any():
        k[turning] = v[turning] * np.sin(hh[turning]) / hh[turning]
    hm = angle + hh
    return k * np.cos(hm), k * np.sin(hm)
