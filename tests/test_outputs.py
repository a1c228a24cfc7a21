"""OutputDir leaves no half-written outputs; write_json converts numpy and rejects NaN."""
import json

import numpy as np
import pytest

from exojax.io.outputs import OutputDir, write_json


def test_success_moves_files(tmp_path):
    out = tmp_path / "results" / "run1"
    with OutputDir(out) as tmp:
        assert tmp.parent == out.parent and tmp.name.startswith(".run1.tmp-")
        assert not out.exists()
        (tmp / "a.txt").write_text("a")
        (tmp / "sub").mkdir()
        (tmp / "sub" / "b.txt").write_text("b")
    assert (out / "a.txt").read_text() == "a"
    assert (out / "sub" / "b.txt").read_text() == "b"
    assert not tmp.exists()
    assert [p.name for p in out.parent.iterdir()] == ["run1"]


def test_replaces_same_name_keeps_others(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "a.txt").write_text("old")
    (out / "keep.txt").write_text("keep")
    with OutputDir(out) as tmp:
        (tmp / "a.txt").write_text("new")
    assert (out / "a.txt").read_text() == "new"
    assert (out / "keep.txt").read_text() == "keep"


def test_exception_leaves_nothing(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(RuntimeError):
        with OutputDir(out) as tmp:
            (tmp / "partial.txt").write_text("half")
            raise RuntimeError("boom")
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_exception_keeps_existing_untouched(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "a.txt").write_text("old")
    with pytest.raises(KeyError):
        with OutputDir(out) as tmp:
            (tmp / "a.txt").write_text("new")
            raise KeyError("x")
    assert [p.name for p in out.iterdir()] == ["a.txt"]
    assert (out / "a.txt").read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_write_json_numpy(tmp_path):
    path = tmp_path / "m.json"
    write_json(path, {"a": np.float32(1.5), "b": np.arange(3), "c": np.int64(7),
                      "d": [np.bool_(True), (1, 2)], "e": np.eye(2)})
    text = path.read_text()
    assert text.startswith("{\n  \"a\"")
    assert json.loads(text) == {"a": 1.5, "b": [0, 1, 2], "c": 7, "d": [True, [1, 2]], "e": [[1.0, 0.0], [0.0, 1.0]]}


@pytest.mark.parametrize("bad", [float("nan"), np.float64("nan"), np.array([1.0, np.inf]), {"x": [float("-inf")]}])
def test_write_json_rejects_nonfinite(tmp_path, bad):
    path = tmp_path / "m.json"
    with pytest.raises(ValueError):
        write_json(path, {"v": bad})
    assert not path.exists()
