"""Read and write OpenSim tables: .mot/.sto motion, storage and ground-reaction-force files.

Every bad-input condition raises :class:`exojax.errors.InputError` naming the file.
"""
import math
import os
import re
import warnings
from dataclasses import dataclass, field

import numpy as np

from exojax.errors import InputError


@dataclass
class Table:
    """A time table. ``data[:, j]`` is column ``columns[j]``; time is kept apart."""

    path: str
    time: np.ndarray
    columns: list
    data: np.ndarray
    in_degrees: object = None  # True/False as in the header, None if the header has no inDegrees line
    header: dict = field(default_factory=dict)

    def has(self, name):
        return name in self.columns

    def column(self, name):
        if name not in self.columns:
            raise InputError(self.path, f"missing column '{name}'")
        return self.data[:, self.columns.index(name)]


def _int_header(path, header, key):
    if key not in header:
        return None
    try:
        return int(header[key])
    except ValueError:
        raise InputError(path, f"header {key}={header[key]!r} is not an integer") from None


def read_table(path):
    """Read an OpenSim 3/4 .mot or .sto file (header, ``endheader``, labels, whitespace-separated rows)."""
    path = str(path)
    try:
        with open(path, encoding="utf-8") as f:
            lines = f.read().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(path, f"cannot read file ({e.__class__.__name__}: {e})") from None

    end = next((i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader"), None)
    if end is None:
        raise InputError(path, "no 'endheader' line: not an OpenSim .mot/.sto file")
    header = {}
    for ln in lines[:end]:
        s = ln.strip()
        if "=" in s:
            k, v = s.split("=", 1)
            header[k.strip()] = v.strip()
        elif s.split()[:1] in (["datarows"], ["datacolumns"]) and len(s.split()) == 2:
            # OpenSim 3 / SIMM style "datarows 244"
            header[{"datarows": "nRows", "datacolumns": "nColumns"}[s.split()[0]]] = s.split()[1]

    body = [(i + 1, ln) for i, ln in enumerate(lines[end + 1:], start=end + 1) if ln.strip()]
    if not body:
        raise InputError(path, "no column labels after 'endheader'")
    label_line = body[0][1]
    labels = [s.strip() for s in (label_line.split("\t") if "\t" in label_line else label_line.split())]
    labels = [s for s in labels if s]
    dup = sorted({s for s in labels if labels.count(s) > 1})
    if dup:
        raise InputError(path, f"duplicate column labels {dup}")
    lower = [s.lower() for s in labels]
    if "time" not in lower:
        raise InputError(path, f"no 'time' column (labels start {labels[:4]})")
    it = lower.index("time")

    ncol_hdr = _int_header(path, header, "nColumns")
    if ncol_hdr is not None and ncol_hdr != len(labels):
        raise InputError(path, f"header nColumns={ncol_hdr} but {len(labels)} column labels")

    rows = []
    for lineno, ln in body[1:]:
        parts = ln.split()
        if len(parts) != len(labels):
            raise InputError(path, f"line {lineno} has {len(parts)} values, expected {len(labels)} "
                                   "(ragged or truncated row)")
        try:
            rows.append([float(p) for p in parts])
        except ValueError:
            bad = next(p for p in parts if not _is_float(p))
            raise InputError(path, f"line {lineno}: non-numeric value {bad!r}") from None

    nrow_hdr = _int_header(path, header, "nRows")
    if nrow_hdr is not None and len(rows) < nrow_hdr:
        raise InputError(path, f"truncated: header nRows={nrow_hdr} but only {len(rows)} data rows")
    if len(rows) < 2:
        raise InputError(path, f"need at least 2 data rows, found {len(rows)}")

    arr = np.asarray(rows, dtype=np.float64)
    time = arr[:, it]
    if not np.all(np.isfinite(time)):
        k = int(np.flatnonzero(~np.isfinite(time))[0])
        raise InputError(path, f"time is {time[k]} in data row {k + 1}")
    data = np.delete(arr, it, axis=1)
    columns = [s for j, s in enumerate(labels) if j != it]
    bad = ~np.isfinite(data)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        raise InputError(path, f"column '{columns[j]}' is {data[k, j]} at time {time[k]:g}")
    dt = np.diff(time)
    if np.any(dt <= 0):
        k = int(np.flatnonzero(dt <= 0)[0])
        raise InputError(path, f"time not strictly increasing: {time[k]:g} then {time[k + 1]:g} "
                               f"(data rows {k + 1}-{k + 2})")

    flag = header.get("inDegrees", "").lower()
    in_degrees = True if flag == "yes" else False if flag == "no" else None
    return Table(path, time, columns, data, in_degrees, header)


def _is_float(s):
    try:
        float(s)
        return True
    except ValueError:
        return False


def is_translational(name):
    """True for coordinates in metres: *_tx/_ty/_tz (also as a token, e.g. knee_tx_r_beta) or '*translation*'."""
    tokens = re.split(r"[_/.]", name.lower())
    return bool({"tx", "ty", "tz"} & set(tokens)) or "translation" in name.lower()


def read_motion(path):
    """Read a coordinates file and return it in radians (in_degrees=False).

    A wrong inDegrees flag is an error: 'no' with any rotational |value| > 2*pi, or 'yes' with all
    rotational values within +-3.5 (they look like radians). A missing flag is inferred by the same
    rule (degrees if any |value| > 2*pi) with a warning.
    """
    t = _coordinate_values(read_table(path))
    rot = [j for j, c in enumerate(t.columns) if not is_translational(c)]
    peak = float(np.max(np.abs(t.data[:, rot]))) if rot else 0.0
    worst = t.columns[rot[int(np.argmax(np.max(np.abs(t.data[:, rot]), axis=0)))]] if rot else None
    deg = t.in_degrees
    if rot:
        if deg is False and peak > 2 * math.pi:
            raise InputError(t.path, f"values look like degrees but inDegrees=no ('{worst}' reaches {peak:.4g})")
        if deg is True and peak <= 3.5:
            raise InputError(t.path, "values look like radians but inDegrees=yes "
                                     f"(all rotational |values| <= {peak:.3g})")
    if deg is None:
        deg = peak > 2 * math.pi
        warnings.warn(f"{t.path}: no inDegrees line; inferred {'degrees' if deg else 'radians'} "
                      f"(largest rotational |value| {peak:.4g})", stacklevel=2)
    if deg:
        t.data = t.data.copy()
        t.data[:, rot] = np.deg2rad(t.data[:, rot])
    t.in_degrees = False
    _check_range(t, rot, MAX_ANGLE, "rad", "not a joint angle")
    _check_range(t, [j for j in range(len(t.columns)) if j not in rot], MAX_TRANSLATION, "m",
                 "wrong units?")
    return t


_STATE_VALUE = re.compile(r"/jointset/[^/]+/([^/]+)/value")


def _coordinate_values(t):
    """An OpenSim 4 states table (Moco solutions, StatesTrajectory; columns such as
    ``/jointset/hip_r/hip_flexion_r/value``) -> its coordinate values named as in a .mot; speeds
    and other state columns dropped. A table without state paths is returned as it is."""
    if not any(c.startswith("/") for c in t.columns):
        return t
    keep = [(j, m.group(1)) for j, c in enumerate(t.columns) if (m := _STATE_VALUE.fullmatch(c))]
    if not keep:
        raise InputError(t.path, "a states table without coordinate values "
                                 "(no /jointset/<joint>/<coordinate>/value column)")
    t.data = t.data[:, [j for j, _ in keep]]
    t.columns = [name for _, name in keep]
    return t


MAX_ANGLE = 4 * math.pi        # rad: two turns either way
MAX_TRANSLATION = 1000.0       # m
MAX_FORCE = 1e5                # N: force plates saturate well below (10-40 kN)
MAX_MOMENT = 1e5               # N m


def _check_range(t, cols, limit, unit, why):
    if not cols:
        return
    peak = np.max(np.abs(t.data[:, cols]), axis=0)
    j = int(np.argmax(peak))
    if peak[j] > limit:
        k = int(np.argmax(np.abs(t.data[:, cols[j]])))
        raise InputError(t.path, f"'{t.columns[cols[j]]}' is {t.data[k, cols[j]]:.4g} {unit} at time "
                                 f"{t.time[k]:g} (beyond {limit:.4g} {unit}: {why})")


@dataclass
class GRF:
    """Ground reaction per foot ('r', 'l'): force (N), centre of pressure (m), free moment (N m), ground frame."""

    path: str
    time: np.ndarray
    force: dict
    point: dict
    moment: dict


def _side(prefix):
    tokens = set(t for t in re.split(r"[_/.\s]", prefix.lower()) if t)
    r = bool(tokens & {"r", "right"})
    l = bool(tokens & {"l", "left"})
    return "r" if r and not l else "l" if l and not r else None


def read_grf(path):
    """Read a GRF .mot: per-foot groups ``<prefix>v{x,y,z}``, ``<prefix>p{x,y,z}`` and optional moments
    ``<prefix>m{x,y,z}`` or ``...ground_torque...{x,y,z}`` (zeros if absent).

    The side comes from name tokens (calcn_r, r_, _r_, right; l likewise). Without side tokens, OpenSim's
    classic pair ``ground_force_v*`` / ``1_ground_force_v*`` is read as right / left.
    """
    t = read_table(path)
    cols = {c: j for j, c in enumerate(t.columns)}

    def group(prefix, kind):
        names = [f"{prefix}{kind}{a}" for a in "xyz"]
        return [cols[n] for n in names] if all(n in cols for n in names) else None

    prefixes = [c[:-2] for c in t.columns if c.endswith("vx")]
    groups = {p: group(p, "v") for p in prefixes if group(p, "v") and group(p, "p")}
    if not groups:
        raise InputError(t.path, "no force columns '<prefix>vx/vy/vz' with matching 'px/py/pz' "
                                 f"(columns: {t.columns[:6]}...)")

    sides = {p: _side(p) for p in groups}
    unsided = [p for p, s in sides.items() if s is None]
    if len(unsided) == 2 and any(p.startswith("1_") and p[2:] in unsided for p in unsided):
        for p in unsided:
            sides[p] = "l" if p.startswith("1_") else "r"
    found = {"r": [p for p, s in sides.items() if s == "r"], "l": [p for p, s in sides.items() if s == "l"]}
    force, point, moment = {}, {}, {}
    for side, ps in found.items():
        if len(ps) != 1:
            desc = ", ".join(f"{p}vx->{sides[p] or '?'}" for p in groups)
            what = "no" if not ps else "several"
            raise InputError(t.path, f"{what} force group for side '{side}' (found: {desc})")
        p = ps[0]
        force[side] = t.data[:, groups[p]].copy()
        point[side] = t.data[:, group(p, "p")].copy()
        m = group(p, "m")
        if m is None:
            tq = [c for c in t.columns if "torque" in c and c[:-1].replace("torque", "force") == p and c[-1] in "xyz"]
            if len(tq) == 3:
                m = [cols[c] for c in sorted(tq, key=lambda c: c[-1])]
        moment[side] = t.data[:, m].copy() if m is not None else np.zeros_like(force[side])
        _check_range(t, groups[p], MAX_FORCE, "N", "wrong units?")
        _check_range(t, group(p, "p"), MAX_TRANSLATION, "m", "wrong units?")
        if m is not None:
            _check_range(t, m, MAX_MOMENT, "N m", "wrong units?")
    return GRF(t.path, t.time, force, point, moment)


def _check_write(path, time, columns, data):
    time = np.asarray(time, dtype=np.float64)
    data = np.asarray(data, dtype=np.float64)
    if data.ndim == 1:
        data = data[:, None]
    columns = [str(c) for c in columns]
    if time.ndim != 1 or data.ndim != 2 or data.shape != (time.size, len(columns)):
        raise InputError(path, f"shape mismatch: time {time.shape}, data {data.shape}, {len(columns)} columns")
    if time.size < 1:
        raise InputError(path, "no rows to write")
    bad = [c for c in columns if not c or any(ch.isspace() for ch in c) or c.lower() == "time"]
    if bad:
        raise InputError(path, f"invalid column names {bad} (empty, whitespace or 'time')")
    if len(set(columns)) != len(columns):
        raise InputError(path, "duplicate column names")
    if not (np.all(np.isfinite(time)) and np.all(np.isfinite(data))):
        raise InputError(path, "non-finite values in data")
    if np.any(np.diff(time) <= 0):
        raise InputError(path, "time not strictly increasing")
    return time, columns, data


def _atomic_write(path, text):
    path = str(path)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8", newline="\n") as f:
        f.write(text)
    os.replace(tmp, path)


def _rows(time, data, sep):
    # time gets more digits than data so high-rate time bases stay strictly increasing
    return "".join(sep.join([f"{ti:.10g}"] + [f"{v:.8g}" for v in row]) + "\n" for ti, row in zip(time, data))


def write_sto(path, time, columns, data, name="exojax", in_degrees=False):
    """Write an OpenSim 4 storage file (readable by read_table and OpenSim)."""
    time, columns, data = _check_write(path, time, columns, data)
    head = (f"{name}\nversion=1\nnRows={time.size}\nnColumns={len(columns) + 1}\n"
            f"inDegrees={'yes' if in_degrees else 'no'}\nendheader\n" + "\t".join(["time"] + columns) + "\n")
    _atomic_write(path, head + _rows(time, data, "\t"))


def write_csv(path, time, columns, data):
    """Write ``time,<columns>`` CSV (pandas/numpy readable)."""
    time, columns, data = _check_write(path, time, columns, data)
    _atomic_write(path, ",".join(["time"] + columns) + "\n" + _rows(time, data, ","))
