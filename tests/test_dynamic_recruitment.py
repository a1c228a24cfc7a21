"""Dynamic recruitment (one banded QP over the cycle with activation dynamics): optimality by an
independent KKT certificate (scipy NNLS), the activation-dynamics bounds on every frame, the
static-optimization limit, the block-tridiagonal solve, the LP bounds on an analytic case, and
gradients vs central differences (subject 19: test_dynamic_recruitment_subject19.py)."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import nnls

import exojax  # noqa: F401  (x64)
from exojax.muscles import banded_qp as bq
from exojax.muscles.activation_dynamics import TAU_ACT, TAU_DEACT, make_mesh, violation
from exojax.muscles.dynamic_optimization import recruit_dynamic
from exojax.muscles.static_optimization import FMAX_FLOOR, recruit, smooth_max
from exojax.synthetic import make_problem

W, DT, T, M, J = 100.0, 1e-3, 60, 40, 7


@pytest.fixture(scope="module")
def prob():
    return make_problem(seed=0, T=T, M=M, J=J, sat_frames=3)


_solve = {}


def solve(args, mesh_s):
    if mesh_s not in _solve:
        mesh = make_mesh(T, DT, mesh_s)
        _solve[mesh_s] = jax.jit(lambda *a: recruit_dynamic(*a, mesh))
    return _solve[mesh_s](*args)


def dense_qp(args, mesh):
    """The same QP written out densely in numpy: frame interpolation Phi, constraints G x <= h."""
    tau, R, fmax, fp = args
    B = R * np.maximum(fmax, FMAX_FLOOR)[:, None, :]
    d = tau - np.einsum("tjm,tm->tj", R, fp)
    N = len(mesh.frames)
    Phi = np.zeros((T, N))
    Phi[np.arange(T), mesh.node] = 1 - mesh.theta
    Phi[np.arange(T), mesh.node + 1] += mesh.theta
    rows, h = [], []
    for n in range(N):
        for i in range(M):
            for sgn, rhs in ((-1.0, 0.0), (1.0, 1.0)):
                r = np.zeros((N, M))
                r[n, i] = sgn
                rows.append(r.ravel())
                h.append(rhs)
    for n, step in enumerate(mesh.step):
        for i in range(M):   # a_{n+1} - a_n <= step (1 - a_{n+1}) / tau_act; a_n - a_{n+1} <= step a_{n+1} / tau_deact
            r = np.zeros((N, M))
            r[n + 1, i], r[n, i] = 1 + step / TAU_ACT, -1.0
            rows.append(r.ravel())
            h.append(step / TAU_ACT)
            r = np.zeros((N, M))
            r[n, i], r[n + 1, i] = 1.0, -(1 + step / TAU_DEACT)
            rows.append(r.ravel())
            h.append(0.0)

    def grad(x):   # gradient of sum_t |a_t|^2 + w |d_t - B_t a_t|^2 w.r.t. the node values
        a = Phi @ x.reshape(N, M)
        return 2 * (Phi.T @ (a - W * np.einsum("tjm,tj->tm", B, d - np.einsum("tjm,tm->tj", B, a)))).ravel()
    return Phi, np.array(rows), np.array(h), grad


@pytest.mark.parametrize("mesh_s", [0.001, 0.005])
def test_kkt_certificate(prob, mesh_s):
    """Optimality checked independently: at the solution, -grad f is a non-negative combination
    of the active constraint normals (scipy NNLS), and the solution is feasible."""
    r = solve(prob, mesh_s)
    mesh = make_mesh(T, DT, mesh_s)
    Phi, G, h, grad = dense_qp(prob, mesh)
    x, *_ = np.linalg.lstsq(Phi, np.asarray(r.activation), rcond=None)   # node values
    np.testing.assert_allclose(Phi @ x, r.activation, atol=1e-12)
    slack = h - G @ x.ravel()
    assert slack.min() > -1e-12
    act = slack < 1e-7
    g = grad(x)
    _, rn = nnls(G[act].T, -g, maxiter=20 * act.sum())
    assert rn < 1e-8 * np.abs(g).max(), (rn, np.abs(g).max())
    # the problem exercises the activation-dynamics rows, not only the box
    n_box = 2 * len(mesh.frames) * M
    assert act[n_box:].sum() > 20


def _limited(prob, mesh):
    """A limit on every row's |residual| halfway between the LP floor (exojax.muscles.bounds: the
    least largest reserve any recruitment under the dynamics reaches) and the unlimited optimum's."""
    from exojax.muscles import bounds
    tau, R, fmax, fp = prob
    top = np.abs(np.asarray(recruit_dynamic(tau, R, fmax, fp, mesh).residual)).max()
    floor = bounds.min_max_reserve(R, fmax, fp, tau, 1.0, mesh)
    return floor + 0.5 * (top - floor)


