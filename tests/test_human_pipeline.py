"""Validation of the human pipeline on measured running data (Hamner & Delp 2013, subject19, 4 m/s)."""
import numpy as np
import pytest

from conftest import SUBJECT19, needs_shared

pytestmark = [needs_shared, pytest.mark.shared]

LEG_CHECKS = ("hip_flexion", "hip_adduction", "knee_angle", "ankle_angle")


@pytest.fixture(scope="module")
def subject():
    import warnings
    from exojax.pipeline import prepare
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return prepare(SUBJECT19 / "IK" / "run400_ik.mot", SUBJECT19 / "ID" / "run400_grf.mot",
                       None, SUBJECT19 / "Models" / "final.osim", dt=0.004)


@pytest.fixture(scope="module")
def reference_id(subject):
    from exojax.io.opensim import read_table
    return read_table(SUBJECT19 / "ID" / "run400_id.sto")


def _torques(subject, use_measured):
    from exojax.metrics import osim_torques
    from exojax.pipeline import human_loads
    _, tau = human_loads(subject, use_measured=use_measured)
    return osim_torques(subject.human, tau)


def _compare(subject, ref, use_measured, checks=LEG_CHECKS):
    """(r, peak ratio) per coordinate over each leg's measured stance phase."""
    T = _torques(subject, use_measured)
    t = subject.track.time
    out = {}
    for side in ("r", "l"):
        stance = subject.measured.force[side][:, 2] > 20.0
        for c in checks:
            name = f"{c}_{side}"
            ours = T[stance, subject.human.coords.index(name)]
            theirs = np.interp(t, ref.time, ref.column(f"{name}_moment"))[stance]
            out[name] = (np.corrcoef(ours, theirs)[0, 1], np.abs(ours).max() / np.abs(theirs).max())
    return out


def test_subject_model_mass(subject):
    assert subject.human.mass == pytest.approx(66.2427, abs=1e-3)
    assert subject.human.model.body_mass.sum() == pytest.approx(subject.human.mass, rel=1e-9)


def test_gait_cycle_from_grf(subject):
    t0, t1 = subject.motion.cycle
    assert 0.6 < t1 - t0 < 0.8
    # left foot is loaded right after the cycle start, and the right foot mid-cycle
    assert subject.measured.force["l"][1, 2] > 50.0


def test_predicted_grf_matches_force_plates(subject):
    from exojax.metrics import grf_validation
    from exojax.pipeline import human_loads
    grf, _ = human_loads(subject)
    meas = np.stack([subject.measured.force[s] for s in ("r", "l")], axis=1)
    v = grf_validation(grf.force, meas, subject.body_weight)
    assert v["vertical"]["r"] >= 0.99
    assert v["vertical"]["rmse_bw"] <= 0.10
    assert abs(v["vertical"]["peak_error_pct"]) <= 5.0
    assert v["fore_aft"]["r"] >= 0.95
    assert v["fore_aft"]["rmse_bw"] <= 0.10
    assert v["lateral"]["rmse_bw"] <= 0.08


def test_flight_residual_is_reported(subject):
    from exojax.pipeline import human_loads
    grf, _ = human_loads(subject)
    flight = subject.contact.sum(1) == 0
    assert flight.any()
    res = np.asarray(grf.residual)
    # in flight nothing is supplied: the residual is exactly what the motion requires
    np.testing.assert_allclose(res[flight], subject.track.wrench[flight], rtol=0, atol=1e-9)
    assert np.abs(res[flight, :3]).max() < 0.1 * subject.body_weight


def test_inverse_dynamics_with_measured_grf(subject, reference_id):
    for name, (r, ratio) in _compare(subject, reference_id, True).items():
        assert r >= 0.9, (name, r)
        assert 0.8 <= ratio <= 1.2, (name, ratio)


def test_inverse_dynamics_with_predicted_grf(subject, reference_id):
    for name, (r, ratio) in _compare(subject, reference_id, False).items():
        assert r >= (0.9 if name.startswith("knee") else 0.8), (name, r)
        assert 0.75 <= ratio <= 1.25, (name, ratio)


def test_free_moment_limit_improves_hip_rotation(subject, reference_id, monkeypatch):
    """An unlimited free moment takes every unbalanced vertical moment, up to 29 N m at 40 N of
    load at contact changes (force plates: <= 11 N m, <= 0.027 m x Fz). The torsional-friction
    limit moves the hip-rotation torques toward AddBiomechanics' (stance r 0.07 / 0.24 unlimited)."""
    import exojax.grf as grf_module
    rot = lambda: [r for r, _ in _compare(subject, reference_id, False, ("hip_rotation",)).values()]  # noqa: E731
    limited = rot()
    monkeypatch.setattr(grf_module, "FREE_MOMENT_RADIUS", 1e6)
    unlimited = rot()
    assert min(limited) >= 0.3, limited
    assert all(a > b + 0.1 for a, b in zip(limited, unlimited)), (limited, unlimited)


@pytest.fixture(scope="module")
def recruitment(subject):
    from exojax.pipeline import run_noexo
    return {fv: run_noexo(subject, force_velocity=fv)["recruitment"] for fv in (True, False)}


def test_static_optimization_bounds_and_timing(subject, recruitment):
    from exojax.metrics import muscle_groups
    for so in recruitment.values():
        a = np.asarray(so.activation)
        assert a.min() >= -1e-12 and a.max() <= 1 + 1e-12
        g = muscle_groups(subject.human, a)
        pct = 100 * np.arange(len(a)) / (len(a) - 1)       # left strike at 0 %
        assert pct[np.argmax(g["vaslat"])] < 30 and pct[np.argmax(g["vasmed"])] < 30   # early stance
        assert pct[np.argmax(g["bflh"])] > 70                                         # late swing


def test_static_optimization_residuals(subject, recruitment):
    """Isometric capacity (F0*FL): |C| < 2 % of the peak joint torque at >= 95 % of frames. With
    the rigid-tendon force-velocity effect the plantarflexors fall short in push-off (reported)."""
    from exojax.pipeline import human_loads
    _, tau = human_loads(subject)
    peak = np.abs(np.asarray(tau)[:, subject.so_coords]).max()
    ok = lambda so: np.mean(np.all(np.abs(np.asarray(so.residual)) < 0.02 * peak, axis=1))  # noqa: E731
    assert ok(recruitment[False]) >= 0.95
    assert ok(recruitment[True]) >= 0.7
