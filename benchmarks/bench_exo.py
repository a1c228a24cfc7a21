"""Hybrid human + exo simulation timings on the embedded default running cycle (dt = 1 ms).

1. One case (MAC) over one gait cycle with its lead-in: compile vs warm.
2. A vmapped batch of 64 designs (strap stiffness, femur length): designs per second.
3. The naive way, same run: the full coupled human + exo model through ``mjx.forward`` every step
   (then the same partitioned solve for exo accelerations and human torques), per design.
Ratios are within this run, on this machine. Run: .venv/bin/python benchmarks/bench_exo.py
"""
import argparse
import warnings

import jax
import jax.numpy as jnp
import numpy as np

import exojax  # noqa: F401
from _timing import timed
from exojax.exo.design import default_design, stack_designs
from exojax.exo.hybrid import simulate
from exojax.human.subject import prepare
from exojax.studies.study import Study


def designs(base, n, seed=0):
    rng = np.random.default_rng(seed)
    stack = stack_designs(base, n)
    k = stack["strap"]["femur"]["k"] * rng.uniform(0.5, 1.5, (n, 1))
    stack["strap"]["femur"]["k"] = k
    stack["geometry"]["femur_length"] = jnp.asarray(rng.uniform(-0.02, 0.02, n))
    return stack


def naive(study, n_steps, minimal):
    """Per-step mjx.forward of the coupled model + partitioned hybrid solve, as a lax.scan.

    minimal=False: the model as built (equality constraints, joint limits, contacts);
    minimal=True: constraint, contact and passive computations disabled (the cheapest forward).
    """
    from exojax._mjx import mjx
    from exojax.exo.model import coupled_mjmodel
    from exojax.human.track import ID_DISABLE
    sub = study.subject
    m = coupled_mjmodel(sub.human, default_design())
    if minimal:
        m.opt.disableflags |= ID_DISABLE
    mx = mjx.put_model(m)
    nh, nq = sub.human.nv, sub.human.model.nq
    tr = sub.track
    xs = (jnp.asarray(tr.qpos[:n_steps]), jnp.asarray(tr.qvel[:n_steps]), jnp.asarray(tr.qacc[:n_steps]))

    def step(state, x):
        qe, ve = state
        qpos, qvel, qacc = x
        d = mjx.make_data(mx).replace(qpos=jnp.concatenate([qpos, qe]), qvel=jnp.concatenate([qvel, ve]))
        d = mjx.forward(mx, d)
        M = mjx.full_m(mx, d)
        a_e = jnp.linalg.solve(M[nh:, nh:], -d.qfrc_bias[nh:] - M[nh:, :nh] @ qacc)
        tau = M[:nh, :nh] @ qacc + M[:nh, nh:] @ a_e + d.qfrc_bias[:nh]
        ve = ve + 0.001 * a_e
        return (qe + 0.001 * ve, ve), tau
    state = (jnp.asarray(study.inputs.exo_q[0]), jnp.asarray(study.inputs.exo_qd[0]))
    return jax.jit(lambda s: jax.lax.scan(step, s, xs)[1]), state, nq


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--naive-steps", type=int, default=100)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    sub = prepare(dt=0.001, lead_in=1.0)
    study = Study(sub, 0.001)
    T = len(sub.track.time)
    base = default_design()
    one = jax.jit(lambda d: simulate(d, study.static, study.inputs, "mac", 0.001).tau)
    first, warm, _ = timed(one, base)
    print(f"one MAC case, {T} steps: compile+run {first:.1f} s, warm {warm:.3f} s "
          f"({1e6 * warm / T:.0f} us/step)")
    batch = designs(base, args.batch)
    many = jax.jit(jax.vmap(lambda d: simulate(d, study.static, study.inputs, "mac", 0.001).tau))
    first_b, warm_b, _ = timed(many, batch, repeats=1)
    print(f"vmap over {args.batch} designs: compile+run {first_b:.1f} s, warm {warm_b:.2f} s, "
          f"{args.batch / warm_b:.1f} designs/s ({warm_b / args.batch:.3f} s per design)")
    for minimal, label in ((False, "as built"), (True, "constraints off")):
        try:
            fn, state, _ = naive(study, args.naive_steps, minimal)
            first_n, warm_n, _ = timed(fn, state, repeats=1)
        except Exception as e:   # MJX may not support every feature of the full model
            print(f"naive coupled mjx.forward ({label}): not available ({type(e).__name__}: {e})")
            continue
        per_design = warm_n / args.naive_steps * T
        print(f"naive coupled mjx.forward ({label}): compile+run {first_n:.1f} s, warm "
              f"{1e3 * warm_n / args.naive_steps:.2f} ms/step -> {per_design:.1f} s per design ({T} steps)")
        print(f"  speed-up per design vs naive ({label}): single {per_design / warm:.0f}x, "
              f"batched {per_design / (warm_b / args.batch):.0f}x")


if __name__ == "__main__":
    main()
