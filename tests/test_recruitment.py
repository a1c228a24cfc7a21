import time

import exojax  # noqa: F401  (x64)
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import lsq_linear

from exojax.muscles import static_optimization as so
from exojax.muscles.static_optimization import FMAX_FLOOR, Recruitment, recruit, smooth_max

from exojax.synthetic import make_problem

W = 100.0




@pytest.fixture(scope="module")
def prob():
    tau, R, fmax, fp = make_problem()
    return tau, R, fmax, fp, recruit(tau, R, fmax, fp, w=W)


def half_grad(a, tau, R, fmax, fp):
    """Half cost gradient and the magnitude of the terms it is summed from
    (rounding scale: C = d - B a cancels)."""
    B = R * np.maximum(fmax, FMAX_FLOOR)[:, None, :]
    d = tau - np.einsum("tjm,tm->tj", R, fp)
    C = d - np.einsum("tjm,tm->tj", B, a)
    wbc = W * np.einsum("tjm,tj->tm", B, C)
    mag = np.abs(d) + np.einsum("tjm,tm->tj", np.abs(B), a)
    scale = np.abs(a) + W * np.einsum("tjm,tj->tm", np.abs(B), mag)
    return a - wbc, scale


def test_matches_bvls(prob):
    tau, R, fmax, fp, r = prob
    a = np.asarray(r.activation)
    assert isinstance(r, Recruitment)
    assert r.activation.shape == fmax.shape and r.force.shape == fmax.shape
    assert r.residual.shape == tau.shape and r.cost.shape == (tau.shape[0],)
    M = a.shape[1]
    for t in range(tau.shape[0]):
        B = R[t] * np.maximum(fmax[t], FMAX_FLOOR)
        d = tau[t] - R[t] @ fp[t]
        A = np.vstack([np.eye(M), np.sqrt(W) * B])
        b = np.concatenate([np.zeros(M), np.sqrt(W) * d])
        s = lsq_linear(A, b, bounds=(0.0, 1.0), method="bvls", tol=1e-15, max_iter=1000)
        np.testing.assert_allclose(a[t], s.x, rtol=0, atol=1e-8)
        np.testing.assert_allclose(float(r.cost[t]), 2.0 * s.cost, rtol=1e-10)
    # the problem exercises both bounds and large residuals
    assert np.sum(a == 1.0) > 5 and np.sum(a == 0.0) > 50
    assert np.abs(np.asarray(r.residual[:3])).max() > 50.0
    # consistency of the returned quantities
    force = a * np.maximum(fmax, FMAX_FLOOR) + fp
    np.testing.assert_allclose(r.force, force, rtol=1e-12)
    res = tau - np.einsum("tjm,tm->tj", R, force)
    np.testing.assert_allclose(r.residual, res, atol=1e-9)
    np.testing.assert_allclose(r.cost, np.sum(a * a, 1) + W * np.sum(res * res, 1), rtol=1e-12)


def test_kkt_and_bounds(prob):
    tau, R, fmax, fp, r = prob
    a = np.asarray(r.activation)
    assert np.all(a >= 0.0) and np.all(a <= 1.0)
    h, scale = half_grad(a, tau, R, fmax, fp)
    free = (a > 0) & (a < 1)
    assert np.max(np.abs(h[free]) / scale[free]) < 1e-13
    assert np.all(h[a == 0] >= -1e-13 * scale[a == 0])   # gradient pushes below 0
    assert np.all(h[a == 1] <= 1e-13 * scale[a == 1])    # gradient pushes above 1


def _frames(tau, R, fmax, fp):
    B = R * np.maximum(fmax, FMAX_FLOOR)[:, None, :]
    return jnp.asarray(B), jnp.asarray(tau - np.einsum("tjm,tm->tj", R, fp))


