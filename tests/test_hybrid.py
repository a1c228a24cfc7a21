"""The decomposed hybrid step (HumanTrack + MJX exo) against one coupled MuJoCo C model."""
import warnings

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

N_FRAMES = 60
SAMPLES = (5, 31, 58)


@pytest.fixture(scope="module")
def setup():
    from exojax.exo.design import default_design
    from exojax.human.subject import prepare
    from exojax.studies.study import Study
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        subject = prepare(dt=0.001)
    study = Study(subject, 0.001)
    inputs = jax.tree_util.tree_map(lambda a: a[:N_FRAMES], study.inputs)
    return subject, study, inputs, default_design()


@pytest.fixture(scope="module")
def step_fn(setup):
    from exojax.exo import hybrid
    from exojax.exo.model import actuator_points, exo_arrays
    _, study, inputs, design = setup
    st = study.static

    def run(design, state, x, FA):
        mx = exo_arrays(st.mx, design, st.fit)
        acts = actuator_points(design, st.fit)
        sites = hybrid.strap_sites(design, st)
        exo_sites = hybrid.fitted_sites(design, st)
        out, _ = hybrid.hybrid_step(design, st, "passive", mx, acts, sites, exo_sites, state, x, FA)
        return out, exo_sites, acts
    return jax.jit(run)


def _apply(m, d, body, force, point, out):
    mujoco.mj_applyFT(m, d, np.asarray(force, float), np.zeros(3), np.asarray(point, float), body, out)


def test_step_matches_coupled_mujoco_model(setup, step_fn):
    """At states of a MIC simulation: strap forces from Eq. 1 on the coupled model's own points
    and velocities (MuJoCo C Jacobians), the MIC actuator forces against scipy's BVLS on that
    model's arms, and exo accelerations and human torques against its dynamics."""
    from scipy.optimize import lsq_linear

    from exojax.exo.hybrid import STRAP_EXO_BODY, STRAPS, simulate, strap_sites
    from exojax.exo.model import coupled_mjmodel
    from exojax.human.track import ID_DISABLE
    subject, study, inputs, design = setup
    human, track = subject.human, subject.track
    traj = jax.jit(lambda d, x: simulate(d, study.static, x, "mic", 0.001))(design, inputs)
    sites = strap_sites(design, study.static)
    m = coupled_mjmodel(human, design)
    d = mujoco.MjData(m)
    nh, nb = human.nv, human.model.nbody
    rng = np.random.default_rng(3)
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))

    def point_jac(body, p):
        mujoco.mj_jac(m, d, jp, jr, p, body)
        return jp.copy(), jr.copy()
    for k in SAMPLES:
        x = jax.tree_util.tree_map(lambda a: a[k], inputs)
        state = (traj.q[k], traj.qvel[k])
        FA = jnp.asarray(rng.uniform(-1500, 1500, 6))
        out, exo_sites, acts = step_fn(design, state, x, FA)
        d.qpos[:human.model.nq] = track.qpos[k]
        d.qpos[human.model.nq:] = np.asarray(out.q)
        d.qvel[:nh] = track.qvel[k]
        d.qvel[nh:] = np.asarray(state[1])
        saved = m.opt.disableflags
        m.opt.disableflags = saved | ID_DISABLE
        mujoco.mj_forward(m, d)
        m.opt.disableflags = saved
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        ext = np.zeros(m.nv)
        for s in range(2):   # GRF as predicted by the step
            foot = human.body(f"calcn_{'rl'[s]}")
            F, Mo = np.asarray(out.grf_force[s]), np.asarray(out.grf_moment[s])
            mujoco.mj_applyFT(m, d, F, Mo - np.cross(d.xpos[foot], F), d.xpos[foot], foot, ext)
        f_all, M_SE = [], []
        for j, name in enumerate(STRAPS):
            eb, hb = nb - 1 + STRAP_EXO_BODY[name], human.body(name)
            R = d.xmat[hb].reshape(3, 3)
            p_e = d.xpos[eb] + d.xmat[eb].reshape(3, 3) @ np.asarray(exo_sites[j])
            p_h = d.xpos[hb] + R @ np.asarray(sites[j])
            Je, _ = point_jac(eb, p_e)
            Jh, Jr = point_jac(hb, p_h)
            dp, dv = p_h - p_e, (Jh - Je) @ d.qvel
            st = design["strap"][name.split("_")[0]]
            f = st["k"] * (R.T @ dp) + st["c"] * (R.T @ (dv - np.cross(Jr @ d.qvel, dp)))   # Eq. 1
            np.testing.assert_allclose(np.asarray(out.strap[j]), f, rtol=1e-7, atol=1e-7 * np.abs(f).max())
            np.testing.assert_allclose(np.asarray(out.strap_displacement[j]), R.T @ dp, rtol=0, atol=1e-9)
            f_all.append(f)
            M_SE.append(Je[:, nh:].T @ R)
            _apply(m, d, hb, -R @ f, p_h, ext)
            _apply(m, d, eb, R @ f, p_e, ext)
        M_A = []
        for i, pa, j, pb in acts:
            bi, bj = nb - 1 + i, nb - 1 + j
            A = d.xpos[bi] + d.xmat[bi].reshape(3, 3) @ np.asarray(pa)
            B = d.xpos[bj] + d.xmat[bj].reshape(3, 3) @ np.asarray(pb)
            M_A.append((point_jac(bi, A)[0] - point_jac(bj, B)[0])[:, nh:].T @ ((B - A) / np.linalg.norm(B - A)))
        mic = lsq_linear(np.stack(M_A, 1), np.concatenate(M_SE, 1) @ np.concatenate(f_all), bounds=(-4000, 4000),
                         method="bvls", tol=1e-14).x
        np.testing.assert_allclose(np.asarray(traj.actuator[k]), mic, rtol=0, atol=1e-3 + 1e-6 * np.abs(mic).max())
        for a, (i, pa, j, pb) in enumerate(acts):
            bi, bj = nb - 1 + i, nb - 1 + j
            A = d.xpos[bi] + d.xmat[bi].reshape(3, 3) @ np.asarray(pa)
            B = d.xpos[bj] + d.xmat[bj].reshape(3, 3) @ np.asarray(pb)
            u = (B - A) / np.linalg.norm(B - A)
            _apply(m, d, bi, float(FA[a]) * u, A, ext)
            _apply(m, d, bj, -float(FA[a]) * u, B, ext)
        bias = d.qfrc_bias
        a_h = track.qacc[k]
        a_e = np.linalg.solve(M[nh:, nh:], ext[nh:] - bias[nh:] - M[nh:, :nh] @ a_h)
        tau_h = M[:nh, :nh] @ a_h + M[:nh, nh:] @ a_e + bias[:nh] - ext[:nh]
        ref = track.P[k] @ tau_h
        np.testing.assert_allclose(np.asarray(out.qacc), a_e, rtol=1e-6, atol=1e-6 * np.abs(a_e).max())
        ours = np.asarray(out.tau)
        scale = np.abs(ref[6:]).max()
        np.testing.assert_allclose(ours[6:], ref[6:], rtol=1e-6, atol=1e-6 * scale)
        # what the ground does not supply stays at the root, as the step reports it
        np.testing.assert_allclose(ours[:3], np.asarray(out.residual[:3]), atol=1e-6 * scale)


