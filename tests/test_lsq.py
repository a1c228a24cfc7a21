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
    f = lambda b, lim: jnp.sum(box_lsq(jnp.asarray(A), b, -lim, lim, ridge=0.0) ** 2)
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


def test_spd_solve_gradient_matches_central_differences():
    """spd_solve's hand-written derivative (the factor reused, K_bar on the lower triangle that
    the factorization reads) against float64 central differences in every entry of K and r,
    vmapped, with K not symmetric above the diagonal."""
    from exojax.linalg import spd_solve
    rng = np.random.default_rng(4)
    A = rng.normal(size=(3, 6, 6))
    K = A @ A.transpose(0, 2, 1) + 3 * np.eye(6) + np.triu(rng.normal(size=(3, 6, 6)), 1)
    r, w = rng.normal(size=(3, 6)), rng.normal(size=(3, 6))
    f = jax.jit(lambda K, r: jnp.sum(jnp.sin(jax.vmap(spd_solve)(K, r)) * w))
    gK, gr = jax.grad(f, argnums=(0, 1))(K, r)
    h = 1e-6
    for arg, g in ((0, gK), (1, gr)):
        x = (K, r)[arg]
        fd = np.zeros(x.shape)
        for i in np.ndindex(x.shape):
            e = np.zeros(x.shape)
            e[i] = h
            hi, lo = [list((K, r)) for _ in range(2)]
            hi[arg], lo[arg] = x + e, x - e
            fd[i] = (f(*hi) - f(*lo)) / (2 * h)
        np.testing.assert_allclose(np.asarray(g), fd, rtol=0, atol=1e-8 * np.abs(fd).max())
    assert np.abs(np.triu(np.asarray(gK), 1)).max() == 0.0     # the upper triangle is not read


class _Static:
    hip_knee_rows = tuple(range(8))


def _controller_problem(rng):
    """A random MIC/MAC problem with the controllers' shapes and magnitudes: actuator arms M_A
    (6, 6), strap-to-exo arms M_SE (6, 12), strap-to-human arms M_SH (8, 12) (m), strap forces
    (4, 3) and human hip/knee torques (8,)."""
    M_A = rng.normal(size=(6, 6)) * 0.08
    M_SE = rng.normal(size=(6, 12)) * 0.3
    M_SH = rng.normal(size=(8, 12)) * 0.3
    return M_A, M_SE, M_SH, rng.normal(size=(4, 3)) * 300.0, rng.normal(size=8) * 150.0


def _bvls(A, b, lim, ridge=1e-9):
    """scipy's BVLS on the controllers' problem, their ridge (ridge tr(A^T A)/n |x|^2) included."""
    n = A.shape[1]
    R = np.sqrt(ridge * np.trace(A.T @ A) / n) * np.eye(n)
    return lsq_linear(np.vstack([A, R]), np.concatenate([b, np.zeros(n)]), bounds=(-lim, lim),
                      method="bvls", tol=1e-14).x


def _scipy_mic(M_A, M_SE, f, lim):
    return _bvls(M_A, M_SE @ f.reshape(-1), lim)


def _scipy_mac(design, M_A, M_SE, M_SH, tau, lim):
    """Eq. 7 with the least-K^-1-norm strap forces (controllers.py): y = K^-1/2 F minimises |y|
    subject to M K^1/2 y = tau on the MAC rows (numpy's minimum-norm lstsq), then BVLS."""
    from exojax.exo.controllers import MAC_ROWS, strap_stiffness
    rows = [4 * s + i for s in range(2) for i in MAC_ROWS]
    sk = np.sqrt(np.asarray(strap_stiffness(design)))
    y = np.linalg.lstsq(M_SH[rows] * sk, tau[rows], rcond=None)[0]
    FS = sk * y
    return FS, _bvls(M_A, -M_SE @ FS, lim)


def test_mac_strap_forces_are_the_least_compliance_norm_solution():
    """F'_S against numpy's minimum-norm solve in y = K^-1/2 F on 40 random problems (to 1e-5:
    MAC_RIDGE, 1e-9 of trace(M K M^T), times that matrix's condition, ~1e3 with K's 100:1 axes)."""
    from exojax.exo.controllers import mac_strap_forces
    from exojax.exo.design import default_design
    design = default_design()
    rng = np.random.default_rng(7)
    for _ in range(40):
        _, _, M_SH, _, tau = _controller_problem(rng)
        FS_ref, _ = _scipy_mac(design, np.eye(6), np.zeros((6, 12)), M_SH, tau, 4000.0)
        FS = np.asarray(mac_strap_forces(design, jnp.asarray(tau), jnp.asarray(M_SH)))
        np.testing.assert_allclose(FS, FS_ref, rtol=0, atol=1e-5 * np.abs(FS_ref).max())


def test_mic_and_mac_solves_match_scipy():
    """controllers.actuator_forces against scipy's BVLS on 40 random problems, many saturated:
    forces within 1 mN and +-4000 N, cost within 1e-10 |b|^2 (the controllers' 1e-9 ridge). MAC's
    box solve is checked on its own strap forces F'_S (their least-norm solve is tested above)."""
    from exojax.exo.controllers import actuator_forces, mac_strap_forces
    from exojax.exo.design import default_design
    design = default_design()
    rng = np.random.default_rng(7)
    mic = jax.jit(lambda M_A, M_SE, f: actuator_forces("mic", design, _Static, M_A, M_SE, f, None, None))
    mac = jax.jit(lambda M_A, M_SE, M_SH, tau: actuator_forces(
        "mac", design, _Static, M_A, M_SE, None, lambda: tau, lambda: M_SH))
    saturated = 0
    for _ in range(40):
        M_A, M_SE, M_SH, f, tau = _controller_problem(rng)
        FS = np.asarray(mac_strap_forces(design, jnp.asarray(tau), jnp.asarray(M_SH)))
        b_mac = -M_SE @ FS
        for x, ref, b in ((mic(M_A, M_SE, f), _scipy_mic(M_A, M_SE, f, 4000.0), M_SE @ f.reshape(-1)),
                          (mac(M_A, M_SE, M_SH, tau), _bvls(M_A, b_mac, 4000.0), b_mac)):
            x = np.asarray(x)
            assert np.all(np.abs(x) <= 4000 + 1e-9), x
            assert np.sum((M_A @ x - b) ** 2) <= np.sum((M_A @ ref - b) ** 2) + 1e-10 * (b @ b)
            np.testing.assert_allclose(x, ref, rtol=0, atol=1e-3)
            saturated += np.any(np.abs(ref) > 3999.999)
    assert saturated > 5
