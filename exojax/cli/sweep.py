"""``exojax sweep``: many designs of one or more controllers, every design's full metrics in one
table (Parquet + CSV) with plots; resumable; optionally on a Ray cluster."""
from __future__ import annotations

import json
import warnings
from pathlib import Path

from exojax.cli import (
    add_lead_in_option,
    add_recruitment_options,
    check_lead_in,
    check_recruitment_options,
    recruitment_options,
)
from exojax.errors import InputError
from exojax.exo.controllers import CONTROLLERS
from exojax.studies.sweep_spec import DESIGN_LIMIT, SAMPLINGS


def add_arguments(p):
    p.add_argument("--controller", action="append", help=f"controller ({', '.join(CONTROLLERS)}); "
                                                         "repeatable; default mac")
    p.add_argument("--grid", help="full grid: 'name=lo:hi:n[:log],...' with the design's dotted names, "
                                  "e.g. 'strap.femur.k.0=2e4:1e6:16:log,geometry.femur_length=-0.03:0.03:8'")
    p.add_argument("--samples", type=int, help="number of sampled designs (with --ranges)")
    p.add_argument("--ranges", help="sampled ranges: 'name=lo:hi[:log],...'; a family of the design space "
                                    "(e.g. strap_sites) or 'all' samples each of its parameters within its bounds")
    p.add_argument("--sampling", default="lhs", help=f"how --samples are drawn ({', '.join(SAMPLINGS)})")
    p.add_argument("--seed", type=int, default=0, help="seed of the sampling")
    p.add_argument("--out", type=Path, default=Path("results/sweep"), help="output directory")
    p.add_argument("--chunk", type=int, help="designs per vmapped chunk (default: from the measured "
                                             "memory per design)")
    p.add_argument("--force", action="store_true", help=f"allow more than {DESIGN_LIMIT} designs")
    p.add_argument("--ray-address", help="run chunks as Ray tasks on this cluster (auto or HOST:PORT)")
    add_lead_in_option(p)
    p.add_argument("--no-force-velocity", action="store_true",
                   help="static optimization with isometric muscle capacity F0*FL (no FV effect)")
    add_recruitment_options(p)
    p.add_argument("--objective", choices=("peak", "effort"),
                   help="add exojax optimize's objective (and its penalty) per design; about doubles the "
                        "time per design (it simulates and recruits again)")
    p.add_argument("--no-plots", action="store_true", help="write the table only")


def _base_design(path):
    """(design, its overrides as JSON) from --design; load_design validates names and values."""
    from exojax.exo.design import load_design
    design = load_design(path)
    return design, ({} if path is None else json.loads(Path(path).read_text()))


def main(args):
    from exojax.io.outputs import check_output_dir
    from exojax.progress import progress
    from exojax.report.summary import case_summary
    from exojax.studies.sweep import Setup, check_manifest, identity, run_sweep
    from exojax.studies.sweep_spec import make_spec

    controllers = args.controller or ["mac"]
    for c in controllers:
        if c not in CONTROLLERS:
            raise InputError("--controller", f"unknown controller '{c}' (choose from {', '.join(CONTROLLERS)})")
    if len(set(controllers)) != len(controllers):
        raise InputError("--controller", "a controller is given twice")
    if args.chunk is not None and args.chunk <= 0:
        raise InputError("--chunk", f"chunk size must be positive, got {args.chunk}")
    check_recruitment_options(args)
    check_lead_in(args.lead_in)
    base, overrides = _base_design(args.design)
    spec = make_spec(args.grid, args.ranges, args.samples, args.sampling, args.seed, force=args.force,
                     base=base)
    check_output_dir(args.out)
    setup = Setup(_abs(args.motion), _abs(args.grf), args.mass, _abs(args.model), args.cutoff, args.dt,
                  args.lead_in, not args.no_force_velocity, overrides, args.objective, **recruitment_options(args))
    check_manifest(args.out, identity(spec, setup, controllers), args.chunk)
    progress(f"sweep: {spec.n_designs} designs x {len(controllers)} controller(s) -> {args.out}")
    stats, table = run_sweep(args.out, spec, setup, controllers, case_summary, args.chunk, args.ray_address)
    if not args.no_plots:
        from exojax.report.sweep_plots import sweep_figures
        sweep_figures(args.out / "plots", table, spec)
    rate = stats["designs_computed"] / stats["compute_s"] if stats["computed"] else float("nan")
    progress(f"sweep: {stats['computed']} chunks computed, {stats['skipped']} already done "
             f"(chunk {stats['chunk']} designs, {rate:.2f} designs/s warm); table {args.out / 'sweep.parquet'}")
    if stats["diverged"]:
        warnings.warn(f"{stats['diverged']} of the {stats['designs_computed']} designs computed diverged "
                      "(column diverged; their metrics are NaN or meaningless, comfort_ok false)")


def _abs(p):
    return None if p is None else str(Path(p).resolve())
