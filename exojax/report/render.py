"""Renderings of the paper's Figures 1-4 with MuJoCo's offscreen renderer.

fig1: the exoskeleton alone with its joint axes and actuators; fig2: assembled on the human at
the reference (standing) pose, front and side; fig3: close-ups of a thigh and a shank strap with
the three strap force components as arrows; fig4: snapshots over the gait cycle, muscles coloured
by activation and the predicted GRF as arrows from the centre of pressure.
"""
from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

from exojax.report import scene as sc

SNAPSHOT_SIZE = (300, 440)      # (width, height) of one fig4 panel


class CaseFrames(NamedTuple):
    """What a rendering of one case needs, per frame of the reported gait cycle."""
    case: str
    time: np.ndarray          # (T,) s
    percent: np.ndarray       # (T,) gait cycle %
    qpos: np.ndarray          # (T, nq) human
    exo_q: np.ndarray | None  # (T, 6) exo joint angles
    activation: np.ndarray    # (T, M)
    grf_force: np.ndarray     # (T, 2, 3) world (r, l)
    grf_cop: np.ndarray       # (T, 2, 3)
    strap: np.ndarray | None  # (T, 4, 3) strap force on the human, segment frame, STRAPS order
    strap_sites: np.ndarray   # (4, 3) human strap points, segment frames
    exo_sites: np.ndarray | None  # (4, 3) exo strap points, exo part frames
    body_weight: float


def case_frames(study, case, design, result):
    """CaseFrames from a ``Study`` and its result for ``case``."""
    from exojax.exo.hybrid import fitted_sites, strap_sites
    sub = study.subject
    t0, t1 = sub.motion.cycle
    time = np.asarray(sub.cycle_time)
    exo = result["exo"]
    sites = np.asarray(strap_sites(design, study.static))
    exo_q = strap = exo_sites = None
    if exo is not None:
        exo_q, strap = np.asarray(exo.q), -np.asarray(exo.strap)
        exo_sites = np.asarray(fitted_sites(design, study.static))
    return CaseFrames(case, time, 100 * (time - t0) / (t1 - t0), np.asarray(sub.track.qpos[sub.cycle]),
                      exo_q, np.asarray(result["recruitment"].activation), np.asarray(result["grf"].force),
                      np.asarray(result["grf"].cop), strap, sites, exo_sites, sub.body_weight)


# software GL: multisampling doubles a frame's time and a 4096 shadow map costs ~40 % more than 1024
FIGURE_QUALITY = {"msaa": 4, "shadow": 2048}
VIDEO_QUALITY = {"msaa": 0, "shadow": 1024}


def open_renderer(model, width, height, msaa=4, shadow=2048):
    """mujoco.Renderer (close it); msaa: offscreen multisamples; shadow: shadow map size."""
    model.vis.quality.offsamples, model.vis.quality.shadowsize = msaa, shadow
    g = model.vis.global_
    g.offwidth, g.offheight = max(g.offwidth, int(width)), max(g.offheight, int(height))
    return mujoco.Renderer(model, height, width)


def draw(r, S, cam, frames=None, k=None, grf=True, straps=False, axes=False, segmentation=False):
    """Render the scene model's current pose; with frames and k, GRF (and strap) arrows of frame k."""
    r.update_scene(S.d, cam)
    sc.add_backdrop(r.scene, cam)
    S.add_exo_parts(r.scene)
    if axes:
        S.add_joint_axes(r.scene)
    if frames is not None and grf:
        S.add_grf(r.scene, frames.grf_force[k], frames.grf_cop[k], frames.body_weight)
    if frames is not None and straps and frames.strap is not None:
        S.add_straps(r.scene, frames.strap_sites, frames.strap[k], lateral=0.09)
    if segmentation:
        r.enable_segmentation_rendering()
    try:
        return r.render()
    finally:
        r.disable_segmentation_rendering()


def pose(S, frames, k):
    S.set_frame(frames.qpos[k], None if frames.exo_q is None else frames.exo_q[k], frames.activation[k])


def follow(S, view="right", distance=3.0, elevation=-4.0, height=0.85, turn=0.0):
    """Camera that follows the pelvis horizontally, aimed ``height`` m above the floor."""
    p, R = S.pelvis()
    p[2] = S.ground_z + height
    return sc.body_camera(R, p, view, distance, elevation, turn)


def snapshot_indices(n_frames, n):
    """n evenly spaced frame indices over a cycle of n_frames (the last frame is the next strike)."""
    return np.round(np.arange(n) * (n_frames - 1) / n).astype(int)


