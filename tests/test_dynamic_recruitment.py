"""Dynamic recruitment (one banded QP over the cycle with activation dynamics): optimality by an
independent KKT certificate (scipy NNLS), the activation-dynamics bounds on every frame, the
static-optimization limit, the block-tridiagonal solve, and gradients vs central differences."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import SUBJECT19, needs_shared
from scipy.optimize import nnls

import exojax  # noqa: F401  (x64)
from exojax.muscles import banded_qp as bq
from exojax.muscles.activation_dynamics import TAU_ACT, TAU_DEACT, make_mesh, violation
from exojax.muscles.dynamic_optimization import recruit_dynamic
from exojax.muscles.recruitment import leg_groups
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


# --- subject 19 (Hamner & Delp 2013), no exo, predicted GRF --------------------------------

S19_DT = 0.002   # 2 ms frames keep the test short; nodes every 10 ms as in `exojax run`


@pytest.fixture(scope="module")
def subject19():
    import warnings

    from exojax.human.loads import human_loads
    from exojax.human.subject import cycle_part, prepare
    from exojax.muscles.recruitment import muscle_recruitment
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sub = prepare(SUBJECT19 / "IK" / "run400_ik.mot", SUBJECT19 / "ID" / "run400_grf.mot", None,
                      SUBJECT19 / "Models" / "final.osim", dt=S19_DT)
    grf, tau = cycle_part(sub, human_loads(sub))
    out = {m: muscle_recruitment(sub, tau, method=m) for m in ("static", "dynamic")}
    return sub, grf, tau, out


def _summary(sub, grf, so):
    from exojax.studies.study import knee_jrf
    a = np.asarray(so.activation)
    knee = -float(np.min(knee_jrf(sub, {"recruitment": so, "grf": grf, "exo": None}, "l"))) / sub.body_weight
    return int(np.sum(a.max(0) >= 0.99)), float(np.abs(np.asarray(so.residual)).max()), knee


@needs_shared
@pytest.mark.shared
def test_subject19_dynamics_and_reserves(subject19):
    """Activation dynamics hold on every frame; reserves are named per coordinate and the largest
    is at most half static optimization's max residual (<= 32 Nm, issue 7)."""
    from exojax.muscles.reserves import reserve_peaks
    sub, _, tau, out = subject19
    dyn, st = out["dynamic"], out["static"]
    rise, fall = violation(dyn.activation, S19_DT)
    assert rise.max() < 1e-12 and fall.max() < 1e-12
    rise_s, fall_s = violation(st.activation, S19_DT)
    assert max(rise_s.max(), fall_s.max()) > 0.1          # static optimization breaks them
    # the residual is the torque the muscles do not supply
    tr = sub.track
    res = np.asarray(tau)[:, sub.so_coords] - np.einsum("tjm,tm->tj", tr.moment_arm[sub.cycle][:, sub.so_coords],
                                                        np.asarray(dyn.force))
    np.testing.assert_allclose(dyn.residual, res, atol=1e-8)
    peaks = reserve_peaks(sub.human, sub.so_coords, dyn.residual)
    assert set(peaks) >= {"hip_flexion_l", "knee_angle_l", "ankle_angle_l"}
    assert max(peaks.values()) <= 32.0, peaks
    assert max(peaks.values()) <= 0.5 * float(np.abs(np.asarray(st.residual)).max())


@needs_shared
@pytest.mark.shared
def test_subject19_static_per_leg_equals_whole_problem(subject19):
    """Static optimization solves the legs separately (their muscles share no coordinate); the
    optimum is the whole 80-muscle problem's: against the joint solve on every frame and scipy's
    bounded least squares on a sample of frames."""
    from scipy.optimize import lsq_linear
    sub, _, tau, out = subject19
    assert leg_groups(sub).muscles.shape == (2, 40)
    tr, idx = sub.track, sub.so_coords
    R, fmax, fp = tr.moment_arm[sub.cycle][:, idx], np.maximum(tr.fmax[sub.cycle], FMAX_FLOOR), tr.fpassive[sub.cycle]
    tau = np.asarray(tau)[:, idx]
    st = np.asarray(out["static"].activation)
    whole = np.asarray(recruit(tau, R, fmax, fp).activation)
    np.testing.assert_allclose(st, whole, atol=1e-8)
    for t in np.linspace(0, len(tau) - 1, 12).astype(int):
        B = R[t] * fmax[t]
        A = np.vstack([np.eye(B.shape[1]), 10.0 * B])
        b = np.concatenate([np.zeros(B.shape[1]), 10.0 * (tau[t] - R[t] @ fp[t])])
        ref = lsq_linear(A, b, bounds=(0.0, 1.0), method="bvls", tol=1e-14).x
        cost = np.sum((np.stack([st[t], ref]) @ A.T - b) ** 2, axis=1)
        assert cost[0] <= cost[1] * (1 + 1e-9) + 1e-12


