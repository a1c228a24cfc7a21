"""The coupled human + exo MuJoCo model dressed for pictures, and what is drawn on top of it.

``SceneModel`` takes the coupled model the cross-checks use (``exo.model.coupled_mjmodel``) and
gives the exo parts their design geometry (femur capsule hip axis -> knee axis, tibia capsule
along the shank, load support box at its centre of mass), hides MyoSuite's room and puts the
floor at the motion's ground height. Decorations (actuators, exo-pelvis links, joint axes, GRF and
strap force arrows) are added to a renderer's scene after ``update_scene``; each carries a tag in
``objid`` (with ``objtype`` mjOBJ_UNKNOWN) so segmentation renders can find it.
"""
from __future__ import annotations

import mujoco
import numpy as np

from exojax.exo.hybrid import STRAPS
from exojax.exo.model import (
    PART_INDEX,
    SIDE_SIGN,
    actuator_points,
    coupled_mjmodel,
    exo_geometry,
    human_fit,
)
from exojax.human.spec import SIDES

EXO_BLUE = (0.15, 0.40, 0.85, 1.0)
PELVIS_GREEN = (0.20, 0.70, 0.30, 1.0)
ACTUATOR_YELLOW = (1.0, 0.82, 0.05, 1.0)
GRF_PURPLE = (0.60, 0.15, 0.80, 1.0)
AXIS_RGB = ((0.9, 0.1, 0.1, 1.0), (0.1, 0.75, 0.1, 1.0), (0.1, 0.3, 0.95, 1.0))   # x, y, z
# decoration tags (objid of scene geoms with objtype mjOBJ_UNKNOWN)
TAG = {"actuator": 1, "exo_pelvis": 2, "joint_axis": 3, "grf": 4, "strap": 5, "strap_point": 6}
MUSCLE_LOW = np.array([0.62, 0.62, 0.78])   # activation 0
MUSCLE_HIGH = np.array([0.95, 0.05, 0.05])  # activation 1
GRF_M_PER_BW = 0.35          # GRF arrow length per body weight
STRAP_M_PER_N = 0.4 / 1000   # strap arrow length per newton


def muscle_rgb(a):
    """Colour scale of muscle activation: (..., 3) RGB in [0, 1] for activations in [0, 1]."""
    a = np.clip(np.asarray(a, float), 0.0, 1.0)[..., None]
    return (1 - a) * MUSCLE_LOW + a * MUSCLE_HIGH


def _capsule(m, g, a, b, radius):
    """Model geom g becomes a capsule from a to b (its body's frame)."""
    v = np.asarray(b, float) - np.asarray(a, float)
    half = np.linalg.norm(v) / 2
    q = np.zeros(4)
    mujoco.mju_quatZ2Vec(q, v / (2 * half))
    m.geom_type[g] = mujoco.mjtGeom.mjGEOM_CAPSULE
    m.geom_pos[g], m.geom_quat[g] = (np.asarray(a) + np.asarray(b)) / 2, q
    m.geom_size[g] = [radius, half, 0.0]
    m.geom_rbound[g] = half + radius