def snapshots(S, frames, n=8, size=SNAPSHOT_SIZE, progress=None, straps=False):
    """(indices, list of RGB images) of n evenly spaced instants, side view following the pelvis."""
    idx = snapshot_indices(len(frames.time), n)
    it = progress(idx) if progress else idx
    imgs = []
    S.show_exo(frames.exo_q is not None)
    r = open_renderer(S.m, *size)
    try:
        for k in it:
            pose(S, frames, k)
            imgs.append(draw(r, S, follow(S, distance=2.35, height=0.88), frames, k, straps=straps))
    finally:
        r.close()
        S.show_exo(True)
    return idx, imgs


def standing(S, exo=True):
    """Reference pose (MyoLeg's qpos0, exo joints at zero) with the floor under the feet."""
    S.set_frame(S.m.qpos0[:S.nq], np.zeros(6) if exo else None)
    return lowest_foot_point(S)


def lowest_foot_point(S):
    """World z of the lowest corner of the feet's contact geoms' bounding boxes."""
    low = np.inf
    for g in np.concatenate(list(S.human.foot_geoms.values())):
        c, h = S.m.geom_aabb[g, :3], S.m.geom_aabb[g, 3:]
        corners = c + h * np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)])
        z = S.d.geom_xpos[g][2] + corners @ S.d.geom_xmat[g].reshape(3, 3)[2]
        low = min(low, z.min())
    return low


def hide_human(S, hidden=True):
    """Make the human's geoms and muscles invisible (fig1) or visible again."""
    human = np.nonzero((S.m.geom_bodyid > 0) & (S.m.geom_bodyid < S.nb))[0]
    if hidden:
        S._saved_alpha = S.m.geom_rgba[human, 3].copy()
        S.m.geom_rgba[human, 3] = 0.0
        S.m.tendon_rgba[:, 3] = 0.0
    else:
        S.m.geom_rgba[human, 3] = S._saved_alpha
        S.m.tendon_rgba[:, 3] = 1.0


def views(S, cams, size, frames=None, k=None, **kw):
    """One image per camera of the current pose."""
    r = open_renderer(S.m, *size)
    try:
        return [draw(r, S, cam, frames, k, **kw) for cam in cams]
    finally:
        r.close()


def fig1_images(S, size=(480, 560)):
    """The exoskeleton alone at the reference pose: 3/4 rear and 3/4 front views, joint axes drawn."""
    ground = S.ground_z
    S.set_floor(standing(S))
    hide_human(S)
    try:
        look, R = S.pelvis()
        look[2] -= 0.3
        cams = [sc.body_camera(R, look, "back", 1.9, -20.0, turn=-40.0),
                sc.body_camera(R, look, "right", 1.9, -8.0, turn=35.0)]
        return views(S, cams, size, axes=True)
    finally:
        hide_human(S, False)
        S.set_floor(ground)


def fig2_images(S, size=(420, 600)):
    """Exo on the human at the reference pose: front and side views."""
    ground = S.ground_z
    S.set_floor(standing(S))
    look, R = S.pelvis()
    look[2] -= 0.1
    try:
        return views(S, [sc.body_camera(R, look, "front", 2.6, -5.0),
                         sc.body_camera(R, look, "right", 2.6, -5.0)], size)
    finally:
        S.set_floor(ground)


def strap_instant(frames, name="femur_r"):
    """Frame of the largest force in the given strap."""
    from exojax.exo.hybrid import STRAPS
    return int(np.argmax(np.linalg.norm(frames.strap[:, STRAPS.index(name)], axis=-1)))


