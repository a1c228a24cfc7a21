"""Dynamic optimization: muscle recruitment over the whole gait cycle as one convex QP.

    min_a  sum_t ( sum_i a_ti^2 + w ||C_t||^2 ),   C_t = tau_t - R_t (a_t * fmax_t + fp_t),
    0 <= a <= 1,  activation dynamics between mesh nodes (exojax.muscles.activation_dynamics)

The cost is static optimization's (the paper's p = 2, w = 100), summed over every simulation
frame; the unknowns are the activations at the mesh nodes, and a frame's activation
interpolates linearly between its nodes. The Hessian is block tridiagonal over the nodes
(M x M blocks), the activation-dynamics rows couple neighbouring nodes muscle by muscle, and
the banded interior point (exojax.muscles.banded_qp) solves it. Without the rate bounds and
with a node on every frame it is static optimization frame by frame.

Limits (``limit``): |C_tj| <= L_j on every frame as elastic frame rows of the same QP
(limit_rows): met wherever some recruitment meets them, exceeded by the least total amount
elsewhere.

Polish and differentiation. The interior point identifies the active set A (rows whose
multiplier exceeds their slack, z > s). With H = Q + G_A^T K G_A (K = KAPPA x the diagonal of Q
of the row's variables), primal-dual active-set rounds (A = {lam + K (Gx - h) > 0}) of
augmented-Lagrangian solves from the interior-point multipliers,

    x <- H^{-1} (-g - G_A^T (lam - K h_A)),   lam <- lam + K (G_A x - h_A),

land on the KKT point of A (the plain interior-point iterate is only as accurate as its barrier).
KAPPA sets the rounding error: the solves lose ~KAPPA x cond(Q) x eps. At KAPPA = 1e5 the
polished activations of the default cycle's first compliant-tendon solve scattered by ~4e-6
between nearby inputs, which that tendon's time derivative amplifies into the objective
(~1.3e-7 of noise); at 1e3, 8e-8 and 2e-9 (rigid tendons: 1.6e-8 -> 1.4e-10). Five steps per
round still converge the active rows (at 1e2 the elastic rows do not, and the polish falls back).
If the polish ever leaves the feasible set, the interior-point iterate is kept. Gradients: with
the solve stop_gradient'ed, x = x* + dx(r - sg(r)), r = Q(theta) x* + g(theta), where dx(.)
solves the tangent problem min 1/2 dx.Q dx + r.dx s.t. G_A dx = 0 by the same
augmented-Lagrangian steps on the held factor: the value is x*, the derivative the
implicit-function derivative of the KKT system with A held as equalities (central differences
agree to ~1e-6, tests/test_dynamic_recruitment.py). At an active-set change it is one-sided.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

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
    """Q (band) and g with 1/2 x.Qx + g.x = 1/2 sum_t (|a_t|^2 + sum_j w_j (d_t - B_t a_t)_j^2) + const;
    w: a scalar or one weight per row j."""
    M = B.shape[-1]
    wB = B * jnp.broadcast_to(w, B.shape[1])[:, None]
    Qt = jnp.eye(M) + jnp.einsum("tjm,tjk->tmk", wB, B)
    return bq.frame_band(mesh, Qt), -to_nodes(mesh, jnp.einsum("tjm,tj->tm", wB, d))


def _half_grad(mesh, x, B, d, w):
    """Q x + g, matrix free (differentiable in B, d, w)."""
    a = to_frames(mesh, x)
    wres = jnp.broadcast_to(w, B.shape[1]) * (d - jnp.einsum("tjm,tm->tj", B, a))
    return to_nodes(mesh, a - jnp.einsum("tjm,tj->tm", B, wres))


KAPPA = 1e3   # active-constraint penalty of the polish's Newton matrix, relative to diag(Q)


def _row_weights(Q, rows=None):
    """KAPPA x the diagonal of Q of each constraint row's variables (lo, hi, rise, fall; a frame
    row: the larger of its two nodes', over its squared coefficient norm)."""
    dq = jnp.einsum("nii->ni", Q.diag)
    pair = jnp.maximum(dq[:-1], dq[1:])
    out = tuple(KAPPA * sc for sc in (dq, dq, pair, pair))
    if rows is None:
        return out
    node = jnp.asarray(rows.mesh.node)
    top = jnp.maximum(jnp.max(dq[node], -1), jnp.max(dq[node + 1], -1))[:, None]
    return out + (KAPPA * top / jnp.maximum(jnp.sum(rows.E ** 2, -1), 1e-30),)


