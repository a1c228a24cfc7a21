"""The paper's four-case pattern (Section 3) on the default motion and on the shared subject."""
import warnings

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
    return sub, {c: case_summary(sub, study.run(c, default_design())) for c in cases}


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
    assert 0.25 <= rise <= 0.40, rise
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
    assert s["mac"]["peak_activation"]["recfem"] < s["noexo"]["peak_activation"]["recfem"]


def test_actuators_within_limits(default_cases):
    for c in ("mic", "mac"):
        assert max(default_cases[1][c]["peak_actuator_force_N"].values()) <= 4000.0 + 1e-6


def test_time_step_convergence_passive(default_cases):
    """All reported peaks at dt = 1 ms and 0.5 ms differ by < 2 %."""
    _, fine = _summaries(dt=0.0005, cases=("passive",))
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
        assert abs(a[k] - b[k]) <= 0.02 * abs(b[k]) + 1e-9, (k, a[k], b[k])
