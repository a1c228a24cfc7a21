"""Hybrid ID/FD of human + exoskeleton: one ``lax.scan`` over time, pure in (design, inputs).

Human joints follow the HumanTrack (inverse dynamics); the six exo joints are integrated
(semi-implicit Euler) from actuator, strap, gravity and inertial forces, with the exo's root
moving with the human pelvis (the load support is tied to it). Each step: strap forces, the
controller's actuator forces, exo accelerations, the load-support wrench, GRF predicted for
human + exo, and the human joint torques.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from exojax._mjx import mjx
from exojax.exo.controllers import actuator_forces
from exojax.exo.model import (
    PART_INDEX,
    SIDE_SIGN,
    actuator_points,
    exo_arrays,
    human_fit,
    mirror,
)
from exojax.exo.straps import displacement, strap_force
from exojax.human.grf import predict_grf
from exojax.human.kinematics import to_mujoco
from exojax.human.loads import foot_points
from exojax.human.motion import motion_coordinates
from exojax.human.spec import SIDES
from exojax.human.track import LOAD_BODIES
from exojax.linalg import spd_solve
from exojax.stored import serializable

ROOT = LOAD_BODIES.index("Full Body")
# straps in the paper's order, with the exo part (body index in the exo model) they hold
STRAPS = ("femur_l", "tibia_l", "femur_r", "tibia_r")
STRAP_EXO_BODY = {name: PART_INDEX[side][seg] for name in STRAPS for seg, side in [name.split("_")]}


@serializable
class Inputs(NamedTuple):
    """Per-frame human quantities the step needs (leading axis: time)."""
    root_qpos: jnp.ndarray     # (T, 7)
    root_qvel: jnp.ndarray     # (T, 6)
    root_qacc: jnp.ndarray     # (T, 6)
    wrench: jnp.ndarray        # (T, 6) external wrench the human motion needs
    tau_free: jnp.ndarray      # (T, n)
    body_pos: jnp.ndarray      # (T, K, 3)
    body_vel: jnp.ndarray      # (T, K, 6)
    body_jacp: jnp.ndarray     # (T, K, 3, n)
    body_jacr: jnp.ndarray     # (T, K, 3, n)
    seg_R: jnp.ndarray         # (T, 4, 3, 3) strap segment orientations, STRAPS order
    contact: jnp.ndarray       # (T, 2)
    foot_xy: jnp.ndarray       # (T, 2, 2)
    exo_q: jnp.ndarray         # (T, 6) human angles mapped onto the exo joints (initial state)
    exo_qd: jnp.ndarray        # (T, 6)
    exo_qdd: jnp.ndarray       # (T, 6) the human joint accelerations the exo joints follow


class Pose(NamedTuple):
    """One frame of the human (and the exo joints following it) with Inputs' field names."""
    root_qpos: np.ndarray      # (7,)
    exo_q: np.ndarray          # (6,)
    body_pos: np.ndarray       # (K, 3)
    seg_R: np.ndarray          # (4, 3, 3)


class Static(NamedTuple):
    mx: object                 # mjx.Model of the exo (structure)
    fit: object                # HumanFit
    ground_z: float
    hip_knee_rows: tuple       # 8 independent-coordinate indices: hip (3) + knee, per side (r, l)
    seg_length: dict           # strap segment -> length used to place strap sites
    fitting: Pose              # where the straps are fitted (standing_pose)


@serializable
class StepOut(NamedTuple):
    tau: jnp.ndarray           # (n,) human generalized forces
    grf_force: jnp.ndarray     # (2, 3)
    grf_cop: jnp.ndarray       # (2, 3)
    grf_free: jnp.ndarray      # (2,)
    grf_moment: jnp.ndarray    # (2, 3)
    residual: jnp.ndarray      # (6,)
    strap: jnp.ndarray         # (4, 3) force on the exo part, segment frame, STRAPS order
    strap_on_human: jnp.ndarray  # (4, 3) world force on the human segment
    actuator: jnp.ndarray      # (6,) pull positive
    q: jnp.ndarray             # (6,)
    qvel: jnp.ndarray          # (6,)
    qacc: jnp.ndarray          # (6,)
    load_support: jnp.ndarray  # (6,) wrench the exo applies to the human root (F, M about origin)
    strap_displacement: jnp.ndarray  # (4, 3) human point from exo point, segment frame, from the fit (m)


def exo_joint_map(human):
    """(6,) independent-coordinate indices of the human joints the exo joints follow."""
    c = human.coords
    idx = []
    for s in SIDES:
        idx += [6 + c.index(f"hip_adduction_{s}"), 6 + c.index(f"hip_flexion_{s}"), 6 + c.index(f"knee_angle_{s}")]
    return np.array(idx)


