"""The pedestrian's goal direction, estimated from its track (``risk.goal_direction``).

The walker of :mod:`hrnav_env.world` heads along ``psi(s) = g + e(s)``: its goal direction
``g`` plus a stationary Ornstein-Uhlenbeck offset ``e`` (std ``sigma``, correlation time
``tau``). Because ``e`` reverts to 0, the headings the tracker has seen over the last ``T``
seconds say where ``g`` lies. For a continuous record ``psi`` on ``[0, T]`` the best linear
unbiased estimate of an OU process's mean is

    g_hat = (psi(0) + psi(T) + (1/tau) int_0^T psi ds) / (2 + T / tau),
    Var(g_hat - g) = 2 sigma^2 / (2 + T / tau),

the endpoints weighted as ``tau`` seconds of the interior each (at ``T = 0`` it is the one
heading seen, with the walk's full variance ``sigma^2``). :class:`GoalDirection` keeps the
record's running sums (trapezoid rule over the control steps) for one pedestrian,
:class:`GoalDirectionBatch` for ``M`` at once; :mod:`hrnav_env.perception.arrival` turns
``(g_hat, Var)`` into the predicted chord heading and its variance.

Headings are taken relative to the record's first one (so the sums never wrap). The record
restarts when the pedestrian stands (no heading to learn from) and when its tracked
heading leaves the estimate by more than :data:`RESTART_SIGMAS` walk stds plus
:data:`RESTART_SLACK`. The deviation's std is at most ``sqrt(2) sigma`` (the walk's offset
and the estimate's error, each at most ``sigma``), so a walk of this model crosses the limit
on a given step with probability below 5e-4 at any ``sigma`` and below 1e-6 at the default
0.1 rad: past it the pedestrian has turned to a new goal (or been pushed off its course),
and the old record describes a direction it no longer keeps.

Where the walker is not the OU walker (social forces bending its course), the estimate is
the same formula applied to a process it does not describe: the calibration study measures
what it is worth there (docs/calibration).
"""

from __future__ import annotations

import math

import numpy as np

#: Restart the record when ``|psi - g_hat| > RESTART_SIGMAS * sigma + RESTART_SLACK``.
RESTART_SIGMAS = 5.0
#: Slack (rad) of the restart test, for the tracker's own heading error at tiny ``sigma``.
RESTART_SLACK = 0.2

_TWO_PI = 2.0 * math.pi


def goal_estimate_variance(duration: float, sigma: float, tau: float) -> float:
    """``Var(g_hat - g) = 2 sigma^2 / (2 + T / tau)`` (rad^2) after a record of ``T`` s."""
    return 2.0 * sigma * sigma / (2.0 + duration / tau)


class GoalDirection:
    """Running goal-direction estimate of one pedestrian (module docstring).

    ``sigma`` (rad) and ``tau`` (s) are the walk's; ``dt`` (s) the time between updates.
    """

    def __init__(self, sigma: float, tau: float, dt: float):
        self.sigma, self.tau, self.dt = float(sigma), float(tau), float(dt)
        self._limit = RESTART_SIGMAS * self.sigma + RESTART_SLACK
        self.restart()

    def restart(self) -> None:
        """Forget the record (a new episode)."""
        self._steps = -1  # no heading seen yet

    def update(self, heading: float, walking: bool) -> tuple[float, float]:
        """Add this step's tracked ``heading`` (rad); return ``(g_hat, Var)`` (rad, rad^2).

        ``walking`` False (the pedestrian stands) restarts the record; the returned
        estimate is then the heading itself with the walk's variance.
        """
        if self._steps >= 0 and walking:
            d = math.remainder(heading - self._ref, _TWO_PI)
            g, var = self._estimate(d, self._steps + 1, self._sum + d)
            if abs(math.remainder(heading - g, _TWO_PI)) <= self._limit:
                self._steps += 1
                self._sum += d
                return g, var
        # a new record starts at this heading
        self._ref, self._sum = heading, 0.0
        self._steps = 0 if walking else -1
        return heading, self.sigma * self.sigma

    def _estimate(self, d: float, steps: int, total: float) -> tuple[float, float]:
        # record of ``steps`` intervals: headings d_0 = 0, ..., d_n = d (relative to the
        # first), trapezoid integral dt * (total - d / 2)
        duration = steps * self.dt
        x = duration / self.tau
        integral = self.dt * (total - 0.5 * d)
        g = self._ref + (d + integral / self.tau) / (2.0 + x)
        return g, 2.0 * self.sigma * self.sigma / (2.0 + x)


class GoalDirectionBatch:
    """:class:`GoalDirection` for ``m`` pedestrians at once (arrays of shape ``(m,)``)."""

    def __init__(self, m: int, sigma: float, tau: float, dt: float):
        self.sigma, self.tau, self.dt = float(sigma), float(tau), float(dt)
        self._limit = RESTART_SIGMAS * self.sigma + RESTART_SLACK
        self._ref = np.zeros(m)
        self._sum = np.zeros(m)
        self._steps = np.full(m, -1, dtype=np.int64)

    def restart(self, rows=None) -> None:
        """Forget the records of ``rows`` (None: all)."""
        self._steps[slice(None) if rows is None else rows] = -1

    def update(self, heading: np.ndarray, walking: np.ndarray, rows=None):
        """:meth:`GoalDirection.update` for ``rows`` (None: all); ``heading``/``walking``
        hold those rows' values. Returns ``(g_hat, Var)`` arrays for those rows."""
        sel = slice(None) if rows is None else rows
        heading = np.asarray(heading, dtype=np.float64)
        walking = np.asarray(walking, dtype=bool)
        ref, total, steps = self._ref[sel], self._sum[sel], self._steps[sel]
        d = np.remainder(heading - ref + math.pi, _TWO_PI) - math.pi
        n = steps + 1
        x = n * self.dt / self.tau
        tot = total + d
        g = ref + (d + self.dt * (tot - 0.5 * d) / self.tau) / (2.0 + x)
        var = 2.0 * self.sigma * self.sigma / (2.0 + x)
        off = np.abs(np.remainder(heading - g + math.pi, _TWO_PI) - math.pi)
        keep = (steps >= 0) & walking & (off <= self._limit)
        g = np.where(keep, g, heading)
        var = np.where(keep, var, self.sigma * self.sigma)
        self._ref[sel] = np.where(keep, ref, heading)
        self._sum[sel] = np.where(keep, tot, 0.0)
        self._steps[sel] = np.where(keep, n, np.where(walking, 0, -1))
        return g, var
