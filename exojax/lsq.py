"""Small bound-constrained least squares, differentiable (controllers' actuator forces).

min_x ||A x - b||^2 + ridge ||x||^2,  lo <= x <= hi. Forward: projected Newton from the clipped
unconstrained solution (active set from bounds and gradient signs, exact Newton step on the free
set, projection, best of a few step lengths) until it stops moving (at most ``iters``), under
stop_gradient. Derivative: one more solve of the reduced normal
equations on the final active set, built from the differentiable inputs (implicit function
theorem; exact wherever the active set is locally constant).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from exojax.linalg import spd_solve

_STEPS = jnp.array([1.0, 0.5, 0.1])


def _reduced_solve(H, r, x, free):
    """Minimiser over the free variables with the others held at x."""
    f = free.astype(H.dtype)
    Hm = H * f[:, None] * f[None, :] + jnp.diag(1.0 - f)
    rhs = f * (r - H @ (x * (1.0 - f))) + (1.0 - f) * x
    return spd_solve(Hm, rhs)


def box_lsq(A, b, lo, hi, ridge=1e-9, iters=12):
    n = A.shape[-1]
    AtA = A.T @ A
    H = AtA + ridge * jnp.trace(AtA) / n * jnp.eye(n)
    r = A.T @ b
    lo = jnp.broadcast_to(lo, (n,))
    hi = jnp.broadcast_to(hi, (n,))
    Hs, rs, los, his = (jax.lax.stop_gradient(v) for v in (H, r, lo, hi))
    cost = lambda x: 0.5 * x @ Hs @ x - rs @ x  # noqa: E731

    def body(x, _):
        g = Hs @ x - rs
        tol = 1e-9 * (his - los)
        fixed = ((x <= los + tol) & (g > 0)) | ((x >= his - tol) & (g < 0))
        xn = _reduced_solve(Hs, rs, x, ~fixed)
        cands = jnp.clip(x[None] + _STEPS[:, None] * (xn - x)[None], los, his)
        best = cands[jnp.argmin(jax.vmap(cost)(cands))]
        return jnp.where(cost(best) <= cost(x), best, x), None

    def cond(c):
        x, x_old, i = c
        return (i < iters) & jnp.any(jnp.abs(x - x_old) > 1e-12 * (his - los))

    def loop(c):
        x, _, i = c
        return body(x, None)[0], x, i + 1

    x = jnp.clip(spd_solve(Hs, rs), los, his)
    x, _, _ = jax.lax.while_loop(cond, loop, (body(x, None)[0], x, 1))
    at_lo = x <= lo + 1e-9 * (hi - lo)
    at_hi = x >= hi - 1e-9 * (hi - lo)
    xb = jnp.where(at_lo, lo, jnp.where(at_hi, hi, x))
    return _reduced_solve(H, r, xb, ~(at_lo | at_hi))
