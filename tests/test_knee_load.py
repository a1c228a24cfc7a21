"""The recruitment's knee-load term (knee_weight x (axial knee JRF / BW)^2 per knee): its rows
against the joint-reaction module, the optimum against scipy's bounded least squares, and what
it does on subject 19 (README, Muscle recruitment)."""
import warnings

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import lsq_linear

from conftest import SUBJECT19, needs_shared

W, LAM = 100.0, 1000.0


@pytest.fixture(scope="module")
def default():
    from exojax.human.loads import human_loads
    from exojax.human.subject import cycle_part, prepare
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sub = prepare(dt=0.001)
    grf, tau = cycle_part(sub, human_loads(sub))
    return sub, grf, tau


def knee_axial(sub, force, grf_force, frames):
    """(T, 2) axial knee JRF (r, l) from exojax.muscles.joint_reaction."""
    from exojax.muscles.joint_reaction import axial, knee_force
    tr = sub.track
    return np.stack([np.asarray(axial(knee_force(jnp.asarray(tr.shank_inertial[frames, k]),
                                                 jnp.asarray(tr.shank_muscle_dir[frames, k]), force,
                                                 grf_force[:, k]),
                                      jnp.asarray(tr.xmat[frames, sub.human.body(f"tibia_{s}")])))
                     for k, s in enumerate("rl")], 1)


def test_knee_term_is_the_joint_reaction_and_scipy_optimum(default):
    """Static recruitment with the knee term on 12 frames of the default cycle: the cost exceeds
    sum a^2 + w |C|^2 by exactly knee_weight (F / BW)^2 for both knees, with F from
    exojax.muscles.joint_reaction; each frame's activations are scipy's BVLS optimum of the
    same cost (muscle_dir taken from the joint-reaction function by unit forces)."""
    from exojax.muscles.recruitment import muscle_recruitment
    sub, grf, tau = default
    n0 = sub.cycle.start + 100          # mid-stance of the first foot
    frames = slice(n0, n0 + 12)
    rows = slice(100, 112)
    g = grf.force[rows]
    so = muscle_recruitment(sub, tau[rows], frames=frames, reserve_weight=W, knee_weight=LAM, shank_external=g)
    F = knee_axial(sub, so.force, g, frames) / sub.body_weight
    a, res = np.asarray(so.activation), np.asarray(so.residual)
    assert res.shape == (12, len(sub.so_coords))
    np.testing.assert_allclose(np.asarray(so.cost) - np.sum(a * a, 1) - W * np.sum(res * res, 1),
                               LAM * np.sum(F * F, 1), rtol=1e-9)
    assert np.abs(F).max() > 2.0        # the knee term matters at these frames
    tr, idx = sub.track, sub.so_coords
    M = a.shape[1]
    for t in range(12):
        k = frames.start + t
        fmax, fp = tr.fmax[k], tr.fpassive[k]
        # knee JRF as an affine function of the activations: F(a) = F0 + G a (from the module)
        zero = knee_axial(sub, jnp.asarray(fp[None]), g[t:t + 1], slice(k, k + 1))[0]
        G = np.stack([knee_axial(sub, jnp.asarray((fp + fmax * e)[None]), g[t:t + 1], slice(k, k + 1))[0] - zero
                      for e in np.eye(M)], 1)
        B = tr.moment_arm[k][idx] * fmax
        d = np.asarray(tau[100 + t])[idx] - tr.moment_arm[k][idx] @ fp
        s = np.sqrt(LAM) / sub.body_weight
        A = np.vstack([np.eye(M), np.sqrt(W) * B, s * G])
        b = np.concatenate([np.zeros(M), np.sqrt(W) * d, -s * zero])
        ref = lsq_linear(A, b, bounds=(0.0, 1.0), method="bvls", tol=1e-15, max_iter=2000)
        np.testing.assert_allclose(a[t], ref.x, atol=1e-7)
        np.testing.assert_allclose(float(so.cost[t]), 2.0 * ref.cost, rtol=1e-8)


def test_knee_weight_needs_the_external_forces(default):
    from exojax.muscles.recruitment import muscle_recruitment
    sub, _, tau = default
    with pytest.raises(ValueError, match="shank_external"):
        muscle_recruitment(sub, tau, knee_weight=1.0)