@needs_shared
@pytest.mark.shared
@pytest.mark.xfail(strict=True, reason="issue 7 targets not reached with w = 100: >19 muscles touch a >= 0.99 "
                                      "and the sum a^2 cost keeps the knee JRF above 13 BW (LP floor 9.1 BW; "
                                      "README, Muscle recruitment)")
def test_subject19_saturation_and_knee_targets(subject19):
    sub, grf, _, out = subject19
    sat, _, knee = _summary(sub, grf, out["dynamic"])
    assert sat <= 19 and knee <= 13.0, (sat, knee)


@needs_shared
@pytest.mark.shared
def test_subject19_dynamic_improves_on_static(subject19):
    """Fewer saturated muscles than static optimization, at a knee load no more than 5 % above it."""
    sub, grf, _, out = subject19
    sat_s, _, knee_s = _summary(sub, grf, out["static"])
    sat_d, _, knee_d = _summary(sub, grf, out["dynamic"])
    assert sat_d < sat_s and knee_d <= 1.05 * knee_s, (sat_s, sat_d, knee_s, knee_d)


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


@needs_shared
@pytest.mark.shared
def test_subject19_what_any_recruitment_can_reach(subject19):
    """LP bounds on every frame (exojax.muscles.bounds): with rigid tendons no recruitment keeps
    the reserves within 32 Nm (issue 7's target is out of static optimization's reach); with the
    compliant capacity and the dynamic recruitment's own activation-dynamics bounds, one exists
    that saturates no muscle (a <= 0.99) with reserves within 32 Nm, and one with the left knee
    below 13 BW, so the remaining gaps are the cost function's. Each solved recruitment's largest
    reserve is at least the bound for its constraints (a check of the LPs)."""
    from exojax.muscles import bounds
    from exojax.muscles.recruitment import MESH, recruitment_capacity
    sub, grf, tau, out = subject19
    tau = np.asarray(tau)
    tr, idx, cyc = sub.track, sub.so_coords, sub.cycle
    R, T = tr.moment_arm[cyc][:, idx], np.arange(len(tr.time))[cyc]
    mesh = make_mesh(len(T), S19_DT, MESH)
    for method, msh in (("static", None), ("dynamic", mesh)):
        fmax, fp = recruitment_capacity(sub, tau, method)
        worst = []
        for m, c in zip(*leg_groups(sub)):
            c = c[c < len(idx)]
            leg = (R[:, c][:, :, m], fmax[:, m], fp[:, m], tau[:, idx][:, c])
            floor = bounds.min_max_reserve(*leg, 1.0, msh)
            assert np.abs(np.asarray(out[method].residual)[:, c]).max() >= floor - 1e-6, method
            worst.append(bounds.min_max_reserve(*leg, 0.99, msh))
        if method == "static":
            assert max(worst) > 32.0, worst               # left leg: 67.7 Nm
        else:
            assert max(worst) <= 32.0, worst              # 20.1 / 26.5 Nm
    # leg, m: the left leg's, with the dynamic recruitment's capacity
    knee = bounds.knee_floor(*leg, tr.shank_inertial[T, 1], tr.shank_muscle_dir[T, 1][:, m],
                             tr.xmat[T, sub.human.body("tibia_l")], np.asarray(grf.force)[:, 1], 32.0, 1.0, mesh)
    assert knee / sub.body_weight <= 13.0                 # 9.1 BW


