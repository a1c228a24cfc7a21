"""Dynamic optimization: muscle recruitment over the whole gait cycle as one convex QP.

    min_a  sum_t ( sum_i a_ti^2 + w ||C_t||^2 ),   C_t = tau_t - R_t (a_t * fmax_t + fp_t),
    0 <= a <= 1,  activation dynamics between mesh nodes (exojax.muscles.activation_dynamics)

The cost is static optimization's (the paper's p = 2, w = 100), summed over every simulation
frame; the unknowns are the activations at the mesh nodes, and a frame's activation
interpolates linearly between its nodes. The Hessian is block tridiagonal over the nodes
(M x M blocks), the activation-dynamics rows couple neighbouring nodes muscle by muscle, and
the banded interior point (exojax.muscles.banded_qp) solves it. Without the rate bounds and
with a node on every frame it is static optimization frame by frame.

Differentiation: implicit, as in static optimization. With the solve stop_gradient'ed, one
Newton correction on the optimality conditions of the final interior-point iterate, with the
Newton matrix H = Q + G^T diag(z/s) G held constant, is added as delta - stop_gradient(delta):

    x = x* + (delta - sg(delta)),   delta = -H^{-1} (Q(theta) x* + g(theta)),

so the value is x* and the derivative is -H^{-1} d(Qx + g)/d theta: the implicit-function
derivative of the central-path point (dz = diag(z/s) G dx), which becomes the active-set
derivative as the barrier parameter goes to zero (tests: central differences agree).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from exojax.muscles import banded_qp as bq
from exojax.muscles.activation_dynamics import TAU_ACT, TAU_DEACT, rate_coefficients, to_frames, to_nodes
from exojax.muscles.static_optimization import FMAX_FLOOR, Recruitment


def _qp(mesh, B, d, w):
    """Q (band) and g with 1/2 x.Qx + g.x = 1/2 sum_t (|a_t|^2 + w |d_t - B_t a_t|^2) + const."""
    M = B.shape[-1]
    Qt = jnp.eye(M) + w * jnp.einsum("tjm,tjk->tmk", B, B)
    th = jnp.asarray(mesh.theta)[:, None, None]
    N = len(mesh.frames)
    diag = jnp.zeros((N, M, M)).at[mesh.node].add((1 - th) ** 2 * Qt).at[mesh.node + 1].add(th ** 2 * Qt)
    off = jnp.zeros((N - 1, M, M)).at[mesh.node].add(th * (1 - th) * Qt)
    return bq.Band(diag, off), -w * to_nodes(mesh, jnp.einsum("tjm,tj->tm", B, d))


def _half_grad(mesh, x, B, d, w):
    """Q x + g, matrix free (differentiable in B, d, w)."""
    a = to_frames(mesh, x)
    return to_nodes(mesh, a - w * jnp.einsum("tjm,tj->tm", B, d - jnp.einsum("tjm,tm->tj", B, a)))


def recruit_dynamic(tau, R, fmax, fp, mesh, w=100.0, iters=30, tau_act=TAU_ACT, tau_deact=TAU_DEACT):
    """Dynamic recruitment of one group of muscles over a trajectory.

    tau (T, J), R (T, J, M), fmax (T, M) active capacity, fp (T, M) passive force; mesh from
    activation_dynamics.make_mesh(T, dt). Differentiable w.r.t. tau, R, fmax, fp, w; vmaps.
    Returns a Recruitment with (T, ...) fields (cost per frame).
    """
    fmax = jnp.maximum(fmax, FMAX_FLOOR)
    B = R * fmax[:, None, :]
    d = tau - jnp.einsum("tjm,tm->tj", R, fp)
    p, q = rate_coefficients(mesh, tau_act, tau_deact)
    Bs, ds, ws = jax.lax.stop_gradient((B, d, w))
    Q, g = _qp(mesh, Bs, ds, ws)
    x, s, z = bq.solve(Q, g, p, q, iters)
    x = jax.lax.stop_gradient(jnp.clip(x, 0.0, 1.0))
    fac = jax.lax.stop_gradient(bq.band_factor(bq.newton_matrix(Q, bq.tmap(jnp.divide, z, s), p, q)))
    delta = -bq.band_solve(fac, _half_grad(mesh, x, B, d, w))
    a = to_frames(mesh, x + (delta - jax.lax.stop_gradient(delta)))
    force = a * fmax + fp
    res = tau - jnp.einsum("tjm,tm->tj", R, force)
    return Recruitment(a, force, res, jnp.sum(a * a, -1) + w * jnp.sum(res * res, -1))
