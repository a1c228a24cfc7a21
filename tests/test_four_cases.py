"""The paper's four-case pattern (Section 3) on the default motion and on the shared subject, and
the README's peak-torque table."""
import re
import warnings
from pathlib import Path

import pytest

from conftest import SUBJECT19, needs_shared


def _summaries(motion=None, grf=None, model=None, dt=0.001, cases=("noexo", "passive", "mic", "mac")):
    from exojax.exo.design import default_design
    from exojax.human.subject import prepare
    from exojax.report.summary import case_summary
    from exojax.studies.study import Study
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sub = prepare(motion, grf, None, model, dt=dt, lead_in=1.0)
    study = Study(sub, dt)
    return sub, {c: case_summary(sub, study.run(c, default_design())) for c in cases}, study


@pytest.fixture(scope="module")
def default_cases():
    return _summaries()


@pytest.fixture(scope="module")
def subject19_cases():
    if not SUBJECT19.is_dir():
        pytest.skip(f"shared reference data absent: {SUBJECT19}")
    return _summaries(SUBJECT19 / "IK" / "run400_ik.mot", SUBJECT19 / "ID" / "run400_grf.mot",
                      SUBJECT19 / "Models" / "final.osim")


def _check_passive_and_mic(s):
    n, p, mic = s["noexo"], s["passive"], s["mic"]
    rise = p["peak_grf_N"]["vertical"] / n["peak_grf_N"]["vertical"] - 1
    assert 0.31 <= rise <= 0.37, rise      # README: +34 % (paper +31 %)
    for k in ("knee_extension", "hip_flexion", "hip_extension", "hip_abduction"):
        assert p["peak_torque_Nm"][k] > n["peak_torque_Nm"][k], k
    for strap in ("femur_l", "tibia_l", "femur_r", "tibia_r"):
        assert mic["peak_strap_force_N"][strap]["fore_aft"] < p["peak_strap_force_N"][strap]["fore_aft"]
    for k in ("hip_flexion", "hip_extension"):
        assert mic["peak_torque_Nm"][k] < p["peak_torque_Nm"][k], k
    assert p["peak_knee_jrf_N"] > n["peak_knee_jrf_N"]
    assert mic["peak_knee_jrf_N"] > n["peak_knee_jrf_N"]


def _check_mac(s):
    n, p, mac = s["noexo"], s["passive"], s["mac"]
    for k in ("knee_extension", "hip_flexion", "hip_extension"):
        assert mac["peak_torque_Nm"][k] < n["peak_torque_Nm"][k], k
        assert mac["peak_torque_Nm"][k] < 0.7 * p["peak_torque_Nm"][k], k
    assert mac["peak_activation"]["bfsh"] < n["peak_activation"]["bfsh"]
    # sane interaction forces (paper: femur fore-aft strap ~840 N)
    assert max(v["fore_aft"] for v in mac["peak_strap_force_N"].values()) < 1500.0


def test_default_motion_passive_and_mic_pattern(default_cases):
    _check_passive_and_mic(default_cases[1])


def test_default_motion_mac_pattern(default_cases):
    _check_mac(default_cases[1])


@needs_shared
def test_subject19_passive_and_mic_pattern(subject19_cases):
    _check_passive_and_mic(subject19_cases[1])


@needs_shared
def test_subject19_mac_pattern(subject19_cases):
    s = subject19_cases[1]
    _check_mac(s)
    # README: MAC's peak femur strap force 837 N (paper 838 N); within 5 % of the paper's
    assert abs(s["mac"]["peak_strap_force_N"]["femur_l"]["fore_aft"] - 838.0) <= 0.05 * 838.0


