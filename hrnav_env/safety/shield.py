"""An action shield that uses the crossing estimate: slow down, stop or yield when risky.

:class:`SafetyShield` wraps ``HRCrossing-v0``. Before each step it scores the policy's
commanded forward speed with the environment's current crossing estimate
(:meth:`HRCrossingEnv.predicted_risk`: the same risk model as the cost, with the robot's
time to the crossing taken at the commanded speed). If that risk exceeds ``threshold``,
the speed is replaced by the closest speed on a grid over ``[0, max_v]`` whose risk is at
most the threshold -- usually slower (yield, or stop), sometimes faster (clear the
crossing first) -- and the turn rate is kept. If no speed is safe, the least risky one
is taken (ties go to the slower). ``info["shield"]`` reports what happened.

:class:`VectorSafetyShield` is the same shield on the native vector env
(:class:`~hrnav_env.envs.HRCrossingVectorEnv`): every env's command is scored with the
batched :meth:`~hrnav_env.envs.HRCrossingVectorEnv.predicted_risk`, the candidates of all
risky envs in one call, and the choice is :func:`choose_speeds`, the rule both shields
share.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from .._gym import masked_info
from .._validate import check_action, check_integer, check_real

#: Largest candidate grid: 10 000 speeds resolve 0.1 mm/s at 1 m/s, far below anything
#: the robot can execute, and keep a shielded step's cost bounded.
MAX_SPEEDS = 10_000


def choose_speeds(v, speeds, cand_risk, threshold: float):
    """The shield's choice for M risky commands: ``(best_v, best_risk, changed)``, (M,).

    ``v`` (M,) are the commanded speeds, ``speeds`` (S,) the grid and ``cand_risk`` (S, M)
    the risk of each grid speed for each command. Safe candidates (risk <= ``threshold``)
    rank by closeness to the command, unsafe ones after all safe ones by risk, then slower
    first; exact ties go to the earlier grid speed, and a NaN risk never wins.
    ``changed`` is False where the best is the command itself or no candidate is usable.
    """
    v = np.asarray(v, dtype=np.float64)
    speeds = np.asarray(speeds, dtype=np.float64)
    r = np.asarray(cand_risk, dtype=np.float64)
    safe = r <= threshold
    rank = np.where(safe, 0.0, 1.0 + r)
    rank = np.where(np.isnan(r), np.inf, rank)
    col = np.broadcast_to(speeds[:, None], r.shape)
    tie = np.where(safe, np.abs(col - v), col)
    # lexsort is stable and sorts by its last key first: the first row of each column is
    # the smallest (rank, tie) pair, the earliest grid speed among equal pairs
    best = np.lexsort((tie, rank), axis=0)[0]
    cols = np.arange(r.shape[1])
    best_v, best_r = speeds[best], r[best, cols]
    changed = np.isfinite(rank[best, cols]) & (best_v != v)
    return best_v, best_r, changed


class _ShieldSettings:
    """The threshold and speed grid both shields check the same way."""

    def _setup(self, base, threshold, n_speeds, what: str) -> None:
        self.threshold = threshold
        n_speeds = check_integer(n_speeds, "n_speeds", 2, MAX_SPEEDS)
        if base.config.action_mode != "unicycle":
            raise ValueError(f"{what} needs action_mode='unicycle'")
        self._max_v = base.config.robot.max_v
        self._speeds = [self._max_v * k / (n_speeds - 1) for k in range(n_speeds)]

    @property
    def threshold(self) -> float:
        """Largest acceptable predicted risk; checked again when set."""
        return self._threshold

    @threshold.setter
    def threshold(self, value: float) -> None:
        self._threshold = check_real(value, "threshold", 0.0, 1.0, lo_open=True)


class SafetyShield(_ShieldSettings, gym.Wrapper):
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
        gym.Wrapper.__init__(self, env)
        base = env.unwrapped
        if not hasattr(base, "predicted_risk"):
            raise ValueError("SafetyShield needs an HRCrossing-v0 environment")
        self._setup(base, threshold, n_speeds, "SafetyShield")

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
        cand = [[base.predicted_risk(c)] for c in self._speeds]
        best_v, best_r, changed = choose_speeds([v], self._speeds, cand, self.threshold)
        if not changed[0]:
            # nothing on the grid is less risky than the command itself: leave it
            return action, record
        best_v, best_r = float(best_v[0]), float(best_r[0])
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


class VectorSafetyShield(_ShieldSettings, gym.vector.VectorWrapper):
    """:class:`SafetyShield` for every env of an ``HRCrossingVectorEnv`` (module docstring).

    ``env`` is the native vector env (``gym.make_vec("HRCrossing-v0", num_envs=N,
    vectorization_mode="vector_entry_point")``, possibly wrapped) in ``"unicycle"`` mode;
    ``threshold`` and ``n_speeds`` as for :class:`SafetyShield`. Actions follow the vector
    env's rule (shape (N, 2), ``ValueError`` naming the env otherwise), checked before
    they are scored. Env ``i``'s decision is the one :class:`SafetyShield` takes on a
    single env in the same state.

    ``info["shield"]`` holds arrays of length N -- ``active``, ``v_before``, ``v_after``,
    ``risk_before``, ``risk_after`` -- with Gymnasium's ``_key`` masks (all True: every
    env's command was scored). It is this step's decision, so for an env that ended and
    was reset in the step it concerns the ended episode; ``info["final_info"]["shield"]``
    holds those rows too, masked to the ended envs.
    """

    def __init__(self, env: gym.vector.VectorEnv, threshold: float = 0.2,
                 n_speeds: int = 21):
        gym.vector.VectorWrapper.__init__(self, env)
        base = env.unwrapped
        if not (hasattr(base, "predicted_risk") and hasattr(base, "check_actions")):
            raise ValueError("VectorSafetyShield needs the native HRCrossing-v0 vector env "
                             "(gym.make_vec(..., vectorization_mode='vector_entry_point'))")
        self._setup(base, threshold, n_speeds, "VectorSafetyShield")
        self._grid = np.array(self._speeds)

    def shield_actions(self, actions):
        """The (N, 2) actions to execute and the ``info["shield"]`` arrays (unmasked)."""
        base = self.env.unwrapped
        a = base.check_actions(actions)
        v = self._max_v * 0.5 * (a[:, 0] + 1.0)
        risk = base.predicted_risk(v)
        record = {"active": np.zeros(len(v), bool), "v_before": v, "v_after": v.copy(),
                  "risk_before": risk, "risk_after": risk.copy()}
        risky = np.flatnonzero(~(risk <= self.threshold))
        if risky.size == 0:
            return a, record
        # every grid speed of every risky env in one batched call (grid-major)
        s = len(self._grid)
        cand = base.predicted_risk(np.repeat(self._grid, risky.size),
                                   env_ids=np.tile(risky, s)).reshape(s, risky.size)
        best_v, best_r, changed = choose_speeds(v[risky], self._grid, cand, self.threshold)
        rows = risky[changed]
        record["active"][rows] = True
        record["v_after"][rows] = best_v[changed]
        record["risk_after"][rows] = best_r[changed]
        # the single shield's float32 action, so a shielded env steps as it would there
        a[rows, 0] = (2.0 * best_v[changed] / self._max_v - 1.0).astype(np.float32)
        a[rows, 1] = a[rows, 1].astype(np.float32)
        return a, record

    def step(self, actions):
        new_actions, record = self.shield_actions(actions)
        obs, reward, terminated, truncated, info = self.env.step(new_actions)
        every = np.ones(len(reward), bool)
        info["shield"], info["_shield"] = masked_info(record, every), every
        done = np.asarray(terminated) | np.asarray(truncated)
        if done.any() and "final_info" in info:
            ended = {k: np.copy(x) for k, x in record.items()}
            info["final_info"]["shield"] = masked_info(ended, done)
            info["final_info"]["_shield"] = done.copy()
        return obs, reward, terminated, truncated, info
