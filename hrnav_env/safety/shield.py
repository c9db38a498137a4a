"""An action shield that uses the crossing estimate: slow down, stop or yield when risky.

:class:`SafetyShield` wraps ``HRCrossing-v0``. Before each step it scores the policy's
commanded forward speed with the environment's current crossing estimate
(:meth:`HRCrossingEnv.predicted_risk`: the same risk model as the cost, with the robot's
time to the crossing taken at the commanded speed). If that risk exceeds ``threshold``,
the speed is replaced by the closest speed on a grid over ``[0, max_v]`` whose risk is at
most the threshold -- usually slower (yield, or stop), sometimes faster (clear the
crossing first) -- and the turn rate is kept. If no speed is safe, the least risky one
is taken (ties go to the slower). ``info["shield"]`` reports what happened.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from .._validate import check_action, check_integer, check_real

#: Largest candidate grid: 10 000 speeds resolve 0.1 mm/s at 1 m/s, far below anything
#: the robot can execute, and keep a shielded step's cost bounded.
MAX_SPEEDS = 10_000


class SafetyShield(gym.Wrapper):
    """Replace risky forward speeds by the closest safe one (module docstring).

    Parameters
    ----------
    env : gym.Env
        An ``HRCrossing-v0`` environment (possibly wrapped), in ``"unicycle"`` action mode.
    threshold : float
        Largest acceptable predicted risk, a real number in (0, 1] (Python or numpy;
        bools and strings are rejected). Default 0.2.
    n_speeds : int
        Size of the candidate speed grid over ``[0, max_v]``, an integer (Python or numpy)
        in [2, 10000]. Default 21.

    Actions follow the environment's rule (:func:`hrnav_env._validate.check_action`): two
    real numbers, shape (2,); anything else raises ``ValueError`` before the shield
    scores it.

    ``info["shield"]`` is ``{"active", "v_before", "v_after", "risk_before",
    "risk_after"}`` (speeds in m/s); ``active`` is ``True`` when the action was changed
    (a risky command that no grid speed improves on is left as it is).
    """

    def __init__(self, env: gym.Env, threshold: float = 0.2, n_speeds: int = 21):
        super().__init__(env)
        self.threshold = threshold
        n_speeds = check_integer(n_speeds, "n_speeds", 2, MAX_SPEEDS)
        base = env.unwrapped
        if not hasattr(base, "predicted_risk"):
            raise ValueError("SafetyShield needs an HRCrossing-v0 environment")
        if base.config.action_mode != "unicycle":
            raise ValueError("SafetyShield needs action_mode='unicycle'")
        self._max_v = base.config.robot.max_v
        self._speeds = [self._max_v * k / (n_speeds - 1) for k in range(n_speeds)]

    @property
    def threshold(self) -> float:
        """Largest acceptable predicted risk; checked again when set."""
        return self._threshold

    @threshold.setter
    def threshold(self, value: float) -> None:
        self._threshold = check_real(value, "threshold", 0.0, 1.0, lo_open=True)

    def shield_action(self, action):
        """The action to execute and the ``info["shield"]`` record for ``action``."""
        base = self.env.unwrapped
        a_v, a_w = check_action(action)
        v = self._max_v * 0.5 * (a_v + 1.0)
        risk = base.predicted_risk(v)
        record = {"active": False, "v_before": v, "v_after": v, "risk_before": risk,
                  "risk_after": risk}
        if risk <= self.threshold:
            return action, record
        best_v, best_key = v, (math.inf, math.inf)
        for cand in self._speeds:
            r = base.predicted_risk(cand)
            # safe candidates rank by closeness to the command; unsafe ones after all safe
            # ones, by risk, then slower first
            key = (0.0, abs(cand - v)) if r <= self.threshold else (1.0 + r, cand)
            if key < best_key:
                best_key, best_v, best_r = key, cand, r
        if best_v == v:
            # nothing on the grid is less risky than the command itself: leave it
            return action, record
        record.update(active=True, v_after=best_v, risk_after=best_r)
        new = np.array([2.0 * best_v / self._max_v - 1.0, a_w], dtype=np.float32)
        return new, record

    def step(self, action):
        new_action, record = self.shield_action(action)
        base = self.env.unwrapped
        base._shield_info = record
        obs, reward, terminated, truncated, info = self.env.step(new_action)
        info["shield"] = record
        return obs, reward, terminated, truncated, info