@pytest.mark.parametrize("motion", ["default", pytest.param("subject19", marks=needs_shared)])
def test_unclamped_actuator_demand_within_the_paper_limit(motion, request):
    """With the +-4000 N limit lifted to 1e9 N, the MIC and MAC controllers' demand stays below
    4000 N over the reported cycle: the paper's actuators suffice and the clamp does not shape
    the results (the start-up transient in the lead-in, the straps stretched from the standing
    fit to the first frame's pose, asks for up to ~12 kN)."""
    import numpy as np

    from exojax.exo.design import apply_overrides, default_design
    sub, _, study = request.getfixturevalue(f"{motion}_cases")
    free = apply_overrides(default_design(), {"actuator_limit": 1e9})
    for c in ("mic", "mac"):
        demand = np.abs(np.asarray(study.simulator(c)(free, study.inputs).actuator)[sub.cycle]).max()
        assert 1.0 < demand < 4000.0, (c, demand)


# Known gaps against the paper's pattern (README): strict xfails flip to failures when fixed.
def _gap(motion, muscle, reason):
    marks = [pytest.mark.xfail(strict=True, reason=f"known gap (README): {reason}")]
    return pytest.param(motion, muscle, marks=marks + ([needs_shared] if motion == "subject19" else []),
                        id=f"{motion}-{muscle}")


@pytest.mark.parametrize("motion, muscle", [
    _gap("default", "recfem", "MAC raises the default cycle's peak recfem activation (0.30 -> 0.55)"),
    _gap("default", "glmax", "MAC raises the default cycle's peak glmax activation (0.29 -> 0.45; 0.21 "
                             "with the straps fitted at the first simulated frame)"),
    _gap("subject19", "recfem", "MAC raises subject 19's peak recfem activation (0.36 -> 0.53)"),
    _gap("subject19", "glmax", "MAC raises subject 19's peak glmax activation (0.32 -> 0.43)")])
def test_mac_lowers_the_papers_muscles(motion, muscle, request):
    s = request.getfixturevalue(f"{motion}_cases")[1]
    assert s["mac"]["peak_activation"][muscle] < s["noexo"]["peak_activation"][muscle]


@pytest.mark.parametrize("motion", ["default", pytest.param("subject19", marks=needs_shared)])
@pytest.mark.xfail(strict=True, reason="known gap: MIC leaves passive's peak hip abduction torque "
                                       "(default 245 -> 248 Nm, subject 19 224 -> 222 Nm); the paper's "
                                       "MIC lowers it by 15 % (171 -> 145 Nm)")
def test_mic_lowers_hip_abduction_like_the_paper(motion, request):
    s = request.getfixturevalue(f"{motion}_cases")[1]
    assert s["mic"]["peak_torque_Nm"]["hip_abduction"] <= 0.9 * s["passive"]["peak_torque_Nm"]["hip_abduction"]


def _readme_table_row(label):
    """{case: {column: Nm}} of one row of the README's peak-torque table."""
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    row = re.search(rf"^\| {re.escape(label)} \|(.*)\|$", text, re.MULTILINE).group(1)
    cols = ("hip_flexion", "hip_extension", "hip_abduction", "hip_rotation", "knee_extension")
    cells = [[float(v) for v in c.split("/")] for c in row.split("|")]
    return {case: {col: cells[j][i] for j, col in enumerate(cols)}
            for i, case in enumerate(("noexo", "passive", "mic", "mac"))}


@pytest.mark.parametrize("motion, label", [("default", "default cycle"),
                                           pytest.param("subject19", "subject 19", marks=needs_shared)])
def test_readme_peak_torque_table(motion, label, request):
    """The README's table is what the code computes: within 2 % (+ 0.5 Nm for the rounding)."""
    s = request.getfixturevalue(f"{motion}_cases")[1]
    for case, row in _readme_table_row(label).items():
        for col, claimed in row.items():
            ours = s[case]["peak_torque_Nm"][col]
            assert abs(ours - claimed) <= 0.02 * claimed + 0.5, (case, col, ours, claimed)


