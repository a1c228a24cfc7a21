"""HumanTrack: everything that depends only on the prescribed human motion, computed once.

Built frame by frame with MuJoCo C (``mj_inverse`` with constraints, contacts and passive forces
disabled): on CPU this is ~100x faster than MJX for the full MyoLeg (see benchmarks/). All
generalized quantities are projected onto the independent coordinates (free joint + hinge
coordinates, coupled knee DOFs folded in), so downstream JAX code never sees the coupled DOFs.
"""
from __future__ import annotations

import contextlib
import dataclasses

import jax
import mujoco
import numpy as np

from exojax.human.kinematics import projection, to_mujoco
from exojax.human.spec import SIDES
from exojax.stored import fingerprint, stored_arrays

ID_DISABLE = (mujoco.mjtDisableBit.mjDSBL_CONSTRAINT | mujoco.mjtDisableBit.mjDSBL_EQUALITY
              | mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_SPRING | mujoco.mjtDisableBit.mjDSBL_DAMPER
              | mujoco.mjtDisableBit.mjDSBL_LIMIT | mujoco.mjtDisableBit.mjDSBL_SENSOR)


# bodies that take external loads: feet (GRF), root (load support), thighs and shanks (straps)
LOAD_BODIES = ("calcn_r", "calcn_l", "Full Body", "femur_r", "femur_l", "tibia_r", "tibia_l")
FEET = slice(0, 2)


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
    body_pos: np.ndarray      # (T, K, 3) origins of LOAD_BODIES, world
    body_vel: np.ndarray      # (T, K, 6) their angular and linear (origin) velocities, world
    body_jacp: np.ndarray     # (T, K, 3, n) projected translational Jacobians at the origins
    body_jacr: np.ndarray     # (T, K, 3, n) projected rotational Jacobians
    foot_low: np.ndarray      # (T, 2) lowest contact-geom height (world z)
    foot_x: np.ndarray        # (T, 2) forward position of the foot's lowest point
    moment_arm: np.ndarray    # (T, n, M) muscle moment arms (tension positive), -dL/dq
    muscle_length: np.ndarray  # (T, M)
    muscle_velocity: np.ndarray  # (T, M)
    fmax: np.ndarray          # (T, M) active capacity F0*FL(l)*FV(v), rigid tendon
    fmax_isometric: np.ndarray  # (T, M) F0*FL(l), the capacity without the force-velocity effect
    fpassive: np.ndarray      # (T, M) passive force F0*FP(l)
    xpos: np.ndarray          # (T, nbody, 3)
    xmat: np.ndarray          # (T, nbody, 3, 3)
    com: np.ndarray           # (T, 3) whole-body centre of mass
    shank_inertial: np.ndarray  # (T, 2, 3) sum m (a - g) over each shank+foot subtree (r, l)
    shank_muscle_dir: np.ndarray  # (T, 2, M, 3) force per newton of tension on each shank subtree

    @property
    def foot_pos(self):
        return self.body_pos[:, FEET]

    @property
    def foot_jacp(self):
        return self.body_jacp[:, FEET]

    @property
    def foot_jacr(self):
        return self.body_jacr[:, FEET]


def _lowest_point(m, d, geoms):
    """Lowest point (z) over capsules/spheres/ellipsoids of a foot, and its forward (x) position."""
    g = np.asarray(geoms)
    R = d.geom_xmat[g].reshape(-1, 3, 3)
    c, size, kind = d.geom_xpos[g], m.geom_size[g], m.geom_type[g]
    # capsule: the lower end of its axis (R[:, 2]) minus the radius
    ax = R[:, :, 2] * size[:, 1:2]
    down = np.where((ax[:, 2] > 0)[:, None], c - ax, c + ax)
    z_caps, x_caps = down[:, 2] - size[:, 0], down[:, 0]
    z_ell = c[:, 2] - np.sqrt(np.sum((R[:, 2, :] * size) ** 2, axis=1))
    z_sph = c[:, 2] - size[:, 0]
    capsule, ellipsoid = kind == mujoco.mjtGeom.mjGEOM_CAPSULE, kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID
    z = np.where(capsule, z_caps, np.where(ellipsoid, z_ell, z_sph))
    x = np.where(capsule, x_caps, c[:, 0])
    k = int(np.argmin(z))
    return float(z[k]), float(x[k])


