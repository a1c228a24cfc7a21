"""Convex QP banded in time, solved by a primal-dual interior point (Mehrotra predictor-corrector).

    min_x  1/2 x.Q x + g.x   s.t.  0 <= x <= 1,
                                   p_n x_{n+1} - x_n <= p_n - 1    (activation: rise bound)
                                   x_n - q_n x_{n+1} <= 0          (deactivation: fall bound)

optionally with elastic rows on frames (``Rows``): E_t a_t - e_t <= h_t, e >= 0, rho sum e added
to the cost, a_t = (1 - theta_t) x_n + theta_t x_{n+1} the frame's activation (e.g. limits on
reserve torques or on a joint reaction force). The L1 penalty is exact: a row holds wherever its
multiplier would stay below rho, and is exceeded by the least amount elsewhere. e is eliminated
from the Newton system row by row, which leaves the row's weight sig_g sig_e / (sig_g + sig_e)
and the band unchanged; the interior point starts infeasible in these rows (slack s > 0, primal
residual Gx + s - h).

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

from exojax.muscles.activation_dynamics import Mesh, to_frames, to_nodes

MU_MIN = 1e-14   # floor on the centering target, relative to the starting gap


class Band(NamedTuple):
    diag: jax.Array   # (N, M, M)
    off: jax.Array    # (N-1, M, M), block (n, n+1)


class Rows(NamedTuple):
    """Elastic constraint rows E_t a_t <= h_t on the frames of ``mesh``, the penalty rho per unit
    of excess."""
    mesh: Mesh
    E: jax.Array   # (T, K, M)
    h: jax.Array   # (T, K)
    rho: jax.Array


def frame_band(mesh, blocks):
    """The band of sum_t a_t.blocks_t a_t in the node values x ((T, M, M) blocks, a_t on mesh)."""
    th = jnp.asarray(mesh.theta)[:, None, None]
    N, M = len(mesh.frames), blocks.shape[-1]
    diag = jnp.zeros((N, M, M)).at[mesh.node].add((1 - th) ** 2 * blocks).at[mesh.node + 1].add(th ** 2 * blocks)
    off = jnp.zeros((N - 1, M, M)).at[mesh.node].add(th * (1 - th) * blocks)
    return Band(diag, off)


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


# --- constraint operator G (box, rate and frame rows), structured -----------

def g_apply(x, p, q, rows=None):
    """G x as the tuple (lo, hi, rise, fall[, frame rows]) of constraint rows; p, q (N-1,)."""
    out = (-x, x, p[:, None] * x[1:] - x[:-1], x[:-1] - q[:, None] * x[1:])
    if rows is None:
        return out
    return out + (jnp.einsum("tkm,tm->tk", rows.E, to_frames(rows.mesh, x)),)


def gt_apply(v, p, q, rows=None):
    lo, hi, r, f = v[:4]
    out = hi - lo
    out = out.at[:-1].add(f - r)
    out = out.at[1:].add(p[:, None] * r - q[:, None] * f)
    if rows is None:
        return out
    return out + to_nodes(rows.mesh, jnp.einsum("tkm,tk->tm", rows.E, v[4]))


def g_rhs(p, q, M, rows=None):
    """h: the right-hand sides of the constraint rows."""
    N = p.shape[0] + 1
    h = (jnp.zeros((N, M)), jnp.ones((N, M)), jnp.broadcast_to((p - 1.0)[:, None], (N - 1, M)),
         jnp.zeros((N - 1, M)))
    return h if rows is None else h + (rows.h,)


def newton_matrix(Q, sig, p, q, rows=None):
    """Q + G^T diag(sig) G; sig as the tuple of row weights."""
    lo, hi, r, f = sig[:4]
    d = lo + hi
    d = d.at[:-1].add(r + f)
    d = d.at[1:].add(p[:, None] ** 2 * r + q[:, None] ** 2 * f)
    M = d.shape[1]
    eye = jnp.eye(M)
    H = Band(Q.diag + d[:, :, None] * eye, Q.off - (p[:, None] * r + q[:, None] * f)[:, :, None] * eye)
    if rows is None:
        return H
    F = frame_band(rows.mesh, jnp.einsum("tkm,tk,tkn->tmn", rows.E, sig[4], rows.E))
    return Band(H.diag + F.diag, H.off + F.off)


def tmap(f, *xs):
    return tuple(f(*a) for a in zip(*xs))


def _dot(u, v):
    return sum(jnp.sum(a * b) for a, b in zip(u, v))


def _to_boundary(x, dx, frac=0.995):
    r = [jnp.min(jnp.where(d < 0, -a / jnp.where(d < 0, d, -1.0), jnp.inf)) for a, d in zip(x, dx)]
    return jnp.minimum(1.0, frac * jnp.min(jnp.stack(r)))


def solve(Q, g, p, q, iters=40, rows=None):
    """Interior-point solution x (N, M) and the final (s, z) of the banded QP above (elastic rows:
    s and z end with those of e >= 0, whose slack is e)."""
    N, M = g.shape
    elastic = rows is not None
    h = g_rhs(p, q, M, rows)
    x = jnp.full((N, M), 0.5)
    # strictly feasible in the box and rate rows; the frame rows start at excess e = 1 and slack
    # >= 1 (E a - e + s = h up to the primal residual), and the slack of e >= 0 is e
    s = tmap(lambda hh, gx: hh - gx, h, g_apply(x, p, q, rows))
    e = jnp.zeros(0)
    if elastic:
        e = jnp.ones_like(s[4])
        s = s[:4] + (jnp.maximum(s[4], 1.0), e)
        h = h + (jnp.zeros_like(e),)
    grad = band_matvec(Q, x) + g
    k = 1.0 + jnp.max(jnp.abs(grad))
    z = tmap(lambda si: jnp.full_like(si, k), s)
    if elastic:    # dual feasible in e: z_g + z_e = rho
        z = z[:4] + (jnp.full_like(e, 0.5 * rows.rho),) * 2
    ncon = sum(si.size for si in s)
    mu0 = _dot(s, z) / ncon

    def rows_of(gx, e):
        """Constraint values G(x, e): the frame rows less e, then -e (elastic)."""
        return gx[:4] + (gx[4] - e, -e) if elastic else gx

    def it(_, state):
        x, e, s, z = state
        nz = 5 if elastic else 4
        rd = band_matvec(Q, x) + g + gt_apply(z[:nz], p, q, rows)
        rp = tmap(lambda gx, ss, hh: gx + ss - hh, rows_of(g_apply(x, p, q, rows), e), s, h)
        mu = _dot(s, z) / ncon
        sig = tmap(jnp.divide, z, s)
        if elastic:
            re = rows.rho - z[4] - z[5]     # dual residual in e
            D = sig[4] + sig[5]
            sig = sig[:4] + (sig[4] * sig[5] / D,)
        fac = band_factor(newton_matrix(Q, sig, p, q, rows))

        def direction(rc):
            v = tmap(lambda c, zz, r, ss: (c - zz * r) / ss, rc, z, rp, s)
            if elastic:     # e eliminated: de = (-re - v_g - v_e + sig_g G dx) / D
                sg, se = z[4] / s[4], z[5] / s[5]
                dx = band_solve(fac, -rd + gt_apply(v[:4] + ((v[4] * se - sg * (re + v[5])) / D,), p, q, rows))
                gd = g_apply(dx, p, q, rows)
                de = (-re - v[4] - v[5] + sg * gd[4]) / D
            else:
                dx = band_solve(fac, -rd + gt_apply(v, p, q, rows))
                gd, de = g_apply(dx, p, q, rows), e
            ds = tmap(lambda r, gg: -r - gg, rp, rows_of(gd, de))
            dz = tmap(lambda r, zz, d, ss: (-r - zz * d) / ss, rc, z, ds, s)
            return dx, de, ds, dz

        def length(ds, dz):
            return jnp.minimum(_to_boundary(s, ds), _to_boundary(z, dz))

        dx, de, ds, dz = direction(tmap(jnp.multiply, s, z))            # predictor
        al = length(ds, dz)
        mu_aff = _dot(tmap(lambda a, b: a + al * b, s, ds), tmap(lambda a, b: a + al * b, z, dz)) / ncon
        smu = jnp.maximum(mu * (mu_aff / mu) ** 3, MU_MIN * mu0)
        dx, de, ds, dz = direction(tmap(lambda a, b, c, d: a * b + c * d - smu, s, z, ds, dz))   # corrector
        al = length(ds, dz)
        return (x + al * dx, e + al * de if elastic else e, tmap(lambda a, b: a + al * b, s, ds),
                tmap(lambda a, b: a + al * b, z, dz))

    x, _, s, z = jax.lax.fori_loop(0, iters, it, (x, e, s, z))
    return x, s, z
