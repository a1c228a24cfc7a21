"""Benchmark muscle recruitment: static optimization (exojax.muscles.static_optimization) and
dynamic optimization over one gait cycle (exojax.muscles.dynamic_optimization: two legs of 40
muscles / 5 coordinates as vmapped groups, 10 ms mesh), compile and warm times, forward and
gradient, a vmapped batch of designs, and the ratio dynamic / static in the same run.

Usage: python benchmarks/bench_recruitment.py [dynamic]  (dynamic: only the dynamic part; static: M=80 muscles, J=14 coordinates)
The persistent compile cache is disabled here so compile times are honest.
"""
import atexit
import shutil
import tempfile
import time

import jax
import jax.numpy as jnp

import exojax  # noqa: F401  (x64)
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
    return min(warm)


def dynamic_problem(T=671, groups=2, seed=0):
    from exojax.synthetic import make_problem as synthetic
    parts = [synthetic(seed + g, T, 40, 5, sat_frames=T // 10) for g in range(groups)]
    return tuple(jnp.stack([jnp.asarray(p[i]) for p in parts]) for i in range(4))


def bench_dynamic(T=671, batch=4):
    from exojax.muscles.activation_dynamics import make_mesh
    from exojax.muscles.dynamic_optimization import recruit_dynamic
    mesh = make_mesh(T, 0.001)

    def one(tau, R, fmax, fp):   # both legs, one design
        return jax.vmap(lambda *a: recruit_dynamic(*a, mesh).activation)(tau, R, fmax, fp)
    args = dynamic_problem(T)
    st = tuple(jnp.concatenate(list(x), axis=-1) for x in (args[2], args[3]))   # (T, 80) per-frame SO inputs
    tau_s = jnp.concatenate(list(args[0]), axis=-1)
    R_s = jnp.zeros((T, 10, 80)).at[:, :5, :40].set(args[1][0]).at[:, 5:, 40:].set(args[1][1])
    t_static = bench(f"static one cycle T={T}", forward, (tau_s, R_s) + st)
    t_dyn = bench(f"dynamic one cycle T={T}", one, args)
    scales = jnp.linspace(0.8, 1.2, batch)
    bench(f"dynamic vmap {batch} designs", lambda s, *a: jax.vmap(lambda k: one(a[0] * k, *a[1:]))(s),
          (scales,) + args)
    bench("dynamic grad one cycle", jax.grad(lambda *a: jnp.sum(one(*a) ** 2)), args)
    print(f"dynamic / static warm time ratio: {t_dyn / t_static:.1f}")
    moco_ratio(t_dyn)


def moco_ratio(t_dyn):
    """MocoInverse's wall time on subject 19's cycle over the dynamic recruitment's warm time. A
    solve takes half an hour or more, so the ones stored under tests/data by
    experiments/moco_inverse_reference.py (run on this kind of machine) are used."""
    import json
    from pathlib import Path
    for path in sorted((Path(__file__).resolve().parents[1] / "tests" / "data").glob("moco_inverse_subject19_*.json")):
        ref = json.loads(path.read_text())
        wall = ref["solve"]["wall_s"]
        print(f"MocoInverse ({ref['tendon']} tendons, {ref['n_muscles']} muscles, mesh "
              f"{ref['solve']['mesh_interval_s']} s; stored solve) {wall:.0f} s: "
              f"{wall / t_dyn:.0f}x exojax's dynamic recruitment warm")


if __name__ == "__main__":
    import sys
    print(f"backend {jax.default_backend()}, M={M}, J={J}, iters={ITERS}")
    for T in (200, 2000) if sys.argv[1:] != ["dynamic"] else ():
        args = make_problem(T)
        bench(f"forward T={T}", forward, args)
        bench(f"grad (tau,R,fmax,fp) T={T}", grad_all, args)
    bench_dynamic()
