"""The exo's start-up transient: decay rates of the strap modes and what is left after a lead-in.

The exo starts at rest on the human (strap forces zero) and settles onto its periodic motion
through the damped strap springs. Linearized about a frame, the exo joints obey
M q'' + C q' + K q = 0 with K = sum_k J_k^T R_k diag(k) R_k^T J_k (C likewise with the damping):
the slowest decay rate among its modes bounds how long the transient lasts.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from exojax.exo.hybrid import STRAPS, exo_arrays, exo_kinematics, initial_state, strap_sites, strap_terms
from exojax.stored import stored_jit


def strap_mode_matrices(design, static, x, exo_sites):
    """(M, K, C) 6 x 6 exo-joint mass, strap stiffness and strap damping matrices at frame x."""
    mx = exo_arrays(static.mx, design, static.fit)
    ex = exo_kinematics(mx, jnp.concatenate([x.root_qpos, x.exo_q]), jnp.concatenate([x.root_qvel, x.exo_qd]))
    Je = strap_terms(design, x, ex, mx, strap_sites(design, static), exo_sites)[3]
    K = C = jnp.zeros((6, 6))
    for k, name in enumerate(STRAPS):
        st = design["strap"][name.split("_")[0]]
        JR = Je[k][6:] @ x.seg_R[k]                       # (6 exo joints, 3 strap axes)
        K = K + JR @ jnp.diag(jnp.asarray(st["k"])) @ JR.T
        C = C + JR @ jnp.diag(jnp.asarray(st["c"])) @ JR.T
    return ex.M[6:, 6:], K, C


def decay_rate_fn(static, inputs, frames=None):
    """design -> smallest modal decay rate (1/s, -Re of the eigenvalues of the linearized exo +
    straps) over the given frames of the inputs (default: ten evenly spaced frames). The matrices
    are one compiled function of the design; the 12 x 12 eigenproblems run in numpy."""
    T = len(inputs.exo_q)
    frames = np.linspace(0, T - 1, 10).astype(int) if frames is None else np.asarray(frames)
    xs = jax.tree_util.tree_map(lambda a: a[frames], inputs)
    x0 = jax.tree_util.tree_map(lambda a: a[0], inputs)

    def modes(design):
        exo_sites = initial_state(design, static, x0)[1]
        return jax.vmap(lambda x: strap_mode_matrices(design, static, x, exo_sites))(xs)
    matrices = stored_jit(modes, "strap_modes", closure=(static, xs, x0))

    def rate(design):
        rates = []
        for M, K, C in zip(*(np.asarray(m) for m in matrices(design))):
            A = np.block([[np.zeros((6, 6)), np.eye(6)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
            rates.append(-np.linalg.eigvals(A).real.max())
        return float(min(rates))
    rate.prefetch = matrices.prefetch    # compile in the background (exojax.stored)
    return rate


def periodicity_error(exo, human_q):
    """How far the exo is from periodic over the reported cycle: the change between its first and
    last frame of the exo's deviation from the human joint angles it follows (max over joints, rad)
    and of the strap forces (max, N). human_q: (T, 6) those human angles (Inputs.exo_q)."""
    dev = np.asarray(exo.q) - np.asarray(human_q)
    strap = np.asarray(exo.strap)
    return {"exo_deviation_rad": float(np.max(np.abs(dev[-1] - dev[0]))),
            "strap_force_n": float(np.max(np.abs(strap[-1] - strap[0])))}