class SceneModel:
    """Coupled human + exo model to render; ``set_frame`` poses it (human qpos, exo joint angles)."""

    def __init__(self, human, design, ground_z=0.0, width=640, height=480):
        self.human, self.exo, self.ground_z = human, True, float(ground_z)
        m = coupled_mjmodel(human, design)
        m.vis.global_.offwidth = max(int(width), m.vis.global_.offwidth)
        m.vis.global_.offheight = max(int(height), m.vis.global_.offheight)
        self.nb, self.nq = human.model.nbody, human.model.nq
        self._dress_room(m, ground_z)
        fit = human_fit(human)
        geo = {s: {k: np.asarray(v) for k, v in g.items()} for s, g in exo_geometry(design, fit).items()}
        shank = self._reference_shanks(human)
        self.exo_geom = {}
        for s in SIDES:
            fb, tb = (self.exo_body(s, p) for p in ("femur", "tibia"))
            gf = int(np.nonzero(m.geom_bodyid == fb)[0][0])
            gt = int(np.nonzero(m.geom_bodyid == tb)[0][0])
            _capsule(m, gf, np.zeros(3), geo[s]["K"] - geo[s]["H"], 0.022)
            _capsule(m, gt, np.zeros(3), 0.9 * shank[s], 0.02)
            self.exo_geom[s] = {"femur": gf, "tibia": gt}
        box = int(np.nonzero(m.geom_bodyid == self.nb)[0][0])      # load support
        R = fit.pelvis_in_root
        m.geom_pos[box] = R @ np.asarray(design["geometry"]["load_support_com"])
        mujoco.mju_mat2Quat(m.geom_quat[box], R.reshape(9))
        m.geom_rgba[m.geom_bodyid >= self.nb] = EXO_BLUE
        m.geom_rgba[box] = (0.35, 0.35, 0.40, 1.0)
        self._exo_alpha = m.geom_rgba[m.geom_bodyid >= self.nb, 3].copy()
        self.actuators = [(i, np.asarray(pa), j, np.asarray(pb)) for i, pa, j, pb in actuator_points(design, fit)]
        self.muscle_tendon = m.actuator_trnid[:, 0].copy()
        m.tendon_width[:] = np.maximum(m.tendon_width, 0.007)
        self.m, self.d = m, mujoco.MjData(m)
        self.exo_joints = [m.jnt_bodyid.tolist().index(self.exo_body(s, p)) for s in SIDES
                           for p in ("pelvis", "femur", "tibia")]

    @staticmethod
    def _dress_room(m, ground_z):
        world = np.nonzero(m.geom_bodyid == 0)[0]
        for g in world:
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
                m.geom_pos[g, 2] = ground_z
                m.geom_size[g, :2] = 200.0       # the runner covers ~4 m per gait cycle
            else:
                m.geom_rgba[g, 3] = 0.0          # MyoSuite's room and furniture
        m.mat_reflectance[:] = 0.0

    @staticmethod
    def _reference_shanks(human):
        """Knee -> ankle vector per side in the pelvis frame at the reference pose."""
        hm = human.model
        hd = mujoco.MjData(hm)
        mujoco.mj_kinematics(hm, hd)
        pel = human.body("pelvis")
        Rp = hd.xmat[pel].reshape(3, 3)
        return {s: Rp.T @ (hd.xpos[human.body(f"talus_{s}")] - hd.xpos[human.body(f"tibia_{s}")]) for s in SIDES}

    def show_exo(self, visible=True):
        """Show or hide the exoskeleton (geoms and decorations); the noexo case hides it."""
        self.exo = bool(visible)
        self.m.geom_rgba[self.m.geom_bodyid >= self.nb, 3] = self._exo_alpha if visible else 0.0

    def exo_body(self, side, part):
        """Body index in the coupled model of an exo part ('pelvis', 'femur', 'tibia')."""
        return self.nb - 1 + PART_INDEX[side][part]

    def set_frame(self, qpos, exo_q=None, activation=None):
        """Pose (human qpos, exo joint angles) and muscle colours (activations, None: grey-blue 0)."""
        self.d.qpos[:self.nq] = qpos
        self.d.qpos[self.nq:] = 0.0 if exo_q is None else exo_q
        a = np.zeros(len(self.muscle_tendon)) if activation is None else np.asarray(activation)
        self.m.tendon_rgba[self.muscle_tendon, :3] = muscle_rgb(a)
        self.m.tendon_rgba[self.muscle_tendon, 3] = 1.0
        mujoco.mj_fwdPosition(self.m, self.d)

    def point(self, body, local):
        """World position of a point given in a body's frame."""
        return self.d.xpos[body] + self.d.xmat[body].reshape(3, 3) @ np.asarray(local, float)

    def frame(self, body):
        return self.d.xmat[body].reshape(3, 3)

    def pelvis(self):
        """(position, orientation) of the human pelvis."""
        b = self.human.body("pelvis")
        return self.d.xpos[b].copy(), self.frame(b).copy()

    def set_floor(self, z):
        floor = [g for g in np.nonzero(self.m.geom_bodyid == 0)[0]
                 if self.m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE]
        self.m.geom_pos[floor, 2] = self.ground_z = float(z)

    # --- decorations (call after renderer.update_scene) ---

    def add_exo_parts(self, scn):
        """Yellow actuator cylinders and the green exo-pelvis links (hinge -> exo hip)."""
        if not self.exo:
            return
        off = self.nb - 1
        for i, pa, j, pb in self.actuators:
            add_connector(scn, mujoco.mjtGeom.mjGEOM_CYLINDER, 0.012, self.point(off + i, pa),
                          self.point(off + j, pb), ACTUATOR_YELLOW, "actuator")
        for s in SIDES:
            add_connector(scn, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.025, self.d.xpos[self.exo_body(s, "pelvis")],
                          self.d.xpos[self.exo_body(s, "femur")], PELVIS_GREEN, "exo_pelvis")

    def add_joint_axes(self, scn, length=0.16):
        """Arrows along the six exo joint axes at their anchors."""
        for j in self.exo_joints:
            p, ax = self.d.xanchor[j], self.d.xaxis[j]
            add_connector(scn, mujoco.mjtGeom.mjGEOM_ARROW, 0.012, p - 0.3 * length * ax, p + length * ax,
                          (0.95, 0.35, 0.05, 1.0), "joint_axis")

    def add_grf(self, scn, force, cop, body_weight, min_bw=0.01):
        """Purple arrows from each foot's centre of pressure, length GRF_M_PER_BW per body weight."""
        for F, c in zip(np.asarray(force), np.asarray(cop)):
            if np.linalg.norm(F) > min_bw * body_weight:
                add_connector(scn, mujoco.mjtGeom.mjGEOM_ARROW, 0.03, c, c + F / body_weight * GRF_M_PER_BW,
                              GRF_PURPLE, "grf")

    def add_straps(self, scn, sites, force_local, scale=STRAP_M_PER_N, points=None, lateral=0.0):
        """Per strap (STRAPS order), three arrows along the segment axes (x red, y green, z blue)
        from the human strap point, scaled by the force on the human (segment frame, N).
        points: optional exo-side strap points (world) drawn as green spheres. lateral: draw from
        this far outside the strap point, towards the exo (the point itself is on the bone axis,
        inside the limb, where a whole-body view cannot see it)."""
        for k, name in enumerate(STRAPS):
            body = self.human.body(name)
            R = self.frame(body)
            p = self.point(body, sites[k]) + R[:, 2] * SIDE_SIGN[name[-1]] * lateral
            add_sphere(scn, p, 0.016, (0.6, 0.2, 0.8, 0.6), "strap_point")
            if points is not None:
                add_sphere(scn, points[k], 0.010, (0.1, 0.8, 0.2, 1.0), "strap_point")
            for i in range(3):
                f = float(force_local[k][i])
                if abs(f) * scale > 0.01:
                    add_connector(scn, mujoco.mjtGeom.mjGEOM_ARROW, 0.018, p, p + R[:, i] * f * scale,
                                  AXIS_RGB[i], "strap")


