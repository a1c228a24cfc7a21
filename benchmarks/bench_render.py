"""Rendering cost: fig4 (MAC, default motion) and the one-cycle 480p video, against a baseline
measured in the same run: one 640x480 frame of bare MyoLeg (MuJoCo's default scene options).

Targets (issue 11, 2 cores): fig4_snapshots.png <= 30 s, cycle.mp4 at 480p <= 3 min. The case's
simulation is set up first and timed on its own (it is not rendering).

    .venv/bin/python benchmarks/bench_render.py [--snapshots 8] [--speed 0.25]
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
import warnings
from pathlib import Path


def bare_frame_s(human, repeats=3):
    """Warm time of one 640x480 frame of the bare human model (no exo, no decorations)."""
    import mujoco
    m = human.model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    with mujoco.Renderer(m, 480, 640) as r:
        r.update_scene(d)
        r.render()
        best = float("inf")
        for _ in range(repeats):
            t = time.perf_counter()
            r.update_scene(d)
            r.render()
            best = min(best, time.perf_counter() - t)
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--snapshots", type=int, default=8)
    ap.add_argument("--speed", type=float, default=0.25)
    args = ap.parse_args()
    from exojax.report.gl import require_gl
    backend = require_gl()
    from exojax.exo.design import default_design
    from exojax.human.subject import prepare
    from exojax.report import render, video
    from exojax.report.scene import SceneModel
    from exojax.studies.study import Study

    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sub = prepare(dt=0.001, lead_in=1.0)
    design = default_design()
    study = Study(sub, 0.001)
    frames = render.case_frames(study, "mac", design, study.run("mac", design))
    setup = time.perf_counter() - t
    t = time.perf_counter()
    S = SceneModel(sub.human, design, sub.ground_z)
    scene_s = time.perf_counter() - t
    bare = bare_frame_s(sub.human)
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        render.write_fig4(Path(tmp) / "fig4_snapshots.png", S, frames, args.snapshots)
        fig4 = time.perf_counter() - t
        t = time.perf_counter()
        n = video.write_video(Path(tmp) / "cycle.mp4", S, frames, args.speed)
        vid = time.perf_counter() - t
    load = os.getloadavg()[0]
    w, h = video.VIDEO_SIZE
    rows = [
        f"GL backend {backend}, {os.cpu_count()} CPUs, load average {load:.1f} at the end",
        f"setup (prepare + MAC simulation + static optimization, not rendering): {setup:.1f} s",
        f"scene model (coupled MuJoCo model dressed for rendering): {scene_s:.2f} s",
        f"baseline: bare MyoLeg frame 640x480, default options: {bare:.2f} s",
        (f"fig4_snapshots.png, {args.snapshots} panels {render.SNAPSHOT_SIZE[0]}x{render.SNAPSHOT_SIZE[1]} "
        f"(msaa {render.FIGURE_QUALITY['msaa']}): {fig4:.1f} s = {fig4 / bare:.0f} bare frames "
        f"(target <= 30 s: {'met' if fig4 <= 30 else 'NOT met'})"),
        (f"cycle.mp4, {n} frames {w}x{h} at {video.FPS} fps, {args.speed:g}x speed: {vid:.1f} s = "
        f"{vid / n:.2f} s/frame = {vid / n / bare:.2f} bare frames per frame "
        f"(target <= 180 s: {'met' if vid <= 180 else 'NOT met'})"),
    ]
    print("\n".join(rows))


if __name__ == "__main__":
    main()
