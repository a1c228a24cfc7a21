"""What any recruitment can reach on subject 19 (no exo): issue 7's targets against LP bounds.

For the rigid-tendon capacity (static optimization's) and the compliant-tendon capacity of the
dynamic recruitment (each frame free, and under its activation dynamics), per leg
(exojax.muscles.bounds):
- the least largest reserve torque of any recruitment with a <= 1, and with a <= 0.99 (if that is
  within the reserve target, some recruitment meets it with no muscle saturated);
- the least peak axial knee compression (each knee, body weights) with every |reserve| <=
  --reserve, with a <= 1 and with a <= 0.99;
then the dynamic recruitment itself over a range of reserve weights w: saturated muscles,
largest reserve and peak knee compression, i.e. what the cost function leaves of those bounds.

    .venv/bin/python experiments/saturation_bound.py [--dt 0.001] [--reserve 32] [--out bounds.json]
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from subject19 import noexo_cycle

import exojax  # noqa: F401  (x64)

WEIGHTS = (100.0, 10.0, 1.0, 0.3, 0.1)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dt", type=float, default=0.001)
    p.add_argument("--reserve", type=float, default=32.0)
    p.add_argument("--out", type=Path, help="JSON file for the results")
    args = p.parse_args()
    from exojax.muscles import bounds
    from exojax.muscles.activation_dynamics import make_mesh
    from exojax.muscles.recruitment import MESH, leg_groups, muscle_recruitment, recruitment_capacity
    from exojax.muscles.reserves import reserve_peaks
    from exojax.studies.study import knee_jrf
    sub, grf, tau = noexo_cycle(args.dt)
    tau = np.asarray(tau)
    tr, idx, cyc = sub.track, sub.so_coords, sub.cycle
    R, T = tr.moment_arm[cyc][:, idx], np.arange(len(tr.time))[cyc]
    bw = sub.body_weight
    out = {"dt_s": args.dt, "reserve_nm": args.reserve, "frames": len(T)}
    mesh = make_mesh(len(T), args.dt, MESH)
    for name, method, msh in (("rigid", "static", None), ("compliant", "dynamic", None),
                              ("compliant, activation dynamics", "dynamic", mesh)):
        fmax, fp = recruitment_capacity(sub, tau, method)
        t0 = time.perf_counter()
        res = {"min_max_reserve_nm": {}}
        for k, (side, m, c) in enumerate(zip("rl", *leg_groups(sub))):
            c = c[c < len(idx)]
            leg = (R[:, c][:, :, m], fmax[:, m], fp[:, m], tau[:, idx][:, c])
            res["min_max_reserve_nm"][side] = least = {str(a): bounds.min_max_reserve(*leg, a, msh)
                                                        for a in (1.0, 0.99)}
            # the least peak knee compression with every reserve within --reserve, with a <= 1 and,
            # where feasible, with no muscle at a >= 0.99 (all three of issue 7's targets at once)
            knee = (tr.shank_inertial[T, k], tr.shank_muscle_dir[T, k][:, m],
                    tr.xmat[T, sub.human.body(f"tibia_{side}")], np.asarray(grf.force)[:, k], args.reserve)
            res.setdefault("knee_floor_bw", {})[side] = {
                str(a): bounds.knee_floor(*leg, *knee, a, msh) / bw for a in (1.0, 0.99)
                if least[str(a)] <= args.reserve}
        res["lp_s"] = time.perf_counter() - t0
        print(name, res, flush=True)
        out[name] = res
    out["dynamic_by_reserve_weight"] = rows = {}
    for w in WEIGHTS:
        so = muscle_recruitment(sub, tau, method="dynamic", reserve_weight=w)
        a = np.asarray(so.activation)
        knee = -float(np.min(knee_jrf(sub, {"recruitment": so, "grf": grf, "exo": None}, "l"))) / bw
        rows[str(w)] = {"saturated": int(np.sum(a.max(0) >= 0.99)),
                        "max_reserve_nm": max(reserve_peaks(sub.human, idx, so.residual).values()),
                        "knee_jrf_bw": knee}
        print(f"w {w:g}:", rows[str(w)], flush=True)
    if args.out:
        args.out.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
