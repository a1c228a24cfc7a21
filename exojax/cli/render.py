"""``exojax render``: the paper's Figures 1-4 and a video of the gait cycle, rendered headless."""
from __future__ import annotations

from pathlib import Path

from exojax.cli import (
    add_lead_in_option,
    add_recruitment_options,
    check_lead_in,
    check_recruitment_options,
    finite,
    recruitment_options,
)
from exojax.errors import InputError
from exojax.studies import CASES

FIGURES = ("fig1_exo.png", "fig2_assembled.png", "fig3_straps.png", "fig4_snapshots.png")


def add_arguments(r):
    r.add_argument("--case", default="mac", help=f"case to render ({', '.join(CASES)}); default mac")
    r.add_argument("--out", type=Path, default=Path("results/render"), help="output directory")
    add_lead_in_option(r)
    r.add_argument("--no-force-velocity", action="store_true",
                   help="static optimization with isometric muscle capacity F0*FL (no FV effect)")
    add_recruitment_options(r)
    r.add_argument("--snapshots", type=int, default=8, help="instants in fig4 (6-10)")
    r.add_argument("--speed", type=finite, default=0.25, help="video playback speed (x real time, 30 fps)")
    r.add_argument("--no-video", action="store_true", help="figures only")
    r.add_argument("--gif", action="store_true", help="also write cycle.gif (half size)")
    r.add_argument("--straps", action="store_true",
                   help="strap force arrows in fig4 and the video (x red, y green, z blue, 0.4 m per kN)")


def _check(args):
    if args.case not in CASES:
        raise InputError("--case", f"unknown case '{args.case}' (choose from {', '.join(CASES)})")
    check_recruitment_options(args)
    if not 6 <= args.snapshots <= 10:
        raise InputError("--snapshots", f"must be 6-10 instants, got {args.snapshots}")
    if not 0.01 <= args.speed <= 4:
        raise InputError("--speed", f"playback speed must be in [0.01, 4], got {args.speed}")
    check_lead_in(args.lead_in)


def _bar(desc):
    from tqdm import tqdm
    return lambda it: tqdm(it, desc=f"exojax: {desc}", unit="frame", leave=False)


def main(args):
    from exojax.io.outputs import OutputDir, check_output_dir
    from exojax.report.gl import require_gl
    check_output_dir(args.out)
    _check(args)
    require_gl()                      # before any computation: says what to install
    from exojax.report import video
    if not args.no_video:
        video.require_writer(args.out / "cycle.mp4")
    from exojax.exo.design import load_design
    from exojax.progress import progress
    from exojax.report import render
    from exojax.report.scene import SceneModel
    from exojax.studies.study import Study, prepare_subject
    design = load_design(args.design)
    exo = args.case != "noexo"
    subject = prepare_subject(args.motion, args.grf, args.mass, args.model, args.cutoff, args.dt, args.lead_in,
                              design if exo else None)
    study = Study(subject, args.dt, not args.no_force_velocity, **recruitment_options(args))
    progress(f"case {args.case}" + (" (hybrid simulation)" if exo else ""))
    result = study.run(args.case, design, str(args.design) if args.design else None)
    frames = render.case_frames(study, args.case, design, result)
    S = SceneModel(subject.human, design, subject.ground_z)
    with OutputDir(args.out) as tmp:
        progress("rendering fig1-fig3")
        render.write_fig1(tmp / FIGURES[0], S)
        render.write_fig2(tmp / FIGURES[1], S)
        if frames.strap is not None:
            render.write_fig3(tmp / FIGURES[2], S, frames)
        else:
            progress("fig3_straps.png skipped: the noexo case has no straps")
        render.write_fig4(tmp / FIGURES[3], S, frames, args.snapshots, progress=_bar("fig4"), straps=args.straps)
        if not args.no_video:
            n = video.write_video(tmp / "cycle.mp4", S, frames, args.speed, progress=_bar("cycle.mp4"),
                                  gif=tmp / "cycle.gif" if args.gif else None, straps=args.straps)
            progress(f"cycle.mp4: {n} frames at {video.FPS} fps ({args.speed:g}x speed)")
    progress(f"wrote {args.out}")
