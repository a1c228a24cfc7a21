"""End-to-end `exojax run` (noexo) on the default motion and on the shared subject."""
import json

import numpy as np
import pytest

from conftest import SUBJECT19, needs_shared
from exojax.cli import main
from exojax.io.opensim import read_table

TABLE3 = {"hip_flexion", "hip_extension", "hip_abduction", "hip_rotation", "knee_extension"}


def test_default_motion_noexo(tmp_path):
    out = tmp_path / "res"
    assert main(["run", "--case", "noexo", "--out", str(out), "--dt", "0.002"]) == 0
    s = json.loads((out / "summary.json").read_text())
    c = s["cases"]["noexo"]
    assert set(c["peak_torque_Nm"]) == TABLE3
    assert set(c["peak_grf_N"]) == {"vertical", "fore_aft", "lateral"}
    assert set(c["peak_activation"]) == {"bflh", "bfsh", "glmax", "recfem", "vaslat", "vasmed"}
    assert 2.0 < c["peak_grf_N"]["vertical"] / (9.81 * s["subject"]["mass_kg"]) < 3.5
    tq = read_table(out / "noexo_torques.sto")
    assert "hip_flexion_r_moment" in tq.columns and "knee_angle_l_moment" in tq.columns
    assert len(read_table(out / "noexo_activations.sto").columns) == 80
    for png in ("grf.png", "torques.png", "activations.png"):
        assert (out / png).stat().st_size > 10_000


