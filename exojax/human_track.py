"""HumanTrack: everything that depends only on the prescribed human motion, computed once.

Built frame by frame with MuJoCo C (``mj_inverse`` with constraints, contacts and passive forces
disabled): on CPU this is ~100x faster than MJX for the full MyoLeg (see benchmarks/). All
generalized quantities are projected onto the independent coordinates (free joint + hinge
coordinates, coupled knee DOFs folded in), so downstream JAX code never sees the coupled DOFs.
"""
from __future__ import annotations

import dataclasses

import jax
import mujoco
import numpy as np

from exojax.human_model import SIDES
from exojax.kinematics import projection, to_mujoco

ID_DISABLE = (mujoco.mjtDisableBit.mjDSBL_CONSTRAINT | mujoco.mjtDisableBit.mjDSBL_EQUALITY
              | mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_SPRING | mujoco.mjtDisableBit.mjDSBL_DAMPER
              | mujoco.mjtDisableBit.mjDSBL_LIMIT)


@jax.tree_util.register_dataclass
@dataclasses.dataclass
class HumanTrack:
    time: np.ndarray          # (T,)
    qpos: np.ndarray          # (T, nq)
    qvel: np.ndarray          # (T, nv)
    qacc: np.ndarray          # (T, nv)
    P: np.ndarray             # (T, n, nv) projection onto independent coordinates
    tau_free: np.ndarray      # (T, n) inverse-dynamics forces with no external load
    wrench: np.ndarray        # (T, 6) external wrench the motion needs: world F, moment about origin
    foot_pos: np.ndarray      # (T, 2, 3) calcn origins (r, l), world
    foot_jacp: np.ndarray     # (T, 2, 3, n) projected translational Jacobians at calcn origins
    foot_jacr: np.ndarray     # (T, 2, 3, n) projected rotational Jacobians
    foot_low: np.ndarray      # (T, 2) lowest contact-geom height (world z)
    foot_x: np.ndarray        # (T, 2) forward position of the foot's lowest point
    moment_arm: np.ndarray    # (T, n, M) muscle moment arms (tension positive), -dL/dq
    muscle_length: np.ndarray  # (T, M)
    muscle_velocity: np.ndarray  # (T, M)
    fmax: np.ndarray          # (T, M) active capacity F0*FL(l)*FV(v), rigid tendon
    fpassive: np.ndarray      # (T, M) passive force F0*FP(l)
    xpos: np.ndarray          # (T, nbody, 3)
    xmat: np.ndarray          # (T, nbody, 3, 3)
    com: np.ndarray           # (T, 3) whole-body centre of mass


def _lowest_point(m, d, geoms):
    """Lowest point (z) over capsules/spheres/ellipsoids of a foot, and its forward (x) position."""
    best, bx = np.inf, 0.0
    for g in geoms:
        R = d.geom_xmat[g].reshape(3, 3)
        c = d.geom_xpos[g]
        t, s = m.geom_type[g], m.geom_size[g]
        if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
            ends = [c + R[:, 2] * s[1], c - R[:, 2] * s[1]]
            z = min(e[2] for e in ends) - s[0]
            x = min(ends, key=lambda e: e[2])[0]
        elif t == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
            z = c[2] - np.sqrt(np.sum((R[2, :] * s[:3]) ** 2))
            x = c[0]
        else:
            z, x = c[2] - s[0], c[0]
        if z < best:
            best, bx = z, x
    return best, bx


def build_track(human, time, q, qd, qdd):
    """HumanTrack for coordinates (T, n) in motion_coordinates() order at the given times."""
    m = human.model
    d = mujoco.MjData(m)
    saved = m.opt.disableflags
    m.opt.disableflags = saved | ID_DISABLE
    qpos, qvel, qacc = to_mujoco(human, q, qd, qdd)
    P = projection(human, qpos)
    T, nv, nu, nb = len(time), m.nv, m.nu, m.nbody
    out = {k: np.zeros(s) for k, s in dict(
        qfrc=(T, nv), wrench=(T, 6), foot_pos=(T, 2, 3), jacp=(T, 2, 3, nv), jacr=(T, 2, 3, nv),
        foot_low=(T, 2), foot_x=(T, 2), moment=(T, nu, nv), length=(T, nu), vel=(T, nu),
        fmax=(T, nu), fp=(T, nu), xpos=(T, nb, 3), xmat=(T, nb, 3, 3), com=(T, 3)).items()}
    feet = [human.body(f"calcn_{s}") for s in SIDES]
    root = human.body("Full Body")
    moment = np.zeros((nu, nv))
    try:
        for t in range(T):
            d.qpos[:], d.qvel[:], d.qacc[:] = qpos[t], qvel[t], qacc[t]
            mujoco.mj_inverse(m, d)
            qf = d.qfrc_inverse
            out["qfrc"][t] = qf
            F = qf[:3].copy()
            tau_root = d.xmat[root].reshape(3, 3) @ qf[3:6]
            out["wrench"][t] = np.concatenate([F, tau_root + np.cross(d.xpos[root], F)])
            for k, (b, s) in enumerate(zip(feet, SIDES)):
                out["foot_pos"][t, k] = d.xpos[b]
                mujoco.mj_jacBody(m, d, out["jacp"][t, k], out["jacr"][t, k], b)
                out["foot_low"][t, k], out["foot_x"][t, k] = _lowest_point(m, d, human.foot_geoms[s])
            mujoco.mju_sparse2dense(moment, d.actuator_moment, d.moment_rownnz, d.moment_rowadr,
                                    d.moment_colind)
            out["moment"][t] = moment
            out["length"][t], out["vel"][t] = d.actuator_length, d.actuator_velocity
            d.act[:] = 0.0
            mujoco.mj_fwdActuation(m, d)
            bias = d.actuator_force.copy()
            d.act[:] = 1.0
            mujoco.mj_fwdActuation(m, d)
            out["fp"][t] = -bias
            out["fmax"][t] = -(d.actuator_force - bias)
            out["xpos"][t], out["xmat"][t] = d.xpos, d.xmat.reshape(nb, 3, 3)
            out["com"][t] = d.subtree_com[0]
    finally:
        m.opt.disableflags = saved
    proj = lambda J: np.einsum("tnv,tkiv->tkin", P, J)  # noqa: E731
    return HumanTrack(
        time=np.asarray(time, float), qpos=qpos, qvel=qvel, qacc=qacc, P=P,
        tau_free=np.einsum("tnv,tv->tn", P, out["qfrc"]), wrench=out["wrench"],
        foot_pos=out["foot_pos"], foot_jacp=proj(out["jacp"]), foot_jacr=proj(out["jacr"]),
        foot_low=out["foot_low"], foot_x=out["foot_x"],
        moment_arm=-np.einsum("tnv,tmv->tnm", P, out["moment"]),
        muscle_length=out["length"], muscle_velocity=out["vel"], fmax=out["fmax"],
        fpassive=out["fp"], xpos=out["xpos"], xmat=out["xmat"], com=out["com"])
