"""Benchmark exojax.muscles.static_optimization: compile and warm times, forward and gradient.

Usage: python benchmarks/bench_recruitment.py  (M=80 muscles, J=14 coordinates)
The persistent compile cache is disabled here so compile times are honest.
"""
import atexit
import shutil
import tempfile
import time

import exojax  # noqa: F401  (x64)
import jax
import jax.numpy as jnp

from exojax.muscles.static_optimization import _recruit

# fresh, empty persistent cache: compile times are honest on every run
_cache = tempfile.mkdtemp(prefix="bench_recruitment_")
atexit.register(shutil.rmtree, _cache, True)
jax.config.update("jax_compilation_cache_dir", _cache)

M, J, ITERS, W = 80, 14, 30, 100.0


def make_problem(T, seed=0):
    from exojax.synthetic import make_problem as synthetic
    return tuple(jnp.asarray(x) for x in synthetic(seed, T, M, J, sat_frames=T // 10))


def forward(tau, R, fmax, fp):
    return _recruit(tau, R, fmax, fp, W, ITERS)


def loss(tau, R, fmax, fp):
    return jnp.sum(forward(tau, R, fmax, fp).activation ** 2)


grad_all = jax.grad(loss, argnums=(0, 1, 2, 3))


def bench(name, fn, args, reps=3):
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    t1 = time.perf_counter()
    jax.block_until_ready(compiled(*args))
    t2 = time.perf_counter()
    warm = []
    for _ in range(reps):
        t = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        warm.append(time.perf_counter() - t)
    print(f"{name:26s} compile {t1 - t0:6.2f} s   first run {t2 - t1:7.3f} s   warm {min(warm):7.3f} s")


if __name__ == "__main__":
    print(f"backend {jax.default_backend()}, M={M}, J={J}, iters={ITERS}")
    for T in (200, 2000):
        args = make_problem(T)
        bench(f"forward T={T}", forward, args)
        bench(f"grad (tau,R,fmax,fp) T={T}", grad_all, args)
