"""Bad input: one-line error naming the file and the problem, non-zero exit, nothing written."""
import numpy as np
import pytest

from exojax.cli import main
from exojax.io.opensim import write_sto


def _motion(path, n=60, degrees=False, drop=None, nan=False, fs=120.0):
    from exojax.human.default_motion import default_motion
    tab = default_motion(n_cycles=1, fs=fs)
    cols = list(tab.columns)
    data = tab.data[:n].copy()
    if degrees:
        rot = [i for i, c in enumerate(cols) if not c.endswith(("_tx", "_ty", "_tz"))]
        data[:, rot] = np.degrees(data[:, rot])
    if drop:
        keep = [i for i, c in enumerate(cols) if c != drop]
        cols, data = [cols[i] for i in keep], data[:, keep]
    write_sto(path, tab.time[:n], cols, data, name="Coordinates", in_degrees=False)
    if nan:   # write_sto refuses NaN, so corrupt one value of the file by hand
        lines = path.read_text().splitlines()
        row = lines.index("endheader") + 2 + n // 2
        vals = lines[row].split("\t")
        vals[1 + cols.index("knee_angle_l")] = "nan"
        lines[row] = "\t".join(vals)
        path.write_text("\n".join(lines) + "\n")
    return path


def _run(capsys, tmp_path, *args):
    out = tmp_path / "out"
    code = main(["run", *args, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in err if line.startswith("exojax: error:")]
    assert code != 0
    assert len(errors) == 1, err
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out")]
    return errors[0]


def test_truncated_file(tmp_path, capsys):
    p = _motion(tmp_path / "m.mot")
    lines = p.read_text().splitlines()
    p.write_text("\n".join(lines[:-10]) + "\n")
    msg = _run(capsys, tmp_path, "--motion", str(p), "--mass", "66")
    assert str(p) in msg


def test_missing_coordinate(tmp_path, capsys):
    p = _motion(tmp_path / "m.mot", drop="hip_flexion_l")
    msg = _run(capsys, tmp_path, "--motion", str(p), "--mass", "66")
    assert str(p) in msg and "hip_flexion_l" in msg


def test_nan(tmp_path, capsys):
    p = _motion(tmp_path / "m.mot", nan=True)
    msg = _run(capsys, tmp_path, "--motion", str(p), "--mass", "66")
    assert str(p) in msg and "knee_angle_l" in msg


def test_degrees_flag_wrong(tmp_path, capsys):
    p = _motion(tmp_path / "m.mot", degrees=True)     # degrees written with inDegrees=no
    msg = _run(capsys, tmp_path, "--motion", str(p), "--mass", "66")
    assert str(p) in msg and "degrees" in msg


def test_shorter_than_one_gait_cycle(tmp_path, capsys):
    p = _motion(tmp_path / "m.mot", n=50)             # 0.42 s of a 0.67 s cycle
    msg = _run(capsys, tmp_path, "--motion", str(p), "--mass", "66")
    assert str(p) in msg and "gait cycle" in msg


def test_unknown_case(tmp_path, capsys):
    msg = _run(capsys, tmp_path, "--case", "turbo")
    assert "turbo" in msg


@pytest.mark.parametrize("mass", ["0", "-5", "nan"])
def test_non_positive_mass(tmp_path, capsys, mass):
    p = _motion(tmp_path / "m.mot")
    msg = _run(capsys, tmp_path, "--motion", str(p), "--mass", mass)
    assert "mass" in msg


def test_measured_grf_without_file(tmp_path, capsys):
    msg = _run(capsys, tmp_path, "--use-measured-grf")
    assert "--use-measured-grf" in msg


def test_grf_without_a_complete_cycle(tmp_path, capsys):
    """A GRF file with one left strike (shorter than the motion) is refused, naming the GRF file."""
    from exojax.human.default_motion import default_motion
    tab = default_motion(n_cycles=3)
    m = tmp_path / "m.mot"
    write_sto(m, tab.time, tab.columns, tab.data, name="Coordinates")
    g = tmp_path / "g.mot"
    t = np.arange(0, 0.9, 1 / 120.0)
    fy = np.where((t % 0.67) < 0.22, 1500.0, 0.0)       # left strikes at 0 and 0.67 s
    cols, data = [], []
    for side in ("r", "l"):
        for q in ("v", "p", "m"):
            for ax in "xyz":
                cols.append(f"ground_force_calcn_{side}_{q}{ax}")
                data.append(fy if (side, q, ax) == ("l", "v", "y") else 0 * t)
    write_sto(g, t, cols, np.stack(data, 1), name="GRF")
    msg = _run(capsys, tmp_path, "--case", "noexo", "--motion", str(m), "--grf", str(g), "--mass", "66")
    assert str(g) in msg and "gait cycle" in msg