def _polish(Q, g, p, q, x_ipm, s, z, rows=None, rounds=3, steps=5):
    """Primal-dual active-set rounds from the interior-point iterate: A = {lam + K (Gx - h) > 0},
    each round a few augmented-Lagrangian solves on A. Elastic frame rows whose multiplier
    reaches rho are exceeded: they leave A and keep lam = rho (a linear cost term). Returns x,
    the factor of the last A, its row weights and the multipliers."""
    h = bq.g_rhs(p, q, x_ipm.shape[1], rows)
    n = len(h)
    rho = None if rows is None else rows.rho    # rows are elastic
    kappa = _row_weights(Q, rows)
    act = tuple(zz > ss for zz, ss in zip(z[:n], s[:n]))
    lam = tuple(jnp.where(a, zz, 0.0) for a, zz in zip(act, z))
    over = jnp.zeros(0, bool)
    if rho is not None:     # exceeded at the interior point: e > 0, its bound's multiplier ~0
        over = z[5] < s[5]
        lam = lam[:4] + (jnp.where(over, rho, lam[4]),)

    def weights(act, over):
        kw = tuple(jnp.where(a, k, 0.0) for a, k in zip(act, kappa))
        return kw if rho is None else kw[:4] + (jnp.where(over, 0.0, kw[4]),)

    x = x_ipm
    for _ in range(rounds):
        kw = weights(act, over)
        fac = bq.band_factor(bq.newton_matrix(Q, kw, p, q, rows))
        for _ in range(steps):
            rhs = -g + bq.gt_apply(tuple(k * hh - lm for k, hh, lm in zip(kw, h, lam)), p, q, rows)
            x = bq.band_solve(fac, rhs)
            lam = tuple(lm + k * (gx - hh) for lm, k, gx, hh in zip(lam, kw, bq.g_apply(x, p, q, rows), h))
        t = tuple(lm + k * (gx - hh) for lm, k, gx, hh in zip(lam, kappa, bq.g_apply(x, p, q, rows), h))
        act = tuple(tt > 0 for tt in t)
        lam = tuple(jnp.where(a, lm, 0.0) for a, lm in zip(act, lam))
        if rho is not None:
            over = t[4] >= rho
            lam = lam[:4] + (jnp.where(over, rho, jnp.minimum(lam[4], rho)),)
    gap = [gx - hh for gx, hh in zip(bq.g_apply(x, p, q, rows), h)]
    if rho is not None:
        gap[4] = jnp.where(over, -jnp.inf, gap[4])
    worst = jnp.max(jnp.stack([jnp.max(gg) for gg in gap]))
    ok = jnp.all(jnp.isfinite(x)) & (worst < 1e-9)
    lam = tuple(jnp.where(ok, lm, jnp.where(zz > ss, zz, 0.0)) for lm, zz, ss in zip(lam, z, s))
    return jnp.clip(jnp.where(ok, x, x_ipm), 0.0, 1.0), fac, kw, lam


def _tangent(fac, kw, p, q, dr, dc=None, rows=None, steps=4):
    """dx of min 1/2 dx.Q dx + dr.dx s.t. G_A dx + dc_A = 0 (augmented Lagrangian on the factor of
    A); dc: the frame rows' change (the box and rate rows do not depend on the inputs)."""
    mu = tuple(jnp.zeros_like(k) for k in kw)
    dc = tuple(jnp.zeros_like(k) for k in kw[:4]) + (() if rows is None else (dc,))
    for _ in range(steps):
        dx = -bq.band_solve(fac, dr + bq.gt_apply(tuple(m + k * c for m, k, c in zip(mu, kw, dc)), p, q, rows))
        mu = tuple(m + k * (gx + c) for m, k, gx, c in zip(mu, kw, bq.g_apply(dx, p, q, rows), dc))
    return dx


