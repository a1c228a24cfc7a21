"""Property-based fuzzing of every reader and validator: each input ends in a valid result or one
clean InputError naming the file, never another exception (hypothesis, fixed seed). The commands'
arguments: test_fuzz_cli.py."""
import json
import math
import os
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from exojax.errors import InputError


def fuzz(n):
    """n examples, fixed seed (derandomized), no example database, no deadline."""
    return settings(max_examples=n, deadline=None, database=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
BAD_NUMBERS = ("nan", "NaN", "inf", "-inf", "1e999", "-1e400", "1e308", "-1e308", "", "x", "1.2.3", "0x10")


@pytest.fixture(scope="module")
def path(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz") / "input"


def _clean(err, path):
    msg = str(err)
    assert "\n" not in msg and msg.startswith(f"{path}: ") and len(msg) > len(str(path)) + 3, msg


def _write(path, data):
    path.write_bytes(data if isinstance(data, bytes) else data.encode("utf-8", "surrogatepass"))


# ---------------------------------------------------------------- text mutations

def _lines_mutation(draw, text, numeric_row0):
    """One structural mutation of an OpenSim table (lines: header ... endheader, labels, rows)."""
    lines = text.splitlines()
    end = lines.index("endheader")
    lab, rows = end + 1, list(range(end + 2, len(lines)))
    kind = draw(st.sampled_from(["truncate", "bytes", "number", "dup_col", "drop_col", "swap_rows",
                                 "repeat_time", "degrees", "nrows", "empty", "random", "huge", "ragged",
                                 "drop_label", "rename_time", "scale"]))
    if kind == "truncate":
        b = text.encode()
        return b[:draw(st.integers(0, len(b)))]
    if kind == "bytes":
        b = bytearray(text.encode())
        for _ in range(draw(st.integers(1, 8))):
            b[draw(st.integers(0, len(b) - 1))] = draw(st.integers(0, 255))
        return bytes(b)
    if kind == "random":
        return draw(st.binary(max_size=400))
    if kind == "empty":
        return draw(st.sampled_from([b"", b"\n", b"endheader\n", b"endheader\ntime\n"]))
    cells = [ln.split("\t") for ln in lines]
    if kind in ("number", "huge"):
        r, c = draw(st.sampled_from(rows)), draw(st.integers(0, len(cells[lab]) - 1))
        cells[r][c] = draw(st.sampled_from(BAD_NUMBERS if kind == "number" else ("1e300", "-1e300", "1e30")))
    elif kind == "dup_col":
        c = draw(st.integers(0, len(cells[lab]) - 1))
        for r in [lab] + rows:
            cells[r].append(cells[r][c])
    elif kind in ("drop_col", "drop_label"):
        c = draw(st.integers(0, len(cells[lab]) - 1))
        for r in [lab] + (rows if kind == "drop_col" else []):
            del cells[r][c]
    elif kind in ("swap_rows", "repeat_time"):
        a, b = sorted(draw(st.lists(st.sampled_from(rows), min_size=2, max_size=2, unique=True)))
        if kind == "swap_rows":
            cells[a], cells[b] = cells[b], cells[a]
        else:
            cells[b][0] = cells[a][0]
    elif kind == "degrees":
        flag = draw(st.sampled_from(["inDegrees=yes", "inDegrees=no", "inDegrees=maybe", ""]))
        cells = [[flag] if ln[0].startswith("inDegrees") else ln for ln in cells]
    elif kind == "nrows":
        n = draw(st.sampled_from(["0", "-1", "1000000", "abc", "2.5"]))
        cells = [[f"nRows={n}"] if ln[0].startswith("nRows") else ln for ln in cells]
    elif kind == "ragged":
        del cells[draw(st.sampled_from(rows))][-1]
    elif kind == "rename_time":
        cells[lab][0] = draw(st.sampled_from(["Time", "t", "TIME", "frame"]))
    elif kind == "scale":   # wrong units: a whole column times 1000 (mm) or 180/pi (degrees)
        c = draw(st.integers(1, len(cells[lab]) - 1))
        k = draw(st.sampled_from([1000.0, 180 / math.pi, -1.0, 1e6]))
        for r in rows:
            cells[r][c] = f"{float(cells[r][c]) * k:.10g}"
    return "\n".join("\t".join(c) for c in cells) + "\n"


def _motion_text(n_rows):
    import tempfile

    from exojax.human.default_motion import default_motion
    from exojax.io.opensim import write_sto
    tab = default_motion(n_cycles=1, fs=60.0)
    with tempfile.TemporaryDirectory() as d:
        p = os.path.join(d, "m.mot")
        write_sto(p, tab.time[:n_rows], tab.columns, tab.data[:n_rows], name="Coordinates")
        return open(p).read()


def _grf_text(n_rows=24):
    t = np.arange(n_rows) / 120.0
    cols, data = [], []
    for side in ("r", "l"):
        for q in ("v", "p", "m"):
            for ax in "xyz":
                cols.append(f"ground_force_calcn_{side}_{q}{ax}")
                data.append(np.full_like(t, 800.0) * np.sin(5 * t + len(cols)))
    head = f"GRF\nversion=1\nnRows={n_rows}\nnColumns={len(cols) + 1}\ninDegrees=no\nendheader\n"
    body = "".join("\t".join(f"{v:.8g}" for v in [ti, *row]) + "\n" for ti, row in zip(t, np.stack(data, 1)))
    return head + "\t".join(["time"] + cols) + "\n" + body


MOTION = _motion_text(40)
GRF_TEXT = _grf_text()


def _check_table(t):
    assert t.data.shape == (t.time.size, len(t.columns)) and t.time.size >= 2
    assert np.all(np.isfinite(t.time)) and np.all(np.isfinite(t.data))
    assert np.all(np.diff(t.time) > 0) and len(set(t.columns)) == len(t.columns)


@fuzz(150)
@given(st.data())
def test_fuzz_motion_reader(path, data):
    from exojax.io.opensim import read_motion
    _write(path, _lines_mutation(data.draw, MOTION, True))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")      # a missing inDegrees line is a warning
            t = read_motion(path)
    except InputError as e:
        _clean(e, path)
        return
    _check_table(t)
    rot = [j for j, c in enumerate(t.columns) if not c.endswith(("_tx", "_ty", "_tz"))]
    assert t.in_degrees is False and np.abs(t.data[:, rot]).max() <= 2 * math.pi * 2 + 1e-9


@fuzz(100)
@given(st.data())
def test_fuzz_grf_reader(path, data):
    from exojax.io.opensim import read_grf
    _write(path, _lines_mutation(data.draw, GRF_TEXT, True))
    try:
        g = read_grf(path)
    except InputError as e:
        _clean(e, path)
        return
    for s in ("r", "l"):
        for a in (g.force[s], g.point[s], g.moment[s]):
            assert a.shape == (g.time.size, 3) and np.all(np.isfinite(a))


# ---------------------------------------------------------------- motion: reader + filter + spline

@fuzz(60)
@given(st.data())
def test_fuzz_motion_build(path, data):
    """read_motion then build_motion (missing coordinates, filter, quintic spline)."""
    from exojax.human.motion import build_motion
    from exojax.io.opensim import read_motion
    n = data.draw(st.integers(2, 40))
    _write(path, _lines_mutation(data.draw, _motion_text(n), True) if data.draw(st.booleans()) else _motion_text(n))
    cutoff = data.draw(st.sampled_from([12.0, 6.0, 29.0, 30.0, 0.0, -1.0, float("nan"), float("inf")]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            t = read_motion(path)
            m = build_motion(t, (t.time[0], t.time[-1]), cutoff)
        except InputError as e:
            assert "\n" not in str(e)
            return
    q, qd, qdd = m.evaluate(m.t_raw)
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(qd)) and np.all(np.isfinite(qdd))


# ---------------------------------------------------------------- .osim

def _osim_mutation(draw, text):
    import xml.etree.ElementTree as ET
    kind = draw(st.sampled_from(["truncate", "bytes", "text", "remove", "duplicate", "attr"]))
    if kind == "truncate":
        return text.encode()[:draw(st.integers(0, len(text)))]
    if kind == "bytes":
        b = bytearray(text.encode())
        for _ in range(draw(st.integers(1, 6))):
            b[draw(st.integers(0, len(b) - 1))] = draw(st.integers(0, 255))
        return bytes(b)
    root = ET.fromstring(text)
    parents = [(p, c) for p in root.iter() for c in p]
    p, c = draw(st.sampled_from(parents))
    if kind == "text":
        words = (c.text or "").split() or ["0"]
        words[draw(st.integers(0, len(words) - 1))] = draw(st.sampled_from(BAD_NUMBERS + ("-1", "-5", "0")))
        c.text = " ".join(draw(st.permutations(words))[:draw(st.integers(0, len(words) + 1))] or words)
    elif kind == "remove":
        p.remove(c)
    elif kind == "duplicate":
        p.append(c)
    else:
        c.set("name", draw(st.sampled_from(["", "ground", "thigh", "shank", "hip", "x y"])))
    return ET.tostring(root)


def _check_osim(m):
    for b in m.bodies.values():
        assert math.isfinite(b.mass) and b.mass >= 0
        assert np.all(np.isfinite(b.com)) and np.all(np.isfinite(b.inertia))
    for j in m.joints.values():
        for off in (j.parent_offset, j.child_offset):
            assert np.all(np.isfinite(off.translation)) and np.all(np.isfinite(off.orientation))
        for ax in j.transform:
            assert ax.name in ("rotation1", "rotation2", "rotation3",
                               "translation1", "translation2", "translation3")
            assert np.all(np.isfinite(ax.axis)) and np.linalg.norm(ax.axis) > 0
        v = j.translation(0.1)
        assert np.all(np.isfinite(v))


@fuzz(100)
@given(st.data())
def test_fuzz_osim_reader(path, data):
    from test_osim import V3, V4

    from exojax.io.osim import read_osim
    _write(path, _osim_mutation(data.draw, data.draw(st.sampled_from([V4, V3]))))
    try:
        m = read_osim(path)
    except InputError as e:
        _clean(e, path)
        return
    _check_osim(m)


# ---------------------------------------------------------------- design JSON

def _names():
    from exojax.exo.design import _flatten, default_design
    return [n for n, _ in _flatten(default_design())]


_leaf = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**400, 10**400),
                  st.booleans(), st.none(), st.text(max_size=5),
                  st.sampled_from([0.0, -0.0, 1e-300, -2.0, 0.13, 3.0, 1e308]))
_value = st.recursive(_leaf, lambda v: st.lists(v, max_size=4) | st.dictionaries(st.text(max_size=6), v, max_size=3),
                      max_leaves=8)


@fuzz(150)
@given(st.data())
def test_fuzz_design_file(path, data):
    from exojax.exo.design import _flatten, default_design, load_design
    names = _names()
    key = st.one_of(st.sampled_from(names), st.sampled_from(names).map(lambda n: n.rsplit(".", 1)[0]),
                    st.text(max_size=12))
    obj = data.draw(st.dictionaries(key, _value, max_size=4))
    text = json.dumps(obj, allow_nan=True)
    if data.draw(st.integers(0, 4)) == 0:   # truncated or corrupted text
        text = text[:data.draw(st.integers(0, len(text)))]
    _write(path, text)
    try:
        d = load_design(path)
    except InputError as e:
        _clean(e, path)
        return
    ref = dict(_flatten(default_design()))
    got = dict(_flatten(d))
    assert got.keys() == ref.keys()
    for k, v in got.items():
        assert v.dtype == np.float64 and v.shape == ref[k].shape and np.all(np.isfinite(v)), k


def _mutate_space(data, node, depth=0):
    """The design-space JSON with one node (drawn along a path from the root) replaced or removed."""
    if depth > 4 or not isinstance(node, (dict, list)) or not node or data.draw(st.integers(0, 3)) == 0:
        return data.draw(st.one_of(_value, st.dictionaries(st.text(max_size=8), _value, max_size=2),
                                   st.sampled_from([{}, [], None, "log", [0, 1.5], ["strap_sites"]])))
    keys = list(node) if isinstance(node, dict) else list(range(len(node)))
    k = data.draw(st.sampled_from(keys))
    out = dict(node) if isinstance(node, dict) else list(node)
    if data.draw(st.integers(0, 5)) == 0:
        out.pop(k)
    else:
        out[k] = _mutate_space(data, node[k], depth + 1)
    return out


@fuzz(150)
@given(st.data())
def test_fuzz_design_space_file(path, data):
    """--space: a mutated models/design_space.json loads into finite bounds, or stops with one
    clean InputError naming the file."""
    from exojax.studies.design_space import DEFAULT_PATH, DesignSpace
    _write(path, json.dumps(_mutate_space(data, json.loads(DEFAULT_PATH.read_text())), allow_nan=True))
    try:
        space = DesignSpace.load(None, path)
    except InputError as e:
        _clean(e, path)
        return
    lo, hi = space._bounds()
    assert space.size == len(lo) > 0 and np.all(np.isfinite(lo)) and np.all(lo < hi)
