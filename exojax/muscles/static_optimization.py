"""Muscle recruitment by static optimization (Zhou & Chen).

Per time frame we solve

    min_a  sum_i a_i^2 + w * ||C||^2,   C = tau - R (a * fmax + fp),   0 <= a <= 1

(the paper's sum (f_i / f_i^max)^2 + w C^T C with p = 2, w = 100, written in
activations). With B = R diag(fmax) and d = tau - R fp this is the bound
constrained linear least-squares problem ||[I; sqrt(w) B] a - [0; sqrt(w) d]||^2.

Forward solve (no gradients, iteration counts fixed per pass so it is jit / vmap /
scan friendly): a first pass of FAST = 18 interior-point and 2 projected-Newton
iterations, whose result is kept on every frame where it meets the optimality
conditions to rounding (``_kkt_ok``; then it is the exact minimiser of a problem
whose linear term differs by at most that tolerance, and since Q >= I below, the
activations by at most as much). Only if some frame fails does the full solve
run (for those frames): `iters` iterations in total, the last iters // 5 (at
least one) projected-Newton iterations, the rest interior-point iterations,
continuing the first pass's interior point. On the four default cases every
frame passes the first pass (20 iterations instead of 30: 37 % less time).

* Mehrotra predictor-corrector primal-dual interior point for the box QP.
  Its Newton system (D + w B^T B) da = r with D diagonal is solved with the
  Woodbury identity, i.e. one J x J Cholesky of I/w + B D^{-1} B^T per
  iteration instead of an M x M one (J ~ 14 << M ~ 80); that matrix is >= I/w,
  so the factorisation never fails. Being a Newton method it is insensitive to
  the bad scaling (w (R fmax)^2 ~ 1e6 vs 1) and its iteration count hardly
  depends on how many bounds are active. The iterates stay strictly inside
  the box, so its divisions are safe (and never differentiated).
* Projected Newton / active-set iterations (Bertsekas 1982) then identify the
  active set exactly and land on the exact solution. Candidates per iteration:
  the Bertsekas projected arc P(a + t p) (variables within eps of a bound with
  the gradient pushing outward fixed, Newton step on the free set, t = 1 ..
  1/128), the longest feasible step along p, the reduced-KKT point for the
  active-set guess {a - g/2 outside [0, 1]} (exact once the guess is right;
  the shrinking Bertsekas eps alone is slow on nearly degenerate frames), and
  a itself. The best by the exactly computed cost change is taken, so the
  cost never increases. Projected Newton alone from a cold start needs 40-60+
  iterations here (projection wrecks the ill-conditioned Newton steps), which
  is why the interior point goes first.

Measured on realistic random frames (M = 40/J = 7 and M = 80/J = 14, 10-30 %
of frames beyond capacity with a = 1 and large residuals, ~40 % of the
activations at a = 0; 10,000 frames): 18-20 total iterations reach 1e-10
relative cost on every frame, 22 reach machine precision (cost ~1e-15,
activations ~1e-14) on every frame. The default iters = 30 keeps a margin.

Differentiation: implicit differentiation through the identified active set.
After the stop_gradient'ed solve a*, one Newton correction on the final free
set F (0 < a* < 1) is built from the differentiable inputs:

    a = a* + (delta - stop_gradient(delta)),
    delta_F = -H_FF^{-1} g_F(a*; tau, R, fmax, fp, w),   delta_B = 0

with H_FF (the Woodbury factor) held constant. The value is exactly a*, the
derivative is da_F = -H_FF^{-1} dg_F, da_B = 0: the implicit-function-theorem
derivative of the reduced KKT system on F with the bounded variables fixed at
their bounds. It is exact wherever the active set is locally constant (central
finite differences agree to ~1e-9 relative, tests/test_recruitment.py), costs
one extra J x J solve, and needs no custom_vjp. At a switching point (a free
variable reaching a bound) the true derivative jumps; this gives one side.
"""
from typing import NamedTuple

import jax
import jax.numpy as jnp

import exojax  # noqa: F401  (x64 + compile cache)
from exojax.linalg import cho_solve, cholesky
from exojax.stored import serializable

