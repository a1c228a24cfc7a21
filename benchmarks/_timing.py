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


def interleaved(fns, *args, rounds=7):
    """Best warm wall time of each compiled fn, called in turn for ``rounds`` rounds after one
    warm-up call each: on a shared machine a slow spell then hits every fn, not just one, so the
    ratios between them hold better than those of back-to-back best-of-n."""
    for fn in fns:
        jax.block_until_ready(fn(*args))
    best = [float("inf")] * len(fns)
    for _ in range(rounds):
        for i, fn in enumerate(fns):
            t = time.perf_counter()
            jax.block_until_ready(fn(*args))
            best[i] = min(best[i], time.perf_counter() - t)
    return best
