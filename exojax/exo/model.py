"""The exoskeleton as an MJX model whose numbers come from the design pytree (differentiable).

Structure (fixed): a floating root that moves with the human's free joint (the load support is
tied rigidly to the pelvis), and per side exo-pelvis (hinge, fore-aft axis: ab/adduction),
exo-femur (hinge, lateral axis: flexion) and exo-tibia (hinge: knee flexion). ``exo_arrays``
turns a design into the model's body positions and inertial properties inside ``jit``.
"""
from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from exojax.human.spec import SIDES

# body indices in the exo model, in ``build_exo_spec`` order (0 world, 1 load support)
PART_INDEX = {s: {"pelvis": 2 + 3 * k, "femur": 3 + 3 * k, "tibia": 4 + 3 * k} for k, s in enumerate(SIDES)}
EXO_JOINTS = tuple(f"exo_{j}_{s}" for s in SIDES for j in ("pelvis", "hip", "knee"))
ACTUATORS = tuple(f"{j}_{s}" for s in SIDES for j in ("pelvis", "hip", "knee"))
SIDE_SIGN = {"r": 1.0, "l": -1.0}


@dataclass(frozen=True)
class HumanFit:
    """Human geometry the exo is fitted to, pelvis frame (OpenSim axes), reference pose."""
    pelvis_in_root: np.ndarray      # (3, 3)
    hip: dict                       # side -> (3,) hip centre
    knee: dict                      # side -> (3,) knee centre with hip and knee angles zero
    tibia_length: dict              # side -> knee-ankle distance


def human_fit(human):
    m = human.model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    pel = human.body("pelvis")
    Rp, xp = d.xmat[pel].reshape(3, 3), d.xpos[pel]
    local = lambda b: Rp.T @ (d.xpos[human.body(b)] - xp)  # noqa: E731
    hip = {s: local(f"femur_{s}") for s in SIDES}
    knee = {s: local(f"tibia_{s}") for s in SIDES}
    tib = {s: float(np.linalg.norm(local(f"talus_{s}") - knee[s])) for s in SIDES}
    return HumanFit(human.pelvis_in_root.copy(), hip, knee, tib)


