"""Argument types shared by hrnav's command lines (``train.py``, ``hrnav-paper``)."""

from __future__ import annotations

import argparse


def int_at_least(lo: int):
    """argparse ``type=``: an integer ``>= lo``, with a message naming what is allowed."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer; got {text!r}") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"must be >= {lo}; got {v}")
        return v

    return parse
