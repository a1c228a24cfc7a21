"""Can any cuff position keep MAC's straps within their comfort limits? issue 8's limits against an LP bound.

Runs MAC with a design (default the paper's) on a motion (default the embedded one) and, per
frame of the reported cycle (exojax.studies.strap_bound):
- the share MAC asks of the straps, S = T / 2 (half the hip and knee torque total), and the
  torques the run's strap forces gave (M_SH f);
- the least peak strap force, over every split of the four straps' forces that gives S, as a
  multiple of the comfort limits: at the design's cuff positions and on a grid over the design
  space's (femur and tibia strap_site y), the other 23 parameters not entering it;
- the same bound for the run's own strap torques, which its strap forces attain: a check that the
  bound stays below the run's peak;
- the exact (ball, not polytope) optimum at the design's cuffs and at the grid's least, by
  cutting planes: the least over the design space lies between the grid's least and the latter.

    .venv/bin/python experiments/strap_force_bound.py [--design D.json] [--grid 30] [--out bound.json]
"""
from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np

import exojax  # noqa: F401  (x64)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--design", type=Path, help="design JSON (default: the paper's)")
    p.add_argument("--motion", help="IK .mot (default: the embedded motion)")
    p.add_argument("--grf")
    p.add_argument("--model")
    p.add_argument("--mass", type=float)
    p.add_argument("--grid", type=int, default=30, help="cuff positions per segment")
    p.add_argument("--out", type=Path, help="JSON file for the results")
    args = p.parse_args()
    from exojax.exo.design import load_design
    from exojax.studies import strap_bound as sb
    from exojax.studies.constraints import strap_limits
    from exojax.studies.design_space import DesignSpace
    from exojax.studies.study import Study, prepare_subject
    design = load_design(args.design)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sub = prepare_subject(args.motion, args.grf, args.mass, args.model, design=design)
        study = Study(sub, 0.001)
        x, exo = sb.mac_run(study, design)
    arms = sb.site_arms(design, study.static, x)
    M = arms.M
    strap = np.asarray(exo.strap)
    share = sb.mac_share(np.asarray(exo.tau)[:, list(study.static.hip_knee_rows)], strap, M)
    given = sb.strap_torques(M, strap)
    peak = np.linalg.norm(strap, axis=2) / np.asarray(strap_limits())           # (T, 4)
    frames = range(len(M))
    t0 = time.perf_counter()
    at_design = sb.frame_bounds(M, share, frames)
    own = sb.frame_bounds(M, given, frames)
    ps = DesignSpace.load(["strap_sites"]).params      # one range per segment; the grid spans both
    lo, hi = min(float(q.lower[0]) for q in ps), max(float(q.upper[0]) for q in ps)
    grid = np.linspace(lo, hi, args.grid)
    binding = np.flatnonzero(at_design > 0.6)     # a subset of frames: still a lower bound
    G = sb.site_grid(arms, share, binding, grid)
    i, j = np.unravel_index(G.argmin(), G.shape)
    # the cone optimum (cutting planes, within 1e-4) at the design's cuffs and at the grid's least
    exact = [sb.peak_bound(Mx, share, frames, rtol=1e-4) for Mx in (M, arms(grid[i], grid[j]))]
    out = {
        "design": str(args.design or "paper"), "frames": len(M),
        "run_peak_over_limit": peak.max(0).round(4).tolist(),
        "run_strap_torque_vs_request_rel": float(np.linalg.norm(given - share) / np.linalg.norm(share)),
        "bound_at_design_sites": round(float(at_design.max()), 4), "its_frame": int(np.argmax(at_design)),
        "bound_own_torques": round(float(own.max()), 4),
        "own_bound_le_run_peak": bool(np.all(own <= peak.max(1) * (1 + 1e-7))),
        "grid": [round(float(lo), 3), round(float(hi), 3), args.grid], "grid_frames": len(binding),
        "bound_min_over_sites": round(float(G.min()), 4),
        "at_sites": [round(float(grid[i]), 3), round(float(grid[j]), 3)],
        "largest_share_within_limits": round(0.5 / float(G.min()), 4),
        "exact_at_design_sites": round(float(exact[0]), 4), "exact_at_least_sites": round(float(exact[1]), 4),
        "seconds": round(time.perf_counter() - t0, 1),
    }
    print(json.dumps(out, indent=1))
    if args.out:
        args.out.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
