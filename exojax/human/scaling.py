"""Transfer a subject's OpenSim model onto MyoLeg: segment lengths, inertial properties, trunk, arms.

Segment scale factors are ratios of the subject's joint offsets to MyoLeg's (uniform per leg
segment, per axis for the pelvis). Muscle path points and wrapping surfaces scale with their
segment; muscle length ranges follow the path-length change (``human_model``). Body frames of
MyoLeg's legs are OpenSim's (Rajagopal lineage), so masses, centres of mass and inertias are
copied body by body.
"""
from __future__ import annotations

import warnings

import mujoco
import numpy as np

from exojax.errors import InputError
from exojax.human.spec import (
    SIDES,
    add_arm,
    lumbar_joints,
    scale_body_geometry,
    set_inertial,
)

LEG_BODIES = ("femur", "tibia", "talus", "calcn", "toes")
# joint whose parent offset sets the length of (parent) segment
LENGTH_JOINT = {"femur": "knee", "tibia": "ankle", "talus": "subtalar", "calcn": "mtp"}
CHILD = {"femur": "tibia", "tibia": "talus", "talus": "calcn", "calcn": "toes"}
TRUNK_CHAIN = ("lumbar4", "lumbar3", "lumbar2", "lumbar1", "torso", "head_attach", "neck", "head",
               "Arm_attachment", "chest_r", "cervical_spine", "Abdomen")


def _joint(osim, name):
    if name not in osim.joints:
        raise InputError(osim.path, f"model has no joint '{name}' (need a gait2392/Rajagopal-style model)")
    return osim.joints[name]


def _body(osim, name):
    if name not in osim.bodies:
        raise InputError(osim.path, f"model has no body '{name}'")
    return osim.bodies[name]


def _axes(osim, joint, coords):
    """Rotation axes of a CustomJoint for the named coordinates, in order."""
    j = _joint(osim, joint)
    axes = []
    for c in coords:
        ax = [a.axis for a in j.transform if a.name.startswith("rotation") and c in a.coordinates]
        if not ax:
            raise InputError(osim.path, f"joint '{joint}' has no rotation axis for '{c}'")
        axes.append(np.asarray(ax[0], float) / np.linalg.norm(ax[0]))
    return axes


def _offset(osim, joint):
    j = _joint(osim, joint)
    if np.any(np.abs(j.child_offset[0]) > 1e-9) or np.any(np.abs(j.child_offset[1]) > 1e-9) \
            or np.any(np.abs(j.parent_offset[1]) > 1e-9):
        warnings.warn(f"{osim.path}: joint '{joint}' has rotated or child offsets; only the parent "
                      "translation is used")
    return np.asarray(j.parent_offset[0], float)


def _inertial(osim, name):
    b = _body(osim, name)
    return b.mass, np.asarray(b.com, float), np.asarray(b.inertia, float)


def scale_factors(base, osim):
    """Per-body scale factors (pelvis: 3-vector) from joint offsets, subject / MyoLeg."""
    def pos(body):
        return base.body_pos[mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_BODY, body)]
    s = {}
    hips = [np.abs(_offset(osim, f"hip_{side}")) / np.abs(pos(f"femur_{side}")) for side in SIDES]
    s["pelvis"] = np.mean(hips, axis=0)
    for side in SIDES:
        for seg, jn in LENGTH_JOINT.items():
            s[f"{seg}_{side}"] = (np.linalg.norm(_offset(osim, f"{jn}_{side}"))
                                  / np.linalg.norm(pos(f"{CHILD[seg]}_{side}")))
        s[f"toes_{side}"] = s[f"calcn_{side}"]
        s[f"patella_{side}"] = s[f"femur_{side}"]
    return s


def apply_osim(spec, base, osim):
    s = scale_factors(base, osim)
    for name, f in s.items():
        scale_body_geometry(spec.body(name), f)
    scale_body_geometry(spec.body("sacrum"), s["pelvis"])
    # knee and patella translations are lengths of the femur
    for e in spec.equalities:
        j = spec.joint(e.name1)
        if j.type == mujoco.mjtJoint.mjJNT_SLIDE:
            side = e.name1[-1]
            e.data = np.concatenate([e.data[:5] * s[f"femur_{side}"], e.data[5:]])
    for name in ("pelvis",) + tuple(f"{b}_{side}" for side in SIDES for b in LEG_BODIES):
        set_inertial(spec.body(name), *_inertial(osim, name))
    for name in ("sacrum",) + TRUNK_CHAIN:
        b = spec.body(name)
        set_inertial(b, 0.0, np.zeros(3), np.zeros(6))
    # trunk: lumbar joint at the subject's back joint (sacrum frame == pelvis frame up to MyoLeg's
    # 0.05 deg pelvis tilt, which we remove by expressing the offset in the sacrum frame)
    trunk = spec.body("lumbar5")
    trunk.pos = _pelvis_to_sacrum(base, _offset(osim, "back"))
    lumbar_joints(trunk, _axes(osim, "back", ("lumbar_extension", "lumbar_bending", "lumbar_rotation")))
    set_inertial(trunk, *_inertial(osim, "torso"))
    for side in SIDES:
        segs = {
            "humerus": _inertial(osim, f"humerus_{side}") + (None,),
            "ulna": _inertial(osim, f"ulna_{side}") + (None,),
            "radius": _inertial(osim, f"radius_{side}") + (_offset(osim, f"radioulnar_{side}"),),
            "hand": _inertial(osim, f"hand_{side}") + (_offset(osim, f"radius_hand_{side}"),),
        }
        axes = _axes(osim, f"acromial_{side}", (f"arm_flex_{side}", f"arm_add_{side}", f"arm_rot_{side}"))
        elbow = _axes(osim, f"elbow_{side}", (f"elbow_flex_{side}",))[0]
        add_arm(trunk, side, _offset(osim, f"acromial_{side}"), axes, segs,
                _offset(osim, f"elbow_{side}"), elbow)


def _pelvis_to_sacrum(base, p):
    d = mujoco.MjData(base)
    mujoco.mj_kinematics(base, d)
    pel = mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_BODY, "pelvis")
    sac = mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_BODY, "sacrum")
    Rp, Rs = d.xmat[pel].reshape(3, 3), d.xmat[sac].reshape(3, 3)
    return Rs.T @ (Rp @ p + d.xpos[pel] - d.xpos[sac])
