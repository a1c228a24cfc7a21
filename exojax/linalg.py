"""Small symmetric positive-definite solves in plain jnp ops.

The systems in the time loop are 6x6 (exo mass matrix, actuator least squares, MAC strap-force
Gram matrix). XLA on CPU runs ``jnp.linalg.solve`` as one LAPACK call per matrix, which under
``vmap`` over designs costs more than the arithmetic; an unrolled Cholesky is a few fused
elementwise kernels over the whole batch.
"""
from __future__ import annotations

import jax.numpy as jnp

_TINY = 1e-300


def spd_solve(K, r):
    """x with K x = r for a small SPD matrix K (n, n) (n static) and r (n,)."""
    n = K.shape[-1]
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        d = jnp.sqrt(jnp.maximum(K[j, j] - sum(L[j][k] ** 2 for k in range(j)), _TINY))
        L[j][j] = d
        for i in range(j + 1, n):
            L[i][j] = (K[i, j] - sum(L[i][k] * L[j][k] for k in range(j))) / d
    y = []
    for i in range(n):
        y.append((r[i] - sum(L[i][k] * y[k] for k in range(i))) / L[i][i])
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum(L[k][i] * x[k] for k in range(i + 1, n))) / L[i][i]
    return jnp.stack(x)
