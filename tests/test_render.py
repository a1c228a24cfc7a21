"""Renderings (MuJoCo's offscreen renderer on the coupled human + exo model), measured in the image:
segmentation renders say which model object every pixel shows, so what is drawn where is checked
against the coupled MuJoCo model's own kinematics. Skipped when no GL context can be made."""
import os
import subprocess
import sys
import warnings

import mujoco
import numpy as np
import pytest

from exojax.errors import InputError

W, H = 320, 240
GEOM, TENDON, DECOR = int(mujoco.mjtObj.mjOBJ_GEOM), int(mujoco.mjtObj.mjOBJ_TENDON), int(mujoco.mjtObj.mjOBJ_UNKNOWN)


@pytest.fixture(scope="module")
def gl():
    from exojax.report.gl import require_gl
    try:
        return require_gl()
    except InputError as e:
        pytest.skip(f"no GL context: {e}")


@pytest.fixture(scope="module")
def sim(gl):
    """MAC on the default motion (no lead-in): its CaseFrames, the scene model, the study result."""
    from exojax.exo.design import default_design
    from exojax.human.subject import prepare
    from exojax.report.render import case_frames
    from exojax.report.scene import SceneModel
    from exojax.studies.study import Study
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sub = prepare(dt=0.001)
    design = default_design()
    study = Study(sub, 0.001)
    result = study.run("mac", design)
    return case_frames(study, "mac", design, result), SceneModel(sub.human, design, sub.ground_z), result


@pytest.fixture(scope="module")
def case(sim):
    return sim[:2]


@pytest.fixture(scope="module")
def renderer(case):
    from exojax.report.render import open_renderer
    r = open_renderer(case[1].m, W, H, msaa=0, shadow=1024)
    yield r
    r.close()


def _render(r, S, frames, k, view="right", **kw):
    """(rgb, segmentation) of frame k of the case, camera following the pelvis."""
    from exojax.report.render import draw, follow, pose
    pose(S, frames, k)
    cam = follow(S, view=view, distance=2.6, height=0.9)
    return draw(r, S, cam, frames, k, **kw), draw(r, S, cam, frames, k, segmentation=True, **kw)


def _px_per_m(r, S, depth_point):
    """Image scale (pixels per metre) at the depth of a world point, from the projection."""
    from exojax.report.scene import project
    up = r.scene.camera[0].up
    a, b = project(r.scene, W, H, np.stack([depth_point, depth_point + 0.1 * np.asarray(up)]))
    return np.linalg.norm(a - b) / 0.1


def _stance_frame(frames):
    Fz = frames.grf_force[:, :, 2]
    k = int(np.argmax(Fz.max(1)))
    return k, int(np.argmax(Fz[k]))


def test_frame_is_not_blank(case, renderer):
    frames, S = case
    k, _ = _stance_frame(frames)
    rgb, seg = _render(renderer, S, frames, k)
    assert rgb.shape == (H, W, 3)
    assert rgb.std() > 20                                   # not one flat colour
    assert len(np.unique(rgb.reshape(-1, 3), axis=0)) > 500
    body = (seg[..., 1] == GEOM) & (seg[..., 0] > 0) | (seg[..., 1] == TENDON)
    assert 0.03 < body.mean() < 0.6                         # the subject fills part of the frame


def test_projection_hits_the_geom_it_projects(case, renderer):
    """sc.project (used to place things in the image) agrees with MuJoCo's rasterization."""
    from exojax.report.scene import project
    frames, S = case
    k, _ = _stance_frame(frames)
    _, seg = _render(renderer, S, frames, k)
    for part in ("femur", "tibia"):
        g = S.exo_geom["r"][part]
        u, v = project(renderer.scene, W, H, S.d.geom_xpos[g])[0]
        win = seg[int(v) - 1:int(v) + 2, int(u) - 1:int(u) + 2]
        assert ((win[..., 1] == GEOM) & (win[..., 0] == g)).any(), part


