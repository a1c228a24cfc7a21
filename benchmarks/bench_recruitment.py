"""Benchmark exojax.recruitment: compile and warm times, forward and gradient.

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
import numpy as np

from exojax.recruitment import _recruit

# fresh, empty persistent cache: compile times are honest on every run
_cache = tempfile.mkdtemp(prefix="bench_recruitment_")
atexit.register(shutil.rmtree, _cache, True)
jax.config.update("jax_compilation_cache_dir", _cache)

M, J, ITERS, W = 80, 14, 30, 100.0


def make_problem(T, seed=0):
    rng = np.random.default_rng(seed)
    R0 = np.zeros((J, M))
    for m in range(M):
        js = rng.choice(J, size=rng.integers(1, 3), replace=False)
        R0[js, m] = rng.choice([-1, 1], size=js.size) * rng.uniform(0.005, 0.05, size=js.size)
    R = R0[None] * (1 + 0.2 * rng.standard_normal((T, J, M)))
    F0 = rng.uniform(200, 4000, M)
    fmax = F0[None] * rng.uniform(0.3, 1.3, (T, M))
    fp = F0[None] * np.where(rng.random((T, M)) < 0.3, rng.uniform(0, 0.05, (T, M)), 0.0)
    a = np.where(rng.random((T, M)) < 0.5, rng.uniform(0, 0.6, (T, M)), 0.0)
    tau = np.einsum("tjm,tm->tj", R, a * fmax + fp) + 10 * rng.standard_normal((T, J))
    tau[: T // 10] *= 4.0   # 10 % of frames beyond capacity
    return tuple(jnp.asarray(x) for x in (tau, R, fmax, fp))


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
