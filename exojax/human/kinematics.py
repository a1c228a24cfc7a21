"""OpenSim coordinates -> MyoLeg generalized positions, velocities and accelerations.

The pelvis uses OpenSim's body-fixed Z-X-Y rotation (tilt, list, rotation) in a y-up ground;
MuJoCo's world is z-up (world = R_WG @ ground). Velocities and accelerations of the free joint
are mapped analytically (angular velocity from Euler rates), so they are consistent on the
rotation manifold. MyoLeg's coupled knee DOFs follow the model's own equality polynomials.
"""
from __future__ import annotations

import mujoco
import numpy as np

# ground (x fwd, y up, z right) -> world (x fwd, y left, z up)
R_WG = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])


def _rot(axis, a):
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    k = 3 - i - j
    R[..., k, k] = 1
    R[..., i, i] = c
    R[..., j, j] = c
    R[..., i, j] = -s
    R[..., j, i] = s
    return R


def pelvis_rotation(a, b, c):
    """OpenSim pelvis orientation in ground: Rz(tilt) Rx(list) Ry(rotation)."""
    return _rot("z", a) @ _rot("x", b) @ _rot("y", c)


def pelvis_angular(ang, rate, acc):
    """Angular velocity and acceleration (ground frame) of the Z-X-Y pelvis rotation."""
    a, b = ang[:, 0], ang[:, 1]
    ez = np.broadcast_to(np.array([0.0, 0, 1]), ang.shape)
    u1 = (_rot("z", a) @ np.array([1.0, 0, 0]))
    u2 = (_rot("z", a) @ _rot("x", b) @ np.array([0.0, 1, 0]))
    da, db, dc = rate[:, :1], rate[:, 1:2], rate[:, 2:3]
    w = da * ez + db * u1 + dc * u2
    du1 = np.cross(da * ez, u1)
    du2 = np.cross(da * ez + db * u1, u2)
    alpha = acc[:, :1] * ez + acc[:, 1:2] * u1 + db * du1 + acc[:, 2:3] * u2 + dc * du2
    return w, alpha


def _mat2quat(R):
    out = np.zeros((R.shape[0], 4))
    for i in range(R.shape[0]):
        mujoco.mju_mat2Quat(out[i], R[i].reshape(9))
    return out


def to_mujoco(human, q, qd, qdd):
    """(T, n) OpenSim-ordered coordinates (motion_coordinates()) -> qpos, qvel, qacc."""
    m = human.model
    T = q.shape[0]
    qpos = np.tile(m.qpos0, (T, 1))
    qvel = np.zeros((T, m.nv))
    qacc = np.zeros((T, m.nv))
    ang, pos = q[:, :3], q[:, 3:6]
    R_gp = pelvis_rotation(ang[:, 0], ang[:, 1], ang[:, 2])
    R_root = R_WG @ R_gp @ human.pelvis_in_root.T
    qpos[:, :3] = pos @ R_WG.T
    qpos[:, 3:7] = _mat2quat(R_root)
    w, alpha = pelvis_angular(ang, qd[:, :3], qdd[:, :3])
    qvel[:, :3] = qd[:, 3:6] @ R_WG.T
    qacc[:, :3] = qdd[:, 3:6] @ R_WG.T
    # free-joint angular DOFs are in the body's local frame: w_local = R^T w_world
    qvel[:, 3:6] = np.einsum("tji,tj->ti", R_root, w @ R_WG.T)
    qacc[:, 3:6] = np.einsum("tji,tj->ti", R_root, alpha @ R_WG.T)
    s = human.coord_sign
    qpos[:, human.coord_qpos] = q[:, 6:] * s
    qvel[:, human.coord_dof] = qd[:, 6:] * s
    qacc[:, human.coord_dof] = qdd[:, 6:] * s
    for c in human.couplings:
        x = qpos[:, human.coord_qpos[c.master]] - c.ref
        xd = qvel[:, human.coord_dof[c.master]]
        xdd = qacc[:, human.coord_dof[c.master]]
        p0, p1, p2 = poly_derivs(c.coef, x)
        qpos[:, c.qpos] = p0
        qvel[:, c.dof] = p1 * xd
        qacc[:, c.dof] = p2 * xd ** 2 + p1 * xdd
    return qpos, qvel, qacc


def poly_derivs(coef, x):
    """Value, first and second derivative of sum_k coef[k] x^k."""
    k = np.arange(len(coef))
    p0 = sum(coef[i] * x ** i for i in k)
    p1 = sum(i * coef[i] * x ** (i - 1) for i in k[1:])
    p2 = sum(i * (i - 1) * coef[i] * x ** (i - 2) for i in k[2:])
    return p0, p1, p2


def projection(human, qpos):
    """P (T, n_ind, nv): generalized forces on the independent coordinates are P @ qfrc.

    Independent coordinates are the 6 free-joint DOFs followed by human.coords (MyoLeg signs).
    Velocities satisfy qvel = P^T qd_ind, so power is preserved.
    """
    m = human.model
    T = qpos.shape[0]
    n = human.n_ind
    P = np.zeros((T, n, m.nv))
    P[:, np.arange(6), np.arange(6)] = 1.0
    P[:, 6 + np.arange(len(human.coords)), human.coord_dof] = 1.0
    for c in human.couplings:
        x = qpos[:, human.coord_qpos[c.master]] - c.ref
        P[:, 6 + c.master, c.dof] += poly_derivs(c.coef, x)[1]
    return P