def _limit_certificate(prob, mesh, r, L, rho):
    """KKT residual (scipy NNLS, relative to the gradient) of the elastic-limit QP at the solution
    r: variables (node activations, excess of each row side), cost f + 2 rho sum e (f = sum a^2 +
    w |C|^2), rows |C_tj| <= L (1 + e), box and rate rows; and whether limit rows are active."""
    tau, R, fmax, fp = prob
    Phi, G, h, grad = dense_qp(prob, mesh)
    B = R * np.maximum(fmax, FMAX_FLOOR)[:, None, :]
    d = tau - np.einsum("tjm,tm->tj", R, fp)
    x, *_ = np.linalg.lstsq(Phi, np.asarray(r.activation), rcond=None)
    C = np.asarray(r.residual)
    e = np.concatenate([np.maximum(0, -C / L - 1).ravel(), np.maximum(0, C / L - 1).ravel()])
    rows = np.einsum("tjm,tn->tjnm", B, Phi).reshape(T * J, -1) / L      # B_tj a_t / L in the node values
    n, K = G.shape[1], 2 * T * J
    A = np.block([[G, np.zeros((len(G), K))], [np.vstack([rows, -rows]), -np.eye(K)], [np.zeros((K, n)), -np.eye(K)]])
    b = np.concatenate([h, ((d + L) / L).ravel(), ((L - d) / L).ravel(), np.zeros(K)])
    z = np.concatenate([x.ravel(), e])
    slack = b - A @ z
    assert slack.min() > -1e-9
    act = slack < 1e-7 * np.maximum(1.0, np.abs(b))
    g = np.concatenate([grad(x), np.full(K, 2 * rho)])
    _, rn = nnls(A[act].T, -g, maxiter=20 * act.sum())
    return rn / np.abs(g).max(), act[len(h):len(h) + K].any(), e


@pytest.mark.parametrize("fraction", [0.5, -0.2], ids=["reachable", "beyond reach"])
def test_limits_kkt_certificate_and_gradient(prob, fraction):
    """Limits on the reserves (elastic rows of the banded QP on every frame), halfway between the
    LP floor and the unlimited optimum's largest reserve, or 20 % below the floor: the solution
    satisfies the KKT conditions with limit rows active (scipy NNLS); where the limit is
    reachable it holds on every frame and the cost gradient matches central differences; beyond
    reach it is exceeded on few frames, by less in total than without the limit."""
    from exojax.muscles import bounds
    from exojax.muscles.dynamic_optimization import RHO
    mesh = make_mesh(T, DT, 0.005)
    tau, R, fmax, fp = prob
    free = np.abs(np.asarray(solve(prob, 0.005).residual))
    floor = bounds.min_max_reserve(R, fmax, fp, tau, 1.0, mesh)
    L = floor + fraction * (free.max() - floor) if fraction > 0 else (1 + fraction) * floor

    def cost(tau):
        r = recruit_dynamic(tau, R, fmax, fp, mesh, limit=(L,) * J)
        return jnp.sum(r.cost), r
    vg = jax.jit(jax.value_and_grad(cost, has_aux=True))    # one compile: solution, values, gradient
    (_, r), grad = vg(tau)
    rn, active, e = _limit_certificate(prob, mesh, r, L, RHO * (1 + M + W * L ** 2))
    assert rn < 1e-8 and active, rn
    res = np.abs(np.asarray(r.residual))
    if fraction < 0:
        over = (res > L * (1 + 1e-9)).any(1)
        assert 0 < over.sum() <= 5 and np.maximum(res - L, 0).sum() < np.maximum(free - L, 0).sum()
        return
    assert res.max() <= L * (1 + 1e-9) and np.sum(res > L * (1 - 1e-7)) >= 1 and e.max() < 1e-9
    v = np.random.default_rng(7).standard_normal(tau.shape) * np.abs(tau)
    ad = float(jnp.sum(grad * v))
    eps = 1e-5
    fd = (float(vg(tau + eps * v)[0][0]) - float(vg(tau - eps * v)[0][0])) / (2 * eps)
    assert abs(ad - fd) <= 1e-4 * abs(fd), (ad, fd)