def make_inputs(subject, start=0, stop=None):
    tr, h = subject.track, subject.human
    sl = slice(start, stop)
    ids = [h.body(n) for n in STRAPS]
    jm = exo_joint_map(h)
    qind = np.concatenate([np.zeros((len(tr.time), 6)), tr.qpos[:, h.coord_qpos]], 1)
    vind = np.concatenate([tr.qvel[:, :6], tr.qvel[:, h.coord_dof]], 1)
    aind = np.concatenate([tr.qacc[:, :6], tr.qacc[:, h.coord_dof]], 1)
    arr = lambda x: jnp.asarray(np.asarray(x)[sl])  # noqa: E731
    return Inputs(arr(tr.qpos[:, :7]), arr(tr.qvel[:, :6]), arr(tr.qacc[:, :6]), arr(tr.wrench),
                  arr(tr.tau_free), arr(tr.body_pos), arr(tr.body_vel), arr(tr.body_jacp),
                  arr(tr.body_jacr), arr(tr.xmat[:, ids]), arr(subject.contact),
                  arr(foot_points(tr)), arr(qind[:, jm]), arr(vind[:, jm]), arr(aind[:, jm]))


def make_static(subject, mx):
    h = subject.human
    c = h.coords
    rows = tuple(6 + c.index(f"{j}_{s}") for s in SIDES
                 for j in ("hip_flexion", "hip_adduction", "hip_rotation", "knee_angle"))
    fit = human_fit(h)
    seg = {f"femur_{s}": float(np.linalg.norm(fit.knee[s] - fit.hip[s])) for s in SIDES}
    seg.update({f"tibia_{s}": fit.tibia_length[s] for s in SIDES})
    return Static(mx, fit, float(subject.ground_z), rows, seg, standing_pose(h))


def standing_pose(human):
    """The human standing, every coordinate zero (the model's default pose, where an OpenSim
    model's bushings are assembled): where the straps are fitted, so their rest points depend
    neither on the motion nor on where its simulation starts."""
    q = np.zeros((1, len(motion_coordinates())))
    qpos = to_mujoco(human, q, q, q)[0][0]
    d = mujoco.MjData(human.model)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(human.model, d)
    qind = np.concatenate([np.zeros(6), qpos[human.coord_qpos]])
    return Pose(qpos[:7], qind[exo_joint_map(human)], d.xpos[[human.body(b) for b in LOAD_BODIES]],
                d.xmat[[human.body(n) for n in STRAPS]].reshape(-1, 3, 3))


def shank_external(grf_force, exo=None):
    """(T, 2, 3) external forces on each shank and foot (legs r, l): the GRF and, with an exo
    (StepOut frames), its tibia strap's force on the human."""
    if exo is None:
        return grf_force
    return grf_force + exo.strap_on_human[:, [STRAPS.index("tibia_r"), STRAPS.index("tibia_l")]]


def strap_sites(design, static):
    """Human-side strap points in segment frames, STRAPS order."""
    out = []
    for name in STRAPS:
        seg, side = name.split("_")
        p = jnp.asarray(design["strap_site"][seg]) * jnp.array([1.0, static.seg_length[name], 1.0])
        out.append(mirror(p, SIDE_SIGN[side]))
    return jnp.stack(out)


def _point_jac(jacp, jacr, origin, p):
    """Translational Jacobian (3, n) of a point p on a body from its origin Jacobians."""
    r = p - origin
    return jacp - jnp.cross(r[:, None], jacr, axis=0)


def _gen(jacp, jacr, origin, force, moment):
    """Generalized force (n,) of a wrench (world F, moment about world origin) on one body."""
    return jacp.T @ force + jacr.T @ (moment - jnp.cross(origin, force))


class _Exo(NamedTuple):
    M: jnp.ndarray
    bias: jnp.ndarray
    xpos: jnp.ndarray
    xmat: jnp.ndarray
    data: object


def exo_kinematics(mx, qpos, qvel):
    d = mjx.make_data(mx).replace(qpos=qpos, qvel=qvel)
    d = mjx.kinematics(mx, d)
    d = mjx.com_pos(mx, d)
    d = mjx.crb(mx, d)
    d = mjx.com_vel(mx, d)
    d = mjx.rne(mx, d)
    return _Exo(mjx.full_m(mx, d), d.qfrc_bias, d.xpos, d.xmat, d)


def _ancestor_dofs(mx, body):
    """Static mask of the DOFs that move ``body`` (its own and its ancestors')."""
    parent = np.asarray(mx.body_parentid)
    chain, b = set(), body
    while b > 0:
        chain.add(b)
        b = int(parent[b])
    return np.isin(np.asarray(mx.dof_bodyid), list(chain)).astype(float)


