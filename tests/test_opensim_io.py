"""exojax.io.opensim: read/write .mot/.sto, bad files, GRF column groups, and the shared subject19 files."""
import math
import warnings

import numpy as np
import pytest
from conftest import SUBJECT19, needs_shared

from exojax.errors import InputError
from exojax.io.opensim import read_grf, read_motion, read_table, write_csv, write_sto

HEAD4 = "Coordinates\nversion=1\nnRows={n}\nnColumns={c}\ninDegrees={deg}\nendheader\n"


def motion_text(values, deg="no", n=None, labels=("time", "hip_flexion_r", "knee_angle_r", "pelvis_tx")):
    rows = "".join("\t".join(f"{v:g}" for v in r) + "\n" for r in values)
    return HEAD4.format(n=len(values) if n is None else n, c=len(labels), deg=deg) + "\t".join(labels) + "\n" + rows


def rows_rad(n=5):
    t = np.arange(n) / 100.0
    return [[ti, 0.5 * math.sin(ti), -1.2 + ti, 1.5 + 4 * ti] for ti in t]


def write(tmp_path, text, name="bad.mot"):
    p = tmp_path / name
    p.write_text(text)
    return p


def assert_input_error(path, match, reader=read_table):
    with pytest.raises(InputError) as e:
        reader(path)
    msg = str(e.value)
    assert str(path) in msg and "\n" not in msg
    assert match in msg, msg


def test_read_table_good(tmp_path):
    p = write(tmp_path, motion_text(rows_rad()), "good.mot")
    t = read_table(p)
    assert t.columns == ["hip_flexion_r", "knee_angle_r", "pelvis_tx"]
    assert t.data.shape == (5, 3) and t.data.dtype == np.float64
    assert t.in_degrees is False and t.header["nRows"] == "5"
    assert t.has("knee_angle_r") and not t.has("time")
    np.testing.assert_allclose(t.column("pelvis_tx"), 1.5 + 4 * t.time, atol=1e-6)
    with pytest.raises(InputError, match="missing column 'nope'"):
        t.column("nope")


def test_opensim3_header_whitespace(tmp_path):
    text = "walk.mot\ndatacolumns 3\ndatarows 3\nrange 0 0.02\nendheader\ntime  a  b\n0 1 2\n0.01 1 2\n 0.02   1   2\n"
    t = read_table(write(tmp_path, text, "v3.mot"))
    assert t.columns == ["a", "b"] and t.in_degrees is None and len(t.time) == 3
    assert_input_error(write(tmp_path, text.replace("datarows 3", "datarows 4"), "v3b.mot"), "truncated")


def test_missing_and_unreadable(tmp_path):
    assert_input_error(tmp_path / "nothere.sto", "cannot read")
    assert_input_error(tmp_path, "cannot read")  # a directory
    p = tmp_path / "binary.sto"
    p.write_bytes(b"\xff\xfe\x00\x81" * 10)
    assert_input_error(p, "cannot read")


def test_bad_files(tmp_path):
    good = motion_text(rows_rad())
    cases = {
        "noend.mot": (good.replace("endheader\n", ""), "endheader"),
        "notime.mot": (good.replace("time\t", "t\t"), "no 'time' column"),
        "truncated_rows.mot": (motion_text(rows_rad(), n=8), "truncated"),
        "truncated_line.mot": (good[: good.rindex("\t")], "line 12 has 3 values"),
        "ncols.mot": (good.replace("nColumns=4", "nColumns=5"), "nColumns=5"),
        "nonnum.mot": (good.replace("-1.19", "abc", 1), "non-numeric value 'abc'"),
        "nan.mot": (motion_text([r if i != 3 else [r[0], r[1], float("nan"), r[3]] for i, r in enumerate(rows_rad())]),
                    "column 'knee_angle_r' is nan at time 0.03"),
        "inf.mot": (good.replace("1.54", "inf", 1), "column 'pelvis_tx' is inf"),
        "time.mot": (motion_text([rows_rad()[0], rows_rad()[2], rows_rad()[1]]), "not strictly increasing"),
        "onerow.mot": (motion_text(rows_rad(1)), "at least 2 data rows"),
        "dup.mot": (good.replace("knee_angle_r", "hip_flexion_r"), "duplicate"),
    }
    for name, (text, match) in cases.items():
        assert_input_error(write(tmp_path, text, name), match)


def test_ragged_row(tmp_path):
    lines = motion_text(rows_rad()).splitlines()
    lines[9] += "\t7"
    assert_input_error(write(tmp_path, "\n".join(lines) + "\n"), "line 10 has 5 values, expected 4")


