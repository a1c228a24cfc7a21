"""Bad input: one-line error naming the file and the problem, exit status 2, nothing written;
an internal error: one line, exit status 1 (a traceback only with --debug)."""
import json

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


def _run(capsys, tmp_path, *args, status=2, out=None):
    out = tmp_path / "out" if out is None else out
    before = sorted(p.name for p in tmp_path.iterdir())
    code = main(["run", *args, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in err if line.startswith("exojax: error:")]
    assert code == status, (code, err)
    assert len(errors) == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before    # nothing written
    return errors[0]


def _design(tmp_path, obj):
    p = tmp_path / "design.json"
    p.write_text(json.dumps(obj))
    return p


@pytest.fixture
def no_compute(monkeypatch):
    """Fail the test if the run gets as far as preparing the subject."""
    from exojax.human import subject

    def prepare(*a, **k):
        raise AssertionError("computation started before the input was validated")
    monkeypatch.setattr(subject, "prepare", prepare)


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
    write_sto(g, t + 100.0, cols, np.stack(data, 1), name="GRF")      # another trial's times
    msg = _run(capsys, tmp_path, "--case", "noexo", "--motion", str(m), "--grf", str(g), "--mass", "66")
    assert msg == (f"exojax: error: {g}: its time 100-100.892 s does not overlap the motion's "
                   f"0-{tab.time[-1]:g} s (another trial?)")


def test_five_row_motion(tmp_path, capsys):
    p = _motion(tmp_path / "m.mot", n=5)
    msg = _run(capsys, tmp_path, "--motion", str(p), "--mass", "66")
    assert msg.startswith(f"exojax: error: {p}: ") and "5 rows" in msg


def test_string_design_value(tmp_path, capsys, no_compute):
    p = _design(tmp_path, {"geometry.hip_lateral": "wide"})
    msg = _run(capsys, tmp_path, "--design", str(p))
    assert msg.startswith(f"exojax: error: {p}: ") and "geometry.hip_lateral" in msg and "wide" in msg


@pytest.mark.parametrize("obj, words", [
    ({"strap_site.femur": [0, 3, 0]}, "strap_site.femur"),
    ({"strap_site": {"tibia": [0.3, -0.5, 0]}}, "strap_site.tibia"),
    ({"mass.femur": 0}, "must be positive"),
    ({"inertia.tibia": [1.0, 0.1, 0.1]}, "triangle inequality"),
    ({"geometry.hip_lateral": -0.1}, "geometry.hip_lateral"),
    ({"strap.femur.k": [1e5, True, 1e3]}, "strap.femur.k"),
    ({"actuator_limit": 10 ** 400}, "actuator_limit"),
])
def test_design_that_cannot_be_built(tmp_path, capsys, no_compute, obj, words):
    p = _design(tmp_path, obj)
    msg = _run(capsys, tmp_path, "--design", str(p))
    assert msg.startswith(f"exojax: error: {p}: ") and words in msg


def test_out_names_an_existing_file(tmp_path, capsys, no_compute):
    f = tmp_path / "results.txt"
    f.write_text("keep me\n")
    msg = _run(capsys, tmp_path, out=f)
    assert msg.startswith(f"exojax: error: {f}: ") and "existing file" in msg
    assert f.read_text() == "keep me\n"


def test_out_below_a_file(tmp_path, capsys, no_compute):
    f = tmp_path / "results.txt"
    f.write_text("")
    msg = _run(capsys, tmp_path, out=f / "sub")
    assert "is a file" in msg


@pytest.mark.parametrize("args, words", [
    (["--mass", "abc"], "--mass"), (["--dt", "nan"], "--dt"), (["--dt", "0.5"], "--dt"),
    (["--cutoff", "-3"], "--cutoff"), (["--lead-in", "inf"], "--lead-in"), (["--bogus"], "--bogus"),
    (["--motion", "/nonexistent/m.mot"], "file not found"), (["--design", "."], "is a directory"),
    (["--reserve-weight", "0"], "--reserve-weight: reserve weight must be positive"),
    (["--knee-weight", "-1"], "--knee-weight: knee weight must be >= 0"),
])
def test_bad_arguments(tmp_path, capsys, no_compute, args, words):
    assert words in _run(capsys, tmp_path, *args)


def test_negative_femur_length(tmp_path, capsys):
    """Geometry checked against the subject before any simulation (was: accepted, then NaN)."""
    p = _design(tmp_path, {"geometry.femur_length": -2})
    msg = _run(capsys, tmp_path, "--case", "passive", "--lead-in", "0", "--design", str(p))
    assert msg.startswith(f"exojax: error: {p}: ") and "geometry.femur_length" in msg


def test_divergence_names_case_design_step_and_quantity(tmp_path, capsys):
    """A design that passes every check but is unstable at dt (strap frequency 5.8e5 rad/s at
    1 ms steps) is stopped right after its simulation, naming the design file, not an output."""
    p = _design(tmp_path, {"strap.femur.k": [1e12, 1e12, 1e12]})
    msg = _run(capsys, tmp_path, "--case", "passive", "--lead-in", "0", "--design", str(p))
    assert msg.startswith(f"exojax: error: {p}: case passive: simulation diverged at step ")
    k = int(msg.split("at step ")[1].split()[0])
    assert 0 < k < 200 and "(t = " in msg


def test_check_simulation_reports_the_first_bad_step():
    from exojax.errors import InputError
    from exojax.studies.divergence import MAX_EXO_LAG, SimulationError, check_simulation
    t = 0.5 + 0.001 * np.arange(50)
    tau, lag = np.zeros((50, 4)), np.zeros((50, 6))
    tau[30, 2], lag[20, 5] = np.inf, 1.5 * MAX_EXO_LAG
    with pytest.raises(InputError) as e:
        check_simulation("mic", t, {"tau": tau}, "d.json", lag)
    assert str(e.value).startswith("d.json: case mic: simulation diverged at step 20 (t = 0.5200 s): exo joint lag")
    with pytest.raises(SimulationError, match=r"step 30 \(t = 0.5300 s\): tau is inf"):
        check_simulation("mac", t, {"tau": tau}, None)
    check_simulation("mac", t, {"tau": np.zeros((50, 4))}, None, lag * 0)


def test_internal_error_is_one_line_exit_1(tmp_path, capsys, monkeypatch):
    from exojax.human import subject

    def prepare(*a, **k):
        return 1 / 0
    monkeypatch.setattr(subject, "prepare", prepare)
    msg = _run(capsys, tmp_path, status=1)
    assert msg.startswith("exojax: error: internal error: ZeroDivisionError: division by zero")
    code = main(["run", "--debug", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 1 and "Traceback (most recent call last)" in err and 'return 1 / 0' in err
    assert err.strip().splitlines()[-1].startswith("exojax: error: internal error: ZeroDivisionError")


@pytest.mark.parametrize("case", ["five_rows", "out_is_file"])
def test_real_cli_in_a_subprocess(tmp_path, case):
    """The installed entry point, as a user runs it: stderr is exactly one line, exit status 2."""
    import subprocess
    import sys
    args = ["--out", str(tmp_path / "out")]
    if case == "five_rows":
        args += ["--motion", str(_motion(tmp_path / "m.mot", n=5)), "--mass", "66"]
    else:
        (tmp_path / "f").write_text("")
        args = ["--out", str(tmp_path / "f")]
    before = sorted(p.name for p in tmp_path.iterdir())
    r = subprocess.run([sys.executable, "-m", "exojax.cli", "run", *args], check=False, capture_output=True, text=True,
                       timeout=300)
    lines = [ln for ln in r.stderr.splitlines() if not ln.startswith(("exojax: warning:", "exojax: building",
                                                                        "exojax: HumanTrack"))]
    assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith("exojax: error: "), r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    if case == "out_is_file":     # refused before any computation
        assert "building the human model" not in r.stderr
