"""``exojax run``: the paper's four-case study on a motion -> summary, Table 3, time series, figures."""
from __future__ import annotations

import time
from pathlib import Path

from exojax.cli import (
    add_lead_in_option,
    add_recruitment_options,
    check_lead_in,
    check_recruitment_options,
    recruitment_options,
)
from exojax.errors import InputError
from exojax.studies import CASES


def add_arguments(r):
    r.add_argument("--case", action="append", help=f"case to run ({', '.join(CASES)}); repeatable; default all")
    r.add_argument("--use-measured-grf", action="store_true", help="apply the measured GRF instead of the predicted")
    r.add_argument("--out", type=Path, default=Path("results"), help="output directory")
    add_lead_in_option(r)
    r.add_argument("--no-force-velocity", action="store_true",
                   help="static optimization with isometric muscle capacity F0*FL (no FV effect)")
    add_recruitment_options(r)


def main(args):
    from exojax.exo.design import load_design
    from exojax.human.loads import human_loads
    from exojax.human.subject import cycle_part
    from exojax.io.outputs import OutputDir, check_output_dir, write_json
    from exojax.progress import progress
    from exojax.report import summary as report
    from exojax.studies.metrics import grf_validation

    check_output_dir(args.out)
    cases = args.case or list(CASES)
    for c in cases:
        if c not in CASES:
            raise InputError("--case", f"unknown case '{c}' (choose from {', '.join(CASES)})")
    if args.use_measured_grf and args.grf is None:
        raise InputError("--use-measured-grf", "needs --grf with measured ground reaction forces")
    if args.use_measured_grf and any(c != "noexo" for c in cases):
        raise InputError("--use-measured-grf", "measured GRF only applies to the noexo case")
    check_recruitment_options(args)
    check_lead_in(args.lead_in)
    design = load_design(args.design)
    t0 = time.perf_counter()
    exo_cases = [c for c in cases if c != "noexo"]
    from exojax.studies.study import Study, prepare_subject
    subject = prepare_subject(args.motion, args.grf, args.mass, args.model, args.cutoff, args.dt, args.lead_in,
                              design if exo_cases else None)
    study = Study(subject, args.dt, not args.no_force_velocity, args.use_measured_grf, **recruitment_options(args))
    source = str(args.design) if args.design else None
    threads = study.prefetch(cases, design, source)
    try:
        progress(f"case{'s' * (len(cases) > 1)} {', '.join(cases)}"
                 + (f" (hybrid simulation{'s' * (len(exo_cases) > 1)})" if exo_cases else ""))
        results = study.run_cases(cases, design, source, done=lambda c: progress(f"case {c} done"))
    finally:
        for t in threads:     # no exit while a compile is running
            t.join()
    summary = {
        "subject": {"mass_kg": subject.human.mass, "model": subject.human.source},
        "motion": {"source": subject.motion.source, "gait_cycle_s": list(subject.motion.cycle),
                   "lead_in_s": subject.n_lead * args.dt, "dt_s": args.dt, "cutoff_hz": args.cutoff,
                   "grf": "measured" if args.use_measured_grf else "predicted"},
        "design": str(args.design) if args.design else "paper defaults",
        "static_optimization": {"weight": args.reserve_weight, "knee_weight": args.knee_weight,
                                "reserve_limit_nm": args.reserve_limit, "knee_limit_bw": args.knee_limit,
                                "force_velocity": not args.no_force_velocity,
                                "method": args.recruitment,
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