def test_read_motion_degrees(tmp_path):
    rad = np.array(rows_rad())
    deg = rad.copy()
    deg[:, 1:3] = np.degrees(deg[:, 1:3])
    deg[:, 2] -= 30  # knee well beyond +-3.5 "degrees"
    t = read_motion(write(tmp_path, motion_text(deg, deg="yes"), "deg.mot"))
    assert t.in_degrees is False
    np.testing.assert_allclose(t.column("hip_flexion_r"), rad[:, 1], atol=1e-5)
    np.testing.assert_allclose(t.column("knee_angle_r"), rad[:, 2] - math.radians(30), atol=1e-5)
    np.testing.assert_allclose(t.column("pelvis_tx"), rad[:, 3], atol=1e-5)  # translation untouched


def test_read_motion_wrong_flag(tmp_path):
    rad = np.array(rows_rad())
    deg = rad.copy()
    deg[:, 1:3] = np.degrees(deg[:, 1:3]) - 30
    assert_input_error(write(tmp_path, motion_text(deg, deg="no"), "says_no.mot"),
                       "values look like degrees but inDegrees=no", read_motion)
    assert_input_error(write(tmp_path, motion_text(rad, deg="yes"), "says_yes.mot"),
                       "values look like radians but inDegrees=yes", read_motion)


def test_read_motion_of_an_opensim4_states_table(tmp_path):
    """A Moco solution / StatesTrajectory .sto: coordinate values under their state paths, speeds
    (here 20 rad/s, which would look like degrees) and other states dropped."""
    rad = np.array(rows_rad())
    plain = read_motion(write(tmp_path, motion_text(rad), "plain.mot"))
    labels = ("time", "/jointset/hip_r/hip_flexion_r/value", "/jointset/hip_r/hip_flexion_r/speed",
              "/forceset/soleus_r/activation", "/jointset/walker_knee_r/knee_angle_r/value",
              "/jointset/ground_pelvis/pelvis_tx/value")
    states = np.column_stack([rad[:, :2], np.full(len(rad), 20.0), np.full(len(rad), 0.3), rad[:, 2:]])
    t = read_motion(write(tmp_path, motion_text(states, labels=labels), "states.sto"))
    assert t.columns == plain.columns == ["hip_flexion_r", "knee_angle_r", "pelvis_tx"]
    np.testing.assert_array_equal(t.data, plain.data)
    no_values = ("time", "/jointset/hip_r/hip_flexion_r/speed", "/forceset/soleus_r/activation")
    assert_input_error(write(tmp_path, motion_text(states[:, :3], labels=no_values), "speeds.sto"),
                       "a states table without coordinate values", read_motion)


def test_read_motion_missing_flag(tmp_path):
    rad = np.array(rows_rad())
    text = motion_text(rad).replace("inDegrees=no\n", "")
    with pytest.warns(UserWarning, match="inferred radians"):
        t = read_motion(write(tmp_path, text, "noflag.mot"))
    np.testing.assert_allclose(t.column("knee_angle_r"), rad[:, 2], atol=1e-5)
    deg = rad.copy()
    deg[:, 2] = np.degrees(deg[:, 2])
    with pytest.warns(UserWarning, match="inferred degrees"):
        t = read_motion(write(tmp_path, motion_text(deg).replace("inDegrees=no\n", ""), "noflag2.mot"))
    np.testing.assert_allclose(t.column("knee_angle_r"), rad[:, 2], atol=1e-5)


def test_write_sto_roundtrip(tmp_path):
    t = np.arange(50) / 120.0
    data = np.stack([np.sin(t), 1e-7 * np.cos(t), 1234.5678 * t], axis=1)
    p = tmp_path / "sub" / "out.sto"
    write_sto(p, t, ["a_moment", "b", "c_force"], data, name="inverse_dynamics")
    assert not (tmp_path / "sub" / "out.sto.tmp").exists()
    lines = p.read_text().splitlines()
    assert lines[:6] == ["inverse_dynamics", "version=1", "nRows=50", "nColumns=4", "inDegrees=no", "endheader"]
    assert lines[6] == "time\ta_moment\tb\tc_force"
    r = read_table(p)
    assert r.columns == ["a_moment", "b", "c_force"] and r.in_degrees is False
    np.testing.assert_allclose(r.time, t, rtol=1e-9)
    np.testing.assert_allclose(r.data, data, rtol=1e-7)
    write_sto(p, t, ["x"], data[:, 0], in_degrees=True)
    assert read_table(p).in_degrees is True


def test_write_csv(tmp_path):
    t = np.array([0.0, 0.5, 1.0])
    p = tmp_path / "out.csv"
    write_csv(p, t, ["a", "b"], np.arange(6.0).reshape(3, 2))
    assert p.read_text().splitlines()[0] == "time,a,b"
    arr = np.loadtxt(p, delimiter=",", skiprows=1)
    np.testing.assert_allclose(arr, [[0, 0, 1], [0.5, 2, 3], [1, 4, 5]])


