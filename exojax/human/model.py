"""The human: MyoLeg (myo-sim, 80 muscles) with an articulated trunk and arms, scaled to a subject.

MyoLeg's torso scaffold is rigid on the pelvis. We add a 3-DOF lumbar joint (OpenSim ``back``:
extension z, bending x, rotation y) on ``lumbar5`` and two arms (3-DOF shoulder, elbow; forearm
and hand welded), then scale masses to the subject and, when an OpenSim model is given, segment
lengths and inertial properties from it. Local body frames are OpenSim's (x forward, y up, z right).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import mujoco
import numpy as np

from exojax.errors import InputError
from exojax.human.scaling import apply_osim
from exojax.human.spec import (
    DE_LEVA,
    GENERIC_ELBOW_AXIS,
    GENERIC_SHOULDER,
    SIDES,
    SIGN_FLIP,
    add_arm,
    compile_spec,
    de_leva,
    independent_coordinates,
    lumbar_joints,
    mirror_axis,
    myolegs_spec,
)


@dataclass(frozen=True)
class Coupling:
    """A dependent DOF set by a polynomial of an independent one (MyoLeg's coupled knee)."""
    qpos: int
    dof: int
    master: int          # index into HumanModel.coords
    coef: np.ndarray     # q_dep = sum_k coef[k] * (q_master - ref)^k
    ref: float


@dataclass(frozen=True)
class HumanModel:
    model: mujoco.MjModel
    mass: float
    coords: tuple                 # hinge coordinate names (OpenSim), see independent_coordinates()
    coord_qpos: np.ndarray
    coord_dof: np.ndarray
    coord_sign: np.ndarray        # +1, or -1 where MyoLeg's sign differs from OpenSim's
    couplings: tuple
    muscles: tuple
    pelvis_in_root: np.ndarray    # rotation of the pelvis frame in the free body's frame (3x3)
    foot_geoms: dict = field(default_factory=dict)   # side -> geom ids touching the ground
    source: str = "MyoLeg"
    build_args: tuple = (None, None)   # (mass, osim) to rebuild the spec

    @property
    def nv(self):
        return self.model.nv

    @property
    def n_ind(self):
        return 6 + len(self.coords)

    def body(self, name):
        i = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
        if i < 0:
            raise KeyError(name)
        return i


def _generic_upper_body(spec, mass_total):
    """Arms from de Leva fractions; their mass is taken out of MyoLeg's torso."""
    arms_mass = 0.0
    segs = {}
    for part in ("humerus", "ulna", "hand"):
        segs[part] = de_leva(mass_total, part)
        arms_mass += segs[part][0]
    L_hum, L_fa = DE_LEVA["humerus"][1], DE_LEVA["ulna"][1]
    segs = {"humerus": segs["humerus"] + (None,), "ulna": segs["ulna"] + (None,),
            "hand": segs["hand"] + (np.array([0.0, -L_fa, 0.0]),)}
    torso = spec.body("torso")
    keep = (torso.mass - 2 * arms_mass) / torso.mass
    torso.mass = torso.mass * keep
    torso.inertia = torso.inertia * keep
    trunk = spec.body("lumbar5")
    for side in SIDES:
        sh = GENERIC_SHOULDER * (1 if side == "r" else np.array([1, 1, -1]))
        ex, ey, ez = np.eye(3)
        axes = (ez, ex, ey) if side == "r" else (ez, -ex, -ey)
        ax = GENERIC_ELBOW_AXIS if side == "r" else mirror_axis(GENERIC_ELBOW_AXIS)
        add_arm(trunk, side, sh, axes, segs, np.array([0.0, -L_hum, 0.0]), ax)


def build_human(mass=None, osim=None, source="MyoLeg"):
    """Build the subject's HumanModel.

    mass: subject mass in kg (required unless ``osim`` gives it). osim: an ``exojax.io.osim``
    OsimModel whose segment lengths and inertial properties are transferred.
    """
    if mass is not None and not (np.isfinite(mass) and mass > 0):
        raise InputError("--mass", f"subject mass must be positive, got {mass}")
    if mass is None and osim is None:
        raise InputError("--mass", "subject mass is required (give --mass KG or --model SUBJECT.osim)")
    spec, base_model, target = _build_spec(mass, osim)
    model = compile_spec(spec)
    model.dof_armature[:] = 0.0   # prescribed-motion dynamics: no solver padding, no joint damping
    model.dof_damping[:] = 0.0
    ratio = target / float(model.body_mass.sum())   # exact subject mass, segment proportions kept
    model.body_mass[:] *= ratio
    model.body_inertia[:] *= ratio
    mujoco.mj_setConst(model, mujoco.MjData(model))
    if osim is not None:
        _rescale_lengthranges(base_model, model)
    return _describe(model, target, source, (mass, osim))


def human_spec(human):
    """The uncompiled MjSpec of a HumanModel (its compiled masses are normalised afterwards)."""
    spec, _, target = _build_spec(*human.build_args)
    return spec, target


def _build_spec(mass, osim):
    spec = myolegs_spec()
    base_model = compile_spec(spec)
    trunk = spec.body("lumbar5")
    if osim is None:
        ex, ey, ez = np.eye(3)
        lumbar_joints(trunk, (ez, ex, ey))
        _generic_upper_body(spec, float(base_model.body_mass.sum()))
        target = float(mass)
    else:
        apply_osim(spec, base_model, osim)
        target = float(mass) if mass is not None else float(osim.total_mass)
    return spec, base_model, target


def _muscle_lengths(model):
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    return d.actuator_length.copy()


def _rescale_lengthranges(base, model):
    """Scale each muscle's length range by its path-length change (OpenSim scale tool practice)."""
    ratio = _muscle_lengths(model) / _muscle_lengths(base)
    model.actuator_lengthrange[:] = base.actuator_lengthrange * ratio[:, None]


def _describe(model, mass, source, build_args):
    coords = independent_coordinates()
    qpos, dof, sign = [], [], []
    for c in coords:
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, c)
        if j < 0:
            raise RuntimeError(f"model lacks joint {c}")
        qpos.append(model.jnt_qposadr[j])
        dof.append(model.jnt_dofadr[j])
        sign.append(-1.0 if c in SIGN_FLIP else 1.0)
    couplings = []
    for e in range(model.neq):
        if model.eq_type[e] != mujoco.mjtEq.mjEQ_JOINT:
            continue
        j1, j2 = model.eq_obj1id[e], model.eq_obj2id[e]
        master = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j2)
        couplings.append(Coupling(int(model.jnt_qposadr[j1]), int(model.jnt_dofadr[j1]),
                                  coords.index(master), model.eq_data[e, :5].copy(),
                                  float(model.qpos0[model.jnt_qposadr[j2]])))
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "Full Body")
    pel = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "pelvis")
    R_root = d.xmat[root].reshape(3, 3)
    R_pel = d.xmat[pel].reshape(3, 3)
    muscles = tuple(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(model.nu))
    feet = {}
    for s in SIDES:
        ids = []
        for bname in (f"calcn_{s}", f"toes_{s}"):
            b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, bname)
            ids += [g for g in range(model.ngeom) if model.geom_bodyid[g] == b and model.geom_contype[g]]
        feet[s] = np.array(ids)
    return HumanModel(model=model, mass=float(mass), coords=coords, coord_qpos=np.array(qpos),
                      coord_dof=np.array(dof), coord_sign=np.array(sign), couplings=tuple(couplings),
                      muscles=muscles, pelvis_in_root=R_root.T @ R_pel, foot_geoms=feet, source=source,
                      build_args=build_args)


def load_human(mass=None, model_path=None):
    """CLI entry: build from --mass and/or --model SUBJECT.osim."""
    osim = None
    src = "MyoLeg scaled by mass"
    if model_path is not None:
        from exojax.io.osim import read_osim
        osim = read_osim(model_path)
        src = f"MyoLeg scaled to {os.path.basename(str(model_path))}"
    return build_human(mass=mass, osim=osim, source=src)
