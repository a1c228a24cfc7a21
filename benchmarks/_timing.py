"""Timing helpers: compile (first call) and warm (best of repeats) measured separately."""
import time

import jax


def timed(fn, *args, repeats=3):
    """(first_call_s, warm_s, result): first call includes tracing and compilation."""
    t = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t
    warm = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        warm = min(warm, time.perf_counter() - t)
    return first, warm, out
