"""Per-env random streams of the batched world, laid out so env ``i`` sees what a lone
:class:`~hrnav_env.world.World` reset with the same generator sees.

Env ``i`` owns an *episode generator* (``np.random.default_rng(seed_i)`` at a seeded reset,
kept and continued by unseeded ones). From it, in this order, a reset draws:

1. the scenario (:func:`hrnav_env.world.scenarios.sample_scenario`, then, for K > 1, the
   further pedestrians of :func:`.crowd.sample_crowd`);
2. three raw 64-bit words that seed the env's private PCG64 *process-noise* generator
   exactly as ``World.reset_to`` does (128-bit state, odd increment);
3. later, on demand, the *measurement noise*, in blocks of :data:`MEASURE_BLOCK` normals
   (a block is replaced when a call needs more normals than it has left, like World's);
   a call may draw for some envs only (:meth:`MeasurementNoise.take`'s ``env_ids``), so
   sensing the envs just reset leaves the others' streams untouched.

The process stream is read row by row, one row of K normals per physics step (row 0 gives
the stationary start offsets ``e_0``); for K = 1 that is World's stream of single normals.
Blocks are refilled env by env (a Python loop over the envs whose block ran out, about
once every ``PROCESS_BLOCK`` physics steps per env), so that every env's stream is
independent of when the others were reset. Nothing here depends on other envs or on N.
"""

from __future__ import annotations

import math

import numpy as np

#: Rows of process noise drawn per refill (one row per physics step).
PROCESS_BLOCK = 256
#: Measurement normals per block for K = 1 (World's ``NOISE_BLOCK``; same discards).
MEASURE_BLOCK = 64


def process_generator(rng: np.random.Generator) -> np.random.Generator:
    """A PCG64 generator seeded from three raw words of ``rng`` (World's rule)."""
    w0, w1, w2 = rng.bit_generator.random_raw(3).tolist()
    bg = np.random.PCG64(0)
    st = bg.state
    st["state"]["state"] = (w0 << 64) | w1
    st["state"]["inc"] = (w2 << 1) | 1
    bg.state = st
    return np.random.Generator(bg)


class ProcessNoise:
    """Rows of K standard normals per env, one row per physics step."""

    def __init__(self, n: int, k: int, block: int = PROCESS_BLOCK):
        self.block = int(block)
        self.buf = np.zeros((n, self.block, k))
        self.idx = np.full(n, self.block, dtype=np.int64)
        self.gens: list[np.random.Generator | None] = [None] * n
        self._rows = np.arange(n)

    def reseed(self, i: int, rng: np.random.Generator) -> np.ndarray:
        """Seed env ``i``'s stream from its episode generator; returns its first row."""
        self.gens[i] = process_generator(rng)
        self._refill(i)
        self.idx[i] = 1
        return self.buf[i, 0]

    def _refill(self, i: int) -> None:
        self.gens[i].standard_normal(out=self.buf[i])
        self.idx[i] = 0

    def take(self) -> np.ndarray:
        """The next row of every env, shape ``(N, K)``."""
        idx = self.idx
        if idx.max() >= self.block:
            for i in np.flatnonzero(idx >= self.block).tolist():
                self._refill(i)
        out = self.buf[self._rows, idx]
        idx += 1
        return out


class MeasurementNoise:
    """Standard normals per env, drawn from each env's episode generator in blocks."""

    def __init__(self, n: int, per_call: int):
        # a block must hold the largest call; K = 1 keeps World's 64
        self.block = MEASURE_BLOCK * max(1, math.ceil(per_call / MEASURE_BLOCK))
        self.buf = np.zeros((n, self.block))
        self.idx = np.full(n, self.block, dtype=np.int64)
        self.rngs: list[np.random.Generator | None] = [None] * n
        self._rows = np.arange(n)[:, None]

    def restart(self, i: int, rng: np.random.Generator) -> None:
        """Env ``i`` draws from ``rng`` from now on, starting with a fresh block."""
        self.rngs[i] = rng
        self.idx[i] = self.block

    def take(self, count: int, env_ids: np.ndarray | None = None) -> np.ndarray:
        """The next ``count`` normals of every env, shape ``(N, count)``, or of the envs
        ``env_ids`` only (distinct indices, checked by the caller), shape
        ``(len(env_ids), count)``: the other envs' streams are left where they are, so an
        env's draws do not depend on which other envs were sensed (a reset's sensing)."""
        if env_ids is None:
            rows, idx = self._rows, self.idx
        else:
            rows = env_ids[:, None]
            idx = self.idx[env_ids]
        full = idx + count > self.block
        if full.any():
            for j in np.flatnonzero(full).tolist():
                i = int(rows[j, 0])
                # drawn into the row in place: the same normals as a fresh array's
                self.rngs[i].standard_normal(out=self.buf[i])
                idx[j] = 0
        out = self.buf[rows, idx[:, None] + np.arange(count)]
        idx += count
        if env_ids is not None:
            self.idx[env_ids] = idx
        return out
