"""Muscle recruitment by static optimization (Zhou & Chen).

Per time frame we solve

    min_a  sum_i a_i^2 + w * ||C||^2,   C = tau - R (a * fmax + fp),   0 <= a <= 1

(the paper's sum (f_i / f_i^max)^2 + w C^T C with p = 2, w = 100, written in
activations). With B = R diag(fmax) and d = tau - R fp this is the bound
constrained linear least-squares problem ||[I; sqrt(w) B] a - [0; sqrt(w) d]||^2.

Forward solve (no gradients): projected Newton / active-set iteration
(Bertsekas 1982). Each iteration fixes the variables that sit (within eps) at a
bound with the gradient pushing outward, snaps them onto the bound, takes the
exact Newton step on the free set and projects onto the box, with a vectorised
backtracking over a few step lengths. The Newton system on the free set,
(I + w B_F^T B_F) x = r, is solved with the Woodbury identity
x = r - B_F^T (I/w + B_F B_F^T)^{-1} B_F r, i.e. one J x J Cholesky per
iteration instead of an M x M one (J ~ 14 << M ~ 80). K = I/w + B_F B_F^T is
always positive definite (>= I/w), so the factorisation never fails. The step
is taken in correction form (from the current gradient), so repeated iterations
on an unchanged active set act as iterative refinement. The iteration count is
fixed, which keeps the solve jit / vmap / scan friendly.

Differentiation: implicit differentiation through the identified active set.
After the stop_gradient'ed solve a*, one more Newton correction on the final
free set F is built from the differentiable inputs:

    a = a* + delta,   delta_F = -(H_FF)^{-1} g_F(a*; tau, R, fmax, fp),  delta_B = 0

with H_FF (its Cholesky factor) held constant. At the optimum g_F(a*) = 0, so
the value is unchanged (the step only refines a* further), while the derivative
is da_F = -H_FF^{-1} dg_F, exactly the implicit-function-theorem derivative of
the reduced KKT system on F with the bounded variables fixed at their bounds.
This is exact wherever the active set is locally constant (checked against
central finite differences in tests/test_recruitment.py), costs one extra
J x J solve in the backward pass, and needs no custom_vjp.
"""
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.scipy.linalg import cho_factor, cho_solve

import exojax  # noqa: F401  (x64 + compile cache)

FMAX_FLOOR = 1e-3   # N; floor on the active capacity, keeps B well defined
EPS_ACTIVE = 1e-3   # Bertsekas epsilon for the near-bound (fixed) set
_STEPS = 2.0 ** -jnp.arange(8.0)   # backtracking step lengths 1 .. 1/128
_TIE = 1e-12        # relative cost tolerance: prefer the longest step among ties


class Recruitment(NamedTuple):
    activation: jax.Array   # (T, M)
    force: jax.Array        # (T, M) a * fmax + fp, N
    residual: jax.Array     # (T, J) tau - R force, Nm
    cost: jax.Array         # (T,) sum a^2 + w ||residual||^2


def smooth_max(x, temperature, axis=None):
    """Log-sum-exp smooth maximum: max(x) <= out <= max(x) + temperature * log(n)."""
    return temperature * jax.nn.logsumexp(x / temperature, axis=axis)


def _cost(a, B, d, w):
    c = d - B @ a
    return a @ a + w * (c @ c)


def _half_grad(a, B, d, w):
    return a - w * (B.T @ (d - B @ a))


def _newton_inverse(B, free, w):
    """r -> (I + w Bp^T Bp)^{-1} r with Bp = B restricted to the free columns."""
    Bp = B * free
    K = Bp @ Bp.T + jnp.eye(B.shape[0]) / w
    fac = cho_factor(K)
    return lambda r: r - Bp.T @ cho_solve(fac, Bp @ r)


