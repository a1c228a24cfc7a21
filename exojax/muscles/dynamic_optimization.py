"""Dynamic optimization: muscle recruitment over the whole gait cycle as one convex QP.

    min_a  sum_t ( sum_i a_ti^2 + w ||C_t||^2 ),   C_t = tau_t - R_t (a_t * fmax_t + fp_t),
    0 <= a <= 1,  activation dynamics between mesh nodes (exojax.muscles.activation_dynamics)

The cost is static optimization's (the paper's p = 2, w = 100), summed over every simulation
frame; the unknowns are the activations at the mesh nodes, and a frame's activation
interpolates linearly between its nodes. The Hessian is block tridiagonal over the nodes
(M x M blocks), the activation-dynamics rows couple neighbouring nodes muscle by muscle, and
the banded interior point (exojax.muscles.banded_qp) solves it. Without the rate bounds and
with a node on every frame it is static optimization frame by frame.

Polish and differentiation. The interior point identifies the active set A (rows whose
multiplier exceeds their slack, z > s). With H = Q + G_A^T K G_A (K = KAPPA x the diagonal of Q
of the row's variables), primal-dual active-set rounds (A = {lam + K (Gx - h) > 0}) of
augmented-Lagrangian solves from the interior-point multipliers,

    x <- H^{-1} (-g - G_A^T (lam - K h_A)),   lam <- lam + K (G_A x - h_A),

land on the KKT point of A (the plain interior-point iterate is only as accurate as its barrier;
KAPPA is moderate because the block sweep loses ~KAPPA x eps to cancellation along chains of
active rate rows). If the polish ever leaves the feasible set, the interior-point iterate is
kept. Gradients: with the solve stop_gradient'ed, x = x* + dx(r - sg(r)), r = Q(theta) x* +
g(theta), where dx(.) solves the tangent problem min 1/2 dx.Q dx + r.dx s.t. G_A dx = 0 by the
same augmented-Lagrangian steps on the held factor: the value is x*, the derivative the
implicit-function derivative of the KKT system with A held as equalities (central differences
agree to ~1e-6, tests/test_dynamic_recruitment.py). At an active-set change it is one-sided.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from exojax.muscles import banded_qp as bq
from exojax.muscles.activation_dynamics import (
    TAU_ACT,
    TAU_DEACT,
    rate_coefficients,
    to_frames,
    to_nodes,
)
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


KAPPA = 1e5   # active-constraint penalty of the derivative's Newton matrix, relative to diag(Q)


def _row_weights(Q):
    """KAPPA x the diagonal of Q of each constraint row's variables (lo, hi, rise, fall)."""
    dq = jnp.einsum("nii->ni", Q.diag)
    pair = jnp.maximum(dq[:-1], dq[1:])
    return tuple(KAPPA * sc for sc in (dq, dq, pair, pair))


def _polish(Q, g, p, q, x_ipm, s, z, rounds=3, steps=4):
    """Primal-dual active-set rounds from the interior-point iterate: A = {lam + K (Gx - h) > 0},
    each round a few augmented-Lagrangian solves on A. Returns x and the factor of the last A."""
    h = bq.g_rhs(p, q, x_ipm.shape[1])
    kappa = _row_weights(Q)
    act = tuple(zz > ss for zz, ss in zip(z, s))
    lam = tuple(jnp.where(a, zz, 0.0) for a, zz in zip(act, z))
    x = x_ipm
    for _ in range(rounds):
        kw = tuple(jnp.where(a, k, 0.0) for a, k in zip(act, kappa))
        fac = bq.band_factor(bq.newton_matrix(Q, kw, p, q))
        for _ in range(steps):
            rhs = -g + bq.gt_apply(tuple(k * hh - lm for k, hh, lm in zip(kw, h, lam)), p, q)
            x = bq.band_solve(fac, rhs)
            lam = tuple(lm + k * (gx - hh) for lm, k, gx, hh in zip(lam, kw, bq.g_apply(x, p, q), h))
        act = tuple(lm + k * (gx - hh) > 0 for lm, k, gx, hh in zip(lam, kappa, bq.g_apply(x, p, q), h))
        lam = tuple(jnp.where(a, lm, 0.0) for a, lm in zip(act, lam))
    worst = jnp.max(jnp.stack([jnp.max(gx - hh) for gx, hh in zip(bq.g_apply(x, p, q), h)]))
    ok = jnp.all(jnp.isfinite(x)) & (worst < 1e-9)
    return jnp.clip(jnp.where(ok, x, x_ipm), 0.0, 1.0), fac, kw


def _tangent(fac, kw, p, q, dr, steps=4):
    """dx of min 1/2 dx.Q dx + dr.dx s.t. G_A dx = 0 (augmented Lagrangian on the factor of A)."""
    mu = tuple(jnp.zeros_like(k) for k in kw)
    for _ in range(steps):
        dx = -bq.band_solve(fac, dr + bq.gt_apply(mu, p, q))
        mu = tuple(m + k * gx for m, k, gx in zip(mu, kw, bq.g_apply(dx, p, q)))
    return dx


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
    x, fac, kw = jax.lax.stop_gradient(_polish(Q, g, p, q, x, s, z))
    r = _half_grad(mesh, x, B, d, w)
    a = to_frames(mesh, x + _tangent(fac, kw, p, q, r - jax.lax.stop_gradient(r)))
    force = a * fmax + fp
    res = tau - jnp.einsum("tjm,tm->tj", R, force)
    return Recruitment(a, force, res, jnp.sum(a * a, -1) + w * jnp.sum(res * res, -1))