def test_muscle_colour_follows_activation(case, renderer):
    """Same pose, activations 0 then 1: muscle pixels turn from grey-blue to red; nothing else changes."""
    from exojax.report.render import draw, follow
    frames, S = case
    k, _ = _stance_frame(frames)
    out = []
    for a in (0.0, 1.0):
        S.set_frame(frames.qpos[k], frames.exo_q[k], np.full(len(S.muscle_tendon), a))
        cam = follow(S, distance=2.6, height=0.9)
        out.append((draw(renderer, S, cam, grf=False).astype(float),
                    draw(renderer, S, cam, grf=False, segmentation=True)))
    (rgb0, seg0), (rgb1, seg1) = out
    np.testing.assert_array_equal(seg0, seg1)
    muscle = seg0[..., 1] == TENDON
    assert muscle.sum() > 300
    m0, m1 = rgb0[muscle].mean(0), rgb1[muscle].mean(0)
    assert m0[2] > m0[0]                         # activation 0: bluish (MUSCLE_LOW)
    assert m1[0] > 3 * m1[2] and m1[0] - m0[0] > 20 and m0[2] - m1[2] > 60   # activation 1: red
    rest = ~muscle & (seg0[..., 1] == GEOM)
    assert np.abs(rgb1[rest] - rgb0[rest]).mean() < 2.0


