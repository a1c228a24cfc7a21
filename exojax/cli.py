"""Command line: ``exojax run`` (the paper's study on a motion) ."""
from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

from exojax.errors import InputError

CASES = ("noexo", "passive", "mic", "mac")


def _parser():
    p = argparse.ArgumentParser(prog="exojax", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run cases on a motion (default: the embedded running cycle)")
    r.add_argument("--case", action="append", help=f"case to run ({', '.join(CASES)}); repeatable; default all")
    r.add_argument("--motion", type=Path, help="OpenSim .mot/.sto coordinates (IK result)")
    r.add_argument("--grf", type=Path, help="measured GRF .mot (validation and gait events)")
    r.add_argument("--use-measured-grf", action="store_true", help="apply the measured GRF instead of the predicted")
    r.add_argument("--mass", type=float, help="subject mass (kg); default from --model or the default motion")
    r.add_argument("--model", type=Path, help="subject's scaled OpenSim model (.osim): segment lengths and inertia")
    r.add_argument("--out", type=Path, default=Path("results"), help="output directory")
    r.add_argument("--cutoff", type=float, default=12.0, help="low-pass cutoff for kinematics and GRF (Hz)")
    r.add_argument("--dt", type=float, default=0.001, help="simulation step (s)")
    r.add_argument("--design", type=Path, help="JSON file overriding exoskeleton design parameters")
    r.add_argument("--lead-in", type=float, default=1.0,
                   help="simulated time before the reported gait cycle (exo start-up transient), s")
    r.add_argument("--no-force-velocity", action="store_true",
                   help="static optimization with isometric muscle capacity F0*FL (no FV effect)")
    return p


def _warn_line(message, category, filename, lineno, file=None, line=None):
    print(f"exojax: warning: {message}", file=sys.stderr)


def run(args):
    from exojax import report
    from exojax.design import load_design
    from exojax.io.outputs import OutputDir, write_json
    from exojax.metrics import grf_validation
    from exojax.pipeline import cycle_part, human_loads, prepare, progress

    cases = args.case or list(CASES)
    for c in cases:
        if c not in CASES:
            raise InputError("--case", f"unknown case '{c}' (choose from {', '.join(CASES)})")
    if args.mass is not None and not args.mass > 0:
        raise InputError("--mass", f"subject mass must be positive, got {args.mass}")
    if args.motion is None and args.grf is not None:
        raise InputError("--grf", "measured GRF needs the matching --motion")
    if args.use_measured_grf and args.grf is None:
        raise InputError("--use-measured-grf", "needs --grf with measured ground reaction forces")
    if args.use_measured_grf and any(c != "noexo" for c in cases):
        raise InputError("--use-measured-grf", "measured GRF only applies to the noexo case")
    if not args.lead_in >= 0:
        raise InputError("--lead-in", f"lead-in must be >= 0 s, got {args.lead_in}")
    design = load_design(args.design)
    t0 = time.perf_counter()
    exo_cases = [c for c in cases if c != "noexo"]
    subject = prepare(args.motion, args.grf, args.mass, args.model, args.cutoff, args.dt,
                      lead_in=args.lead_in if exo_cases else 0.0)
    from exojax.study import Study
    study = Study(subject, args.dt, not args.no_force_velocity, args.use_measured_grf)
    results = {}
    for c in cases:
        progress(f"case {c}" + (" (compiling the hybrid simulation)" if c in exo_cases else ""))
        results[c] = study.run(c, design)
    summary = {
        "subject": {"mass_kg": subject.human.mass, "model": subject.human.source},
        "motion": {"source": subject.motion.source, "gait_cycle_s": list(subject.motion.cycle),
                   "lead_in_s": subject.n_lead * args.dt, "dt_s": args.dt, "cutoff_hz": args.cutoff,
                   "grf": "measured" if args.use_measured_grf else "predicted"},
        "design": str(args.design) if args.design else "paper defaults",
        "static_optimization": {"weight": 100.0, "force_velocity": not args.no_force_velocity,
                                "coordinates": [subject.human.coords[i - 6] for i in subject.so_coords]},
        "cases": {c: report.case_summary(subject, r) for c, r in results.items()},
    }
    if subject.measured is not None:
        pred, _ = cycle_part(subject, human_loads(subject))
        summary["validation"] = {"grf": grf_validation(pred.force, subject.measured_force(),
                                                       subject.body_weight)}
    progress(f"writing {args.out}")
    with OutputDir(args.out) as tmp:
        for c, r in results.items():
            report.write_case(tmp, c, subject, r)
        report.figures(tmp, subject, results)
        md, csv = report.table3(summary, report.PAPER_TABLE3)
        (tmp / "table3.md").write_text(md)
        (tmp / "table3.csv").write_text(csv)
        summary["elapsed_s"] = time.perf_counter() - t0
        write_json(tmp / "summary.json", summary)
    progress(f"done in {time.perf_counter() - t0:.1f} s")


def main(argv=None):
    args = _parser().parse_args(argv)
    warnings.showwarning = _warn_line
    try:
        run(args)
    except InputError as e:
        print(f"exojax: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