RHO = 1e4   # elastic limits: penalty per limit's worth of excess, relative to 1 + M + max_j w_j L_j^2


def limit_rows(mesh, B, d, w, limit):
    """Rows |d_j - B_j a| <= limit_j (every frame; limit (J,), inf: none) as elastic bq.Rows,
    scaled by the limit; None if no limit is finite. The finite pattern must be concrete (it
    sets shapes). The L1 penalty is exact where rho exceeds the limit row's multiplier: rho is
    RHO times the scale of what one limit's worth of change costs (w L^2 of reserve, at most M of
    activations)."""
    lim = np.asarray(limit, dtype=float)
    keep = np.flatnonzero(np.isfinite(lim))
    if keep.size == 0:
        return None
    L = jnp.asarray(lim[keep])
    E = B[:, keep] / L[:, None]
    e = d[:, keep] / L
    wk = jnp.broadcast_to(w, B.shape[1])[keep]
    rho = RHO * (1.0 + B.shape[2] + jnp.max(wk * L ** 2))
    return bq.Rows(mesh, jnp.concatenate([E, -E], 1), jnp.concatenate([e + 1.0, 1.0 - e], 1), rho)


def recruit_dynamic(tau, R, fmax, fp, mesh, w=100.0, iters=30, tau_act=TAU_ACT, tau_deact=TAU_DEACT,
                    limit=None):
    """Dynamic recruitment of one group of muscles over a trajectory.

    tau (T, J), R (T, J, M), fmax (T, M) active capacity, fp (T, M) passive force; mesh from
    activation_dynamics.make_mesh(T, dt). w: the residual weight, a scalar or one per row of tau.
    limit: None, or (J,) bounds on each row's |residual| on every frame (inf: none; a concrete
    array): elastic constraints of the QP (met wherever a recruitment can meet them, exceeded by
    the least amount elsewhere; limit_rows). Differentiable w.r.t. tau, R, fmax, fp, w; vmaps.
    Returns a Recruitment with (T, ...) fields (cost per frame).
    """
    fmax = jnp.maximum(fmax, FMAX_FLOOR)
    B = R * fmax[:, None, :]
    d = tau - jnp.einsum("tjm,tm->tj", R, fp)
    p, q = rate_coefficients(mesh, tau_act, tau_deact)
    Bs, ds, ws = jax.lax.stop_gradient((B, d, w))
    Q, g = _qp(mesh, Bs, ds, ws)
    rows = None if limit is None else limit_rows(mesh, B, d, ws, limit)
    rows_s = None if rows is None else rows._replace(E=jax.lax.stop_gradient(rows.E), h=jax.lax.stop_gradient(rows.h))
    x, s, z = bq.solve(Q, g, p, q, iters, rows_s)
    x, fac, kw, lam = jax.lax.stop_gradient(_polish(Q, g, p, q, x, s, z, rows_s))
    r = _half_grad(mesh, x, B, d, w)
    dc = None
    if rows is not None:    # the frame rows move with the inputs: their multipliers and change
        r = r + to_nodes(mesh, jnp.einsum("tkm,tk->tm", rows.E, lam[4]))
        c = jnp.einsum("tkm,tm->tk", rows.E, to_frames(mesh, x)) - rows.h
        dc = c - jax.lax.stop_gradient(c)
    a = to_frames(mesh, x + _tangent(fac, kw, p, q, r - jax.lax.stop_gradient(r), dc, rows_s))
    force = a * fmax + fp
    res = tau - jnp.einsum("tjm,tm->tj", R, force)
    cost = jnp.sum(a * a, -1) + jnp.sum(jnp.broadcast_to(w, res.shape[1]) * res * res, -1)
    return Recruitment(a, force, res, cost)
