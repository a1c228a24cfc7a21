"""Net joint torques of the independent human coordinates under external loads.

tau = tau_free - sum_k J_k^T [F_k; M_k - x_k x F_k]: the HumanTrack's load-free inverse dynamics
minus the generalized forces of external wrenches (force F_k, moment M_k about the world origin)
applied to bodies whose origin x_k and projected Jacobians J_k the track holds.
"""
from __future__ import annotations

import jax.numpy as jnp


def generalized_force(jacp, jacr, origin, force, moment):
    """(T, K, 3, n) Jacobians at body origins (T, K, 3); F, M about world origin -> (T, n)."""
    m_body = moment - jnp.cross(origin, force)
    return (jnp.einsum("tkin,tki->tn", jacp, force) + jnp.einsum("tkin,tki->tn", jacr, m_body))


def joint_torques(track, grf_force, grf_moment, extra=None):
    """(T, n) generalized forces the human must supply; extra: more (T, n) external terms."""
    tau = jnp.asarray(track.tau_free) - generalized_force(
        jnp.asarray(track.foot_jacp), jnp.asarray(track.foot_jacr), jnp.asarray(track.foot_pos),
        grf_force, grf_moment)
    return tau if extra is None else tau - extra