def test_unmet_limits_warn_with_the_frames():
    """A limit exceeded on some frames is a warning naming the option, the frames and the worst."""
    from exojax.muscles.recruitment import _check_limits
    res = np.zeros((10, 3))
    res[4, 1], res[7, 2] = 40.0, -0.2
    msg = []
    _check_limits(res, (32.0, 32.0, 0.1), 2, np.arange(10) * 0.01, msg.append)
    assert msg[0].startswith("--reserve-limit 32: exceeded on 1 of 10 frames, up to 40 at t = 0.040 s")
    assert msg[1].startswith("--knee-limit 0.1: exceeded on 1 of 10 frames, up to 0.2 at t = 0.070 s")


def test_activation_dynamics_on_every_frame(prob):
    """Explicit-Euler bounds a_{t+1} <= a_t + dt (1 - a_t)/tau_act, a_{t+1} >= a_t (1 - dt/tau_deact)
    hold on every 1 ms frame (also between 5 ms nodes), and are reached (not vacuous)."""
    for mesh_s in (0.001, 0.005):
        a = np.asarray(solve(prob, mesh_s).activation)
        rise, fall = violation(a, DT)
        assert rise.max() < 1e-12 and fall.max() < 1e-12
        assert a.min() >= -1e-12 and a.max() <= 1 + 1e-12
        # rate-limited frames exist: rises within 1e-3 of the bound (the node-level implicit
        # bound is a little stricter; test_kkt_certificate shows those rows active)
        assert np.sum(rise > -1e-3) > 10
    # static optimization violates them on the same problem (what the dynamics change)
    rise, fall = violation(np.asarray(recruit(*prob).activation), DT)
    assert max(rise.max(), fall.max()) > 0.1


def test_static_limit_when_the_bounds_are_slack():
    """Torques from slowly varying activations: the static solution already satisfies the rate
    bounds, so the dynamic optimum on a 1 ms mesh (same cost, strictly convex) must equal it."""
    rng = np.random.default_rng(3)
    tau, R, fmax, fp = make_problem(seed=3, T=T, M=M, J=J, sat_frames=0)
    R = np.broadcast_to(R[:1], R.shape).copy()
    fmax = np.broadcast_to(fmax[:1], fmax.shape).copy()
    fp = np.zeros_like(fp)
    s = np.sin(np.linspace(0, np.pi, T))[:, None]
    a_true = 0.3 * rng.random(M)[None] * (0.95 + 0.05 * s)
    tau = np.einsum("tjm,tm->tj", R, a_true * fmax)
    st = np.asarray(recruit(tau, R, fmax, fp).activation)
    rise, fall = violation(st, DT)
    assert max(rise.max(), fall.max()) < 1e-12    # the premise (a = 0 on both frames: equality)
    dyn = np.asarray(solve((tau, R, fmax, fp), 0.001).activation)
    np.testing.assert_allclose(dyn, st, atol=1e-8)