@needs_shared
@pytest.mark.shared
def test_subject19_reserves_below_moco_inverse(subject19):
    """The dynamic recruitment's largest reserve is below MocoInverse's (rigid tendons, the
    subject's own 92-muscle model, reserves of optimal force 1 Nm) on the same cycle, from the
    solution stored by experiments/moco_inverse_reference.py."""
    import json
    from pathlib import Path

    from exojax.muscles.reserves import reserve_peaks
    ref = json.loads((Path(__file__).parent / "data" / "moco_inverse_subject19_rigid.json").read_text())
    sub, _, _, out = subject19
    np.testing.assert_allclose(ref["cycle_s"], sub.motion.cycle, atol=1e-3)
    ours = reserve_peaks(sub.human, sub.so_coords, out["dynamic"].residual)
    assert max(ours.values()) < max(ref["reserve_peak_nm"].values()), (ours, ref["reserve_peak_nm"])


@pytest.fixture(scope="module")
def subject19_low_w(subject19):
    from exojax.muscles.recruitment import muscle_recruitment
    sub, grf, tau, _ = subject19
    return _summary(sub, grf, muscle_recruitment(sub, tau, method="dynamic", reserve_weight=LOW_W))


LOW_W = 0.3


@needs_shared
@pytest.mark.shared
def test_subject19_low_reserve_weight_meets_saturation_and_reserves(subject19_low_w):
    """--reserve-weight 0.3 (reserves cheaper than Moco's 1 Nm convention): at most 19 muscles
    saturate and the largest reserve stays within 32 Nm (issue 7; README, Muscle recruitment)."""
    sat, res, _ = subject19_low_w
    assert sat <= 19 and res <= 32.0, (sat, res)


@needs_shared
@pytest.mark.shared
@pytest.mark.xfail(strict=True, reason="the sum a^2 cost keeps the knee above 13 BW at every reserve weight "
                                      "(17.6-17.9 BW over w = 0.03-100), against an LP floor of 9.1 BW; "
                                      "--knee-limit makes it a constraint (test_subject19_limits_meet_issue_7_targets)")
def test_subject19_low_reserve_weight_knee(subject19_low_w):
    assert subject19_low_w[2] <= 13.0


LIMIT_W, RESERVE_LIMIT, KNEE_LIMIT = 0.1, 32.0, 13.0


@needs_shared
@pytest.mark.shared
def test_subject19_limits_meet_issue_7_targets(subject19):
    """--reserve-weight 0.1 --reserve-limit 32 --knee-limit 13 (bounds of the QP): at most 19
    muscles touch a >= 0.99, every reserve within 32 Nm and both knees' axial JRF, computed from
    the muscle forces by joint_reaction, within 13 BW; the activation dynamics hold (README)."""
    import warnings

    from exojax.muscles.recruitment import muscle_recruitment
    from exojax.studies.study import knee_jrf
    sub, grf, tau, _ = subject19
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message="--(reserve|knee)-limit")     # no frame beyond reach
        so = muscle_recruitment(sub, tau, method="dynamic", reserve_weight=LIMIT_W, shank_external=grf.force,
                                reserve_limit=RESERVE_LIMIT, knee_limit=KNEE_LIMIT)
    a = np.asarray(so.activation)
    r = {"recruitment": so, "grf": grf, "exo": None}
    knees = [-float(np.min(knee_jrf(sub, r, s))) / sub.body_weight for s in "lr"]
    assert int(np.sum(a.max(0) >= 0.99)) <= 19
    assert np.abs(np.asarray(so.residual)).max() <= RESERVE_LIMIT * (1 + 1e-6)
    assert max(knees) <= KNEE_LIMIT * (1 + 1e-6), knees
    rise, fall = violation(a, S19_DT)
    assert max(rise.max(), fall.max()) < 1e-12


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
    vg = jax.jit(jax.value_and_grad(loss))     # one compile for the derivative and the differences

    def central(step):
        return (float(vg(x0 + step)[0]) - float(vg(x0 - step)[0])) / (2 * step)
    xs = x0 + np.linspace(-h, h, 21)
    mean_g = simpson([float(vg(x)[1]) for x in xs], x=xs) / (2 * h)
    fd = central(h)
    assert abs(mean_g - fd) <= 1e-4 * abs(fd) and abs(fd) > 0, (mean_g, fd)
    if point_h is not None:
        g, fd = float(vg(x0)[1]), central(point_h)
        assert abs(g - fd) <= 1e-4 * abs(fd), (g, fd)
