"""MyoLeg's spec and the pieces shared by building and scaling the human (a leaf module).

Coordinate names (OpenSim), segment data and the MjSpec edits (inertia, geometry scale, lumbar joint,
arms) that both ``model`` (generic subject) and ``scaling`` (subject from an .osim) apply.
"""
from __future__ import annotations

import contextlib
import sys
import warnings

import mujoco
import numpy as np

SIDES = ("r", "l")
LEG_COORDS = ("hip_flexion", "hip_adduction", "hip_rotation", "knee_angle", "ankle_angle",
              "subtalar_angle", "mtp_angle")
LUMBAR_COORDS = ("lumbar_extension", "lumbar_bending", "lumbar_rotation")
ARM_COORDS = ("arm_flex", "arm_add", "arm_rot", "elbow_flex")
PELVIS_COORDS = ("pelvis_tilt", "pelvis_list", "pelvis_rotation", "pelvis_tx", "pelvis_ty", "pelvis_tz")
# MyoLeg knee flexion is positive; OpenSim (gait2392/Rajagopal) knee flexion is negative.
SIGN_FLIP = {"knee_angle_r", "knee_angle_l"}

# de Leva (1996) J Biomech 29:1223, male: mass fraction, length (m), COM from proximal joint
# (fraction of length), radii of gyration (x sagittal, y longitudinal, z transverse; fraction).
DE_LEVA = {
    "humerus": (0.0271, 0.2817, 0.5772, (0.285, 0.158, 0.269)),
    "ulna": (0.0162, 0.2689, 0.4574, (0.276, 0.121, 0.265)),
    "hand": (0.0061, 0.0862, 0.7900, (0.628, 0.401, 0.513)),
}
GENERIC_SHOULDER = np.array([0.003155, 0.3715, 0.17])   # Rajagopal (2016) acromial joint in torso
GENERIC_ELBOW_AXIS = np.array([0.0494, 0.0366, 0.9981])



def leg_coordinates():
    return tuple(f"{c}_{s}" for s in SIDES for c in LEG_COORDS)


def independent_coordinates():
    """Hinge coordinates of the human (OpenSim names), in model order after the pelvis."""
    arms = tuple(f"{c}_{s}" for s in SIDES for c in ARM_COORDS)
    return leg_coordinates() + LUMBAR_COORDS + arms


EMPTY_PREFIX = "Attaching a spec with an empty prefix"


def _mujoco_warning(message):
    """MuJoCo's warnings while building the human: myo-sim's empty-prefix one dropped, the others on
    stderr (MuJoCo's own handler would also append them to MUJOCO_LOG.TXT in the working directory)."""
    if not message.startswith(EMPTY_PREFIX):
        sys.stderr.write(f"MuJoCo warning: {message}\n")


@contextlib.contextmanager
def _quiet():
    """Build without myo-sim's empty-prefix warning (and its Python warnings)."""
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(_mujoco_warning)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        mujoco.set_mju_user_warning(previous)


def myolegs_spec():
    import myo_sim
    with _quiet():
        return myo_sim.load_spec("myolegs")


def compile_spec(spec):
    """Compile an MjSpec without myo-sim's empty-prefix warning."""
    with _quiet():
        return spec.compile()


def set_inertial(body, mass, com, inertia6):
    body.explicitinertial = True
    body.mass = float(mass)
    body.ipos = np.asarray(com, float)
    I = np.asarray(inertia6, float)
    if np.any(I[3:] != 0):
        body.fullinertia = I
    else:
        body.fullinertia = np.full(6, np.nan)
        body.inertia = I[:3]
        body.iquat = np.array([1.0, 0, 0, 0])


def scale_body_geometry(body, s):
    """Scale sites, geoms and child-body positions of one body by s (scalar or 3-vector)."""
    s = np.asarray(s, float) * np.ones(3)
    for site in body.sites:
        site.pos = site.pos * s
    for g in body.geoms:
        g.pos = g.pos * s
        if not np.any(np.isnan(g.fromto)):
            g.fromto = g.fromto * np.tile(s, 2)
        if g.type != mujoco.mjtGeom.mjGEOM_MESH:
            g.size = g.size * s.mean()
    for child in body.bodies:
        child.pos = child.pos * s
    for j in body.joints:
        j.pos = j.pos * s


def de_leva(mass, part, length=None):
    frac, L, com, k = DE_LEVA[part]
    L = L if length is None else length
    m = frac * mass
    I = m * (np.asarray(k) * L) ** 2
    return m, np.array([0.0, -com * L, 0.0]), np.concatenate([I, np.zeros(3)])


def add_arm(trunk, side, shoulder, axes, segs, elbow_pos, elbow_axis):
    """segs: name -> (mass, com, inertia6, pos-in-parent) for humerus, ulna, radius, hand."""
    hum = trunk.add_body(name=f"humerus_{side}", pos=shoulder)
    names = ("arm_flex", "arm_add", "arm_rot")
    for n, ax in zip(names, axes):
        hum.add_joint(name=f"{n}_{side}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=ax, range=[-3.2, 3.2])
    set_inertial(hum, *segs["humerus"][:3])
    ulna = hum.add_body(name=f"ulna_{side}", pos=elbow_pos)
    ulna.add_joint(name=f"elbow_flex_{side}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=elbow_axis,
                   range=[-0.5, 3.2])
    set_inertial(ulna, *segs["ulna"][:3])
    parent = ulna
    for part in ("radius", "hand"):
        if part in segs:
            b = parent.add_body(name=f"{part}_{side}", pos=segs[part][3])
            set_inertial(b, *segs[part][:3])
            parent = b
    hum.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.03, 0, 0], contype=0, conaffinity=0,
                 fromto=np.concatenate([np.zeros(3), elbow_pos]), mass=0, rgba=[0.8, 0.7, 0.6, 1])
    ulna.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.025, 0, 0], contype=0, conaffinity=0,
                  fromto=[0, 0, 0, 0, -0.25, 0], mass=0, rgba=[0.8, 0.7, 0.6, 1])


def mirror_axis(ax):
    """Right-side axis -> left side (mirror about the sagittal plane, OpenSim convention)."""
    return np.array([-ax[0], -ax[1], ax[2]])


def lumbar_joints(trunk, axes):
    for name, ax in zip(LUMBAR_COORDS, axes):
        trunk.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=ax, range=[-1.6, 1.6])
