"""Dynamic recruitment on Hamner & Delp subject 19 (shared data): activation dynamics and named
reserves on the cycle, the per-leg static solve against the whole problem, the LP bounds of what
any recruitment can reach, MocoInverse's reserves, and issue 7's targets with the reserve weight
and the limits."""
import numpy as np
import pytest
from conftest import SUBJECT19, needs_shared

import exojax  # noqa: F401  (x64)
from exojax.muscles.activation_dynamics import make_mesh, violation
from exojax.muscles.recruitment import leg_groups
from exojax.muscles.static_optimization import FMAX_FLOOR, recruit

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


def _moco(tendon):
    import json
    from pathlib import Path
    return json.loads((Path(__file__).parent / "data" / f"moco_inverse_subject19_{tendon}.json").read_text())


@needs_shared
@pytest.mark.shared
@pytest.mark.parametrize("tendon", ["rigid", "compliant"])
def test_subject19_reserves_below_moco_inverse(subject19, tendon):
    """The dynamic recruitment's largest reserve is below MocoInverse's (the subject's own
    92-muscle model, reserves of optimal force 1 Nm; rigid tendons, or compliant soleus and
    gastrocnemii) on the same cycle, from the solutions stored by
    experiments/moco_inverse_reference.py."""
    from exojax.muscles.reserves import reserve_peaks
    ref = _moco(tendon)
    sub, _, _, out = subject19
    np.testing.assert_allclose(ref["cycle_s"], sub.motion.cycle, atol=1e-3)
    ours = reserve_peaks(sub.human, sub.so_coords, out["dynamic"].residual)
    assert max(ours.values()) < max(ref["reserve_peak_nm"].values()), (ours, ref["reserve_peak_nm"])


@needs_shared
@pytest.mark.shared
def test_subject19_compliant_tendons_as_moco_inverse(subject19):
    """Compliant tendons lower the largest ankle reserve and the peak knee load in the dynamic
    recruitment, as they do in MocoInverse (its stored rigid and compliant solutions: ankle
    150 -> 88 Nm, knee 13.7 -> 11.2 BW): the long-tendon plantarflexors' fibres are then slower
    and stronger in push-off."""
    from exojax.muscles.recruitment import muscle_recruitment
    from exojax.muscles.reserves import reserve_peaks
    sub, grf, tau, out = subject19

    def ankle(peaks):
        return max(v for k, v in peaks.items() if k.startswith("ankle_angle"))
    moco = {t: _moco(t) for t in ("rigid", "compliant")}
    assert ankle(moco["compliant"]["reserve_peak_nm"]) < ankle(moco["rigid"]["reserve_peak_nm"])
    assert moco["compliant"]["knee_axial_peak_bw"] < moco["rigid"]["knee_axial_peak_bw"]
    rigid = muscle_recruitment(sub, tau, method="dynamic", tendon="rigid")
    ours = {t: reserve_peaks(sub.human, sub.so_coords, so.residual)
            for t, so in (("rigid", rigid), ("compliant", out["dynamic"]))}
    assert ankle(ours["compliant"]) < ankle(ours["rigid"]), ours
    assert _summary(sub, grf, out["dynamic"])[2] < _summary(sub, grf, rigid)[2]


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