@pytest.fixture(scope="module")
def subject19():
    from exojax.human.loads import human_loads
    from exojax.human.subject import cycle_part, prepare
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sub = prepare(SUBJECT19 / "IK" / "run400_ik.mot", SUBJECT19 / "ID" / "run400_grf.mot", None,
                      SUBJECT19 / "Models" / "final.osim", dt=0.001)
    grf, tau = cycle_part(sub, human_loads(sub))
    return sub, grf, tau


@needs_shared
@pytest.mark.shared
def test_subject19_knee_weight_trades_knee_load_for_reserves(subject19):
    """Subject 19, no exo, dynamic recruitment with w = 0.3 and knee_weight 10: both knees below
    13 BW (11.1 / 13.5 BW l / r in the README, against 17.8 / 18.3 without the term), activation
    dynamics intact, at the price the README states: reserves up to 60 Nm and 23 muscles
    saturated (without the term: 30.7 Nm, 17)."""
    from exojax.muscles.activation_dynamics import violation
    from exojax.muscles.recruitment import muscle_recruitment
    sub, grf, tau = subject19
    so = muscle_recruitment(sub, tau, method="dynamic", reserve_weight=0.3, knee_weight=10.0,
                            shank_external=grf.force)
    knee = -knee_axial(sub, so.force, grf.force, sub.cycle).min(0) / sub.body_weight
    a = np.asarray(so.activation)
    assert knee[1] <= 11.3 and knee[0] <= 13.8, knee
    assert np.abs(np.asarray(so.residual)).max() <= 61.0 and int((a.max(0) >= 0.99).sum()) <= 23
    rise, fall = violation(a, 0.001)
    assert max(rise.max(), fall.max()) < 1e-12


class _Recorded(Exception):
    pass


@pytest.mark.parametrize("where", ["objectives", "sweep"])
def test_optimize_and_sweep_recruit_with_the_studys_weights(default, monkeypatch, where):
    """exojax optimize's objective and exojax sweep's case function pass the Study's reserve and
    knee weights and limits to the recruitment (through Study.recruit), with the GRF plus each tibia strap's force on the human as
    the shank's external force (traced with jax.eval_shape: nothing is computed)."""
    import importlib

    import jax
    from exojax.exo.design import default_design
    from exojax.exo.hybrid import STRAPS
    from exojax.studies.study import Study
    mod = importlib.import_module(f"exojax.studies.{where}")
    seen = {}

    def record(sub, tau, *args, **kw):
        seen.update(kw, tau=tau)
        raise _Recorded
    monkeypatch.setattr(importlib.import_module("exojax.studies.study"), "muscle_recruitment", record)
    sub = default[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        study = Study(sub, 0.001, reserve_weight=2.0, knee_weight=5.0, reserve_limit=40.0, knee_limit=12.0)
    if where == "objectives":
        f = mod.design_objective(study, "mac", frames=slice(0, 50))
    else:
        f = lambda d: mod.case_result(study, "mac", d)  # noqa: E731
    with pytest.raises(_Recorded):
        jax.eval_shape(f, default_design())
    assert seen["reserve_weight"] == 2.0 and seen["knee_weight"] == 5.0
    assert seen["reserve_limit"] == 40.0 and seen["knee_limit"] == 12.0
    assert seen["shank_external"].shape == (seen["tau"].shape[0], 2, 3)
    # the external force is the GRF and the strap of the same leg (r, l)
    from exojax.exo.hybrid import shank_external
    grf, strap = np.random.default_rng(0).normal(size=(3, 2, 3)), np.random.default_rng(1).normal(size=(3, 4, 3))
    exo = type("Exo", (), {"strap_on_human": strap})
    for k, s in enumerate("rl"):
        np.testing.assert_array_equal(shank_external(grf, exo)[:, k], grf[:, k] + strap[:, STRAPS.index(f"tibia_{s}")])


def test_study_names_the_case_of_an_unmet_limit(default, monkeypatch):
    """A limit warning from the recruitment reaches the user with the case it belongs to."""
    import importlib

    from exojax.exo.design import default_design
    from exojax.studies.study import Study
    mod = importlib.import_module("exojax.studies.study")
    real = mod.muscle_recruitment

    def warn_then_recruit(*args, warn, **kw):
        warn("--reserve-limit 1: exceeded on 3 of 675 frames")
        return real(*args, warn=warn, **kw)
    monkeypatch.setattr(mod, "muscle_recruitment", warn_then_recruit)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        study = Study(default[0], 0.001)
    with pytest.warns(UserWarning, match=r"^case noexo: --reserve-limit 1: exceeded on 3 of 675 frames$"):
        study.run("noexo", default_design())
