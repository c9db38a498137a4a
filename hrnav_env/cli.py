"""Argument checks shared by hrnav's command lines (``train.py``, ``agents.evaluate``,
``hrnav-paper``): argparse ``type=`` factories for counts and comma-separated lists, and the
check that an output folder is usable, so that every CLI refuses bad input the same way
(exit status 2 and a message, before any work starts)."""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np


def int_at_least(lo: int, hi: int | None = None):
    """argparse ``type=``: an integer ``>= lo`` (and ``<= hi`` if given), with a message
    naming what is allowed."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer; got {text!r}") from None
        if v < lo or (hi is not None and v > hi):
            allowed = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
            raise argparse.ArgumentTypeError(f"must be {allowed}; got {v}")
        return v

    return parse


def _items(text: str, what: str) -> list[str]:
    """The non-empty entries of a comma-separated list (at least one)."""
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        raise argparse.ArgumentTypeError(
            f"expected a comma-separated list of at least one {what}; got {text!r}")
    return items


def choice_list(choices: Sequence[str], what: str = "name"):
    """argparse ``type=``: a comma-separated list of names from ``choices`` (at least one).

    The message of a bad entry lists every allowed name."""
    allowed = tuple(choices)

    def parse(text: str) -> list[str]:
        items = _items(text, what)
        for item in items:
            if item not in allowed:
                raise argparse.ArgumentTypeError(
                    f"unknown {what} {item!r}; choose from {', '.join(allowed)} "
                    "(comma-separated)")
        return items

    return parse


def float_list(check: Callable[[float], object] | None = None, what: str = "number"):
    """argparse ``type=``: a comma-separated list of finite numbers (at least one).

    ``check(value)`` may add a rule of its own by raising ``ValueError``; its message is
    passed on (callers pass the validator that owns the rule, e.g. the env config's)."""

    def parse(text: str) -> list[float]:
        out = []
        for item in _items(text, what):
            try:
                v = float(item)
            except ValueError:
                raise argparse.ArgumentTypeError(
                    f"expected comma-separated numbers; {item!r} is not a number") from None
            if not math.isfinite(v):
                raise argparse.ArgumentTypeError(f"each {what} must be finite; got {item!r}")
            if check is not None:
                try:
                    check(v)
                except ValueError as exc:
                    raise argparse.ArgumentTypeError(str(exc)) from None
            out.append(v)
        return out

    return parse


def check_output_dir(path: Path | str, option: str) -> Path:
    """Check that ``path`` can serve as an output folder; leaves the file system as it was.

    An existing folder must accept a new file; a missing one must be creatable together
    with its missing parents. Both are tried for real (a temporary file; the folders are
    made and removed again) because permission bits do not tell: root passes every
    ``os.access`` test, yet cannot create folders in ``/proc`` or on a read-only mount.
    Returns ``path``; raises ``ValueError`` naming ``option`` and the reason otherwise.
    """
    p = Path(path)
    try:
        exists, is_dir = p.exists(), p.is_dir()
    except OSError as exc:  # e.g. a parent folder that may not be read
        raise ValueError(f"{option}: cannot use {p} as an output folder: "
                         f"{exc.strerror or exc}") from None
    if exists and not is_dir:
        raise ValueError(f"{option}: {p} exists and is not a folder; give a folder path")
    if is_dir:
        try:
            with tempfile.TemporaryFile(dir=p):
                pass
        except OSError as exc:
            raise ValueError(f"{option}: cannot write into the folder {p}: "
                             f"{exc.strerror or exc}") from None
        return p
    missing = []  # p and its missing parents, deepest first: what the probe must remove
    q = p.absolute()
    while not os.path.lexists(q) and q.parent != q:
        missing.append(q)
        q = q.parent
    try:
        p.mkdir(parents=True)
    except OSError as exc:
        raise ValueError(f"{option}: cannot create the folder {p}: "
                         f"{exc.strerror or exc}") from None
    finally:
        for d in missing:
            with contextlib.suppress(OSError):
                d.rmdir()
    return p


def jsonable(x):
    """``x`` with numpy scalars and arrays as plain Python values, tuples as lists, dict keys
    as strings and non-finite floats as ``None`` (strict JSON has no NaN or inf)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    return x