def test_time_step_convergence_passive(default_cases):
    """All reported peaks at dt = 1 ms and 0.5 ms differ by < 2 %, strap displacements by < 2 % or
    0.1 mm (the stiff fore-aft direction's 0.2-0.7 mm peaks sit in the touchdown transients)."""
    _, fine, _ = _summaries(dt=0.0005, cases=("passive",))
    coarse = default_cases[1]["passive"]

    def flat(d, p=""):
        for k, v in d.items():
            if isinstance(v, dict):
                yield from flat(v, f"{p}{k}.")
            elif (p + k).startswith("peak") and not k.startswith("peak_flight"):
                yield p + k, v
    a, b = dict(flat(coarse)), dict(flat(fine["passive"]))
    assert len(a) > 30
    for k in a:
        assert abs(a[k] - b[k]) <= 0.02 * abs(b[k]) + (1e-4 if "displacement" in k else 1e-9), (k, a[k], b[k])


@pytest.mark.parametrize("motion", ["default", pytest.param("subject19", marks=[needs_shared, pytest.mark.shared])])
def test_activation_dynamics_hold_in_every_case(motion, request):
    """The dynamic recruitment of each case's joint torques (no exo, passive, MIC, MAC) keeps
    every frame's rise and fall within the activation-dynamics bounds (issue 7)."""
    import numpy as np

    from exojax.exo.design import default_design
    from exojax.muscles.activation_dynamics import violation
    from exojax.muscles.recruitment import muscle_recruitment
    sub, _, study = request.getfixturevalue(f"{motion}_cases")
    for case in ("noexo", "passive", "mic", "mac"):
        tau = study.run(case, default_design())["tau"]
        a = np.asarray(muscle_recruitment(sub, tau, method="dynamic").activation)
        rise, fall = violation(a, study.dt)
        assert max(rise.max(), fall.max()) < 1e-12, case
        assert a.min() >= 0.0 and a.max() <= 1.0


def test_concurrent_cases_equal_one_after_another(default_cases):
    """Study.run_cases (one thread per case) gives each case exactly what Study.run gives alone."""
    import numpy as np

    from exojax.exo.design import default_design
    sub, _, study = default_cases
    cases = ("noexo", "passive", "mic", "mac")
    together = study.run_cases(cases, default_design())
    for c in cases:
        alone = study.run(c, default_design())
        for key in ("tau", "knee_jrf", "knee_jrf_r"):
            np.testing.assert_array_equal(together[c][key], alone[key], err_msg=f"{c} {key}")
        np.testing.assert_array_equal(together[c]["recruitment"].activation, alone["recruitment"].activation)
        if c != "noexo":
            np.testing.assert_array_equal(together[c]["exo"].q, alone["exo"].q)
            assert together[c]["transient"] == alone["transient"]


@pytest.mark.parametrize("motion", ["default", pytest.param("subject19", marks=needs_shared)])
def test_static_optimization_first_pass_certifies_every_frame(motion, request):
    """README (static optimization): every frame of the four cases passes the first pass's
    optimality test, so none needs the full 30-iteration solve."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from exojax.exo.design import default_design
    from exojax.muscles import static_optimization as so
    from exojax.muscles.recruitment import _arrays
    sub, _, study = request.getfixturevalue(f"{motion}_cases")
    x = _arrays(sub, sub.cycle, "static", "compliant", None, True)
    first = jax.jit(jax.vmap(lambda B, d: so._first_pass(B, d, 100.0)[2]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        runs = study.run_cases(("noexo", "passive", "mic", "mac"), default_design())
    for case, r in runs.items():
        tau = np.asarray(r["tau"])[:, sub.so_coords]
        for m, c in zip(x["groups"].muscles, x["groups"].coords):
            R = np.asarray(x["R"])[:, c][:, :, m]
            B = R * np.maximum(np.asarray(x["fmax"])[:, m], so.FMAX_FLOOR)[:, None, :]
            d = tau[:, c] - np.einsum("tjm,tm->tj", R, np.asarray(x["fp"])[:, m])
            ok = np.asarray(first(jnp.asarray(B), jnp.asarray(d)))
            assert ok.all(), (case, np.flatnonzero(~ok)[:10])
