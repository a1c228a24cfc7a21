"""Validation of the human pipeline on measured running data (Hamner & Delp 2013, subject19, 4 m/s)."""
import numpy as np
import pytest

from conftest import SUBJECT19, needs_shared

pytestmark = [needs_shared, pytest.mark.shared]

LEG_CHECKS = ("hip_flexion", "hip_adduction", "knee_angle", "ankle_angle")


@pytest.fixture(scope="module")
def subject():
    import warnings
    from exojax.human.subject import prepare
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return prepare(SUBJECT19 / "IK" / "run400_ik.mot", SUBJECT19 / "ID" / "run400_grf.mot",
                       None, SUBJECT19 / "Models" / "final.osim", dt=0.004)


@pytest.fixture(scope="module")
def reference_id(subject):
    from exojax.io.opensim import read_table
    return read_table(SUBJECT19 / "ID" / "run400_id.sto")


def _torques(subject, use_measured):
    from exojax.studies.metrics import osim_torques
    from exojax.human.loads import human_loads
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
    from exojax.studies.metrics import grf_validation
    from exojax.human.loads import human_loads
    grf, _ = human_loads(subject)
    meas = np.stack([subject.measured.force[s] for s in ("r", "l")], axis=1)
    v = grf_validation(grf.force, meas, subject.body_weight)
    # README: r 0.9998 / 0.998 / 0.76, RMSE 0.026 / 0.019 / 0.020 BW, vertical peak -2.8 %
    for axis, r, rmse in (("vertical", 0.9998, 0.026), ("fore_aft", 0.998, 0.019), ("lateral", 0.76, 0.020)):
        assert v[axis]["r"] >= _r_floor(r), (axis, v[axis])
        assert v[axis]["rmse_bw"] <= 1.1 * rmse, (axis, v[axis])
    assert -3.3 <= v["vertical"]["peak_error_pct"] <= -2.3


def test_flight_residual_is_reported(subject):
    from exojax.human.loads import human_loads
    grf, _ = human_loads(subject)
    flight = subject.contact.sum(1) == 0
    assert flight.any()
    res = np.asarray(grf.residual)
    # in flight nothing is supplied: the residual is exactly what the motion requires
    np.testing.assert_allclose(res[flight], subject.track.wrench[flight], rtol=0, atol=1e-9)
    assert np.abs(res[flight, :3]).max() < 0.1 * subject.body_weight


# README claims (stance phase, both legs): r per coordinate, and the range of peak ratios
# ours / AddBiomechanics'. Tests allow r >= claim - min(0.005, (1 - claim) / 2) and ratios 0.02
# outside the claimed range.
CLAIMED_R = {True: {"hip_flexion": 0.978, "hip_adduction": 0.988, "knee_angle": 0.997,
                    "ankle_angle": 0.999, "hip_rotation": 0.977},
             False: {"hip_flexion": 0.84, "hip_adduction": 0.90, "knee_angle": 0.98, "ankle_angle": 0.98}}
CLAIMED_RATIO = {True: (0.92, 1.12), False: (0.95, 1.18)}


def _r_floor(claim):
    return claim - min(0.005, (1 - claim) / 2)


@pytest.mark.parametrize("use_measured", [True, False], ids=["measured_grf", "predicted_grf"])
def test_inverse_dynamics_against_addbiomechanics(subject, reference_id, use_measured):
    claims = CLAIMED_R[use_measured]
    lo, hi = CLAIMED_RATIO[use_measured]
    for name, (r, ratio) in _compare(subject, reference_id, use_measured, tuple(claims)).items():
        coord = name[:-2]
        assert r >= _r_floor(claims[coord]), (name, r, claims[coord])
        if coord != "hip_rotation":
            assert lo - 0.02 <= ratio <= hi + 0.02, (name, ratio)


def test_free_moment_limit_improves_hip_rotation(subject, reference_id, monkeypatch):
    """An unlimited free moment takes every unbalanced vertical moment, up to 29 N m at 40 N of
    load at contact changes (force plates: <= 11 N m, <= 0.027 m x Fz). The torsional-friction
    limit moves the hip-rotation torques toward AddBiomechanics' (stance r 0.07 / 0.24 unlimited)."""
    import exojax.human.grf as grf_module
    def rot():
        return [r for r, _ in _compare(subject, reference_id, False, ("hip_rotation",)).values()]
    import exojax.human.loads as loads_module
    limited = rot()
    monkeypatch.setattr(grf_module, "FREE_MOMENT_RADIUS", 1e6)
    loads_module._loads.clear_cache()      # the constant is compiled into the jitted loads
    try:
        unlimited = rot()
    finally:
        monkeypatch.undo()
        loads_module._loads.clear_cache()
    for r, claim in zip(limited, (0.34, 0.49)):      # README: r 0.34 / 0.49 (right / left)
        assert r >= _r_floor(claim), (limited, claim)
    assert all(a > b + 0.1 for a, b in zip(limited, unlimited)), (limited, unlimited)