def test_write_rejects_bad_input(tmp_path):
    p = tmp_path / "x.sto"
    for cols, data, time in [(["a"], np.zeros((3, 2)), np.arange(3.0)), (["a b"], np.zeros(3), np.arange(3.0)),
                             (["a"], [0, np.nan, 0], np.arange(3.0)), (["a"], np.zeros(3), [0, 2, 1])]:
        with pytest.raises(InputError, match=str(p)):
            write_sto(p, time, cols, data)
    assert not p.exists()


def grf_text(labels, n=4):
    vals = [[i * 0.01] + [(j + 1) * (i + 1) for j in range(len(labels))] for i in range(n)]
    rows = "".join("\t".join(f"{v:g}" for v in r) + "\n" for r in vals)
    return f"grf\nnColumns={len(labels) + 1}\nnRows={n}\nendheader\ntime\t" + "\t".join(labels) + "\n" + rows


def test_read_grf_naming_schemes(tmp_path):
    def names(prefix, torque=None):
        out = [f"{prefix}{k}{a}" for k in "vp" for a in "xyz"]
        return out + ([f"{torque}{a}" for a in "xyz"] if torque else [])

    schemes = {
        "classic": names("ground_force_", "ground_torque_") + names("1_ground_force_", "1_ground_torque_"),
        "prefix": names("l_ground_force_") + names("r_ground_force_", "r_ground_torque_"),
        "suffix": names("ground_force_r_", "ground_torque_r_") + names("ground_force_l_", "ground_torque_l_"),
        "calcn": (names("ground_force_calcn_r_") + [f"ground_force_calcn_r_m{a}" for a in "xyz"]
                  + names("ground_force_calcn_l_")),
    }
    for name, labels in schemes.items():
        g = read_grf(write(tmp_path, grf_text(labels), f"{name}.mot"))
        first = "l" if name == "prefix" else "r"
        second = "r" if first == "l" else "l"
        # column j holds (j+1)*(row+1): the first group's vx is column 0
        np.testing.assert_allclose(g.force[first][:, 0], np.arange(1, 5))
        np.testing.assert_allclose(g.point[first][0], [4, 5, 6])
        off = len(names("")) + (3 if name in ("classic", "suffix", "calcn") else 0)
        np.testing.assert_allclose(g.force[second][0], [off + 1, off + 2, off + 3])
        if name == "prefix":
            assert np.all(g.moment["l"] == 0) and np.all(g.moment["r"][0] == [13, 14, 15])
        else:
            np.testing.assert_allclose(g.moment[first][0], [7, 8, 9])


def test_read_grf_missing_side(tmp_path):
    labels = [f"ground_force_r_{k}{a}" for k in "vp" for a in "xyz"]
    p = write(tmp_path, grf_text(labels), "oneside.mot")
    assert_input_error(p, "no force group for side 'l' (found: ground_force_r_vx->r)", read_grf)
    assert_input_error(write(tmp_path, grf_text(["fx", "fy"]), "nogrf.mot"), "no force columns", read_grf)


@needs_shared
@pytest.mark.shared
def test_shared_ik():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ik = read_motion(SUBJECT19 / "IK" / "run400_ik.mot")
    assert ik.data.shape == (244, 37) and ik.in_degrees is False
    assert ik.columns[:6] == ["pelvis_tilt", "pelvis_list", "pelvis_rotation", "pelvis_tx", "pelvis_ty", "pelvis_tz"]
    assert ik.time[0] == pytest.approx(0.641667) and ik.time[-1] == pytest.approx(2.66667)
    np.testing.assert_allclose(np.diff(ik.time), 1 / 120, atol=2e-5)
    knee = ik.column("knee_angle_r")
    assert knee.min() < -2.0 and knee.max() < 0.1  # flexion negative, ~130 deg peak in swing


@needs_shared
@pytest.mark.shared
def test_shared_grf():
    g = read_grf(SUBJECT19 / "ID" / "run400_grf.mot")
    assert g.time.shape == (244,) and set(g.force) == {"r", "l"}
    mg = 66.24 * 9.81
    for s in "rl":
        assert g.force[s].shape == (244, 3) and 2.5 < g.force[s][:, 1].max() / mg < 3.5  # running: ~3 BW
        assert g.force[s][:, 1].min() > -20
    raw = read_table(g.path)
    np.testing.assert_array_equal(g.moment["l"][:, 2], raw.column("ground_force_calcn_l_mz"))
    np.testing.assert_array_equal(g.point["r"][:, 0], raw.column("ground_force_calcn_r_px"))


@needs_shared
@pytest.mark.shared
def test_shared_id():
    t = read_table(SUBJECT19 / "ID" / "run400_id.sto")
    assert t.has("knee_angle_r_moment") and t.has("pelvis_tx_force") and len(t.time) == 244