def _external_wrench(d, root):
    """After mj_inverse: world force and moment about the origin that the motion needs."""
    F = d.qfrc_inverse[:3].copy()
    tau_root = d.xmat[root].reshape(3, 3) @ d.qfrc_inverse[3:6]
    return np.concatenate([F, tau_root + np.cross(d.xpos[root], F)])


@contextlib.contextmanager
def _inverse_dynamics(m):
    """MjData for prescribed-motion inverse dynamics: ID_DISABLE set on the model meanwhile."""
    saved = m.opt.disableflags
    m.opt.disableflags = saved | ID_DISABLE
    try:
        yield mujoco.MjData(m)
    finally:
        m.opt.disableflags = saved


def _inverse_frames(m, d, qpos, qvel, qacc):
    """mj_inverse frame by frame; yields each frame's index with d filled in."""
    for t in range(len(qpos)):
        d.qpos[:], d.qvel[:], d.qacc[:] = qpos[t], qvel[t], qacc[t]
        mujoco.mj_inverse(m, d)
        yield t


def support_signals(human, time, q, qd, qdd):
    """What contact detection needs, without the rest of the track: the vertical force the
    motion needs (T,) and each foot's lowest point (T, 2)."""
    m = human.model
    qpos, qvel, qacc = to_mujoco(human, q, qd, qdd)
    root = human.body("Full Body")
    fz, low = np.zeros(len(time)), np.zeros((len(time), 2))
    with _inverse_dynamics(m) as d:
        for t in _inverse_frames(m, d, qpos, qvel, qacc):
            fz[t] = _external_wrench(d, root)[2]
            for k, s in enumerate(SIDES):
                low[t, k] = _lowest_point(m, d, human.foot_geoms[s])[0]
    return fz, low


