"""The exo's start-up transient: strap-mode matrices against finite differences of the strap
forces, and the lead-in's measured periodicity."""
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest


@pytest.fixture(scope="module")
def setup():
    from exojax.exo.design import default_design
    from exojax.human.subject import prepare
    from exojax.studies.study import Study
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        study = Study(prepare(dt=0.001), 0.001)
    return study, default_design()


@pytest.mark.parametrize("frame, changed", [(0, False), (400, True)])
def test_strap_modes_match_mjx_and_finite_differences(setup, frame, changed):
    """The MuJoCo C strap-mode matrices against the hybrid step's own (MJX) exo: M its mass
    matrix; K = -d tau_S / d q_exo and C = -d tau_S / d qd_exo by central differences of the
    straps' generalized force on the exo joints, the human held still, the straps fitted at
    that frame (zero strap force: K is then exact); the paper's design and one with
    other link lengths, offsets, masses, sites and straps."""
    from exojax.exo.hybrid import exo_arrays, exo_kinematics, fitted_sites, strap_sites, strap_terms
    from exojax.exo.model import exo_mjmodel
    from exojax.exo.settling import StrapModes, design_bodies
    study, design = setup
    if changed:
        design = jax.tree_util.tree_map(lambda a: np.array(a, float), design)
        g = design["geometry"]
        g["femur_length"], g["hip_lateral"], g["femur_com"] = 0.03, 0.15, np.array([0.01, -0.45, 0.0])
        design["mass"]["tibia"] = 2.5
        design["strap_site"]["tibia"] = np.array([0.01, 0.4, 0.0])
        design["strap"]["femur"]["k"] = design["strap"]["femur"]["k"] * np.array([0.5, 2.0, 1.5])
    st = study.static
    x = jax.tree_util.tree_map(lambda a: a[frame], study.inputs)
    x = x._replace(body_vel=jnp.zeros_like(x.body_vel), root_qvel=jnp.zeros(6), exo_qd=jnp.zeros(6))
    exo_sites = fitted_sites(design, st, x)
    mx = exo_arrays(st.mx, design, st.fit)
    sites = strap_sites(design, st)

    @jax.jit
    def tau_s(q, qd):
        ex = exo_kinematics(mx, jnp.concatenate([x.root_qpos, q]), jnp.concatenate([jnp.zeros(6), qd]))
        _, Fw, _, Je, _ = strap_terms(design, x, ex, mx, sites, exo_sites)
        return jnp.einsum("kvi,ki->v", Je, Fw)[6:], ex.M[6:, 6:]

    q, z = x.exo_q, jnp.zeros(6)
    assert float(jnp.max(jnp.abs(tau_s(q, z)[0]))) < 1e-8     # assembled at zero strap force
    h = 1e-6
    fd_k = np.stack([(tau_s(q + h * e, z)[0] - tau_s(q - h * e, z)[0]) / (2 * h) for e in jnp.eye(6)], axis=1)
    fd_c = np.stack([(tau_s(q, h * e)[0] - tau_s(q, -h * e)[0]) / (2 * h) for e in jnp.eye(6)], axis=1)
    xn = jax.tree_util.tree_map(np.asarray, x)
    M, K, C = StrapModes(exo_mjmodel(), design_bodies(st)(design), design, xn).matrices(xn)
    np.testing.assert_allclose(M, np.asarray(tau_s(q, z)[1]), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(K, -fd_k, rtol=1e-5, atol=1e-5 * np.abs(fd_k).max())
    np.testing.assert_allclose(C, -fd_c, rtol=1e-5, atol=1e-5 * np.abs(fd_c).max())
    assert np.all(np.linalg.eigvalsh(M) > 0) and np.all(np.linalg.eigvalsh(C) >= -1e-9)


def test_auto_lead_in_settles_without_moving_the_results(setup):
    """--lead-in auto picks the shortest multiple of 50 ms after which the slowest strap mode
    leaves <= 0.1 % of the start-up transient; the passive exo then comes back to where it started
    the cycle, and its strap forces over the cycle are those of a 1 s lead-in (the straps are
    fitted at the cycle's first frame whatever the lead-in) to what the transients leave."""
    from exojax.exo.settling import settle
    from exojax.human.subject import prepare
    from exojax.studies.study import Study
    _, design = setup
    dt = 0.002
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        full = prepare(dt=dt, lead_in=1.0)
        auto = settle(full, design, dt)
        r_full, r_auto = (Study(s, dt).run("passive", design) for s in (full, auto))
    tr = r_auto["transient"]
    rate, lead = tr["slowest_strap_mode_per_s"], tr["lead_in_s"]
    assert 5.0 < rate < 100.0 and lead == pytest.approx(auto.n_lead * dt)
    assert lead == pytest.approx(0.05 * round(lead / 0.05), abs=1e-9) and lead < 1.0
    assert tr["transient_left"] <= 1e-3 < np.exp(-rate * (lead - 0.05))
    strap, strap_full = np.asarray(r_auto["exo"].strap), np.asarray(r_full["exo"].strap)
    peak = float(np.abs(strap_full).max())
    assert tr["periodicity"]["exo_deviation_rad"] < np.deg2rad(0.1)
    assert tr["periodicity"]["strap_force_n"] < 0.01 * peak
    # 0.1 % of a transient of peak size would leave 1e-3; measured 2e-5 (README)
    assert np.abs(strap - strap_full).max() < 1e-4 * peak


def test_short_lead_in_warns():
    """0.2 s before the cycle leaves exp(-rate 0.2 s) ~ 15 % of the transient: run() says so and
    reports the same fraction."""
    from exojax.exo.design import default_design
    from exojax.human.subject import prepare
    from exojax.studies.study import Study
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        study = Study(prepare(dt=0.002, lead_in=0.2), 0.002)
    with pytest.warns(UserWarning, match="start-up transient") as rec:
        r = study.run("passive", default_design())["transient"]
    left = np.exp(-r["slowest_strap_mode_per_s"] * r["lead_in_s"])
    assert r["transient_left"] == pytest.approx(left, rel=1e-12) and 0.05 < left < 0.5
    assert f"{left:.1%}" in str(rec[-1].message)
