"""Benchmark one design-optimization step: compile time, warm time per step, gradient/forward ratio.

Usage: python benchmarks/bench_optimize.py [--lead-in 1.0] [--repeats 7]
Default motion, MAC, the paper's design, all families of models/design_space.json. The forward
is the same objective (simulation, recruitment, penalties) without the gradient; a step is one
value-and-grad plus the optax update and the orbax checkpoint. Forward and value-and-grad are
timed interleaved (best of --repeats rounds each), so their ratio is within the same spells.
The persistent compile cache is off here so compile times are honest.
"""
import argparse
import atexit
import json
import shutil
import tempfile
import time
import warnings

import jax
import jax.numpy as jnp

import exojax  # noqa: F401  (x64)
from _timing import interleaved

_cache = tempfile.mkdtemp(prefix="bench_optimize_")
atexit.register(shutil.rmtree, _cache, True)
jax.config.update("jax_compilation_cache_dir", _cache)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lead-in", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    import numpy as np

    from exojax.exo.design import default_design
    from exojax.human.subject import prepare
    from exojax.studies.design_space import DesignSpace
    from exojax.studies.objectives import design_objective
    from exojax.studies.optimize import Checkpoints, Settings, make_optimizer
    from exojax.studies.study import Study
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sub = prepare(dt=0.001, lead_in=args.lead_in)
    space, base = DesignSpace.load(), default_design()
    z = jnp.asarray(space.from_design(base))
    f = design_objective(Study(sub, 0.001), "mac")
    ref = jnp.full(6, jnp.inf)
    loss = lambda zz, r: f(space.to_design(zz, base), r)
    fwd = jax.jit(lambda zz, r: loss(zz, r)[0])
    vg = jax.jit(jax.value_and_grad(loss, has_aux=True))
    out = {"frames_simulated": len(sub.track.time), "frames_objective": len(sub.cycle_time),
           "parameters": space.size}
    comp = {}
    for name, fn in (("forward", fwd), ("value_and_grad", vg)):
        t = time.perf_counter()
        comp[name] = fn.lower(z, ref).compile()
        out[f"{name}_compile_s"] = time.perf_counter() - t
    warm = interleaved(list(comp.values()), z, ref, rounds=args.repeats)
    for name, w in zip(comp, warm):
        out[f"{name}_warm_s"] = w
    step_fn = comp["value_and_grad"]
    out["gradient_forward_ratio"] = out["value_and_grad_warm_s"] / out["forward_warm_s"]
    # a whole optimizer step: value-and-grad, optax update, orbax checkpoint
    s = Settings(families=space.families)
    opt = make_optimizer(s)
    state = opt.init(z)
    tmp = tempfile.mkdtemp(prefix="bench_optimize_ckpt_")
    ck = Checkpoints(tmp)
    ck.start(s, space)
    best = np.inf
    for k in range(3):
        t = time.perf_counter()
        _, g = step_fn(z, ref)
        u, state = opt.update(g, state, z)
        z = jax.block_until_ready(z + u)
        ck.save(k + 1, {"z": np.asarray(z), "opt": state, "step": np.int64(k + 1)})
        best = min(best, time.perf_counter() - t)
    shutil.rmtree(tmp, True)
    out["step_warm_s"] = best
    print(json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in out.items()}, indent=1))


if __name__ == "__main__":
    main()
