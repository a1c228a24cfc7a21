"""Small bound-constrained least squares, differentiable (controllers' actuator forces).

min_x ||A x - b||^2 + ridge ||x||^2,  lo <= x <= hi. Forward (under stop_gradient): a primal
active-set method (as BVLS, Stark & Parker 1995) from the clipped unconstrained solution. Each
iteration solves the normal equations on the free set with the bound set held; if that point is
feasible, the bound variable whose multiplier has the wrong sign is freed (optimal when none has),
otherwise the iterate steps to the first bound it meets and fixes it. The cost never rises and an
active set never repeats, so it ends in finitely many iterations at the exact optimum (at most
``iters``). Derivative: one more solve of the reduced normal equations on the final active set,
built from the differentiable inputs (implicit function theorem; exact wherever the active set is
locally constant).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from exojax.linalg import spd_solve


def _reduced_solve(H, r, x, free):
    """Minimiser over the free variables with the others held at x."""
    f = free.astype(H.dtype)
    Hm = H * f[:, None] * f[None, :] + jnp.diag(1.0 - f)
    rhs = f * (r - H @ (x * (1.0 - f))) + (1.0 - f) * x
    return spd_solve(Hm, rhs)


def box_lsq(A, b, lo, hi, ridge=1e-9, iters=30):
    n = A.shape[-1]
    AtA = A.T @ A
    H = AtA + ridge * jnp.trace(AtA) / n * jnp.eye(n)
    r = A.T @ b
    lo = jnp.broadcast_to(lo, (n,))
    hi = jnp.broadcast_to(hi, (n,))
    Hs, rs, los, his = (jax.lax.stop_gradient(v) for v in (H, r, lo, hi))
    tol = 1e-12 * (his - los)

    def iterate(c):
        x, side, _, i = c            # side: -1 held at lo, +1 held at hi, 0 free
        xf = _reduced_solve(Hs, rs, x, side == 0)
        d = xf - x
        # longest step in [0, 1] along d that stays feasible, and the variables it blocks
        t = jnp.where(d > tol, (his - x) / jnp.where(d > tol, d, 1.0),
                      jnp.where(d < -tol, (los - x) / jnp.where(d < -tol, d, -1.0), jnp.inf))
        t = jnp.where(side == 0, t, jnp.inf)
        alpha = jnp.minimum(1.0, jnp.min(t))
        feasible = alpha >= 1.0
        x_new = jnp.clip(x + alpha * d, los, his)
        blocked = (side == 0) & (t <= alpha) & ~feasible
        side_step = jnp.where(blocked, jnp.where(d > 0, 1, -1), side)
        # at the free-set optimum: free the bound variable with the most wrong-signed multiplier
        g = Hs @ xf - rs
        wrong = jnp.where(side == -1, -g, jnp.where(side == 1, g, -jnp.inf))
        k = jnp.argmax(wrong)
        done = feasible & (wrong[k] <= 1e-12 * (1.0 + jnp.max(jnp.abs(rs))))
        side_opt = jnp.where(done, side, side.at[k].set(0))
        return (jnp.where(feasible, xf, x_new), jnp.where(feasible, side_opt, side_step), done, i + 1)

    x0 = jnp.clip(spd_solve(Hs, rs), los, his)
    side0 = jnp.where(x0 <= los, -1, jnp.where(x0 >= his, 1, 0))
    x, side, _, _ = jax.lax.while_loop(lambda c: ~c[2] & (c[3] < iters), iterate,
                                       (x0, side0, jnp.array(False), 0))
    x = jnp.clip(x, los, his)
    xb = jnp.where(side == -1, lo, jnp.where(side == 1, hi, x))
    return _reduced_solve(H, r, xb, side == 0)
