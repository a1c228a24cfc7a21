"""Bounded least squares for the controllers: optimality vs scipy BVLS, gradients vs central differences."""
import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import lsq_linear

from exojax.lsq import box_lsq

solve = jax.jit(lambda A, b, lim: box_lsq(A, b, -lim, lim, ridge=0.0))


def _problem(rng, m):
    A = rng.normal(size=(m, 6)) * rng.uniform(0.01, 0.2, size=6)   # moment arms, m
    return A, rng.normal(size=m) * 300.0                          # torques, Nm


def test_matches_scipy_bvls_including_saturation():
    rng = np.random.default_rng(0)
    saturated = 0
    for _ in range(100):
        A, b = _problem(rng, int(rng.integers(6, 13)))
        x = np.asarray(solve(A, b, 4000.0))
        ref = lsq_linear(A, b, bounds=(-4000, 4000), method="bvls", tol=1e-14).x
        c, c_ref = np.sum((A @ x - b) ** 2), np.sum((A @ ref - b) ** 2)
        assert c <= c_ref * (1 + 1e-10) + 1e-12
        assert np.all(np.abs(x) <= 4000.0 + 1e-9)
        saturated += np.any(np.abs(x) > 3999.999)
    assert saturated > 10     # the bounds were exercised


def test_gradient_matches_central_differences():
    rng = np.random.default_rng(1)
    A, b = _problem(rng, 6)
    b = b * 2.0
    f = lambda b, lim: jnp.sum(box_lsq(jnp.asarray(A), b, -lim, lim, ridge=0.0) ** 2)  # noqa: E731
    x = np.asarray(solve(A, b, 4000.0))
    assert np.any(np.abs(x) > 3999.999) and np.any(np.abs(x) < 3990)   # mixed active set
    g_b, g_lim = jax.grad(f, argnums=(0, 1))(jnp.asarray(b), 4000.0)
    h = 1e-4
    fd = np.array([(f(b + h * e, 4000.0) - f(b - h * e, 4000.0)) / (2 * h) for e in np.eye(6)])
    np.testing.assert_allclose(np.asarray(g_b), fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())
    fd_lim = (f(jnp.asarray(b), 4000.0 + 1e-2) - f(jnp.asarray(b), 4000.0 - 1e-2)) / 2e-2
    np.testing.assert_allclose(float(g_lim), float(fd_lim), rtol=1e-6)


def test_spd_solve_matches_lapack():
    """The unrolled Cholesky used in the time loop agrees with LAPACK, batched, up to cond 1e8."""
    from exojax.linalg import spd_solve
    rng = np.random.default_rng(3)
    conds = (1.0, 1e3, 1e8) * 4
    Ks, rs = [], []
    for cond in conds:
        Q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
        Ks.append(Q @ np.diag(np.geomspace(1.0, 1.0 / cond, 6)) @ Q.T)
        rs.append(rng.normal(size=6))
    Ks, rs = np.array(Ks), np.array(rs)
    x = np.asarray(jax.jit(jax.vmap(spd_solve))(Ks, rs))
    ref = np.linalg.solve(Ks, rs[..., None])[..., 0]
    for k, c in enumerate(conds):   # backward-stable: error ~ eps * cond
        assert np.linalg.norm(x[k] - ref[k]) <= 1e-13 * c * np.linalg.norm(ref[k]), (k, c)