FMAX_FLOOR = 1e-3   # N; floor on the active capacity (also guards negative inputs)
EPS_ACTIVE = 1e-3   # Bertsekas epsilon for the near-bound (fixed) set
MU_MIN = 1e-13      # lower bound on the interior-point centering target
_STEPS = 2.0 ** -jnp.arange(8.0)   # backtracking step lengths 1 .. 1/128
FAST = (18, 2)      # interior-point and projected-Newton iterations of the first pass
KKT_TOL = 1e-13     # optimality test of the first pass, relative to the magnitude of the gradient's terms


@serializable
class Recruitment(NamedTuple):
    activation: jax.Array   # (T, M)
    force: jax.Array        # (T, M) a * fmax + fp, N
    residual: jax.Array     # (T, J) tau - R force, Nm
    cost: jax.Array         # (T,) sum a^2 + w ||residual||^2


def smooth_max(x, temperature, axis=None):
    """Log-sum-exp smooth maximum: max(x) <= out <= max(x) + temperature * log(n)."""
    return temperature * jax.nn.logsumexp(x / temperature, axis=axis)


def _half_grad(a, B, d, w):
    # half the cost gradient: Q a + c with Q = I + w B^T B, c = -w B^T d
    return a - w * (B.T @ (d - B @ a))


def _woodbury(B, dinv, w):
    """r -> (diag(1/dinv) + w B^T B)^{-1} r via one J x J Cholesky."""
    BD = B * dinv
    L = cholesky(BD @ B.T + jnp.eye(B.shape[0]) / w)
    return lambda r: dinv * r - BD.T @ cho_solve(L, BD @ r)


def _newton_inverse(B, free, w):
    """r -> (I + w Bp^T Bp)^{-1} r, Bp = B restricted to the free columns.

    This is the free-set Newton matrix with identity rows for the fixed set."""
    return _woodbury(B * free, jnp.ones(B.shape[1]), w)


# --- primal-dual interior point (Mehrotra predictor-corrector) -------------

def _ipm_init(B, d, w):
    a = jnp.full(B.shape[1], 0.5)
    g = _half_grad(a, B, d, w)
    k = 1.0 + jnp.max(jnp.abs(g))
    # dual feasible start: z - y = g
    return a, 1.0 - a, jnp.maximum(g, 0.0) + k, jnp.maximum(-g, 0.0) + k


def _to_boundary(x, dx, frac=0.995):
    r = jnp.where(dx < 0, -x / jnp.where(dx < 0, dx, -1.0), jnp.inf)
    return jnp.minimum(1.0, frac * jnp.min(r))


def _ipm_iter(state, B, d, w):
    # a: activations, s = 1 - a (kept separately for accuracy near a = 1),
    # z, y: multipliers of a >= 0 and a <= 1; all strictly positive.
    a, s, z, y = state
    rd = _half_grad(a, B, d, w) - z + y
    mu = (a @ z + s @ y) / (2 * a.shape[0])
    solve = _woodbury(B, 1.0 / (1.0 + z / a + y / s), w)

    def direction(rz, ry):
        da = solve(-rd - rz / a + ry / s)
        return da, (-rz - z * da) / a, (-ry + y * da) / s

    def step_length(da, dz, dy):
        return jnp.minimum(jnp.minimum(_to_boundary(a, da), _to_boundary(s, -da)),
                           jnp.minimum(_to_boundary(z, dz), _to_boundary(y, dy)))

    da, dz, dy = direction(a * z, s * y)                       # predictor
    al = step_length(da, dz, dy)
    mu_aff = ((a + al * da) @ (z + al * dz) + (s - al * da) @ (y + al * dy)) / (2 * a.shape[0])
    smu = jnp.maximum(mu * (mu_aff / mu) ** 3, MU_MIN)
    da, dz, dy = direction(a * z + da * dz - smu, s * y - da * dy - smu)   # corrector
    al = step_length(da, dz, dy)
    return a + al * da, s - al * da, z + al * dz, y + al * dy


# --- projected Newton (Bertsekas) finishing iterations ---------------------