def _jac(mx, d, point, body):
    """(nv, 3) translational Jacobian of a point on ``body`` (static index), as mjx.jac."""
    offset = point - d.subtree_com[int(np.asarray(mx.body_rootid)[body])]
    jacp = d.cdof[:, 3:] + jnp.cross(d.cdof[:, :3], offset)
    return jacp * _ancestor_dofs(mx, body)[:, None]


def _actuator_arms(mx, ex, acts):
    """M_A (6, 6): exo-joint torque per newton of actuator pull."""
    cols = []
    for (i, pa, j, pb) in acts:
        a = ex.xpos[i] + ex.xmat[i] @ pa
        b = ex.xpos[j] + ex.xmat[j] @ pb
        Ja, Jb = _jac(mx, ex.data, a, i), _jac(mx, ex.data, b, j)
        u = (b - a) / jnp.linalg.norm(b - a)
        cols.append((Ja - Jb) @ u)
    return jnp.stack(cols, axis=1)[6:]


def fitted_sites(design, static, pose=None, mx=None, sites=None):
    """Exo-side strap points in their exo bodies' frames: on the human strap points at the pose
    where the straps are fitted (default static.fitting; zero strap force there). pose: any
    frame with Pose's fields (an Inputs frame too). mx, sites: the design's exo model and strap
    sites when the caller has them already."""
    pose = static.fitting if pose is None else pose
    mx = exo_arrays(static.mx, design, static.fit) if mx is None else mx
    ex = exo_kinematics(mx, jnp.concatenate([jnp.asarray(pose.root_qpos), jnp.asarray(pose.exo_q)]), jnp.zeros(12))
    sites = strap_sites(design, static) if sites is None else sites
    local = []
    for k, name in enumerate(STRAPS):
        p_h = pose.body_pos[LOAD_BODIES.index(name)] + pose.seg_R[k] @ sites[k]
        b = STRAP_EXO_BODY[name]
        local.append(ex.xmat[b].T @ (p_h - ex.xpos[b]))
    return jnp.stack(local)


def strap_terms(design, x, ex, mx, sites, exo_sites):
    """Strap forces (on exo, segment frame), their world forces, points, Jacobians and displacements."""
    f, Fw, ph, Je, d = [], [], [], [], []
    for k, name in enumerate(STRAPS):
        seg = name.split("_")[0]
        kb = LOAD_BODIES.index(name)
        R = x.seg_R[k]
        p_h = x.body_pos[kb] + R @ sites[k]
        w, v0 = x.body_vel[kb, :3], x.body_vel[kb, 3:]
        v_h = v0 + jnp.cross(w, p_h - x.body_pos[kb])
        b = STRAP_EXO_BODY[name]
        p_e = ex.xpos[b] + ex.xmat[b] @ exo_sites[k]
        J = _jac(mx, ex.data, p_e, b)
        v_e = J.T @ ex.data.qvel
        rel, rate = displacement(R, p_h, p_e, w, v_h, v_e)
        st = design["strap"][seg]
        fk = strap_force(jnp.asarray(st["k"]), jnp.asarray(st["c"]), rel, rate, 0.0)
        f.append(fk)
        Fw.append(R @ fk)
        ph.append(p_h)
        Je.append(J)
        d.append(rel)
    return jnp.stack(f), jnp.stack(Fw), jnp.stack(ph), jnp.stack(Je), jnp.stack(d)


def _human_side(static, x, Fw, ph, ls_F, ls_M):
    """GRF and human torques given the exo's loads on the human (straps, load support)."""
    F_on_h = -Fw
    ext_F = F_on_h.sum(0) + ls_F
    ext_M = jnp.cross(ph, F_on_h).sum(0) + ls_M
    required = x.wrench - jnp.concatenate([ext_F, ext_M])
    grf = predict_grf(required[None], x.contact[None], x.foot_xy[None], static.ground_z)
    tau = x.tau_free
    for s in range(2):
        tau = tau - _gen(x.body_jacp[s], x.body_jacr[s], x.body_pos[s], grf.force[0, s], grf.moment[0, s])
    for k, name in enumerate(STRAPS):
        kb = LOAD_BODIES.index(name)
        tau = tau - _gen(x.body_jacp[kb], x.body_jacr[kb], x.body_pos[kb], F_on_h[k],
                         jnp.cross(ph[k], F_on_h[k]))
    tau = tau - _gen(x.body_jacp[ROOT], x.body_jacr[ROOT], x.body_pos[ROOT], ls_F, ls_M)
    return grf, tau