def test_grf_arrow_under_stance_foot_and_none_in_flight(case, renderer):
    from exojax.report.scene import TAG
    frames, S = case
    k, s = _stance_frame(frames)
    _, seg = _render(renderer, S, frames, k)
    arrow = (seg[..., 1] == DECOR) & (seg[..., 0] == TAG["grf"])
    assert arrow.sum() > 100
    rows, cols = np.nonzero(arrow)
    base = np.array([cols[rows >= rows.max() - 2].mean(), rows.max()])   # lowest arrow pixels
    scale = _px_per_m(renderer, S, frames.grf_cop[k, s])
    dist = {}
    for side in "rl":
        ids = [S.human.body(f"{b}_{side}") for b in ("calcn", "toes")]
        foot = (seg[..., 1] == GEOM) & np.isin(S.m.geom_bodyid[np.maximum(seg[..., 0], 0)], ids)
        fr, fc = np.nonzero(foot)
        dist[side] = np.hypot(fc - base[0], fr - base[1]).min() / scale if len(fr) else np.inf
    stance, swing = "rl"[s], "rl"[1 - s]
    assert dist[stance] < 0.05          # the arrow starts at the stance foot (within 5 cm)
    assert dist[swing] > 0.15
    flight = np.nonzero(np.abs(frames.grf_force).sum((1, 2)) == 0)[0]
    assert len(flight) > 50             # running has flight phases
    _, seg = _render(renderer, S, frames, int(flight[len(flight) // 2]))
    assert not ((seg[..., 1] == DECOR) & (seg[..., 0] == TAG["grf"])).any()


def test_noexo_frames_show_no_exo(case, renderer):
    """A case without the exo (exo_q None, as noexo) renders no exo part, actuator or link."""
    from exojax.report.render import draw, follow, pose
    frames, S = case
    k, _ = _stance_frame(frames)
    bare = frames._replace(exo_q=None, strap=None)
    exo_geoms = np.nonzero(S.m.geom_bodyid >= S.nb)[0]
    counts = []
    for fr in (frames, bare):
        S.show_exo(fr.exo_q is not None)
        pose(S, fr, k)
        seg = draw(renderer, S, follow(S), fr, k, grf=False, segmentation=True)
        counts.append(((seg[..., 1] == GEOM) & np.isin(seg[..., 0], exo_geoms)).sum()
                      + (seg[..., 1] == DECOR).sum())
    S.show_exo(True)
    assert counts[0] > 500 and counts[1] == 0


def test_strap_arrows_are_the_simulated_force_on_the_leg(sim, renderer):
    """The three arrows drawn at each strap add up to the world force the simulation applies to
    the human segment (StepOut.strap_on_human), at STRAP_M_PER_N; components under the drawing
    threshold (1 cm of arrow) are left out, so the tolerance is two of them."""
    from exojax.exo.hybrid import STRAPS
    from exojax.report.render import draw, follow, pose, strap_instant
    from exojax.report.scene import STRAP_M_PER_N, TAG
    frames, S, result = sim
    k = strap_instant(frames)
    pose(S, frames, k)
    draw(renderer, S, follow(S), frames, k, grf=False, straps=True)
    scn = renderer.scene
    arrows = [g for g in scn.geoms[:scn.ngeom] if g.objtype == DECOR and g.objid == TAG["strap"]]
    world = np.asarray(result["exo"].strap_on_human[k])
    for j, name in enumerate(STRAPS):
        body = S.human.body(name)
        here = [g for g in arrows if np.linalg.norm(g.pos - S.point(body, frames.strap_sites[j])) < 0.1]
        drawn = sum((g.mat[:, 2] * g.size[2] for g in here), np.zeros(3)) / STRAP_M_PER_N
        assert np.linalg.norm(drawn - world[j]) < 2 * 0.01 / STRAP_M_PER_N, name
    assert np.linalg.norm(world[STRAPS.index("femur_r")]) > 500      # a loaded instant


def _segment_distance(p, a, b):
    """Distances of pixels p (N, 2) to the segment a-b."""
    d = b - a
    t = np.clip((p - a) @ d / (d @ d), 0, 1)
    return np.linalg.norm(p - (a + t[:, None] * d), axis=1)


@pytest.mark.parametrize("side", ["r", "l"])
def test_exo_parts_project_onto_thigh_and_shank(case, renderer, side):
    """Exo femur / tibia pixels lie along the human thigh / shank (hip, knee, ankle centres of the
    coupled model, projected) at MAC's peak-GRF frame, seen from the exo's side. Bound on the median
    pixel distance: 10 cm, a limb's radius (6 cm thigh, 4 cm shank) plus the exo's 2 cm capsule
    radius plus what the straps' compliant lateral axis (1600 N/m) lets the exo part slide, seen
    through 17 deg of hip adduction (measured: 5 / 6 cm right femur / tibia, 4 / 9 cm left). The
    other segment's axis is farther (the check discriminates)."""
    from exojax.report.scene import project
    frames, S = case
    k, _ = _stance_frame(frames)
    _, seg = _render(renderer, S, frames, k, view="right" if side == "r" else "left", grf=False)
    joints = {j: S.d.xpos[S.human.body(f"{j}_{side}")] for j in ("femur", "tibia", "talus")}
    uv = {j: project(renderer.scene, W, H, p)[0] for j, p in joints.items()}
    scale = _px_per_m(renderer, S, joints["tibia"])
    segs = {"femur": ("femur", "tibia"), "tibia": ("tibia", "talus")}
    for part, other in (("femur", "tibia"), ("tibia", "femur")):
        g = S.exo_geom[side][part]
        rows, cols = np.nonzero((seg[..., 1] == GEOM) & (seg[..., 0] == g))
        assert len(rows) > 50, part
        px = np.stack([cols, rows], axis=1).astype(float)
        own = np.median(_segment_distance(px, *(uv[j] for j in segs[part]))) / scale
        far = np.median(_segment_distance(px, *(uv[j] for j in segs[other]))) / scale
        assert own < 0.10, (part, own)
        assert far > own + 0.03, (part, own, far)


@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")     # the ffmpeg reader's Popen
def test_video_frames_round_trip(case, tmp_path):
    """cycle.mp4 holds one frame per 1/30 s of played time, the rendered pictures (H.264 error small)."""
    import imageio.v2 as imageio

    from exojax.report import video
    frames, S = case
    speed = 4.0
    n = video.write_video(tmp_path / "c.mp4", S, frames, speed=speed, size=(160, 128))
    duration = frames.time[-1] - frames.time[0]
    assert n == int(np.floor(duration / (speed / video.FPS) + 1e-9)) + 1
    with imageio.get_reader(str(tmp_path / "c.mp4"), format="FFMPEG") as reader:
        got = np.stack(list(reader.iter_data()))
    assert got.shape == (n, 128, 160, 3)
    idx = video.video_indices(frames.time, speed)
    ref = np.stack(list(video.frame_images(S, frames, idx[:2], (160, 128), speed)))
    assert np.abs(got[:2].astype(float) - ref).mean() < 6.0


def test_video_indices_sample_the_cycle_at_30_fps():
    from exojax.report.video import video_indices
    t = 1.0 + 0.001 * np.arange(675)
    for speed in (0.25, 1.0):
        idx = video_indices(t, speed)
        want = t[0] + np.arange(len(idx)) * speed / 30
        assert np.all(np.abs(t[idx] - want) <= 0.0005 + 1e-12)
        assert want[-1] <= t[-1] < want[-1] + speed / 30


def test_no_gl_is_one_line_naming_what_to_install(tmp_path):
    """EGL without a vendor library (and OSMesa pinned out): exit 2, one line, nothing written."""
    env = dict(os.environ, MUJOCO_GL="egl", PYOPENGL_PLATFORM="egl",
               __EGL_VENDOR_LIBRARY_FILENAMES=str(tmp_path / "none.json"))
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "exojax.cli", "render", "--out", str(out)], env=env,
                       capture_output=True, text=True, timeout=300, check=False)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("exojax: error: MUJOCO_GL: ")
    assert "libegl1" in lines[0] and "libosmesa6" in lines[0]
    assert not out.exists()


def test_single_panel_legend_is_not_clipped(tmp_path):
    """knee_jrf.png's layout (one panel, four cases): the legend stays inside the image, so the
    image's left and right edge columns are background (a clipped legend runs off both edges)."""
    from PIL import Image

    from exojax.report.plots import plot_panels
    x = np.linspace(0, 100, 101)
    cases = {c: -1000 * (i + 1) * np.sin(x / 32) for i, c in enumerate(("noexo", "passive", "mic", "mac"))}
    path = tmp_path / "knee_jrf.png"
    plot_panels(path, x, {"left knee axial force (compression < 0)": cases}, "Knee joint reaction force",
                "force (N)", ncols=1)
    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    for col in (0, -1):
        assert (img[:, col] >= 250).all()


@pytest.mark.parametrize("argv, where", [(["--case", "exo"], "--case"), (["--snapshots", "11"], "--snapshots"),
                                          (["--speed", "0"], "--speed"),
                                          (["--recruitment", "x"], "--recruitment"),
                                          (["--knee-weight", "-1"], "--knee-weight")])
def test_render_bad_options_are_one_line(tmp_path, capsys, argv, where):
    from exojax.cli import main
    out = tmp_path / "out"
    assert main(["render", "--out", str(out), *argv]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"exojax: error: {where}: ")
    assert not out.exists()


def test_gl_falls_back_from_egl_to_osmesa(monkeypatch):
    """Backend choice: MUJOCO_GL's if it is one of ours, then EGL, then OSMesa; the first that makes
    a context is activated (the probe and activation are stubbed: this checks the order)."""
    from exojax.report import gl as glmod
    tried, activated = [], []
    monkeypatch.setattr(glmod, "_chosen", None)
    monkeypatch.setattr(glmod, "_works", lambda b: tried.append(b) or b == "osmesa")
    monkeypatch.setattr(glmod, "_activate", activated.append)
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    monkeypatch.setenv("MUJOCO_GL", "glfw")
    assert glmod.require_gl() == "osmesa"
    assert tried == ["egl", "osmesa"] and activated == ["osmesa"]
    monkeypatch.setattr(glmod, "_chosen", None)
    monkeypatch.setattr(glmod, "_works", lambda b: False)
    with pytest.raises(InputError, match="tried egl, osmesa"):
        glmod.require_gl()
