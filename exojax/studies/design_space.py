"""The design space of the optimizer: named parameter families read from models/design_space.json.

Each tuned component v of a design array lives in (lower, upper) through a smooth map of an
unconstrained variable z:  u = sigmoid(z),  v = lower + (upper - lower) u  (linear families) or
log10 v = log10 lower + (log10 upper - log10 lower) u  (log families). dv/dz never vanishes, so
a parameter near a bound keeps its gradient (a clip would zero it and leave it stuck).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exojax.errors import InputError

DEFAULT_PATH = Path(__file__).resolve().parents[2] / "models" / "design_space.json"


@dataclass(frozen=True)
class Param:
    """One design array (dotted name) and the components of it that are tuned."""
    family: str
    name: str                 # dotted design name, e.g. "strap.femur.k"
    components: tuple         # indices into the flattened array; () for a scalar
    lower: np.ndarray         # (n,) per tuned component
    upper: np.ndarray
    log: bool

    @property
    def path(self):
        return tuple(self.name.split("."))

    def labels(self):
        return [self.name] if not self.components else [f"{self.name}[{i}]" for i in self.components]


def _node(design, path, source):
    node = design
    for i, key in enumerate(path):
        if not isinstance(node, dict) or key not in node:
            raise InputError(source, f"unknown design parameter '{'.'.join(path[:i + 1])}'")
        node = node[key]
    if isinstance(node, dict):
        raise InputError(source, f"'{'.'.join(path)}' is a group, not a design parameter")
    return node


def _param(family, name, spec, log, design, source):
    arr = np.asarray(_node(design, tuple(name.split(".")), source), float)
    if not isinstance(spec, dict):
        raise InputError(source, f"{name}: needs an object with 'lower' and 'upper'")
    comps = spec.get("components", list(range(arr.size)) if arr.ndim else [])
    if not (isinstance(comps, list) and all(type(i) is int for i in comps)):
        raise InputError(source, f"{name}: components must be a list of indices")
    comps = tuple(comps)
    n = max(len(comps), 1)
    if any(not 0 <= i < arr.size for i in comps):
        raise InputError(source, f"{name}: component index out of range for shape {arr.shape}")
    try:
        lo = np.broadcast_to(np.asarray(spec["lower"], float), (n,)).copy()
        hi = np.broadcast_to(np.asarray(spec["upper"], float), (n,)).copy()
    except KeyError as e:
        raise InputError(source, f"{name}: missing {e.args[0]!r} bound") from None
    except ValueError:
        raise InputError(source, f"{name}: bounds must be numbers, one per component ({n})") from None
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise InputError(source, f"{name}: bounds must be finite")
    if np.any(lo >= hi):
        raise InputError(source, f"{name}: lower bound {lo.tolist()} must be below upper bound {hi.tolist()}")
    if log and np.any(lo <= 0):
        raise InputError(source, f"{name}: a log-scale family needs positive bounds, got {lo.tolist()}")
    return Param(family, name, comps, lo, hi, log)


class DesignSpace:
    """The tuned parameters of the chosen families, and the map z <-> design."""

    def __init__(self, params, families):
        self.params, self.families = tuple(params), tuple(families)

    @classmethod
    def load(cls, families=None, path=None):
        """families: names (default: the file's default_families); path: the JSON file."""
        from exojax.exo.design import default_design
        path = Path(path) if path is not None else DEFAULT_PATH
        try:
            spec = json.loads(path.read_text())
        except OSError as e:
            raise InputError(path, f"cannot read design space ({e.strerror})") from None
        except ValueError as e:
            raise InputError(path, f"not valid JSON ({e})") from None
        fams = spec.get("families") if isinstance(spec, dict) else None
        if not (isinstance(fams, dict) and fams):
            raise InputError(path, "needs a non-empty 'families' object")
        for f, fam in fams.items():
            if not (isinstance(fam, dict) and isinstance(fam.get("params"), dict) and fam["params"]):
                raise InputError(path, f"{f}: needs a non-empty 'params' object")
        defaults = spec.get("default_families", list(fams))
        if not (isinstance(defaults, list) and defaults and all(isinstance(d, str) and d in fams for d in defaults)):
            raise InputError(path, "default_families must be a non-empty list of its families")
        families = list(families) if families else defaults
        base, params = default_design(), []
        for f in families:
            if f not in fams:
                raise InputError("--params", f"unknown family '{f}' (choose from {', '.join(fams)})")
            fam = fams[f]
            if fam.get("scale", "linear") not in ("linear", "log"):
                raise InputError(path, f"{f}: scale must be 'linear' or 'log'")
            for name, ps in fam["params"].items():
                params.append(_param(f, name, ps, fam.get("scale") == "log", base, path))
        return cls(params, families)

    @property
    def size(self):
        return sum(len(p.lower) for p in self.params)

    def labels(self):
        return [lab for p in self.params for lab in p.labels()]

    def family_slices(self):
        """family -> slice of z."""
        out, i = {}, 0
        for p in self.params:
            n = len(p.lower)
            s = out.get(p.family, slice(i, i))
            out[p.family] = slice(s.start, i + n)
            i += n
        return out

    def _bounds(self):
        """Bounds of the mapped variable t (log10 for log families)."""
        lo = np.concatenate([np.log10(p.lower) if p.log else p.lower for p in self.params])
        hi = np.concatenate([np.log10(p.upper) if p.log else p.upper for p in self.params])
        return lo, hi

    def values(self, z):
        """Physical values (n,) of the tuned components (differentiable in z)."""
        import jax
        import jax.numpy as jnp
        lo, hi = self._bounds()
        t = lo + (hi - lo) * jax.nn.sigmoid(jnp.asarray(z))
        log = np.concatenate([np.full(len(p.lower), p.log) for p in self.params])
        return jnp.where(log, 10.0 ** t, t)

    def to_design(self, z, base):
        """base design with the tuned components set from z (jnp arrays; differentiable)."""
        import jax.numpy as jnp
        v = self.values(z)
        d = _copy_tree(base)
        i = 0
        for p in self.params:
            n = len(p.lower)
            *head, last = p.path
            node = d
            for k in head:
                node = node[k]
            old = jnp.asarray(node[last], float)
            if p.components:
                node[last] = old.reshape(-1).at[np.array(p.components)].set(v[i:i + n]).reshape(old.shape)
            else:
                node[last] = v[i]
            i += n
        return d

    def from_design(self, design, source="--design"):
        """z (n,) of a design whose tuned components lie strictly inside the bounds."""
        lo, hi = self._bounds()
        z, i = np.empty(self.size), 0
        for p in self.params:
            n = len(p.lower)
            arr = np.asarray(_node(design, p.path, source), float).reshape(-1)
            v = arr[list(p.components)] if p.components else arr[:1]
            for lab, x, a, b in zip(p.labels(), v, p.lower, p.upper):
                if not a < x < b:
                    raise InputError(source, f"start value {lab} = {x:g} is outside its bounds ({a:g}, {b:g})")
            t = np.log10(v) if p.log else v
            u = (t - lo[i:i + n]) / (hi[i:i + n] - lo[i:i + n])
            z[i:i + n] = np.log(u) - np.log1p(-u)
            i += n
        return z

    def overrides(self, design):
        """{dotted name: full array as list} of every tuned array, for a design.json file."""
        return {p.name: np.asarray(_node(design, p.path, "design"), float).tolist() for p in self.params}

    def describe(self):
        """Rows (label, family, lower, upper, scale) for reports."""
        return [(lab, p.family, float(a), float(b), "log" if p.log else "linear")
                for p in self.params for lab, a, b in zip(p.labels(), p.lower, p.upper)]


def _copy_tree(tree):
    return {k: _copy_tree(v) for k, v in tree.items()} if isinstance(tree, dict) else tree