def test_band_solve_matches_dense():
    rng = np.random.default_rng(0)
    N, m = 7, 5
    X = rng.standard_normal((N, m, m))
    diag = np.einsum("nij,nkj->nik", X, X) + 3 * np.eye(m)
    off = 0.4 * rng.standard_normal((N - 1, m, m))
    H = np.zeros((N * m, N * m))
    for n in range(N):
        H[n * m:(n + 1) * m, n * m:(n + 1) * m] = diag[n]
    for n in range(N - 1):
        H[n * m:(n + 1) * m, (n + 1) * m:(n + 2) * m] = off[n]
        H[(n + 1) * m:(n + 2) * m, n * m:(n + 1) * m] = off[n].T
    r = rng.standard_normal((N, m))
    band = bq.Band(jnp.asarray(diag), jnp.asarray(off))
    x = bq.band_solve(bq.band_factor(band), jnp.asarray(r))
    np.testing.assert_allclose(np.asarray(x).ravel(), np.linalg.solve(H, r.ravel()), rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(bq.band_matvec(band, jnp.asarray(r)).ravel(), H @ r.ravel(), rtol=1e-13)
    np.testing.assert_allclose(bq.spd_inverse(jnp.asarray(diag[0])), np.linalg.inv(diag[0]), rtol=1e-11, atol=1e-13)


def _losses(mesh):
    def cost(tau, fmax, R, fp):
        return jnp.sum(recruit_dynamic(tau, R, fmax, fp, mesh).cost)

    def peak(tau, fmax, R, fp):
        return smooth_max(recruit_dynamic(tau, R, fmax, fp, mesh).activation.reshape(-1), 0.05)
    return {"cost": cost, "smooth peak": peak}


@pytest.mark.parametrize("wrt", [0, 1], ids=["tau", "fmax"])
def test_gradients_match_central_differences(prob, wrt):
    """d/d tau and d/d fmax of the summed cost and of a smooth peak activation, float64 central
    differences, relative error < 1e-4, along random directions."""
    tau, R, fmax, fp = prob
    mesh = make_mesh(T, DT, 0.005)
    x0 = (tau, fmax)[wrt]
    rng = np.random.default_rng(7)
    v = rng.standard_normal(x0.shape) * np.abs(x0)
    eps = 1e-5   # relative; the polished solve is smooth to ~1e-9, so smaller steps see rounding
    for name, f in _losses(mesh).items():
        fj = jax.jit(f)
        g = jax.jit(jax.grad(f, argnums=wrt))(tau, fmax, R, fp)
        ad = float(jnp.sum(g * v))
        args = lambda x: (x, fmax) if wrt == 0 else (tau, x)
        fd = (float(fj(*args(x0 + eps * v), R, fp)) - float(fj(*args(x0 - eps * v), R, fp))) / (2 * eps)
        assert abs(ad - fd) <= 1e-4 * abs(fd), (name, ad, fd)


def test_vmap_over_designs(prob):
    """vmapped over a batch (e.g. designs scaling the torques) equals one solve per member."""
    tau, R, fmax, fp = prob
    mesh = make_mesh(T, DT, 0.005)
    scales = jnp.array([0.7, 1.0])
    out = jax.jit(jax.vmap(lambda s: recruit_dynamic(tau * s, R, fmax, fp, mesh).activation))(scales)
    for k, s in enumerate(scales):
        np.testing.assert_allclose(out[k], solve((tau * float(s), R, fmax, fp), 0.005).activation, atol=1e-10)


def test_bounds_analytic():
    """One muscle, one coordinate: the least largest reserve is what the capacity leaves,
    max(0, tau - r F amax); held activations under the dynamics reach a constant demand exactly;
    the knee floor of a muscle pulling along the tibia is its least force."""
    from exojax.muscles import bounds
    R, fmax, fp = np.full((3, 1, 1), 0.05), np.full((3, 1), 800.0), np.zeros((3, 1))
    tau = np.array([[50.0], [30.0], [-5.0]])
    assert bounds.min_max_reserve(R, fmax, fp, tau, 1.0) == pytest.approx(10.0, abs=1e-9)
    assert bounds.min_max_reserve(R, fmax, fp, tau, 0.5) == pytest.approx(30.0, abs=1e-9)
    flat = np.full((6, 1), 20.0)
    mesh = make_mesh(6, 0.01, 0.02)
    assert bounds.min_max_reserve(np.full((6, 1, 1), 0.05), np.full((6, 1), 800.0), np.zeros((6, 1)), flat,
                                  1.0, mesh) == pytest.approx(0.0, abs=1e-9)
    # a step from 0 to full demand between two nodes 10 ms apart: a1 <= 0.4 + 0.6 a0 (implicit
    # Euler, tau_act 15 ms) and max(40 a0, 40 (1 - a1)) is least at a0 = 0.375, a1 = 0.625
    step = (np.full((2, 1, 1), 0.05), np.full((2, 1), 800.0), np.zeros((2, 1)), np.array([[0.0], [40.0]]))
    assert bounds.min_max_reserve(*step) == pytest.approx(0.0, abs=1e-9)
    assert bounds.min_max_reserve(*step, 1.0, make_mesh(2, 0.01, 0.01)) == pytest.approx(15.0, abs=1e-9)
    # a = 0.5 needed, reserve 4 Nm allowed: a >= 0.4, 320 N along the tibia axis (compression)
    y = np.eye(3)[None].repeat(3, 0)
    knee = bounds.knee_floor(R[:1], fmax[:1], fp[:1], np.array([[20.0]]), np.zeros((1, 3)),
                             np.array([[[0.0, 1.0, 0.0]]]), y[:1], np.zeros((1, 3)), 4.0)
    assert knee == pytest.approx(320.0, abs=1e-6)


@pytest.mark.parametrize("argv, message", [
    (["--recruitment", "dynamic", "--knee-limit", "0"], "--knee-limit: limit must be a positive number of body weights, got 0.0"),
    (["--reserve-limit", "30"], "--reserve-limit: limits are constraints of the dynamic recruitment: give --recruitment dynamic"),
])
def test_bad_limits_are_one_line(capsys, tmp_path, argv, message):
    """Invalid limits are refused before computing: exit 2, nothing written."""
    from exojax.cli import main
    code = main(["run", *argv, "--out", str(tmp_path / "out")])
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("exojax: error:")]
    assert code == 2 and len(err) == 1 and err[0].startswith("exojax: error: " + message), err
    assert not (tmp_path / "out").exists()


