"""Actuator force controllers (paper Sections 2.3-2.4), each a bounded least-squares solve.

passive: F_A = 0.
MIC (Eq. 5): min ||M_A F_A - tau_SE||^2, |F_A| <= limit: the actuators drive the exo where the
straps pull it, which lowers the interaction forces.
MAC (Eq. 7): F'_S = least-norm solution of M_SH F'_S = tau_M (tau_M: the human hip and knee
torques muscles must supply, with the current strap forces), then min ||M_SE F'_S + M_A F_A||^2.
"""
from __future__ import annotations

import jax.numpy as jnp

from exojax.lsq import box_lsq

CONTROLLERS = ("passive", "mic", "mac")
MAC_RIDGE = 1e-9   # relative Tikhonov term of the least-norm strap-force solve


def actuator_forces(controller, design, static, M_A, M_SE, strap_force, human_torques, human_arms):
    """F_A (6,). strap_force (4, 3): current strap forces on the exo; human_torques() -> (n,)
    human torques with F_A = 0; human_arms() -> M_SH (8, 12). Callables are evaluated lazily."""
    lim = design["actuator_limit"]
    if controller == "passive":
        return jnp.zeros(6)
    if controller == "mic":
        return box_lsq(M_A, M_SE @ strap_force.reshape(-1), -lim, lim)
    if controller == "mac":
        tau_M = human_torques()[jnp.array(static.hip_knee_rows)]
        M_SH = human_arms()
        G = M_SH @ M_SH.T
        FS_des = M_SH.T @ jnp.linalg.solve(G + MAC_RIDGE * jnp.trace(G) / 8 * jnp.eye(8), tau_M)
        return box_lsq(M_A, -M_SE @ FS_des, -lim, lim)
    raise ValueError(f"unknown controller '{controller}'")
