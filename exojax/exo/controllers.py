"""Actuator force controllers (paper Sections 2.3-2.4), each a bounded least-squares solve.

passive: F_A = 0.
MIC (Eq. 5): min ||M_A F_A - tau_SE||^2, |F_A| <= limit: the actuators drive the exo where the
straps pull it, which lowers the interaction forces.
MAC (Eq. 7): F'_S = least-norm solution of M_SH F'_S = tau_M (tau_M: the human hip and knee
torques muscles must supply, with the current strap forces), then
min ||M_SE F'_S + M_A F_A||^2, |F_A| <= limit. Because tau_M already contains the current strap
forces, the loop settles where the straps carry about half of what the muscles would otherwise
supply (the paper's MAC halves the passive knee and hip flexion/extension torques).

Two documented, physically argued departures from the literal Eq. 6-7 in the strap-force solve:

* Target rows: hip flexion, hip adduction and knee per side (6 rows), not hip axial rotation.
  The exo has no axial-rotation DOF, so it can hold no rotation torque: a rotation target only
  makes the least-norm F'_S ask for strap forces the exo cannot realise (the paper attributes
  its MAC rotation increase to that missing DOF). Rotation is left to the muscles.
* Least norm in the straps' compliance metric: F'_S minimises F^T K^-1 F (the straps' elastic
  energy, K the diagonal strap stiffness) instead of F^T F, i.e. F'_S = K M^T (M K M^T)^-1 tau_M.
  A strap force only exists as K times a relative displacement, and the straps are 100x softer
  along the segment and laterally than fore-aft: the plain least-norm solution weights a newton
  of lateral force (16 cm of slip at 250 N) like a newton of fore-aft force (1.6 mm), and the exo
  turns what it cannot realise into other forces. The weighted solution is the one the exo can
  produce with the least relative motion.

tau_M must be the torques of the human carrying the exo along its motion (the exo joints
accelerating with the human joints they follow) plus the measured strap forces; torques
evaluated with the actuators switched off (F_A = 0) include the exo accelerations that switching
them off would cause (thousands of rad/s^2 under MAC loads), whose inertial GRF corrupts the
stance-leg torques and destabilises the loop.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from exojax.linalg import spd_solve
from exojax.lsq import box_lsq

CONTROLLERS = ("passive", "mic", "mac")
MAC_RIDGE = 1e-9   # relative Tikhonov term of the least-norm strap-force solve
# MAC target rows within each side's (hip flexion, hip adduction, hip rotation, knee) block
MAC_ROWS = (0, 1, 3)
MAC_SEL = tuple(4 * s + i for s in range(2) for i in MAC_ROWS)   # the same in the 8 hip/knee rows
# segments of the four straps in the hybrid's order (femur_l, tibia_l, femur_r, tibia_r)
_STRAP_SEGMENTS = ("femur", "tibia", "femur", "tibia")


def strap_stiffness(design):
    """(12,) diagonal strap stiffness, strap-force order (4 straps x fore-aft/along/lateral)."""
    return jnp.concatenate([jnp.asarray(design["strap"][s]["k"], float) for s in _STRAP_SEGMENTS])


def mac_strap_forces(design, tau_M, M_SH):
    """F'_S (12,): least-K^-1-norm strap forces with M_SH F'_S = tau_M on the MAC rows.
    tau_M (8,), M_SH (8, 12) in the static.hip_knee_rows order (hip flexion, adduction,
    rotation, knee per side)."""
    sel = jnp.array(MAC_SEL)
    M, t = M_SH[sel], tau_M[sel]
    k = strap_stiffness(design)
    G = (M * k) @ M.T
    n = G.shape[0]
    return k * (M.T @ spd_solve(G + MAC_RIDGE * jnp.trace(G) / n * jnp.eye(n), t))


def actuator_forces(controller, design, static, M_A, M_SE, strap_force, human_torques, human_arms):
    """F_A (6,). strap_force (4, 3): current strap forces on the exo; human_torques() -> (n,)
    human torques (see the module docstring for what MAC needs them to be); human_arms() ->
    M_SH (8, 12). Callables are evaluated lazily. controller: a name, or a traced index into
    CONTROLLERS (one compiled program for all three, lax.switch)."""
    if not isinstance(controller, str):
        return jax.lax.switch(controller, [
            lambda c=c: actuator_forces(c, design, static, M_A, M_SE, strap_force, human_torques, human_arms)
            for c in CONTROLLERS])
    lim = design["actuator_limit"]
    if controller == "passive":
        return jnp.zeros(6)
    if controller == "mic":
        return box_lsq(M_A, M_SE @ strap_force.reshape(-1), -lim, lim)
    if controller == "mac":
        tau_M = human_torques()[jnp.array(static.hip_knee_rows)]
        FS_des = mac_strap_forces(design, tau_M, human_arms())
        return box_lsq(M_A, -M_SE @ FS_des, -lim, lim)
    raise ValueError(f"unknown controller '{controller}'")