@pytest.fixture(scope="module")
def recruitment(subject):
    from exojax.studies.study import run_noexo
    return {fv: run_noexo(subject, force_velocity=fv)["recruitment"] for fv in (True, False)}


def test_static_optimization_bounds_and_timing(subject, recruitment):
    from exojax.studies.metrics import muscle_groups
    for so in recruitment.values():
        a = np.asarray(so.activation)
        assert a.min() >= -1e-12 and a.max() <= 1 + 1e-12
        g = muscle_groups(subject.human, a)
        pct = 100 * np.arange(len(a)) / (len(a) - 1)       # left strike at 0 %
        assert pct[np.argmax(g["vaslat"])] < 30 and pct[np.argmax(g["vasmed"])] < 30   # early stance
        assert pct[np.argmax(g["bflh"])] > 70                                         # late swing


@pytest.fixture(scope="module")
def loads(subject):
    """Predicted GRF and static-optimization torques over the cycle, and the peak torque."""
    from exojax.human.loads import human_loads
    from exojax.human.subject import cycle_part
    grf, tau = human_loads(subject)
    tau = np.asarray(tau)[:, subject.so_coords]
    return cycle_part(subject, grf), tau[subject.cycle], np.abs(tau).max()


def _torque_lps(subject, tau, capacity, tol, cost=None):
    """Per cycle frame, an LP over activations 0 <= a <= 1 with |tau - R (a cap + fp)| <= tol on
    every coordinate; cost(track index, cap) gives the objective (None: feasibility)."""
    from scipy.optimize import linprog
    tr = subject.track
    out = []
    for f, t in enumerate(np.arange(len(tr.time))[subject.cycle]):
        R = tr.moment_arm[t][subject.so_coords]
        B, d = R * capacity[t], tau[f] - R @ tr.fpassive[t]
        c = np.zeros(B.shape[1]) if cost is None else cost(t, capacity[t])
        out.append(linprog(c, A_ub=np.vstack([B, -B]), b_ub=np.concatenate([d + tol, tol - d]),
                           bounds=(0, 1), method="highs"))
    return out


def test_static_optimization_residuals(subject, recruitment, loads):
    """|C| < 2 % of the peak joint torque: >= 95 % of frames with the isometric capacity F0*FL.
    With the rigid-tendon F0*FL*FV capacity no activation pattern reaches it at more than ~79 %
    of frames (LP feasibility per frame: soleus and gluteus medius shorten too fast in push-off),
    and the solver must get within 2 % of frames of that bound."""
    _, tau, peak = loads
    ok = lambda so: np.mean(np.all(np.abs(np.asarray(so.residual)) < 0.02 * peak, axis=1))  # noqa: E731
    # README: 100 % of frames with F0*FL, at most 79 % reachable with FV, static optimization 79 %
    assert ok(recruitment[False]) >= 0.99
    bound = np.mean([r.status == 0 for r in _torque_lps(subject, tau, subject.track.fmax, 0.02 * peak)])
    assert bound <= 0.81, bound          # the criterion is out of reach of any recruitment with FV
    assert ok(recruitment[True]) >= max(bound - 0.02, 0.77), (ok(recruitment[True]), bound)


def test_knee_jrf_not_below_the_least_possible(subject, recruitment, loads):
    """The noexo knee compression is at least the smallest any recruitment reproducing the joint
    torques (|C| <= 2 % peak, capacity max(F0 FL FV, F0 FL)) allows: an LP per frame. That floor
    is ~10 body weights on this trial, so 3-9 BW is out of reach for this model."""
    from exojax.muscles.joint_reaction import axial, knee_force
    from exojax.studies.study import knee_jrf
    grf, tau, peak = loads
    tr, k, tibia = subject.track, 1, subject.human.body("tibia_l")
    cap = np.maximum(tr.fmax, tr.fmax_isometric)
    # objective: muscle force along the tibia axis (most negative = least compression)
    lps = _torque_lps(subject, tau, cap, 0.02 * peak,
                      lambda t, c: (tr.shank_muscle_dir[t, k] @ tr.xmat[t, tibia][:, 1]) * c)
    ok = [f for f, r in enumerate(lps) if r.status == 0]
    t_ok = np.arange(len(tr.time))[subject.cycle][ok]
    forces = np.stack([lps[f].x * cap[t] + tr.fpassive[t] for f, t in zip(ok, t_ok)])
    least = axial(knee_force(tr.shank_inertial[t_ok, k], tr.shank_muscle_dir[t_ok, k], forces,
                             np.asarray(grf.force)[ok, k]), tr.xmat[t_ok, tibia])
    floor = -float(np.min(least))
    ours = -float(np.min(knee_jrf(subject, {"recruitment": recruitment[True], "grf": grf, "exo": None}, "l")))
    # README: the floor is 10.4 BW, static optimization's peak 17-18 BW
    bw = subject.body_weight
    assert 10.0 * bw <= floor <= ours * 1.001, (floor / bw, ours / bw)
    assert 16.5 * bw <= ours <= 19.0 * bw, ours / bw