def _iterate(a, B, d, w):
    """One projected Newton iteration with vectorised backtracking."""
    h = _half_grad(a, B, d, w)
    hdiag = 1.0 + w * jnp.sum(B * B, axis=0)
    eps = jnp.minimum(EPS_ACTIVE, jnp.max(jnp.abs(a - jnp.clip(a - h / hdiag, 0.0, 1.0))))
    fix_lo = (a <= eps) & (h > 0)
    fix_hi = (a >= 1.0 - eps) & (h < 0)
    free = ~(fix_lo | fix_hi)
    a_snap = jnp.where(fix_lo, 0.0, jnp.where(fix_hi, 1.0, a))
    hs = jnp.where(free, _half_grad(a_snap, B, d, w), 0.0)
    step = jnp.where(free, -_newton_inverse(B, free, w)(hs), a_snap - a)
    cand = jnp.clip(a[None] + _STEPS[:, None] * step[None], 0.0, 1.0)
    cand = jnp.concatenate([cand, a[None]])          # t = 0 keeps the cost monotone
    costs = jax.vmap(_cost, (0, None, None, None))(cand, B, d, w)
    ok = costs <= jnp.min(costs) * (1.0 + _TIE)
    return cand[jnp.argmax(ok)]


def _solve_frame(tau, R, fmax, fp, w, iters):
    fmax = jnp.maximum(fmax, FMAX_FLOOR)
    B = R * fmax[None, :]
    d = tau - R @ fp

    # forward solve, no gradients
    Bs, ds, ws = jax.lax.stop_gradient((B, d, w))
    allfree = jnp.ones(B.shape[1], bool)
    a0 = jnp.clip(-_newton_inverse(Bs, allfree, ws)(_half_grad(jnp.zeros(B.shape[1]), Bs, ds, ws)), 0.0, 1.0)
    a_star = jax.lax.fori_loop(0, iters, lambda _, a: _iterate(a, Bs, ds, ws), a0)
    a_star = jax.lax.stop_gradient(a_star)

    # differentiable polish: one Newton correction on the final free set
    free = (a_star > 0.0) & (a_star < 1.0)
    hs = jnp.where(free, _half_grad(a_star, B, d, w), 0.0)
    delta = -_newton_inverse(Bs, free, ws)(hs)
    a = jnp.clip(a_star + jax.lax.stop_gradient(delta), 0.0, 1.0) + (delta - jax.lax.stop_gradient(delta))

    force = a * fmax + fp
    res = tau - R @ force
    return Recruitment(a, force, res, a @ a + w * (res @ res))


def _recruit(tau, R, fmax, fp, w, iters):
    tau, R, fmax, fp = (jnp.asarray(x, jnp.float64) for x in (tau, R, fmax, fp))
    if tau.ndim == 1:
        return _solve_frame(tau, R, fmax, fp, w, iters)
    T = tau.shape[0]
    R = jnp.broadcast_to(R, (T,) + R.shape[-2:])
    fmax = jnp.broadcast_to(fmax, (T, R.shape[-1]))
    fp = jnp.broadcast_to(fp, (T, R.shape[-1]))
    return jax.vmap(_solve_frame, (0, 0, 0, 0, None, None))(tau, R, fmax, fp, w, iters)


_recruit_jit = jax.jit(_recruit, static_argnames="iters")


def recruit(tau, R, fmax, fp, w=100.0, iters=30):
    """Static-optimization muscle recruitment, batched over frames.

    tau (T, J) desired joint torques [Nm]; R (T, J, M) moment arms [m];
    fmax (T, M) active capacity F0 * FL * FV [N], floored at FMAX_FLOOR;
    fp (T, M) passive forces [N]. A single frame without the T axis is accepted;
    R, fmax, fp without a T axis are broadcast over frames. w > 0 is the residual
    weight, iters the fixed projected-Newton iteration count. Differentiable
    (jax.grad / vmap / jit) w.r.t. tau, R, fmax, fp and w.
    """
    return _recruit_jit(tau, R, fmax, fp, w, iters)
