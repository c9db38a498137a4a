"""Timing helpers shared by the benchmark scripts (``from _timing import ...``).

The machines these run on are shared and noisy, so every helper reports a *median* over
blocks of calls, not a minimum or a mean. All times are seconds per call.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable


def median_per_call(fn: Callable[[], object], calls: int, repeats: int) -> float:
    """Median seconds per call of ``fn`` over ``repeats`` blocks of ``calls`` calls."""
    samples = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        samples.append((time.perf_counter() - t0) / calls)
    return statistics.median(samples)


def median_time(fn: Callable[[], object], repeats: int, min_time: float = 0.05) -> float:
    """Median seconds per call of ``fn`` over ``repeats`` blocks of enough calls to last
    about ``min_time`` seconds each (after one warm-up call and one timed call)."""
    fn()
    t0 = time.perf_counter()
    fn()
    once = max(time.perf_counter() - t0, 1e-7)
    return median_per_call(fn, max(1, int(min_time / once)), repeats)


def per_call(fn: Callable[[], object], n: int, block: int = 50) -> float:
    """Median seconds of ``fn()`` over ``n`` calls, timed in blocks of ``block``."""
    return median_per_call(fn, block, max(1, n // block))


def cartpole_vector_step(n: int, calls: int, repeats: int) -> float:
    """Median seconds per env-step of gymnasium's native ``CartPoleVectorEnv`` with ``n``
    envs (the reference the batched benchmarks quote ratios against)."""
    import numpy as np
    from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

    env = CartPoleVectorEnv(num_envs=n)
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 2, (64, n))
    state = {"i": 0}

    def step():
        state["i"] = (state["i"] + 1) & 63
        env.step(actions[state["i"]])

    out = median_per_call(step, calls, repeats) / n
    env.close()
    return out