def _new_geom(scn, tag):
    if scn.ngeom >= scn.maxgeom:
        raise RuntimeError("scene geom buffer full")
    g = scn.geoms[scn.ngeom]
    g.segid = scn.ngeom
    scn.ngeom += 1
    return g


def add_connector(scn, gtype, width, a, b, rgba, tag):
    g = _new_geom(scn, tag)
    mujoco.mjv_initGeom(g, gtype, np.zeros(3), np.zeros(3), np.eye(3).ravel(), np.asarray(rgba, np.float32))
    mujoco.mjv_connector(g, gtype, width, np.asarray(a, float), np.asarray(b, float))
    g.objtype, g.objid, g.category = mujoco.mjtObj.mjOBJ_UNKNOWN, TAG[tag], mujoco.mjtCatBit.mjCAT_DECOR
    return g


def add_sphere(scn, p, radius, rgba, tag):
    g = _new_geom(scn, tag)
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.full(3, radius), np.asarray(p, float),
                        np.eye(3).ravel(), np.asarray(rgba, np.float32))
    g.objtype, g.objid, g.category = mujoco.mjtObj.mjOBJ_UNKNOWN, TAG[tag], mujoco.mjtCatBit.mjCAT_DECOR
    return g


def camera(lookat, distance=2.6, azimuth=90.0, elevation=-8.0):
    """A free camera (MuJoCo degrees: it looks along azimuth, elevation)."""
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = lookat
    cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
    return cam


def body_camera(R_pelvis, lookat, view="right", distance=2.6, elevation=-6.0, turn=0.0):
    """Camera relative to the pelvis heading (OpenSim pelvis axes: x forward, z right):
    view 'right' looks at the right side ('left', 'front', 'back' likewise);
    ``turn`` (degrees) swings the camera about the vertical, positive towards the front."""
    x, z = R_pelvis[:, 0], R_pelvis[:, 2]
    look = {"right": -z, "left": z, "front": -x, "back": x}[view]
    az = np.degrees(np.arctan2(look[1], look[0])) - turn
    return camera(lookat, distance, az, elevation)


def add_backdrop(scn, cam, rgba=(0.93, 0.94, 0.96, 1.0), far=12.0):
    """A lit-independent wall behind the subject, facing the camera (not in segmentation)."""
    g = scn.geoms[scn.ngeom]
    scn.ngeom += 1
    az, el = np.radians(cam.azimuth), np.radians(cam.elevation)
    fwd = np.array([np.cos(az) * np.cos(el), np.sin(az) * np.cos(el), np.sin(el)])
    e = np.array([np.cos(az), np.sin(az), 0.0])
    side = np.cross(e, [0.0, 0.0, 1.0])
    R = np.stack([side, [0.0, 0.0, 1.0], -e], axis=1)         # box z axis towards the camera
    centre = np.asarray(cam.lookat) + fwd * far
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_BOX, np.array([60.0, 60.0, 0.01]), centre, R.ravel(),
                        np.asarray(rgba, np.float32))
    g.emission, g.segid, g.category = 1.0, -1, mujoco.mjtCatBit.mjCAT_DECOR
    return g


def project(scn, width, height, points):
    """Pixel coordinates (column, row) of world points in the image of the last ``update_scene``."""
    c = scn.camera[0]
    pos, fwd, up = np.asarray(c.pos), np.asarray(c.forward), np.asarray(c.up)
    right = np.cross(fwd, up)
    rel = np.atleast_2d(points) - pos
    x, y, z = rel @ right, rel @ up, rel @ fwd
    half_h = (c.frustum_top - c.frustum_bottom) / 2
    ndc_x = x / z * c.frustum_near / (half_h * width / height)
    ndc_y = (y / z * c.frustum_near - (c.frustum_top + c.frustum_bottom) / 2) / half_h
    return np.stack([(ndc_x + 1) / 2 * width, (1 - ndc_y) / 2 * height], axis=-1)
