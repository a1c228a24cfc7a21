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


def test_strap_stiffness_matches_finite_differences(setup):
    """At assembly (zero strap force) K = -d tau_S / d q_exo exactly: central differences of the
    straps' generalized force on the exo joints, the human held still."""
    from exojax.exo.hybrid import exo_arrays, exo_kinematics, initial_state, strap_sites, strap_terms
    from exojax.exo.settling import strap_mode_matrices
    study, design = setup
    st = study.static
    x = jax.tree_util.tree_map(lambda a: a[0], study.inputs)
    x = x._replace(body_vel=jnp.zeros_like(x.body_vel), root_qvel=jnp.zeros(6), exo_qd=jnp.zeros(6))
    exo_sites = initial_state(design, st, x)[1]
    mx = exo_arrays(st.mx, design, st.fit)
    sites = strap_sites(design, st)

    @jax.jit
    def tau_s(q):
        ex = exo_kinematics(mx, jnp.concatenate([x.root_qpos, q]), jnp.zeros(12))
        _, Fw, _, Je = strap_terms(design, x, ex, mx, sites, exo_sites)
        return jnp.einsum("kvi,ki->v", Je, Fw)[6:]

    assert float(jnp.max(jnp.abs(tau_s(x.exo_q)))) < 1e-8     # assembled at zero strap force
    h = 1e-6
    fd = np.stack([(tau_s(x.exo_q + h * e) - tau_s(x.exo_q - h * e)) / (2 * h) for e in jnp.eye(6)], axis=1)
    M, K, C = strap_mode_matrices(design, st, x, exo_sites)
    np.testing.assert_allclose(np.asarray(K), -fd, rtol=1e-5, atol=1e-5 * np.abs(fd).max())
    assert np.all(np.linalg.eigvalsh(np.asarray(M)) > 0) and np.all(np.linalg.eigvalsh(np.asarray(C)) >= -1e-9)


def test_lead_in_settles_the_passive_exo(setup):
    """The default 1 s lead-in is many time constants of the slowest strap mode, and the passive
    exo's state comes back to where it started the cycle."""
    from exojax.human.subject import prepare
    from exojax.studies.study import Study
    _, design = setup
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        study = Study(prepare(dt=0.002, lead_in=1.0), 0.002)
    r = study.run("passive", design)["transient"]
    assert 5.0 < r["slowest_strap_mode_per_s"] < 100.0
    assert r["lead_in_s"] == pytest.approx(1.0, abs=1e-3) and r["transient_left"] < 1e-4
    peak = float(np.abs(np.asarray(study.run("passive", design)["exo"].strap)).max())
    assert r["periodicity"]["exo_deviation_rad"] < np.deg2rad(0.1)
    assert r["periodicity"]["strap_force_n"] < 0.01 * peak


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
