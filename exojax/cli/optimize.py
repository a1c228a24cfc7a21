"""``exojax optimize``: gradient-based design optimization -> design.json, history, before/after study.

Outputs in DIR: design.json (loadable by ``exojax run --design``), history.csv, convergence.png,
compare.md with the four cases for the start and the optimized design (Table 3, peak
activations, strap and actuator peaks) and their figures (compare_*.png), ckpt/ (orbax).
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from exojax.cli import add_lead_in_option, add_recruitment_options, check_lead_in, names, recruitment_options
from exojax.errors import InputError


def add_arguments(p):
    from exojax.studies.constraints import PENALTY_WEIGHT
    from exojax.studies.objectives import OBJECTIVES, RESERVE_WEIGHT, TEMPERATURE
    from exojax.studies.optimize import CONTROLLERS
    p.add_argument("--controller", default="mac", help=f"controller being designed for ({', '.join(CONTROLLERS)}); default mac")
    p.add_argument("--params", help="parameter families, comma separated (models/design_space.json); default: its default_families")
    p.add_argument("--space", type=Path, help="design-space JSON (default models/design_space.json)")
    p.add_argument("--objective", default="peak", help=f"{' | '.join(OBJECTIVES)}: smooth peak activation + reserve torque, or recruitment effort")
    add_recruitment_options(p)
    p.add_argument("--muscles", help="muscles of the peak objective, comma separated (paper groups or MyoLeg names); default the six reported")
    p.add_argument("--temperature", type=float, default=TEMPERATURE,
                   help=f"smooth-max temperature of the peak objective, activation (default {TEMPERATURE:g})")
    p.add_argument("--objective-reserve", type=float, default=RESERVE_WEIGHT,
                   help=f"peak objective's weight per Nm^2 of the cycle-mean squared reserve torque (default {RESERVE_WEIGHT:g})")
    p.add_argument("--steps", type=int, default=300, help="optimizer steps")
    p.add_argument("--lr", type=float, default=0.1, help="Adam learning rate (in the unconstrained variables)")
    p.add_argument("--clip", type=float, default=1.0, help="global gradient-norm clip")
    p.add_argument("--patience", type=int, default=20,
                   help="a plateau: the best loss did not improve for this many steps (lowers the lr, then stops)")
    p.add_argument("--lr-drops", type=int, default=2, help="learning-rate drops on a plateau before one stops the run")
    p.add_argument("--lr-factor", type=float, default=0.2, help="factor of each learning-rate drop")
    p.add_argument("--femur-limit", type=float, default=600.0, help="femur strap comfort limit, N")
    p.add_argument("--tibia-limit", type=float, default=500.0, help="tibia strap comfort limit, N")
    p.add_argument("--actuator-limit", type=float, default=4000.0, help="actuator force limit, N")
    p.add_argument("--displacement-limit", type=float,
                   help="peak strap displacement limit (how far a cuff slides on the limb), m; default none")
    p.add_argument("--penalty-weight", type=float, default=PENALTY_WEIGHT,
                   help=f"weight of the squared relative excess over the limits (default {PENALTY_WEIGHT:g})")
    p.add_argument("--muscle-rise-limit", type=float, default=0.01,
                   help="largest rise of a muscle's smooth peak activation over the start design")
    p.add_argument("--out", type=Path, default=Path("results/optimize"), help="output directory")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint in DIR/ckpt")
    p.add_argument("--no-compare", action="store_true", help="skip the before/after four-case study")
    add_lead_in_option(p)


def settings_from_args(args):
    from exojax.studies.constraints import Limits
    from exojax.studies.objectives import REPORTED
    from exojax.studies.optimize import Settings
    motion = {"motion": str(args.motion), "grf": str(args.grf), "mass": args.mass, "model": str(args.model),
              "cutoff": args.cutoff, "dt": args.dt, "lead_in": args.lead_in}
    return Settings(controller=args.controller, families=names(args.params, "--params"),
                    objective=args.objective,
                    **recruitment_options(args), muscles=names(args.muscles, "--muscles") or REPORTED,
                    temperature=args.temperature, objective_reserve=args.objective_reserve, steps=args.steps,
                    lr=args.lr, clip=args.clip, patience=args.patience, lr_drops=args.lr_drops, lr_factor=args.lr_factor,
                    limits=Limits(femur=args.femur_limit, tibia=args.tibia_limit, actuator=args.actuator_limit,
                                  muscle_rise=args.muscle_rise_limit, displacement=args.displacement_limit,
                                  weight=args.penalty_weight),
                    motion=motion)


def main(args):
    optimize(**{k: getattr(args, k) for k in (
        "motion", "grf", "mass", "model", "cutoff", "dt", "lead_in", "design", "space", "out", "resume")},
        settings=settings_from_args(args), compare=not args.no_compare)


def optimize(settings=None, motion=None, grf=None, mass=None, model=None, cutoff=12.0, dt=0.001,
             lead_in="auto", design=None, space=None, out="results/optimize", resume=False, compare=True,
             frames=None, show_progress=True, **kw):
    """The product: optimize, then write design.json, history.csv, convergence.png and compare.md.

    settings: studies.optimize.Settings (or its fields as keyword arguments); design: start
    design JSON path (default the paper's). Returns the studies.optimize.Result.
    """
    from exojax.exo.design import load_design
    from exojax.io.outputs import check_output_dir
    from exojax.progress import progress
    from exojax.studies.design_space import DesignSpace
    from exojax.studies.optimize import (
        Checkpoints,
        Settings,
        check_settings,
        make_optimizer,
    )
    from exojax.studies.optimize import optimize as run_optimizer
    from exojax.studies.study import Study, prepare_subject

    settings = settings or Settings(**kw)
    if not settings.motion:     # what defines the subject: a checkpoint must match it to resume
        settings.motion = {"motion": str(motion), "grf": str(grf), "mass": mass, "model": str(model),
                           "cutoff": cutoff, "dt": dt, "lead_in": lead_in}
    check_lead_in(lead_in)
    if mass is not None and not mass > 0:
        raise InputError("--mass", f"subject mass must be positive, got {mass}")
    check_settings(settings)
    check_output_dir(out)
    ds = DesignSpace.load(settings.families or None, space)
    settings.families = ds.families
    start = load_design(design)
    ds.from_design(start, str(design) if design else "paper design")
    if resume:   # validate the checkpoint before any computation
        Checkpoints(out).restore(settings, ds, make_optimizer(settings).init)
    t0 = time.perf_counter()
    subject = prepare_subject(motion, grf, mass, model, cutoff, dt, lead_in, start)
    check_settings(settings, subject.human)
    study = Study(subject, dt, **recruitment_options(settings))
    progress(f"optimizing {ds.size} parameters ({', '.join(ds.families)}) for {settings.controller}, "
             f"objective {settings.objective} (compiling the gradient first)")
    res = run_optimizer(study, settings, ds, start, out, resume, frames=frames, show_progress=show_progress)
    progress(f"{res.stopped}: best step {res.best_step} of {len(res.history)}; writing {out}")
    write_outputs(out, study, res, compare)
    progress(f"done in {time.perf_counter() - t0:.1f} s")
    return res


def write_outputs(out, study, res, compare=True):
    from exojax.exo.hybrid import STRAPS
    from exojax.io.outputs import OutputDir, write_json
    from exojax.report.plots import plot_panels
    from exojax.studies.optimize import write_history
    with OutputDir(out) as tmp:
        write_json(tmp / "design.json", res.space.overrides(res.design))
        write_history(tmp / "history.csv", res.columns, res.history)
        h = {c: res.history[:, i] for i, c in enumerate(res.columns)}
        m = list(res.settings.muscles)
        panels = {"objective": {"objective": h["objective"]},
                  "penalty (device limits, muscle rise)": {"penalty": h["penalty"]},
                  f"gradient norm (clipped at {res.settings.clip:g})": {"|g|": h["grad_norm"]},
                  "learning rate": {"lr": h["lr"]},
                  "true peak activation": {k: h[f"peak_{k}"] for k in m},
                  "peak strap force (N)": {n: h[f"strap_{n}_N"] for n in STRAPS},
                  "peak strap displacement (cm)": {n: 100 * h[f"strap_{n}_displacement_m"] for n in STRAPS}}
        plot_panels(tmp / "convergence.png", h["step"], panels, "Design optimization", "", ncols=3, xlabel="step")
        if compare:
            _compare(tmp, study, res)


def _compare(tmp, study, res):
    from exojax.progress import progress
    from exojax.report.plots import plot_panels
    from exojax.report.summary import TABLE3, case_summary, cycle_percent
    from exojax.studies import CASES
    from exojax.studies.metrics import PAPER_MUSCLES, muscle_groups
    sub = study.subject
    runs = {}
    for label, d in (("start", res.start), ("optimized", res.design)):
        cases = CASES if label == "start" else [c for c in CASES if c != "noexo"]
        progress(f"compare: {', '.join(cases)} with the {label} design")
        runs.update({(c, label): r for c, r in study.run_cases(cases, d).items()})
    runs[("noexo", "optimized")] = runs[("noexo", "start")]
    summ = {k: case_summary(sub, r) for k, r in runs.items()}
    lines = ["# Start vs optimized design", "",
             (f"Controller optimized for: {res.settings.controller}; objective {res.settings.objective}; "
              f"best step {res.best_step} ({res.stopped})."), "",
             "Peak left hip and knee torques (Nm), start -> optimized:", "",
             "| case | " + " | ".join(TABLE3) + " |", "|---" * (len(TABLE3) + 1) + "|"]
    for c in CASES:
        a, b = summ[(c, "start")]["peak_torque_Nm"], summ[(c, "optimized")]["peak_torque_Nm"]
        lines.append(f"| {c} | " + " | ".join(f"{a[k]:.0f} -> {b[k]:.0f}" for k in TABLE3) + " |")
    lines += ["", "Peak activations of the six reported muscles (true peaks), start -> optimized:", "",
              "| case | " + " | ".join(PAPER_MUSCLES) + " | mean |", "|---" * (len(PAPER_MUSCLES) + 2) + "|"]
    for c in CASES:
        a, b = summ[(c, "start")]["peak_activation"], summ[(c, "optimized")]["peak_activation"]
        cells = [f"{a[k]:.3f} -> {b[k]:.3f}" for k in PAPER_MUSCLES]
        ma, mb = np.mean(list(a.values())), np.mean(list(b.values()))
        lines.append(f"| {c} | " + " | ".join(cells) + f" | {ma:.3f} -> {mb:.3f} ({100 * (mb - ma) / ma:+.1f}%) |")
    lines += ["", "Peak strap force magnitude and actuator force (N), start -> optimized:", "",
              "| case | femur_l | tibia_l | femur_r | tibia_r | max actuator |", "|---|---|---|---|---|---|"]
    for c in CASES[1:]:
        ra, rb = runs[(c, "start")]["exo"], runs[(c, "optimized")]["exo"]
        sa, sb = (np.linalg.norm(np.asarray(r.strap), axis=-1).max(0) for r in (ra, rb))
        aa, ab = (float(np.abs(np.asarray(r.actuator)).max()) for r in (ra, rb))
        lines.append(f"| {c} | " + " | ".join(f"{x:.0f} -> {y:.0f}" for x, y in zip(sa, sb))
                     + f" | {aa:.0f} -> {ab:.0f} |")
    lines += ["", "Figures: compare_activations.png, compare_torques.png.", ""]
    (tmp / "compare.md").write_text("\n".join(lines))
    x = cycle_percent(sub.cycle_time)
    acts = {k: {} for k in PAPER_MUSCLES}
    for (c, label), r in runs.items():
        if c == "noexo" and label == "optimized":
            continue
        for k, v in muscle_groups(sub.human, r["recruitment"].activation).items():
            acts[k][f"{c} {label}"] = v
    plot_panels(tmp / "compare_activations.png", x, acts, "Left leg muscle activations, start vs optimized design",
                "activation")
    from exojax.report.summary import TORQUE_PANELS
    from exojax.studies.metrics import osim_torques
    torques = {p: {} for p in TORQUE_PANELS}
    for (c, label), r in runs.items():
        if c == "noexo" and label == "optimized":
            continue
        T = osim_torques(sub.human, r["tau"])
        for p, col in TORQUE_PANELS.items():
            torques[p][f"{c} {label}"] = T[:, sub.human.coords.index(col)]
    plot_panels(tmp / "compare_torques.png", x, torques, "Left hip and knee torques, start vs optimized design",
                "torque (Nm)", ncols=2)