def test_first_pass_certificate_and_fallback(prob, monkeypatch):
    """The first pass's optimality test accepts the optimum and rejects points 1e-6 off it; with
    a first pass too short to pass anywhere, the full solve runs and gives the same optimum,
    also under an outer vmap (designs)."""
    tau, R, fmax, fp, r = prob
    B, d = _frames(tau, R, fmax, fp)
    a = jnp.asarray(r.activation)
    ok = jax.vmap(so._kkt_ok, (0, 0, 0, None))(a, B, d, W)
    assert bool(jnp.all(ok))
    t, m = np.argwhere((np.asarray(a) > 1e-3) & (np.asarray(a) < 1 - 1e-3))[0]
    t0, m0 = np.argwhere(np.asarray(a) == 0.0)[0]
    for (ti, mi), da in (((t, m), 1e-6), ((t, m), -1e-6), ((t0, m0), 1e-6)):
        assert not bool(so._kkt_ok(a[ti].at[mi].add(da), B[ti], d[ti], W))
    first = jax.vmap(so._first_pass, (0, 0, None))(B, d, W)
    assert bool(jnp.all(first[2]))    # realistic frames: the first pass is enough
    np.testing.assert_allclose(first[1], a, atol=1e-12)

    monkeypatch.setattr(so, "FAST", (4, 1))    # fails on every frame: the full solve runs
    assert not bool(jnp.any(jax.vmap(so._first_pass, (0, 0, None))(B, d, W)[2]))
    full = jax.jit(lambda B, d: so._solve(B, d, W, 30))(B, d)
    np.testing.assert_allclose(full, a, atol=1e-12)
    # designs under vmap: each gets its own optimum (d = 0: a = 0)
    both = jax.jit(jax.vmap(lambda B, d: so._solve(B, d, W, 30)))(jnp.stack([B, B]), jnp.stack([d, 0 * d]))
    np.testing.assert_allclose(both[0], a, atol=1e-12)
    np.testing.assert_allclose(both[1], 0.0, atol=1e-12)


def test_single_frame_and_broadcast(prob):
    tau, R, fmax, fp, r = prob
    r1 = recruit(tau[4], R[4], fmax[4], fp[4])
    assert r1.activation.shape == (fmax.shape[1],) and r1.cost.shape == ()
    np.testing.assert_allclose(r1.activation, r.activation[4], atol=1e-13)
    rb = recruit(tau, R[0], fmax[0], fp[0])   # shared R, fmax, fp across frames
    assert rb.activation.shape == fmax.shape
    np.testing.assert_allclose(rb.activation[0], r.activation[0], atol=1e-13)


def test_frames_in_chunks_equal_all_at_once(prob):
    """chunk (lax.map over frame blocks, the last one padded) changes the schedule, not the result
    or its gradient."""
    tau, R, fmax, fp, r = prob
    chunk = 5
    assert len(tau) % chunk                   # a partial last chunk
    rc = recruit(tau, R, fmax, fp, w=W, chunk=chunk)
    np.testing.assert_allclose(rc.activation, r.activation, atol=1e-12)
    np.testing.assert_allclose(rc.cost, r.cost, rtol=1e-12)
    grads = [jax.grad(lambda t, c=c: jnp.sum(recruit(t, R, fmax, fp, w=W, chunk=c).activation ** 2))(tau)
             for c in (None, chunk)]
    np.testing.assert_allclose(grads[1], grads[0], atol=1e-9 * float(jnp.max(jnp.abs(grads[0]))))


def _loss(tau, R, fmax, fp, wts):
    return jnp.sum(wts[:, None] * recruit(tau, R, fmax, fp).activation ** 2)


_loss_grad = jax.jit(jax.grad(_loss, argnums=(0, 1, 2, 3)))
_loss_jit = jax.jit(_loss)


def _active(tau, R, fmax, fp):
    a = np.asarray(recruit(tau, R, fmax, fp).activation)
    return (a == 0.0), (a == 1.0)