def hybrid_step(design, static, controller, mx, acts, sites, exo_sites, state, x, FA=None,
                FA_prev=None, lag=1.0):
    """One hybrid step at the state's time; FA overrides the controller (for cross-checks).

    With FA_prev, the actuators follow the controller's command through a first-order lag:
    F_A = FA_prev + lag (command - FA_prev), lag = dt / (time constant + dt).
    """
    q_e, v_e = state
    ex = exo_kinematics(mx, jnp.concatenate([x.root_qpos, q_e]), jnp.concatenate([x.root_qvel, v_e]))
    f, Fw, ph, Je, rel = strap_terms(design, x, ex, mx, sites, exo_sites)
    tau_S = jnp.einsum("kvi,ki->v", Je, Fw)                      # (12,) strap forces on the exo
    M_A = _actuator_arms(mx, ex, acts)
    M_SE = jnp.concatenate([Je[k][6:] @ x.seg_R[k] for k in range(4)], axis=1)   # (6, 12)
    a_b = x.root_qacc
    M, bias = ex.M, ex.bias

    def dynamics(F_A, a_e=None):
        """Exo accelerations (from F_A, or a_e given), GRF, human torques, load-support wrench."""
        if a_e is None:
            tau_e = M_A @ F_A + tau_S[6:]
            a_e = spd_solve(M[6:, 6:], tau_e - bias[6:] - M[6:, :6] @ a_b)
        tau_b = M[:6, :6] @ a_b + M[:6, 6:] @ a_e + bias[:6] - tau_S[:6]
        R_root = ex.xmat[1]
        F = tau_b[:3]
        Mo = R_root @ tau_b[3:] + jnp.cross(ex.xpos[1], F)
        grf, tau = _human_side(static, x, Fw, ph, -F, -Mo)
        return a_e, grf, tau, jnp.concatenate([-F, -Mo])

    if FA is None:
        # human torques for the controller: the exo carried along the human's joint motion, with
        # the current strap forces (not F_A = 0, whose exo accelerations are fictitious)
        FA = actuator_forces(controller, design, static, M_A, M_SE, f,
                             lambda: dynamics(None, x.exo_qdd)[2], lambda: _human_arms(static, x, ph))
        if FA_prev is not None:
            FA = FA_prev + lag * (FA - FA_prev)
    a_e, grf, tau, ls = dynamics(FA)
    out = StepOut(tau, grf.force[0], grf.cop[0], grf.free_moment[0], grf.moment[0], grf.residual[0],
                  f, -Fw, FA, q_e, v_e, a_e, ls, rel)
    return out, a_e


def _human_arms(static, x, ph):
    """M_SH (8, 12): human hip/knee torques per unit strap force (force on exo, segment frame)."""
    rows = jnp.array(static.hip_knee_rows)
    blocks = []
    for k, name in enumerate(STRAPS):
        kb = LOAD_BODIES.index(name)
        J = _point_jac(x.body_jacp[kb], x.body_jacr[kb], x.body_pos[kb], ph[k])   # (3, n)
        blocks.append(-(J[:, rows]).T @ x.seg_R[k])
    return jnp.concatenate(blocks, axis=1)


def human_strap_arms(static, x, sites):
    """M_SH (8, 12) at one frame with the human-side strap points ``sites`` (strap_sites)."""
    ph = jnp.stack([x.body_pos[LOAD_BODIES.index(n)] + x.seg_R[k] @ sites[k] for k, n in enumerate(STRAPS)])
    return _human_arms(static, x, ph)


def simulate(design, static, inputs, controller, dt):
    """lax.scan of the hybrid step over all frames of ``inputs``; returns StepOut per frame."""
    mx = exo_arrays(static.mx, design, static.fit)
    acts = actuator_points(design, static.fit)
    sites = strap_sites(design, static)
    exo_sites = fitted_sites(design, static, None, mx, sites)
    state = (inputs.exo_q[0], inputs.exo_qd[0])      # the exo joints at the human's to start
    lag = dt / (design["actuator_time_constant"] + dt)

    def step(carry, x):
        state, FA_prev = carry
        out, a_e = hybrid_step(design, static, controller, mx, acts, sites, exo_sites, state, x,
                               FA_prev=FA_prev, lag=lag)
        q_e, v_e = state
        v_new = v_e + dt * a_e
        return ((q_e + dt * v_new, v_new), out.actuator), out

    # reverse mode saves only the step's matrix products and recomputes the rest: writing every
    # small intermediate to the scan's residual stacks cost more than recomputing it (the
    # gradient of a cycle ~25 % faster; the forward compiles to the same kernels)
    step = jax.checkpoint(step, policy=jax.checkpoint_policies.dots_with_no_batch_dims_saveable)
    _, outs = jax.lax.scan(step, (state, jnp.zeros(6)), inputs)
    return outs
