"""Gradient-based design optimization: strap stiffness, strap placement and exo femur length tuned
with optax (Adam) to lower the MAC case's smooth peak activation of bfsh, glmax and recfem.

    .venv/bin/python experiments/optimize_design.py --steps 30 --out results/opt

Writes OUT/design.json (usable as ``exojax run --design``), OUT/history.csv and orbax
checkpoints of the optimizer state (OUT/ckpt) so a long run can be resumed with --resume.
"""
import argparse
import json
import sys
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax

import exojax  # noqa: F401
from exojax.exo.design import default_design
from exojax.studies.objectives import activation_objective
from exojax.human.subject import prepare
from exojax.studies.study import Study

# tuned parameters: (path, lower, upper); stiffness in log10 space
PARAMS = {
    "log10_k_femur": (("strap", "femur", "k"), np.log10(2e4), np.log10(1e6)),
    "log10_k_tibia": (("strap", "tibia", "k"), np.log10(2e4), np.log10(1e6)),
    "femur_site_y": (("strap_site", "femur"), -0.95, -0.2),
    "tibia_site_y": (("strap_site", "tibia"), -0.9, -0.15),
    "femur_length": (("geometry", "femur_length"), -0.03, 0.03),
}


def to_design(theta, base):
    """theta: each parameter normalised to [0, 1] over its range (equal Adam steps for all)."""
    d = jax.tree_util.tree_map(jnp.asarray, base)
    for name, (path, lo, hi) in PARAMS.items():
        v = lo + (hi - lo) * jnp.clip(theta[name], 0.0, 1.0)
        node = d
        for key in path[:-1]:
            node = node[key]
        old = node[path[-1]]
        if name.startswith("log10_k"):
            node[path[-1]] = old.at[0].set(10.0 ** v)          # fore-aft stiffness
        elif name.endswith("site_y"):
            node[path[-1]] = old.at[1].set(v)
        else:
            node[path[-1]] = v
    return d


def initial_theta(base):
    raw = {"log10_k_femur": np.log10(base["strap"]["femur"]["k"][0]),
           "log10_k_tibia": np.log10(base["strap"]["tibia"]["k"][0]),
           "femur_site_y": base["strap_site"]["femur"][1], "tibia_site_y": base["strap_site"]["tibia"][1],
           "femur_length": base["geometry"]["femur_length"]}
    return {k: jnp.asarray((raw[k] - lo) / (hi - lo)) for k, (_, lo, hi) in PARAMS.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--lr", type=float, default=0.02)
    ap.add_argument("--controller", default="mac", choices=("passive", "mic", "mac"))
    ap.add_argument("--out", type=Path, default=Path("results/opt"))
    ap.add_argument("--resume", action="store_true")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    sub = prepare(dt=0.001, lead_in=1.0)
    f = activation_objective(Study(sub, 0.001), args.controller)
    base = default_design()
    loss = lambda th: f(to_design(th, base))  # noqa: E731
    step_fn = jax.jit(jax.value_and_grad(loss))
    opt = optax.adam(args.lr)
    theta = initial_theta(base)
    state = opt.init(theta)
    args.out.mkdir(parents=True, exist_ok=True)
    import orbax.checkpoint as ocp
    ckpt = ocp.CheckpointManager(args.out.resolve() / "ckpt", options=ocp.CheckpointManagerOptions(max_to_keep=2))
    start = 0
    if args.resume and ckpt.latest_step() is not None:
        start = ckpt.latest_step()
        theta, state = ckpt.restore(start, args=ocp.args.StandardRestore((theta, state)))
    history = []
    for i in range(start, args.steps):
        value, grad = step_fn(theta)
        updates, state = opt.update(grad, state)
        theta = optax.apply_updates(theta, updates)
        history.append([i, float(value)] + [float(lo + (hi - lo) * np.clip(theta[k], 0, 1))
                                             for k, (_, lo, hi) in PARAMS.items()])
        print(f"step {i:3d}  smooth peak activation {float(value):.4f}", file=sys.stderr, flush=True)
        ckpt.save(i + 1, args=ocp.args.StandardSave((theta, state)))
    ckpt.wait_until_finished()
    d = to_design(theta, base)
    overrides = {"strap": {s: {"k": np.asarray(d["strap"][s]["k"]).tolist()} for s in ("femur", "tibia")},
                 "strap_site": {s: np.asarray(d["strap_site"][s]).tolist() for s in ("femur", "tibia")},
                 "geometry": {"femur_length": float(d["geometry"]["femur_length"])}}
    (args.out / "design.json").write_text(json.dumps(overrides, indent=2))
    with open(args.out / "history.csv", "w") as fh:
        fh.write(",".join(["step", "objective"] + list(PARAMS)) + "\n")
        for row in history:
            fh.write(",".join(f"{v:.6g}" for v in row) + "\n")


if __name__ == "__main__":
    main()