def _pn_iter(a, B, d, w):
    h = _half_grad(a, B, d, w)
    hdiag = 1.0 + w * jnp.sum(B * B, axis=0)
    eps = jnp.minimum(EPS_ACTIVE, jnp.max(jnp.abs(a - jnp.clip(a - h / hdiag, 0.0, 1.0))))
    fixed = ((a <= eps) & (h > 0)) | ((a >= 1.0 - eps) & (h < 0))
    free = ~fixed
    # Bertsekas direction: Newton on the free set, scaled gradient on the fixed set
    step = jnp.where(free, -_newton_inverse(B, free, w)(jnp.where(free, h, 0.0)), -h / hdiag)
    ratio = jnp.where(step > 0, (1.0 - a) / jnp.where(step > 0, step, 1.0),
                      jnp.where(step < 0, -a / jnp.where(step < 0, step, -1.0), jnp.inf))
    tmax = jnp.clip(jnp.min(jnp.where(free, ratio, jnp.inf)), 0.0, 1.0)
    # active-set guess from the unscaled projected gradient step a - h (Q >= I;
    # primal-dual active-set rule): snap onto the bounds and solve the reduced
    # KKT system on the rest. Lands on the solution once the guess is right;
    # Bertsekas' shrinking eps alone is slow on nearly degenerate frames.
    lo = a - h <= 0.0
    hi = a - h >= 1.0
    free_s = ~(lo | hi)
    a_snap = jnp.where(lo, 0.0, jnp.where(hi, 1.0, a))
    hs = jnp.where(free_s, _half_grad(a_snap, B, d, w), 0.0)
    a_kkt = jnp.clip(a_snap - _newton_inverse(B, free_s, w)(hs), 0.0, 1.0)
    # candidates: projected arc P(a + t step), the longest feasible step along
    # the free-set direction, the snapped KKT point, and a itself (monotone)
    cand = jnp.concatenate([jnp.clip(a[None] + _STEPS[:, None] * step[None], 0.0, 1.0),
                            jnp.clip(a + tmax * step, 0.0, 1.0)[None], a_kkt[None], a[None]])
    # exact cost change f(a + p) - f(a) = 2 h.p + p.p + w |B p|^2, accurate
    # for small p (no cancellation against the full cost); longest step wins ties
    p = cand - a[None]
    bp = p @ B.T
    dcost = 2.0 * p @ h + jnp.sum(p * p, 1) + w * jnp.sum(bp * bp, 1)
    return cand[jnp.argmin(dcost)]


def _kkt_ok(a, B, d, w):
    """Whether a meets the box QP's optimality conditions to rounding: h = 0 where 0 < a < 1,
    h >= 0 at a = 0, h <= 0 at a = 1, within KKT_TOL times the magnitude of the terms of h."""
    h = _half_grad(a, B, d, w)
    tol = KKT_TOL * (1.0 + w * (jnp.abs(B).T @ (jnp.abs(d) + jnp.abs(B) @ a)))
    return jnp.all(jnp.where(a <= 0.0, h >= -tol, jnp.where(a >= 1.0, h <= tol, jnp.abs(h) <= tol)))


def _ipm(state, B, d, w, n):
    return jax.lax.fori_loop(0, n, lambda _, s: _ipm_iter(s, B, d, w), state)


def _pn(state, B, d, w, n):
    a = jnp.clip(jnp.nan_to_num(state[0], nan=0.5), 0.0, 1.0)
    return jax.lax.fori_loop(0, n, lambda _, a: _pn_iter(a, B, d, w), a)


def _first_pass(B, d, w):
    st = _ipm(_ipm_init(B, d, w), B, d, w, FAST[0])
    a = _pn(st, B, d, w, FAST[1])
    return st, a, _kkt_ok(a, B, d, w)