def test_massless_unstrapped_exo_reproduces_noexo(setup):
    """Exo masses and strap constants driven to zero: passive == noexo to 1e-6."""
    from exojax.exo.design import apply_overrides
    from exojax.exo.hybrid import simulate
    from exojax.human.loads import human_loads
    subject, study, inputs, design = setup
    tiny = {"mass": {p: 1e-9 for p in ("load_support", "pelvis", "femur", "tibia")},
            "inertia": {p: [1e-12] * 3 for p in ("load_support", "pelvis", "femur", "tibia")},
            "strap": {s: {"k": [0.0] * 3, "c": [0.0] * 3} for s in ("femur", "tibia")}}
    d0 = apply_overrides(design, tiny)
    out = jax.jit(lambda d, x: simulate(d, study.static, x, "passive", 0.001))(d0, inputs)
    grf, tau = human_loads(subject)
    ref = np.asarray(tau)[:N_FRAMES]
    scale = np.abs(ref[:, 6:]).max()
    np.testing.assert_allclose(np.asarray(out.tau)[:, 6:], ref[:, 6:], rtol=0, atol=1e-6 * scale)
    fz = np.asarray(grf.force)[:N_FRAMES]
    np.testing.assert_allclose(np.asarray(out.grf_force), fz, rtol=0, atol=1e-6 * np.abs(fz).max())


def test_vmap_over_designs_matches_single_runs(setup):
    """A batch of designs (stack_designs + vmap) gives each design's own simulation."""
    from exojax.exo.design import stack_designs
    from exojax.exo.hybrid import simulate
    _, study, inputs, design = setup
    batch = stack_designs(design, 2)
    batch["strap"]["femur"]["k"] = batch["strap"]["femur"]["k"] * jnp.array([[0.5], [2.0]])
    run = lambda d: simulate(d, study.static, inputs, "mic", 0.001).tau  # noqa: E731
    many = np.asarray(jax.jit(jax.vmap(run))(batch))
    for i in range(2):
        one = np.asarray(jax.jit(run)(jax.tree_util.tree_map(lambda a: a[i], batch)))
        np.testing.assert_allclose(many[i], one, rtol=1e-9, atol=1e-9)
    assert np.abs(many[0] - many[1]).max() > 1e-3     # the designs do differ