@needs_shared
@pytest.mark.shared
def test_subject19_with_measured_grf(tmp_path):
    out = tmp_path / "res"
    args = ["run", "--case", "noexo", "--motion", str(SUBJECT19 / "IK" / "run400_ik.mot"),
            "--grf", str(SUBJECT19 / "ID" / "run400_grf.mot"), "--model", str(SUBJECT19 / "Models" / "final.osim"),
            "--dt", "0.004", "--out", str(out)]
    assert main(args + ["--use-measured-grf"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["subject"]["mass_kg"] == pytest.approx(66.24, abs=0.01)
    v = s["validation"]["grf"]
    assert v["vertical"]["r"] > 0.99 and v["fore_aft"]["r"] > 0.95
    assert s["motion"]["grf"] == "measured"


def test_degrees_file_gives_the_same_result(tmp_path):
    """A motion written in degrees (inDegrees=yes) runs to the same torques as in radians."""
    from exojax.human.default_motion import default_motion
    from exojax.io.opensim import is_translational, write_sto
    tab = default_motion(n_cycles=3)
    deg = tab.data.copy()
    rot = [i for i, c in enumerate(tab.columns) if not is_translational(c)]
    deg[:, rot] = np.degrees(deg[:, rot])
    paths = {"rad": (tmp_path / "rad.mot", tab.data, False), "deg": (tmp_path / "deg.mot", deg, True)}
    peaks = {}
    for key, (p, data, in_deg) in paths.items():
        write_sto(p, tab.time, tab.columns, data, name="Coordinates", in_degrees=in_deg)
        out = tmp_path / key
        assert main(["run", "--case", "noexo", "--motion", str(p), "--mass", "66", "--dt", "0.004",
                     "--out", str(out)]) == 0
        peaks[key] = json.loads((out / "summary.json").read_text())["cases"]["noexo"]["peak_torque_Nm"]
    for k in TABLE3:
        assert peaks["deg"][k] == pytest.approx(peaks["rad"][k], rel=1e-6)


def test_default_motion_four_cases(tmp_path):
    out = tmp_path / "four"
    assert main(["run", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert list(s["cases"]) == ["noexo", "passive", "mic", "mac"]
    for c in ("passive", "mic", "mac"):
        r = s["cases"][c]
        assert set(r["peak_strap_force_N"]) == {"femur_l", "tibia_l", "femur_r", "tibia_r"}
        assert set(r["peak_actuator_force_N"]) == {"pelvis_l", "hip_l", "knee_l", "pelvis_r", "hip_r", "knee_r"}
        knee = read_table(out / f"{c}_knee_jrf.sto")
        assert knee.columns == ["knee_l_axial_force", "knee_r_axial_force"]
        assert r["peak_knee_jrf_N"] > 0 and r["peak_knee_jrf_right_N"] > 0
        assert r["peak_knee_jrf_N"] == pytest.approx(-knee.data[:, 0].min(), rel=1e-6)
        assert r["peak_knee_jrf_right_N"] == pytest.approx(-knee.data[:, 1].min(), rel=1e-6)
        exo = read_table(out / f"{c}_exo.sto")
        assert len(exo.columns) == 12 + 6 + 6 + 12
        disp = exo.data[:, exo.columns.index("strap_femur_l_lateral_displacement")]
        assert r["peak_strap_displacement_m"]["femur_l"]["lateral"] == pytest.approx(abs(disp).max(), rel=1e-6)
        for key, kind in (("peak_strap_force_N", ""), ("peak_strap_displacement_m", "_displacement")):
            cols = [exo.columns.index(f"strap_tibia_r_{a}{kind}") for a in ("fore_aft", "vertical", "lateral")]
            mag = np.linalg.norm(exo.data[:, cols], axis=1).max()
            assert r[key]["tibia_r"]["magnitude"] == pytest.approx(mag, rel=1e-6)
    md = (out / "table3.md").read_text()
    assert "| mac |" in md and "Paper" in md
    assert len((out / "table3.csv").read_text().splitlines()) == 5
    for png in ("strap_femur.png", "strap_tibia.png", "actuators.png", "knee_jrf.png"):
        assert (out / png).stat().st_size > 10_000


def test_reserve_and_knee_weights_reach_the_recruitment(tmp_path):
    """`--recruitment dynamic --reserve-weight 1 --knee-weight 10`: summary.json records them, and
    the written activations are the library's at w = 1 with the knee term (not the default cost)."""
    import warnings

    from exojax.human.loads import human_loads
    from exojax.human.subject import cycle_part, prepare
    from exojax.muscles.recruitment import muscle_recruitment
    out = tmp_path / "res"
    assert main(["run", "--case", "noexo", "--dt", "0.004", "--recruitment", "dynamic", "--reserve-weight", "1",
                 "--knee-weight", "10", "--out", str(out)]) == 0
    so = json.loads((out / "summary.json").read_text())["static_optimization"]
    assert so["method"] == "dynamic" and so["weight"] == 1.0 and so["knee_weight"] == 10.0
    written = read_table(out / "noexo_activations.sto")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sub = prepare(dt=0.004)
    grf, tau = cycle_part(sub, human_loads(sub))
    # the default cost through the same compiled program: a knee weight of 1e-12 keeps the knee
    # rows (the same shapes; the weights are values) but not their effect
    a = {(w, k): np.asarray(muscle_recruitment(sub, tau, method="dynamic", reserve_weight=w, knee_weight=k,
                                               shank_external=grf.force).activation)
         for w, k in ((1.0, 10.0), (100.0, 1e-12))}
    cols = [written.columns.index(m) for m in sub.human.muscles]
    np.testing.assert_allclose(written.data[:, cols], a[1.0, 10.0], atol=1e-6)
    assert np.abs(a[1.0, 10.0] - a[100.0, 1e-12]).max() > 0.05


def test_building_the_human_leaves_no_mujoco_log(tmp_path, monkeypatch, capfd):
    """myo-sim's empty-prefix warning is dropped without MuJoCo's MUJOCO_LOG.TXT in the user's
    directory; other MuJoCo warnings still reach stderr, and MuJoCo's handler is restored."""
    import mujoco
    from exojax.human.spec import _quiet, compile_spec, myolegs_spec
    monkeypatch.chdir(tmp_path)
    assert compile_spec(myolegs_spec()).nu == 80
    assert list(tmp_path.iterdir()) == []
    with _quiet():
        mujoco.get_mju_user_warning()("another warning")
    assert "MuJoCo warning: another warning" in capfd.readouterr().err
    assert mujoco.get_mju_user_warning() is None
