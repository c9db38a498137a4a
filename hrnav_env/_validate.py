"""One rule for numbers, flags and actions at the environment's boundaries.

The world and environment configs, :class:`~hrnav_env.envs.HRCrossingEnv` and its
wrappers all check their scalar arguments here, so that every entry point accepts and
rejects the same things and says so with a ``ValueError`` that names the parameter and
what is allowed:

* a **real number** is a Python or numpy integer or float (:class:`numbers.Real`) that is
  finite and inside the parameter's range; ``bool`` (Python or numpy), strings, ``None``,
  complex numbers and containers are rejected, and so is an integer too large for a float
  (``10**400``);
* an **integer** is a Python or numpy integer (:class:`numbers.Integral`) inside its range,
  bools rejected;
* a **flag** is ``True`` or ``False`` (Python or numpy bool) and nothing else: not ``0``/``1``,
  not ``"false"``, not ``None``;
* an **action** of ``HRCrossing-v0`` is an array-like of exactly two real numbers (shape
  ``(2,)``); arrays of bool, string, complex or object dtype and any other shape are
  rejected, NaN and inf too; finite values outside ``[-1, 1]`` are clipped (the usual
  practice for Gymnasium ``Box`` actions).

Only ``math``, ``numbers``, numpy and the core's validators are imported: the configs use
this without pymunk.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

# integers, flags and the shortened repr are the core's own rules, shared
from .core._checks import check_bool as check_flag
from .core._checks import check_int as check_integer
from .core._checks import show

__all__ = ["check_action", "check_flag", "check_integer", "check_real", "describe_range",
           "show"]

_INF = math.inf
_BOOLS = (bool, np.bool_)
# numpy's native float dtypes are singletons: an identity test is the cheapest check, and
# anything else (other widths, byte orders) just takes the general path
_F32, _F64 = np.dtype(np.float32), np.dtype(np.float64)


def describe_range(lo: float, hi: float, lo_open: bool = False, hi_open: bool = False) -> str:
    """``"in (0, 5]"``, ``"> 0"``, ``"<= 1"`` or ``""`` for the range ``lo .. hi``."""
    if lo == -_INF and hi == _INF:
        return ""
    if hi == _INF:
        return f"{'>' if lo_open else '>='} {lo:g}"
    if lo == -_INF:
        return f"{'<' if hi_open else '<='} {hi:g}"
    return f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def check_real(value, name: str, lo: float = -_INF, hi: float = _INF, *,
               lo_open: bool = False, hi_open: bool = False, unit: str = "") -> float:
    """``value`` as a finite float in the range ``lo .. hi`` (module docstring's rule).

    ``lo_open``/``hi_open`` exclude the end points; ``unit`` is shown in the message.
    """
    if type(value) is float:  # the common case: skip the ABC checks
        v = value
    elif isinstance(value, _BOOLS) or not isinstance(value, numbers.Real):
        v = math.nan
    else:
        try:
            v = float(value)
        except (OverflowError, TypeError, ValueError):  # 10**400: beyond every range
            v = math.nan
    if not (math.isfinite(v) and (lo < v if lo_open else lo <= v)
            and (v < hi if hi_open else v <= hi)):
        rng = describe_range(lo, hi, lo_open, hi_open)
        raise ValueError(f"{name} must be a finite real number{' ' + rng if rng else ''}"
                         f"{f' ({unit})' if unit else ''}; got {show(value)}")
    return v


def check_action(action, name: str = "action") -> tuple[float, float]:
    """The two entries of an ``HRCrossing-v0`` action as floats clipped to ``[-1, 1]``.

    The rule is the module docstring's. A float32 or float64 ndarray of shape (2,), what
    agents send, takes a short path: this runs on every environment step.
    """
    if isinstance(action, np.ndarray) and action.shape == (2,) and (
            action.dtype is _F32 or action.dtype is _F64):
        a0, a1 = action.tolist()
    else:
        a0, a1 = _action_slow(action, name)
    if not (math.isfinite(a0) and math.isfinite(a1)):
        raise ValueError(f"{name} must be finite (NaN and inf are rejected); got {show(action)}")
    a0 = -1.0 if a0 < -1.0 else (1.0 if a0 > 1.0 else a0)
    a1 = -1.0 if a1 < -1.0 else (1.0 if a1 > 1.0 else a1)
    return a0, a1


def _action_slow(action, name: str) -> tuple[float, float]:
    try:
        arr = np.asarray(action)
    except (TypeError, ValueError):  # ragged nesting and the like
        arr = None
    if arr is None or arr.dtype.kind not in "iuf" or arr.shape != (2,):
        what = "?" if arr is None else f"dtype {arr.dtype}, shape {arr.shape}"
        raise ValueError(f"{name} must be an array-like of 2 real numbers (shape (2,); bool, "
                         f"str, complex and object entries are rejected); got {show(action)} "
                         f"({what})")
    a0, a1 = arr.astype(np.float64).tolist()
    return a0, a1
