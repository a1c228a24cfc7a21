"""Convex QP banded in time, solved by a primal-dual interior point (Mehrotra predictor-corrector).

    min_x  1/2 x.Q x + g.x   s.t.  0 <= x <= 1,
                                   p_n x_{n+1} - x_n <= p_n - 1    (activation: rise bound)
                                   x_n - q_n x_{n+1} <= 0          (deactivation: fall bound)

x is (N, M): N mesh nodes, M muscles. Q is symmetric block tridiagonal with M x M blocks
(``diag`` (N, M, M), ``off`` (N-1, M, M) = Q[n, n+1]); the rate bounds couple node n to n+1 per
muscle, so the Newton matrix Q + G^T diag(z/s) G keeps that structure. It is solved by a block
LDL^T sweep over the nodes (Jacobi scaled; SPD inverses by the sweep operator in plain jnp ops,
no LAPACK custom calls, see exojax/linalg.py): N sequential M x M steps instead of one
(NM) x (NM) factorization. Fixed iteration count, so it jits, vmaps and scans.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

MU_MIN = 1e-14   # floor on the centering target, relative to the starting gap


class Band(NamedTuple):
    diag: jax.Array   # (N, M, M)
    off: jax.Array    # (N-1, M, M), block (n, n+1)


def spd_inverse(A):
    """Inverse of a small SPD matrix by the sweep operator (Gauss-Jordan on diagonal pivots,
    stable for SPD): plain jnp ops, one fused update per pivot, no LAPACK custom call."""
    n = A.shape[-1]
    idx = jnp.arange(n)

    def sweep(k, B):
        p = B[k, k]
        c = B[:, k]
        cp = c / p
        e = idx == k
        edge = jnp.where(e[:, None] & e[None, :], -1.0 / p, jnp.where(e[None, :], cp[:, None], cp[None, :]))
        return jnp.where(e[:, None] | e[None, :], edge, B - jnp.outer(c, cp))

    return -jax.lax.fori_loop(0, n, sweep, A)


def band_matvec(H, x):
    y = jnp.einsum("nij,nj->ni", H.diag, x)
    y = y.at[:-1].add(jnp.einsum("nij,nj->ni", H.off, x[1:]))
    return y.at[1:].add(jnp.einsum("nji,nj->ni", H.off, x[:-1]))


def band_factor(H):
    """Block LDL^T of a block-tridiagonal SPD matrix, Jacobi scaled. Returns the solver data."""
    dsc = 1.0 / jnp.sqrt(jnp.einsum("nii->ni", H.diag))
    A = H.diag * dsc[:, :, None] * dsc[:, None, :]
    C = H.off * dsc[:-1, :, None] * dsc[1:, None, :]

    def step(Sinv_prev, inp):
        A_n, C_prev = inp
        Sinv = spd_inverse(A_n - C_prev.T @ Sinv_prev @ C_prev)
        return Sinv, Sinv

    Sinv0 = spd_inverse(A[0])
    _, Sinv = jax.lax.scan(step, Sinv0, (A[1:], C))
    Sinv = jnp.concatenate([Sinv0[None], Sinv])
    E = jnp.einsum("nij,njk->nik", Sinv[:-1], C)   # Sinv_n C_n
    return dsc, Sinv, C, E


def band_solve(fac, r):
    """x with H x = r, H factored by ``band_factor``."""
    dsc, Sinv, C, E = fac
    r = r * dsc

    def fwd(y_prev, inp):
        S, Cp, rn = inp
        y = S @ (rn - Cp.T @ y_prev)
        return y, y

    y0 = Sinv[0] @ r[0]
    _, y = jax.lax.scan(fwd, y0, (Sinv[1:], C, r[1:]))
    y = jnp.concatenate([y0[None], y])

    def bwd(x_next, inp):
        yn, En = inp
        x = yn - En @ x_next
        return x, x

    _, x = jax.lax.scan(bwd, y[-1], (y[:-1], E), reverse=True)
    return jnp.concatenate([x, y[-1:]]) * dsc


# --- constraint operator G (box and rate rows), structured -----------------

def g_apply(x, p, q):
    """G x as the tuple (lo, hi, rise, fall) of constraint rows; p, q (N-1,)."""
    return (-x, x, p[:, None] * x[1:] - x[:-1], x[:-1] - q[:, None] * x[1:])


def gt_apply(v, p, q):
    lo, hi, r, f = v
    out = hi - lo
    out = out.at[:-1].add(f - r)
    return out.at[1:].add(p[:, None] * r - q[:, None] * f)


def g_rhs(p, q, M):
    """h: the right-hand sides of the constraint rows."""
    N = p.shape[0] + 1
    return (jnp.zeros((N, M)), jnp.ones((N, M)), jnp.broadcast_to((p - 1.0)[:, None], (N - 1, M)),
            jnp.zeros((N - 1, M)))


def newton_matrix(Q, sig, p, q):
    """Q + G^T diag(sig) G; sig as the tuple of row weights."""
    lo, hi, r, f = sig
    d = lo + hi
    d = d.at[:-1].add(r + f)
    d = d.at[1:].add(p[:, None] ** 2 * r + q[:, None] ** 2 * f)
    M = d.shape[1]
    eye = jnp.eye(M)
    return Band(Q.diag + d[:, :, None] * eye, Q.off - (p[:, None] * r + q[:, None] * f)[:, :, None] * eye)


def tmap(f, *xs):
    return tuple(f(*a) for a in zip(*xs))


def _dot(u, v):
    return sum(jnp.sum(a * b) for a, b in zip(u, v))


def _to_boundary(x, dx, frac=0.995):
    r = [jnp.min(jnp.where(d < 0, -a / jnp.where(d < 0, d, -1.0), jnp.inf)) for a, d in zip(x, dx)]
    return jnp.minimum(1.0, frac * jnp.min(jnp.stack(r)))


def solve(Q, g, p, q, iters=40):
    """Interior-point solution x (N, M) and the final (s, z) of the banded QP above."""
    N, M = g.shape
    h = g_rhs(p, q, M)
    x = jnp.full((N, M), 0.5)
    s = tmap(lambda hh, gx: hh - gx, h, g_apply(x, p, q))   # strictly feasible start
    grad = band_matvec(Q, x) + g
    k = 1.0 + jnp.max(jnp.abs(grad))
    z = tmap(lambda si: jnp.full_like(si, k), s)
    ncon = 2 * N * M + 2 * (N - 1) * M
    mu0 = _dot(s, z) / ncon

    def it(_, state):
        x, s, z = state
        rd = band_matvec(Q, x) + g + gt_apply(z, p, q)
        mu = _dot(s, z) / ncon
        fac = band_factor(newton_matrix(Q, tmap(jnp.divide, z, s), p, q))

        def direction(rc):
            dx = band_solve(fac, -rd + gt_apply(tmap(jnp.divide, rc, s), p, q))
            ds = tmap(jnp.negative, g_apply(dx, p, q))
            dz = tmap(lambda r, zz, d, ss: (-r - zz * d) / ss, rc, z, ds, s)
            return dx, ds, dz

        def length(ds, dz):
            return jnp.minimum(_to_boundary(s, ds), _to_boundary(z, dz))

        dx, ds, dz = direction(tmap(jnp.multiply, s, z))            # predictor
        al = length(ds, dz)
        mu_aff = _dot(tmap(lambda a, b: a + al * b, s, ds), tmap(lambda a, b: a + al * b, z, dz)) / ncon
        smu = jnp.maximum(mu * (mu_aff / mu) ** 3, MU_MIN * mu0)
        dx, ds, dz = direction(tmap(lambda a, b, c, d: a * b + c * d - smu, s, z, ds, dz))   # corrector
        al = length(ds, dz)
        return (x + al * dx, tmap(lambda a, b: a + al * b, s, ds), tmap(lambda a, b: a + al * b, z, dz))

    return jax.lax.fori_loop(0, iters, it, (x, s, z))
