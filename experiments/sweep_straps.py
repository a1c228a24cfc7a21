"""Parameter sweep on CPU: fore-aft strap stiffness of femur and tibia straps on a log grid, one
controller, vmapped in chunks. Writes OUT/sweep.csv (peak left-leg torques, strap forces, GRF).

    .venv/bin/python experiments/sweep_straps.py --n 16 --controller mic --out results/sweep
"""
import argparse
import sys
import time
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import exojax  # noqa: F401
from exojax.exo.design import default_design, stack_designs
from exojax.exo.hybrid import STRAPS, simulate
from exojax.human.subject import prepare
from exojax.report.summary import AXES
from exojax.studies.study import Study


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=16, help="grid points per stiffness (n*n designs)")
    ap.add_argument("--controller", default="mic", choices=("passive", "mic", "mac"))
    ap.add_argument("--chunk", type=int, default=64)
    ap.add_argument("--out", type=Path, default=Path("results/sweep"))
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    sub = prepare(dt=0.001, lead_in=1.0)
    study = Study(sub, 0.001)
    h = sub.human
    cols = [6 + h.coords.index(c) for c in ("hip_flexion_l", "hip_adduction_l", "knee_angle_l")]
    cyc = sub.n_lead

    def metrics(design):
        out = simulate(design, study.static, study.inputs, args.controller, 0.001)
        tau = out.tau[cyc:][:, jnp.array(cols)] * jnp.asarray(h.coord_sign[np.array(cols) - 6])
        return jnp.concatenate([tau.max(0), -tau.min(0), jnp.abs(out.strap[cyc:]).max(0).reshape(-1),
                                out.grf_force[cyc:, :, 2].max()[None]])
    batched = jax.jit(jax.vmap(metrics))
    k = np.logspace(4, 6, args.n)
    grid = np.array([(a, b) for a in k for b in k])
    base = default_design()
    rows = []
    t0 = time.perf_counter()
    for s in range(0, len(grid), args.chunk):
        part = grid[s:s + args.chunk]
        pad = args.chunk - len(part)
        kk = np.concatenate([part, np.repeat(part[-1:], pad, 0)])
        stack = stack_designs(base, args.chunk)
        stack["strap"]["femur"]["k"] = stack["strap"]["femur"]["k"].at[:, 0].set(kk[:, 0])
        stack["strap"]["tibia"]["k"] = stack["strap"]["tibia"]["k"].at[:, 0].set(kk[:, 1])
        res = np.asarray(batched(stack))[:len(part)]
        rows += [np.concatenate([p, r]) for p, r in zip(part, res)]
        done = min(s + args.chunk, len(grid))
        print(f"{done}/{len(grid)} designs, {done / (time.perf_counter() - t0):.1f} designs/s",
              file=sys.stderr, flush=True)
    head = ["k_femur_x", "k_tibia_x", "hip_flexion_max", "hip_adduction_max", "knee_extension_max",
            "hip_extension_max", "hip_abduction_max", "knee_flexion_max"]
    head += [f"strap_{n}_{a}" for n in STRAPS for a in AXES] + ["grf_vertical_max"]
    args.out.mkdir(parents=True, exist_ok=True)
    tmp = args.out / "sweep.csv.tmp"
    with open(tmp, "w") as fh:
        fh.write(",".join(head) + "\n")
        for r in rows:
            fh.write(",".join(f"{v:.6g}" for v in r) + "\n")
    tmp.replace(args.out / "sweep.csv")


if __name__ == "__main__":
    main()