def fig3_images(S, frames, k, size=(420, 420), scale=None):
    """Close-ups of the right thigh and shank straps at frame k (strap arrows scaled by force)."""
    from exojax.exo.hybrid import STRAP_EXO_BODY, STRAPS
    pose(S, frames, k)
    f = frames.strap[k]
    scale = scale or 0.2 / max(np.abs(f[[STRAPS.index("femur_r"), STRAPS.index("tibia_r")]]).max(), 1.0)
    exo_pts = [S.point(S.nb - 1 + STRAP_EXO_BODY[n], frames.exo_sites[j]) for j, n in enumerate(STRAPS)]
    imgs = []
    human = np.nonzero((S.m.geom_bodyid > 0) & (S.m.geom_bodyid < S.nb))[0]
    alpha = S.m.geom_rgba[human, 3].copy()
    S.m.tendon_rgba[:, 3] = 0.15          # see the strap points (on the bone axis) through the leg
    S.m.geom_rgba[human, 3] = np.minimum(alpha, 0.3)
    r = open_renderer(S.m, *size)
    try:
        for name in ("femur_r", "tibia_r"):
            j = STRAPS.index(name)
            p = S.point(S.human.body(name), frames.strap_sites[j])
            cam = sc.body_camera(S.pelvis()[1], p, "right", 0.8, -15.0, turn=-45.0)
            r.update_scene(S.d, cam)
            sc.add_backdrop(r.scene, cam)
            S.add_exo_parts(r.scene)
            S.add_straps(r.scene, frames.strap_sites, f, scale=scale, points=exo_pts)
            imgs.append(r.render())
    finally:
        r.close()
        S.m.tendon_rgba[:, 3] = 1.0
        S.m.geom_rgba[human, 3] = alpha
    return imgs, scale


# --- figures (matplotlib composition of the rendered images) ---

def _figure(w_in, h_in):
    from matplotlib.figure import Figure
    return Figure(figsize=(w_in, h_in), layout="constrained")


def _save(fig, path, dpi=100):
    """PNG with an adaptive, dithered 256-colour palette (a quarter of the RGB file's size)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image
    canvas = FigureCanvasAgg(fig)
    fig.set_dpi(dpi)
    canvas.draw()
    rgb = Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3])
    rgb.quantize(256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.FLOYDSTEINBERG).save(
        path, format="PNG", optimize=True)
    fig.clear()


def _panels(fig, imgs, titles):
    axes = fig.subplots(1, len(imgs), squeeze=False)[0]
    for ax, img, t in zip(axes, imgs, titles):
        ax.imshow(img)
        ax.set_title(t, fontsize=9)
        ax.set_axis_off()
    return axes


def muscle_colorbar(fig, axes):
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import ListedColormap, Normalize
    cmap = ListedColormap(sc.muscle_rgb(np.linspace(0, 1, 256)))
    cb = fig.colorbar(ScalarMappable(Normalize(0, 1), cmap), ax=list(axes), fraction=0.02, pad=0.01, shrink=0.75)
    cb.set_label("muscle activation")
    return cb


def write_fig1(path, S):
    imgs = fig1_images(S)
    fig = _figure(9.6, 5.8)
    _panels(fig, imgs, ["rear three-quarter view", "front three-quarter view"])
    fig.suptitle("Exoskeleton: joint axes (orange arrows), actuators (yellow), exo-pelvis (green), "
                 "exo-femur/tibia (blue), load support (grey)", fontsize=9)
    _save(fig, path)


def write_fig2(path, S):
    imgs = fig2_images(S)
    fig = _figure(8.4, 6.4)
    _panels(fig, imgs, ["front", "side"])
    fig.suptitle("Exoskeleton assembled on the human (reference pose)", fontsize=10)
    _save(fig, path)


def write_fig3(path, S, frames, k=None):
    from exojax.exo.hybrid import STRAPS
    k = strap_instant(frames) if k is None else k
    imgs, scale = fig3_images(S, frames, k)
    titles = []
    for name in ("femur_r", "tibia_r"):
        f = frames.strap[k, STRAPS.index(name)]
        titles.append(f"{name.replace('_r', '')} strap (right): force on the leg\n"
                      f"x {f[0]:.0f} N (red), y {f[1]:.0f} N (green), z {f[2]:.0f} N (blue)")
    fig = _figure(8.4, 4.9)
    _panels(fig, imgs, titles)
    fig.suptitle(f"Tri-directional strap force elements, {frames.case.upper()} at {frames.percent[k]:.0f} % "
                 f"of the gait cycle ({scale * 1000:.2f} m per kN; purple: human point, green: exo point)",
                 fontsize=9)
    _save(fig, path)


def write_fig4(path, S, frames, n=8, progress=None, straps=False):
    idx, imgs = snapshots(S, frames, n, progress=progress, straps=straps)
    fig = _figure(1.55 * n + 1.0, 3.9)
    axes = _panels(fig, imgs, [f"{frames.percent[k]:.0f} %" for k in idx])
    muscle_colorbar(fig, axes)
    fig.suptitle(f"{frames.case.upper()}: snapshots over the gait cycle (muscles coloured by activation, "
                 f"purple: predicted GRF, {sc.GRF_M_PER_BW:.2f} m per body weight)", fontsize=9)
    _save(fig, path)