def _solve(B, d, w, iters):
    """Activations (T, M) of the frames' box QPs (no gradients): iters - iters // 5 interior-point
    iterations, then iters // 5 (at least one) projected-Newton ones; the frames that the first
    pass (FAST) already certifies optimal stop there."""
    n_pn = max(1, iters // 5)
    n_ipm = iters - n_pn
    if n_ipm <= FAST[0]:   # too few iterations for a first pass
        st = jax.vmap(_ipm_init, (0, 0, None))(B, d, w)
        st = jax.vmap(_ipm, (0, 0, 0, None, None))(st, B, d, w, n_ipm)
        return jax.vmap(_pn, (0, 0, 0, None, None))(st, B, d, w, n_pn)
    st, a, ok = jax.vmap(_first_pass, (0, 0, None))(B, d, w)

    def rest(carry):   # the rest of the full solve, for the frames not certified
        _, a, st = carry
        st = jax.vmap(_ipm, (0, 0, 0, None, None))(st, B, d, w, n_ipm - FAST[0])
        full = jax.vmap(_pn, (0, 0, 0, None, None))(st, B, d, w, n_pn)
        return jnp.bool_(True), jnp.where(ok[:, None], a, full), st
    # a loop that runs once, only when some frame needs it: under an outer vmap a cond would run
    # its branch for every design, a batched loop runs while any lane needs it (its state is in
    # the carry, so that XLA does not hoist the work out of the loop as invariant)
    return jax.lax.while_loop(lambda c: ~c[0], rest, (jnp.all(ok), a, st))[1]


def _polish(a_star, B, Bs, d, tau, R, fmax, fp, w):
    """The differentiable polish: one Newton correction on the final free set with the Newton
    matrix held constant (value a*, implicit-function-theorem gradient)."""
    free = (a_star > 0.0) & (a_star < 1.0)
    hs = jnp.where(free, _half_grad(a_star, B, d, w), 0.0)
    delta = -_newton_inverse(Bs, free, jax.lax.stop_gradient(w))(hs)
    a = a_star + (delta - jax.lax.stop_gradient(delta))   # value a*, gradient d(delta)
    force = a * fmax + fp
    res = tau - R @ force
    return Recruitment(a, force, res, a @ a + w * (res @ res))


def _solve_frames(tau, R, fmax, fp, w, iters):
    fmax = jnp.maximum(fmax, FMAX_FLOOR)
    B = R * fmax[:, None, :]
    d = tau - jnp.einsum("tjm,tm->tj", R, fp)
    Bs, ds, ws = jax.lax.stop_gradient((B, d, w))
    a_star = jax.lax.stop_gradient(_solve(Bs, ds, ws, iters))
    return jax.vmap(_polish, (0,) * 8 + (None,))(a_star, B, Bs, d, tau, R, fmax, fp, w)


def _recruit(tau, R, fmax, fp, w, iters, chunk=None):
    tau, R, fmax, fp = (jnp.asarray(x, jnp.float64) for x in (tau, R, fmax, fp))
    if tau.ndim == 1:
        out = _recruit(tau[None], R, fmax, fp, w, iters)
        return jax.tree_util.tree_map(lambda y: y[0], out)
    T = tau.shape[0]
    R = jnp.broadcast_to(R, (T,) + R.shape[-2:])
    fmax = jnp.broadcast_to(fmax, (T, R.shape[-1]))
    fp = jnp.broadcast_to(fp, (T, R.shape[-1]))
    if chunk is None or T <= chunk:
        return _solve_frames(tau, R, fmax, fp, w, iters)
    # frames in chunks, one after the other, so that the solver's working set stays in cache
    # under a large outer vmap (designs); the last frame pads the last chunk
    n = -(-T // chunk)
    parts = [jnp.concatenate([x, jnp.repeat(x[-1:], n * chunk - T, 0)]).reshape((n, chunk) + x.shape[1:])
             for x in (tau, R, fmax, fp)]
    out = jax.lax.map(lambda xs: _solve_frames(*xs, w, iters), parts)
    return jax.tree_util.tree_map(lambda y: y.reshape((n * chunk,) + y.shape[2:])[:T], out)


_recruit_jit = jax.jit(_recruit, static_argnames=("iters", "chunk"))


def recruit(tau, R, fmax, fp, w=100.0, iters=30, chunk=None):
    """Static-optimization muscle recruitment, batched over frames.

    tau (T, J) desired joint torques [Nm]; R (T, J, M) moment arms [m];
    fmax (T, M) active capacity F0 * FL * FV [N], floored at FMAX_FLOOR;
    fp (T, M) passive forces [N]. A single frame without the T axis is accepted;
    R, fmax, fp without a T axis are broadcast over frames. w > 0 is the residual
    weight, iters the fixed total iteration count (interior point + projected
    Newton, see the module docstring). chunk: solve the frames this many at a time (lax.map),
    for large outer vmaps; None: all at once. Differentiable (jax.grad / vmap / jit) w.r.t.
    tau, R, fmax, fp and w.
    """
    return _recruit_jit(tau, R, fmax, fp, w, iters, chunk)