def test_bad_recruitment_method_is_one_line(capsys, tmp_path):
    from exojax.cli import main
    code = main(["run", "--recruitment", "dynamc", "--out", str(tmp_path / "out")])
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("exojax: error:")]
    assert code == 2 and err == ["exojax: error: --recruitment: unknown method 'dynamc' (choose from static, dynamic)"]
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
@pytest.mark.parametrize("tendon, x0, h, point_h", [("rigid", 0.0, 2e-2, 3e-4), ("compliant", 1.4e-2, 3.7e-3, None)])
def test_design_gradient_through_dynamic_recruitment(tendon, x0, h, point_h):
    """d/d(log femur strap stiffness) of MAC's smooth peak activation (hybrid simulation ->
    dynamic recruitment), default motion, 100 frames after a 0.5 s lead-in and 40 ms, in float64.

    The objective is piecewise smooth: where the QP's active set changes (a rate bound of a
    peaking muscle), its slope jumps. With rigid tendons none does within +-3e-2 of x0 = 0; with
    compliant tendons (two solves) they come every few 1e-3 (around this interval: by 5.5e-5
    near 9.7e-3 and by 1.2e-2 near 1.83e-2). Between them the analytic derivative is the
    derivative.
    f carries rounding noise (the polish's linear solves; compliant tendons differentiate the
    first solve's forces in time): ~1.4e-10 rigid, ~2e-9 compliant (quadratic-fit residuals of
    21 values over +-2e-4).

    Checks: the central difference over [x0 - h, x0 + h] (a kink-free interval) equals the mean of
    the analytic derivative over it (21 gradients, Simpson's rule; 11 and 41 points give the
    same mean to 4e-6) to 1e-4 (measured 5e-7 rigid, 6e-5 compliant: the noise
    over 2h); rigid also pointwise, the central difference at h = 3e-4 against the derivative at
    x0 to 1e-4 (6e-6; the compliant noise over the widest kink-free h leaves ~1e-4 there).
    (Right after the start the exo is still settling from the standing fit, actuators clamp at
    +-4000 N and the objective is rough: hence the 40 ms.)"""
    import warnings

    from scipy.integrate import simpson

    from exojax.exo.design import default_design
    from exojax.human.subject import prepare
    from exojax.studies.objectives import design_objective
    from exojax.studies.study import Study
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sub = prepare(dt=0.001, lead_in=0.5)
    f = design_objective(Study(sub, 0.001), "mac", frames=slice(sub.n_lead + 40, sub.n_lead + 140),
                         method="dynamic", tendon=tendon)
    base = default_design()

    def loss(log_k):
        d = jax.tree_util.tree_map(lambda x: x, base)
        d["strap"]["femur"]["k"] = d["strap"]["femur"]["k"] * jnp.exp(log_k)
        return f(d)[0]
    jitted = jax.jit(jax.value_and_grad(loss))

    def vg(x):      # one argument type: one compile for the derivative and the differences
        return jitted(np.float64(x))

    def central(step):
        return (float(vg(x0 + step)[0]) - float(vg(x0 - step)[0])) / (2 * step)
    xs = x0 + np.linspace(-h, h, 21)
    mean_g = simpson([float(vg(x)[1]) for x in xs], x=xs) / (2 * h)
    fd = central(h)
    assert abs(mean_g - fd) <= 1e-4 * abs(fd) and abs(fd) > 0, (mean_g, fd)
    if point_h is not None:
        g, fd = float(vg(x0)[1]), central(point_h)
        assert abs(g - fd) <= 1e-4 * abs(fd), (g, fd)
