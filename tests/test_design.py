"""Design files: overrides, and bad input rejected with one line naming the file."""
import json

import numpy as np
import pytest

from exojax.exo.design import default_design, load_design
from exojax.errors import InputError


def _write(tmp_path, obj, raw=None):
    p = tmp_path / "design.json"
    p.write_text(raw if raw is not None else json.dumps(obj))
    return p


def test_paper_defaults():
    d = default_design()
    total = float(d["mass"]["load_support"] + 2 * (d["mass"]["pelvis"] + d["mass"]["femur"] + d["mass"]["tibia"]))
    assert total == pytest.approx(23.0)
    np.testing.assert_array_equal(d["strap"]["femur"]["k"], [160000.0, 1600.0, 1600.0])
    np.testing.assert_array_equal(d["strap"]["tibia"]["c"], [400.0, 40.0, 40.0])
    assert float(d["actuator_limit"]) == 4000.0


def test_override_nested_and_dotted(tmp_path):
    p = _write(tmp_path, {"strap": {"femur": {"k": [1e5, 1e3, 1e3]}}, "geometry.hip_lateral": 0.1})
    d = load_design(p)
    np.testing.assert_array_equal(d["strap"]["femur"]["k"], [1e5, 1e3, 1e3])
    assert float(d["geometry"]["hip_lateral"]) == 0.1
    assert float(default_design()["geometry"]["hip_lateral"]) != 0.1


@pytest.mark.parametrize("obj,raw,words", [
    ({"strap": {"femur": {"stiffness": 1.0}}}, None, "unknown design parameter 'strap.femur.stiffness'"),
    ({"mass": {"femur": -3.0}}, None, "must not be negative"),
    ({"strap.tibia.k": [1.0, -2.0, 3.0]}, None, "must not be negative"),
    ({"actuator_limit": 0.0}, None, "actuator_limit"),
    ({"strap.tibia.k": [1.0, 2.0]}, None, "shape"),
    (None, "{not json", "not valid JSON"),
    (None, "[1, 2]", "JSON object"),
])
def test_bad_design_files(tmp_path, obj, raw, words):
    p = _write(tmp_path, obj, raw)
    with pytest.raises(InputError) as e:
        load_design(p)
    msg = str(e.value)
    assert str(p) in msg and words in msg and "\n" not in msg


def test_bad_design_cli_writes_nothing(tmp_path, capsys):
    from exojax.cli import main
    p = _write(tmp_path, {"mass": {"tibia": -1}})
    out = tmp_path / "out"
    assert main(["run", "--case", "passive", "--design", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "exojax: error:" in err and str(p) in err
    assert not out.exists()
