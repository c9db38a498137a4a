"""The paper's two scenarios as data: the static crossing of Section 6 and the moving pair of 6.2.

Static (Section 6, used by Tables 1-2 and Figures 8-12): robot at ``x_R = (2, 0)`` m with
heading ``phi_R = 1.78`` rad, human at ``x_H = (4, 10)`` m with ``phi_H = 3.69`` rad, heading
noise 0.02 rad; the 6-input rows add 0.02 m of noise on each position coordinate.

Moving (Section 6.2, "two-inputs-two-outputs, moving robot-human", Table 3 and Figures
13-14): both agents start at the static positions and move with

    xdot_R = -0.21 m/s,  ydot_R(1) = +0.24 m/s,   xdot_H = -0.26 m/s,  ydot_H(1) = -0.24 m/s,

the x components constant, the y components multiplied by ``K_R = 1.2`` and ``K_H = 0.9``
at every update, and the headings starting at 1.78 and 3.69 rad and "changing their values
every second according to the direction of motion". Evaluated at ``t_1 .. t_5 = 0.58,
1.58, .., 4.58`` s on a 0.04 s time grid.

Interpretations (the paper leaves them open; the report lists them):

* **velocity update per second**, not per 0.04 s step: ``1.2`` per step would multiply
  ``ydot_R`` by ``1.2^25 ~ 95`` every second. Between updates the velocity is constant,
  so positions are evaluated exactly at any instant (``0.58`` s is not a multiple of 0.04 s);
* **headings** (``heading_mode``): ``"motion"`` (default, :data:`DEFAULT_HEADING_MODE`) --
  the text read literally: the printed start headings until the first update at 1 s, then
  the direction of the velocity of the second that begins; during the first second the
  agents move off their heading lines, and the crossing jumps at 1 s. ``"velocity"`` -- the
  heading is always the direction of motion, so it changes every second with the velocity,
  and the crossing is that of the lines the agents actually move along; the printed start
  headings are then not used (they are the static scenario's and lie 29 and 11 degrees off
  the printed start velocities). ``"fixed"`` -- the start headings throughout.

Numpy only, like :mod:`hrnav_env.core`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hrnav_env.core._checks import check_positive

#: The static scenario's mean input ``(phi_R, phi_H, x_R, y_R, x_H, y_H)`` (Section 6).
PAPER_INPUT = np.array([1.78, 3.69, 2.0, 0.0, 4.0, 10.0])
#: Heading noise std of Section 6 (rad).
PAPER_HEADING_STD = 0.02
#: Position noise std of the 6-input case (m), applied to all four position coordinates.
PAPER_POSITION_STD = 0.02

HEADING_MODES = ("velocity", "motion", "fixed")
#: The literal reading of Section 6.2 (closest to the paper's Table 3 at t_1).
DEFAULT_HEADING_MODE = "motion"


def input_cov(heading_std: float, position_std: float = 0.0) -> np.ndarray:
    """Diagonal 6x6 input covariance: ``heading_std^2`` on both headings, ``position_std^2``
    on the four positions (0: the paper's 2-input case)."""
    h = check_positive(heading_std, "heading_std", allow_zero=True)
    p = check_positive(position_std, "position_std", allow_zero=True)
    return np.diag([h * h] * 2 + [p * p] * 4)


@dataclass(frozen=True)
class MovingScenario:
    """Section 6.2's robot and human in motion (defaults: the paper's values).

    Attributes
    ----------
    robot_start, human_start : (float, float)
        Start positions (m).
    robot_velocity, human_velocity : (float, float)
        Start velocities (m/s); the x components stay constant.
    k_robot, k_human : float
        Factors on the y velocity components at every update (``K_R``, ``K_H``).
    robot_heading0, human_heading0 : float
        Start headings (rad).
    update_period : float
        Seconds between velocity (and, for ``"motion"``, heading) updates; 1 s.
    dt : float
        Time step of the trajectory grid (s); 0.04 s, 25 steps per second.
    times : tuple of float
        The table's instants ``t_1 .. t_5`` (s).
    heading_mode : {"velocity", "motion", "fixed"}
        See the module docstring.
    """

    robot_start: tuple[float, float] = (2.0, 0.0)
    human_start: tuple[float, float] = (4.0, 10.0)
    robot_velocity: tuple[float, float] = (-0.21, 0.24)
    human_velocity: tuple[float, float] = (-0.26, -0.24)
    k_robot: float = 1.2
    k_human: float = 0.9
    robot_heading0: float = 1.78
    human_heading0: float = 3.69
    update_period: float = 1.0
    dt: float = 0.04
    times: tuple[float, ...] = (0.58, 1.58, 2.58, 3.58, 4.58)
    heading_mode: str = DEFAULT_HEADING_MODE

    def __post_init__(self) -> None:
        if self.heading_mode not in HEADING_MODES:
            raise ValueError(
                f"heading_mode must be one of {HEADING_MODES}; got {self.heading_mode!r}"
            )
        check_positive(self.update_period, "update_period")
        check_positive(self.dt, "dt")
        if not self.times or any(not (math.isfinite(t) and t >= 0) for t in self.times):
            raise ValueError(f"times must be a non-empty tuple of numbers >= 0; got {self.times!r}")

    def _heading(self, v: np.ndarray, fallback: float, updated: bool) -> float:
        if self.heading_mode == "fixed" or (self.heading_mode == "motion" and not updated):
            return fallback
        return math.atan2(v[1], v[0]) % (2.0 * math.pi)

    def inputs_at(self, t) -> np.ndarray:
        """Mean input ``(phi_R, phi_H, x_R, y_R, x_H, y_H)`` at time(s) ``t`` (s), shape (..., 6).

        Exact for the piecewise-constant velocities (no integration error).
        """
        t_arr = np.asarray(t, dtype=np.float64)
        if not np.all(np.isfinite(t_arr)) or np.any(t_arr < 0):
            raise ValueError("t must be finite and >= 0")
        flat = t_arr.reshape(-1)
        out = np.empty((flat.size, 6))
        for i, ti in enumerate(flat):
            out[i] = self._inputs_scalar(float(ti))
        return out.reshape((*t_arr.shape, 6))

    def _inputs_scalar(self, t: float) -> np.ndarray:
        pr, ph = np.array(self.robot_start, float), np.array(self.human_start, float)
        vr, vh = np.array(self.robot_velocity, float), np.array(self.human_velocity, float)
        # round-off guard so that t = 1.0 counts as "after the first update"
        n_updates = math.floor(t / self.update_period + 1e-9)
        for _ in range(n_updates):
            pr += vr * self.update_period
            ph += vh * self.update_period
            vr[1] *= self.k_robot
            vh[1] *= self.k_human
        rest = t - n_updates * self.update_period
        pr += vr * rest
        ph += vh * rest
        updated = n_updates > 0
        phi_r = self._heading(vr, self.robot_heading0, updated)
        phi_h = self._heading(vh, self.human_heading0, updated)
        return np.array([phi_r, phi_h, pr[0], pr[1], ph[0], ph[1]])

    def time_grid(self, until: float | None = None) -> np.ndarray:
        """``0, dt, 2 dt, ..`` up to ``until`` (default: the last of :attr:`times`), inclusive."""
        end = max(self.times) if until is None else float(until)
        n = math.floor(end / self.dt + 1e-9)
        return np.arange(n + 1) * self.dt