def build_track(human, time, q, qd, qdd, pull_from=0):
    """HumanTrack for coordinates (T, n) in motion_coordinates() order at the given times.
    pull_from: first frame of the muscles' pull on the shanks (knee joint reaction; zero before,
    e.g. in a lead-in that reports no knee load)."""
    m = human.model
    qpos, qvel, qacc = to_mujoco(human, q, qd, qdd)
    P = projection(human, qpos)
    T, nv, nu, nb, K = len(time), m.nv, m.nu, m.nbody, len(LOAD_BODIES)
    out = {k: np.zeros(s) for k, s in dict(
        qfrc=(T, nv), wrench=(T, 6), pos=(T, K, 3), vel=(T, K, 6), jacp=(T, K, 3, nv),
        jacr=(T, K, 3, nv), shank=(T, 2, 3), mdir=(T, 2, nu, 3),
        foot_low=(T, 2), foot_x=(T, 2), moment=(T, nu, nv), length=(T, nu), mvel=(T, nu),
        fmax=(T, nu), fiso=(T, nu), fp=(T, nu), xpos=(T, nb, 3), xmat=(T, nb, 3, 3), com=(T, 3)).items()}
    loads = [human.body(b) for b in LOAD_BODIES]
    shanks = [_subtree(m, human.body(f"tibia_{s}")) for s in SIDES]
    root = human.body("Full Body")
    moment = np.zeros((nu, nv))
    scratch = mujoco.MjData(m)
    with _inverse_dynamics(m) as d:
        for t in _inverse_frames(m, d, qpos, qvel, qacc):
            out["qfrc"][t] = d.qfrc_inverse
            out["wrench"][t] = _external_wrench(d, root)
            for k, b in enumerate(loads):
                out["pos"][t, k] = d.xpos[b]
                mujoco.mj_jacBody(m, d, out["jacp"][t, k], out["jacr"][t, k], b)
                out["vel"][t, k] = np.concatenate([out["jacr"][t, k] @ d.qvel, out["jacp"][t, k] @ d.qvel])
            for k, s in enumerate(SIDES):
                out["foot_low"][t, k], out["foot_x"][t, k] = _lowest_point(m, d, human.foot_geoms[s])
            mujoco.mj_rnePostConstraint(m, d)
            acc = np.zeros(6)
            for k, bodies in enumerate(shanks):
                for b in bodies:   # object acceleration includes -gravity: m (a - g)
                    mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_BODY, b, acc, 0)
                    out["shank"][t, k] += m.body_mass[b] * acc[3:]
            mujoco.mju_sparse2dense(moment, d.actuator_moment, d.moment_rownnz, d.moment_rowadr,
                                    d.moment_colind)
            out["moment"][t] = moment
            out["length"][t], out["mvel"][t] = d.actuator_length, d.actuator_velocity
            d.act[:] = 0.0
            mujoco.mj_fwdActuation(m, d)
            bias = d.actuator_force.copy()
            d.act[:] = 1.0
            mujoco.mj_fwdActuation(m, d)
            out["fp"][t] = -bias
            out["fmax"][t] = -(d.actuator_force - bias)
            d.actuator_velocity[:] = 0.0
            mujoco.mj_fwdActuation(m, d)
            out["fiso"][t] = -(d.actuator_force - bias)
            out["xpos"][t], out["xmat"][t] = d.xpos, d.xmat.reshape(nb, 3, 3)
            out["com"][t] = d.subtree_com[0]
            for k, s in enumerate(SIDES if t >= pull_from else ()):
                out["mdir"][t, k] = _subtree_pull(m, d, scratch, human.body(f"tibia_{s}"))
    proj = lambda J: np.einsum("tnv,tkiv->tkin", P, J)  # noqa: E731
    return HumanTrack(
        time=np.asarray(time, float), qpos=qpos, qvel=qvel, qacc=qacc, P=P,
        tau_free=np.einsum("tnv,tv->tn", P, out["qfrc"]), wrench=out["wrench"],
        body_pos=out["pos"], body_vel=out["vel"], body_jacp=proj(out["jacp"]),
        body_jacr=proj(out["jacr"]),
        foot_low=out["foot_low"], foot_x=out["foot_x"],
        moment_arm=-np.einsum("tnv,tmv->tnm", P, out["moment"]),
        muscle_length=out["length"], muscle_velocity=out["mvel"], fmax=out["fmax"], fmax_isometric=out["fiso"],
        fpassive=out["fp"], xpos=out["xpos"], xmat=out["xmat"], com=out["com"],
        shank_inertial=out["shank"], shank_muscle_dir=out["mdir"])


def cached_track(human, time, q, qd, qdd, pull_from=0):
    """build_track, kept on disk for the next process with the same model, motion and source."""
    mjb = np.zeros(mujoco.mj_sizeModel(human.model), np.uint8)
    mujoco.mj_saveModel(human.model, None, mjb)
    key = fingerprint(mjb, np.asarray(time, float), q, qd, qdd, pull_from)
    arrays = stored_arrays("track", key, lambda: dataclasses.asdict(build_track(human, time, q, qd, qdd, pull_from)))
    return HumanTrack(**arrays)


def _subtree(m, root):
    out = [root]
    for b in range(root + 1, m.nbody):
        if m.body_parentid[b] in out:
            out.append(b)
    return out


def _subtree_pull(m, d, scratch, body, h=1e-6):
    """(M, 3) force each muscle exerts per newton of tension on the subtree of ``body``:
    -dL/d(rigid translation of the subtree), by central differences of the path lengths."""
    R_parent = d.xmat[m.body_parentid[body]].reshape(3, 3)
    pos0 = m.body_pos[body].copy()
    tendon = m.actuator_trnid[:, 0]     # MyoLeg muscles act through tendons, gear 1
    grad = np.zeros((m.nu, 3))
    scratch.qpos[:] = d.qpos
    try:
        for i in range(3):
            lens = []
            for sgn in (1.0, -1.0):
                m.body_pos[body] = pos0 + sgn * h * R_parent[i]   # world direction i, in the parent frame
                mujoco.mj_kinematics(m, scratch)
                mujoco.mj_tendon(m, scratch)
                lens.append(scratch.ten_length[tendon] * m.actuator_gear[:, 0])
            grad[:, i] = (lens[0] - lens[1]) / (2 * h)
    finally:
        m.body_pos[body] = pos0
    return -grad