def build_exo_spec(parent=None):
    """Exo structure; numbers are placeholders replaced by ``exo_arrays``.

    parent: an MjSpec body to weld the load support to (the coupled human + exo model);
    default a new spec whose root has a free joint.
    """
    spec = None
    if parent is None:
        spec = mujoco.MjSpec()
        spec.option.disableflags = int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
                                       | mujoco.mjtDisableBit.mjDSBL_CONTACT)
        parent = spec.worldbody
    root = parent.add_body(name="load_support", mass=1.0, inertia=[1, 1, 1])
    if spec is not None:
        root.add_freejoint(name="exo_root")
    root.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.05, 0.15, 0.1], contype=0, conaffinity=0,
                  mass=0, rgba=[0.3, 0.3, 0.35, 1])
    for s in SIDES:
        sg = SIDE_SIGN[s]
        pel = root.add_body(name=f"exo_pelvis_{s}", mass=1.0, inertia=[1, 1, 1])
        pel.add_joint(name=f"exo_pelvis_{s}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[sg, 0, 0])
        fem = pel.add_body(name=f"exo_femur_{s}", mass=1.0, inertia=[1, 1, 1])
        fem.add_joint(name=f"exo_hip_{s}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1])
        tib = fem.add_body(name=f"exo_tibia_{s}", mass=1.0, inertia=[1, 1, 1])
        tib.add_joint(name=f"exo_knee_{s}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, -1])
        for b, L in ((fem, 0.4), (tib, 0.4)):
            b.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, 0, -L, 0], size=[0.02, 0, 0],
                       contype=0, conaffinity=0, mass=0, rgba=[0.2, 0.5, 0.8, 1])
    return spec


def coupled_mjmodel(human, design):
    """One MjModel of human and exo (load support welded to the human's root), for cross-checks:
    human bodies and DOFs first, exo appended; exo numbers from ``exo_arrays``."""
    from exojax._mjx import mjx
    from exojax.human.model import human_spec
    from exojax.human.spec import compile_spec
    spec, _ = human_spec(human)
    build_exo_spec(spec.body("Full Body"))
    m = compile_spec(spec)
    nb = human.model.nbody
    for f in ("body_mass", "body_inertia", "body_ipos", "body_iquat"):
        getattr(m, f)[:nb] = getattr(human.model, f)
    m.opt.disableflags = human.model.opt.disableflags
    m.dof_armature[:], m.dof_damping[:] = 0.0, 0.0
    ex = exo_arrays(mjx.put_model(exo_mjmodel()), design, human_fit(human))
    for f in ("body_pos", "body_quat", "body_ipos", "body_iquat", "body_mass", "body_inertia"):
        getattr(m, f)[nb:] = np.asarray(getattr(ex, f))[1:]
    m.body_pos[nb], m.body_quat[nb] = 0.0, [1.0, 0, 0, 0]    # load support frame = human root frame
    mujoco.mj_setConst(m, mujoco.MjData(m))
    return m


def exo_mjmodel():
    return build_exo_spec().compile()


def mirror(v, sg):
    """Right-side point -> side with sign sg (+1 right, -1 left): z mirrored."""
    return v * jnp.array([1.0, 1.0, sg])


def exo_geometry(design, fit):
    """Joint points and inertial properties in the pelvis frame, per side (jnp, differentiable)."""
    g = design["geometry"]
    out = {}
    for s in SIDES:
        sg = SIDE_SIGN[s]
        hip, knee = jnp.asarray(fit.hip[s]), jnp.asarray(fit.knee[s])
        A = hip + mirror(jnp.asarray(g["pelvis_hinge"]), sg)
        H = hip + jnp.array([0.0, 0.0, sg]) * g["hip_lateral"]
        L_h = jnp.linalg.norm(knee - hip)
        K = knee + (knee - hip) / L_h * g["femur_length"] + jnp.array([0.0, 0.0, sg]) * g["knee_lateral"]
        L_f = jnp.linalg.norm(K - H)
        fc, tc = jnp.asarray(g["femur_com"]), jnp.asarray(g["tibia_com"])
        out[s] = {"A": A, "H": H, "K": K, "femur_length": L_f,
                  "pelvis_com": mirror(jnp.asarray(g["pelvis_com"]), sg),
                  "femur_com": mirror(fc * jnp.array([1.0, L_f, 1.0]), sg),
                  "tibia_com": mirror(tc * jnp.array([1.0, fit.tibia_length[s], 1.0]), sg)}
    return out


def exo_arrays(mx, design, fit):
    """mjx.Model with body positions, masses and inertias from the design."""
    geo = exo_geometry(design, fit)
    R = jnp.asarray(fit.pelvis_in_root)
    q_pel = np.zeros(4)
    mujoco.mju_mat2Quat(q_pel, fit.pelvis_in_root.reshape(9))
    body_pos, body_ipos = mx.body_pos, mx.body_ipos
    body_mass, body_inertia = mx.body_mass, mx.body_inertia
    body_quat, body_iquat = mx.body_quat, mx.body_iquat
    m, I = design["mass"], design["inertia"]
    body_ipos = body_ipos.at[1].set(R @ jnp.asarray(design["geometry"]["load_support_com"]))
    body_iquat = body_iquat.at[1].set(jnp.asarray(q_pel))
    body_mass = body_mass.at[1].set(m["load_support"])
    body_inertia = body_inertia.at[1].set(jnp.asarray(I["load_support"]))
    for s in SIDES:
        gp = geo[s]
        ip, if_, it = PART_INDEX[s].values()
        body_pos = body_pos.at[ip].set(R @ gp["A"]).at[if_].set(gp["H"] - gp["A"]).at[it].set(gp["K"] - gp["H"])
        body_quat = body_quat.at[ip].set(jnp.asarray(q_pel))
        body_ipos = body_ipos.at[ip].set(gp["pelvis_com"]).at[if_].set(gp["femur_com"]).at[it].set(gp["tibia_com"])
        for b, part in ((ip, "pelvis"), (if_, "femur"), (it, "tibia")):
            body_mass = body_mass.at[b].set(m[part])
            body_inertia = body_inertia.at[b].set(jnp.asarray(I[part]))
            body_iquat = body_iquat.at[b].set(jnp.array([1.0, 0, 0, 0]))
    return mx.replace(body_pos=body_pos, body_quat=body_quat, body_ipos=body_ipos,
                      body_iquat=body_iquat, body_mass=body_mass, body_inertia=body_inertia)


def actuator_points(design, fit):
    """Per actuator: (parent body index, parent-frame point, child body index, child-frame point)."""
    geo = exo_geometry(design, fit)
    R = jnp.asarray(fit.pelvis_in_root)
    sites = design["actuator_site"]
    out = []
    for s in SIDES:
        sg, gp = SIDE_SIGN[s], geo[s]
        ip, if_, it = PART_INDEX[s].values()
        mir = lambda v: mirror(jnp.asarray(v), sg)  # noqa: E731
        out.append((1, R @ (gp["A"] + mir(sites["pelvis"]["parent"])), ip, mir(sites["pelvis"]["child"])))
        out.append((ip, gp["H"] - gp["A"] + mir(sites["hip"]["parent"]), if_, mir(sites["hip"]["child"])))
        out.append((if_, gp["K"] - gp["H"] + mir(sites["knee"]["parent"]), it, mir(sites["knee"]["child"])))
    return out


jax.tree_util.register_static(HumanFit)
