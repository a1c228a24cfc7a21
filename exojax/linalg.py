"""Small symmetric positive-definite solves in plain jnp ops, instead of LAPACK custom calls.

XLA on CPU runs ``jnp.linalg.solve`` / ``cholesky`` as one LAPACK call per matrix, which under
``vmap`` costs more than the arithmetic, and several independent batched cholesky custom calls
in one XLA CPU program intermittently deadlock the runtime (jax 0.10.2).

``spd_solve`` (fully unrolled, fastest) serves the time loop's 6x6 systems: exo mass matrix,
actuator least squares, MAC strap-force Gram matrix. ``cholesky`` / ``cho_solve`` (loops, a
graph that stays small) serve static optimization, where unrolling its J x J factor made the
compile 4-5x longer for a 1.4x faster solve.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp


def _tiny(x):
    """Smallest positive normal number of x's dtype (a pivot floor that is not 0 in float32)."""
    return jnp.finfo(jnp.result_type(x)).tiny


def _factor(K):
    """Unrolled lower Cholesky factor of K, as a list of rows of scalars (upper part None)."""
    n = K.shape[-1]
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        d = jnp.sqrt(jnp.maximum(K[j, j] - sum(L[j][k] ** 2 for k in range(j)), _tiny(K)))
        L[j][j] = d
        for i in range(j + 1, n):
            L[i][j] = (K[i, j] - sum(L[i][k] * L[j][k] for k in range(j))) / d
    return L


def _substitute(L, r):
    """x with L L^T x = r, unrolled."""
    n = len(L)
    y = []
    for i in range(n):
        y.append((r[i] - sum(L[i][k] * y[k] for k in range(i))) / L[i][i])
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum(L[k][i] * x[k] for k in range(i + 1, n))) / L[i][i]
    return jnp.stack(x)


@jax.custom_vjp
def spd_solve(K, r):
    """x with K x = r for a small SPD matrix K (n, n) (n static) and r (n,); K's lower triangle
    is read. The derivative reuses the factor: r_bar = K^-1 x_bar, K_bar = -r_bar x^T (folded onto
    the lower triangle), instead of reversing the unrolled factorization (7x cheaper in the
    6x6 time loop)."""
    return _substitute(_factor(K), r)


def _spd_solve_fwd(K, r):
    L = _factor(K)
    x = _substitute(L, r)
    return x, (L, x)


def _spd_solve_bwd(res, x_bar):
    L, x = res
    r_bar = _substitute(L, x_bar)
    G = -jnp.outer(r_bar, x)
    K_bar = jnp.tril(G + G.T) - jnp.diag(jnp.diag(G))
    return K_bar, r_bar


spd_solve.defvjp(_spd_solve_fwd, _spd_solve_bwd)


def cholesky(K):
    """Lower Cholesky factor of a small SPD matrix, as a loop over columns (a compact graph:
    static optimization factors J x J matrices, J ~ 10-20, inside its iterations). Columns not
    yet computed are zero, so the full matvecs only pick up the finished ones."""
    n = K.shape[0]
    idx = jnp.arange(n)

    def col(j, L):
        v = K[:, j] - L @ L[j]
        return L.at[:, j].set(jnp.where(idx >= j, v, 0.0) / jnp.sqrt(jnp.maximum(v[j], _tiny(K))))

    return jax.lax.fori_loop(0, n, col, jnp.zeros_like(K))


def cho_solve(L, r):
    """x with L L^T x = r (L from ``cholesky``)."""
    n = L.shape[0]
    y = jax.lax.fori_loop(0, n, lambda j, y: y.at[j].set((r[j] - L[j] @ y) / L[j, j]), jnp.zeros_like(r))
    return jax.lax.fori_loop(0, n, lambda i, x: x.at[n - 1 - i].set(
        (y[n - 1 - i] - L[:, n - 1 - i] @ x) / L[n - 1 - i, n - 1 - i]), jnp.zeros_like(r))