def test_grad_matches_finite_differences(prob):
    """Directional derivatives of sum a^2 (over frames) vs central differences."""
    tau, R, fmax, fp, _ = prob
    inputs = (tau, R, fmax, fp)
    T = tau.shape[0]
    rng = np.random.default_rng(1)
    eps = 1e-6
    errs = {}
    for i, name in enumerate(("tau", "R", "fmax", "fp")):
        v = rng.standard_normal(inputs[i].shape) * np.abs(inputs[i])   # relative step eps
        args = lambda x: inputs[:i] + (x,) + inputs[i + 1:]
        # keep frames whose active set is the same at x - eps v and x + eps v
        base = _active(*inputs)
        same = np.ones(T, bool)
        for sgn in (-1.0, 1.0):
            pert = _active(*args(inputs[i] + sgn * eps * v))
            same &= np.all(pert[0] == base[0], 1) & np.all(pert[1] == base[1], 1)
        assert same[:3].any() and same.sum() >= T // 2   # saturated frames included
        wts = jnp.asarray(same, jnp.float64)
        g = _loss_grad(*(jnp.asarray(x) for x in inputs), wts)[i]
        assert np.all(np.isfinite(g))
        ad = float(jnp.sum(g * v))
        fd = (float(_loss_jit(*args(inputs[i] + eps * v), wts))
              - float(_loss_jit(*args(inputs[i] - eps * v), wts))) / (2 * eps)
        errs[name] = abs(ad - fd) / abs(fd)
        assert errs[name] < 1e-4, (name, ad, fd)
    print("\nFD relative error: " + ", ".join(f"{k} {e:.1e}" for k, e in errs.items()))


def test_grad_safe_numerics(prob):
    tau, R, fmax, fp, _ = prob
    R, fmax = R.copy(), fmax.copy()
    R[:, :, 0] = 0.0           # muscle spanning no joint
    fmax[:, 1] = 0.0           # no active capacity
    fmax[:, 2] = -1.0          # bad input, floored
    tau = tau.copy()
    tau[5] = 0.0
    fp = fp.copy()
    fp[5] = 0.0                # nothing to do: a = 0 everywhere
    r = recruit(tau, R, fmax, fp)
    assert all(np.all(np.isfinite(np.asarray(x))) for x in r)
    assert np.max(np.asarray(r.activation[5])) < 1e-12
    grads = _loss_grad(jnp.asarray(tau), jnp.asarray(R), jnp.asarray(fmax), jnp.asarray(fp), jnp.ones(tau.shape[0]))
    assert all(np.all(np.isfinite(np.asarray(g))) for g in grads)


def test_vmap_designs_and_timing():
    tau, R, fmax, fp = make_problem(seed=2, T=500, sat_frames=50)
    scales = jnp.array([0.8, 1.0, 1.25])          # e.g. exo assistance designs
    f = jax.jit(jax.vmap(lambda s: recruit(tau * s, R, fmax, fp)))
    t0 = time.perf_counter()
    out = jax.block_until_ready(f(scales))
    t1 = time.perf_counter()
    jax.block_until_ready(f(scales))
    t2 = time.perf_counter()
    assert out.activation.shape == (3,) + fmax.shape
    single = recruit(tau * 1.25, R, fmax, fp)
    np.testing.assert_allclose(out.activation[2], single.activation, atol=1e-12)
    print(f"\nT=500 x 3 designs: jit compile+first run {t1 - t0:.2f} s, warm run {t2 - t1:.3f} s")


def test_smooth_max():
    x = jnp.array([[0.1, 0.7, 0.3], [0.9, 0.2, 0.95]])
    for temp in (0.01, 0.1):
        s = smooth_max(x, temp)
        assert float(x.max()) <= float(s) <= float(x.max()) + temp * np.log(x.size) + 1e-15
    s = smooth_max(x, 0.05, axis=1)
    assert s.shape == (2,) and np.all(np.asarray(s) >= np.asarray(x.max(1)))
    g = jax.grad(lambda x: smooth_max(x, 0.05))(x)
    np.testing.assert_allclose(float(jnp.sum(g)), 1.0, rtol=1e-12)
    assert np.all(np.asarray(g) >= 0)
