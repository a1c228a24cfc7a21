"""What a parameter sweep varies: design parameters by their dotted names, and the designs.

A grid gives each parameter ``lo:hi:n`` (``:log`` for log spacing) and takes every combination;
samples give each parameter ``lo:hi`` (``:log``) and draw ``N`` seeded random or Latin-hypercube
points; a family of the optimizer's design space (``strap_sites``, or ``all``) stands for each of
its parameters over its physical bounds. Names are the design's own (``strap.femur.k.0`` is the
fore-aft element of the femur strap stiffness, ``geometry.femur_length`` a scalar), as in
``--design`` files.
"""
from __future__ import annotations

import copy
import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from exojax.errors import InputError
from exojax.exo.design import check_design, default_design

DESIGN_LIMIT = 10_000   # more designs need --force (about 17 min at 10 designs/s)
SAMPLINGS = ("lhs", "random")
DESIGN_SPACE = Path(__file__).resolve().parents[2] / "models" / "design_space.json"


@dataclass(frozen=True)
class Param:
    name: str            # dotted design name, element index last for vector parameters
    lo: float
    hi: float
    n: int = 0           # grid points (0 for sampled parameters)
    log: bool = False


@dataclass(frozen=True)
class SweepSpec:
    params: tuple        # of Param
    samples: int = 0     # 0: full grid
    sampling: str = "lhs"
    seed: int = 0

    @property
    def names(self):
        return [p.name for p in self.params]

    @property
    def n_designs(self):
        return self.samples if self.samples else int(np.prod([p.n for p in self.params]))

    def to_json(self):
        return {"params": [asdict(p) for p in self.params], "samples": self.samples,
                "sampling": self.sampling, "seed": self.seed}

    def values(self):
        """(n_designs, n_params) parameter values, one row per design."""
        if not self.samples:
            axes = [_spaced(p, np.linspace(0.0, 1.0, p.n)) for p in self.params]
            mesh = np.meshgrid(*axes, indexing="ij")
            return np.stack([m.ravel() for m in mesh], axis=1)
        if self.sampling == "lhs":
            from scipy.stats import qmc
            u = qmc.LatinHypercube(d=len(self.params), seed=np.random.default_rng(self.seed)).random(self.samples)
        else:
            u = np.random.default_rng(self.seed).random((self.samples, len(self.params)))
        return np.stack([_spaced(p, u[:, i]) for i, p in enumerate(self.params)], axis=1)


def _spaced(p, u):
    """Map u in [0, 1] onto [lo, hi], linearly or logarithmically."""
    if p.n == 1 or p.lo == p.hi:
        return np.full(np.shape(u), p.lo)
    if p.log:
        return np.exp(np.log(p.lo) + u * (np.log(p.hi) - np.log(p.lo)))
    return p.lo + u * (p.hi - p.lo)


def resolve(name, design=None, where="--grid"):
    """Dotted name -> (path of keys, element index or None); InputError when the design lacks it."""
    node = default_design() if design is None else design
    keys = name.split(".")
    path = []
    for i, k in enumerate(keys):
        if isinstance(node, dict) and k in node:
            node = node[k]
            path.append(k)
            continue
        arr = np.asarray(node)
        if not isinstance(node, dict) and arr.ndim == 1 and i == len(keys) - 1 and k.isdigit():
            if int(k) >= arr.shape[0]:
                raise InputError(where, f"parameter '{name}': index {k} out of range (size {arr.shape[0]})")
            return tuple(path), int(k)
        raise InputError(where, f"unknown design parameter '{name}'")
    if isinstance(node, dict):
        raise InputError(where, f"'{name}' is a group of parameters, not one (e.g. '{name}.{next(iter(node))}')")
    if np.ndim(node) != 0:
        raise InputError(where, f"parameter '{name}' is a vector of {np.size(node)}: name one element "
                                f"('{name}.0' ... '{name}.{np.size(node) - 1}')")
    return tuple(path), None


def set_value(design, name, value):
    """Set one named scalar of a design (nested dict of arrays) in place."""
    path, idx = resolve(name, design)
    node = design
    for k in path[:-1]:
        node = node[k]
    if idx is None:
        node[path[-1]] = np.asarray(float(value))
    else:
        arr = np.array(node[path[-1]], dtype=float)
        arr[idx] = value
        node[path[-1]] = arr


def design_overrides(base, names, values):
    """A ``--design`` JSON object (dotted names, whole vectors) for one row of a sweep."""
    d = copy.deepcopy(base)
    for name, v in zip(names, values):
        set_value(d, name, v)
    return {".".join(resolve(n, d)[0]): np.asarray(_get(d, resolve(n, d)[0])).tolist() for n in names}


def _get(tree, path):
    for k in path:
        tree = tree[k]
    return tree


def design_space_families(path=DESIGN_SPACE):
    """family -> tuple of sampled Params over its scalars' physical bounds (vector elements as
    ``name.i``, log ranges for log-scale families) from the optimizer's design space
    (models/design_space.json), {} when there is none."""
    try:
        families = json.loads(Path(path).read_text())["families"]
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    out = {}
    for family, fam in families.items():
        params, log = [], fam.get("scale") == "log"
        for name, b in fam.get("params", {}).items():
            lo, hi = np.atleast_1d(b["lower"]).astype(float), np.atleast_1d(b["upper"]).astype(float)
            if "components" in b:
                names = [f"{name}.{c}" for c in b["components"]]
            elif np.ndim(b["lower"]) == 0:
                names = [name]
            else:
                names = [f"{name}.{i}" for i in range(len(lo))]
            params += [Param(n, float(lo[i]), float(hi[i]), 0, log) for i, n in enumerate(names)]
        out[family] = tuple(params)
    return out


def design_space_bounds(path=DESIGN_SPACE):
    """name -> (lo, hi) physical bounds of each scalar of the design space, {} when there is none."""
    return {p.name: (p.lo, p.hi) for fam in design_space_families(path).values() for p in fam}


def _number(text, where, what):
    try:
        v = float(text)
    except ValueError:
        raise InputError(where, f"{what} '{text}' is not a number") from None
    if not np.isfinite(v):
        raise InputError(where, f"{what} '{text}' is not finite")
    return v


def parse_params(text, where, grid):
    """'name=lo:hi:n[:log],...' (grid) or 'name=lo:hi[:log],...' (ranges) -> tuple of Param.
    Ranges also take families of the design space (``strap_sites``; ``all``: every family),
    each parameter over its physical bounds."""
    if not text or not text.strip():
        raise InputError(where, "no parameters given")
    params = []
    families = design_space_families()
    for item in text.split(","):
        item = item.strip()
        name, eq, rng = item.partition("=")
        name = name.strip()
        if not eq and (name in families or name == "all"):
            if grid:
                raise InputError(where, f"'{name}': a design-space family goes with --samples and "
                                        "--ranges (a grid needs a count per parameter)")
            for p in (q for f in families.values() for q in f) if name == "all" else families[name]:
                if any(q.name == p.name for q in params):
                    raise InputError(where, f"parameter '{p.name}' given twice")
                params.append(p)
            continue
        if not eq or not name:
            fam = "" if grid else ", a design-space family or all"
            raise InputError(where, f"'{item}' is not name={'lo:hi:n' if grid else 'lo:hi'}[:log]{fam}")
        resolve(name, where=where)
        fields = rng.split(":")
        log = fields[-1].strip() == "log"
        fields = fields[:-1] if log else fields
        if len(fields) != (3 if grid else 2):
            raise InputError(where, f"'{item}': expected {'lo:hi:n' if grid else 'lo:hi'}[:log]")
        lo, hi = (_number(f, where, f"'{name}' bound") for f in fields[:2])
        n = 0
        if grid:
            try:
                n = int(fields[2])
            except ValueError:
                raise InputError(where, f"'{name}': count '{fields[2]}' is not an integer") from None
            if n <= 0:
                raise InputError(where, f"'{name}': count must be positive, got {n}")
        if hi < lo:
            raise InputError(where, f"'{name}': reversed range {lo:g}:{hi:g}")
        if hi == lo and (not grid or n > 1):
            raise InputError(where, f"'{name}': empty range {lo:g}:{hi:g}")
        if log and lo <= 0:
            raise InputError(where, f"'{name}': a log range needs lo > 0, got {lo:g}")
        _append(params, Param(name, lo, hi, n, log), where)
    return tuple(params)


def _append(params, p, where):
    if any(q.name == p.name for q in params):
        raise InputError(where, f"parameter '{p.name}' given twice")
    params.append(p)


def check_bounds(params, where, base=None, bounds=None):
    """Every range inside the parameter's physical bounds: the optimizer's design space where it
    names the parameter, and the design's own validity checks at both ends of each range."""
    bounds = design_space_bounds() if bounds is None else bounds
    base = default_design() if base is None else base
    for p in params:
        if p.name in bounds:
            lo, hi = bounds[p.name]
            if p.lo < lo or p.hi > hi:
                raise InputError(where, f"'{p.name}': range {p.lo:g}:{p.hi:g} is outside the parameter's "
                                        f"physical bounds {lo:g}:{hi:g}")
        for v in (p.lo, p.hi):
            d = copy.deepcopy(base)
            set_value(d, p.name, v)
            try:
                check_design(d, where)
            except InputError as e:
                raise InputError(where, f"'{p.name}' = {v:g} is outside the parameter's physical bounds "
                                        f"({e.problem})") from None


def make_spec(grid=None, ranges=None, samples=None, sampling="lhs", seed=0, limit=DESIGN_LIMIT, force=False,
              base=None, bounds=None):
    """Validated SweepSpec from the command-line texts (InputError on a bad spec)."""
    if (grid is None) == (ranges is None):
        raise InputError("--grid", "give either --grid or --samples with --ranges")
    if grid is not None:
        if samples is not None:
            raise InputError("--samples", "--samples goes with --ranges, not --grid")
        params, where = parse_params(grid, "--grid", True), "--grid"
        spec = SweepSpec(params)
    else:
        if samples is None:
            raise InputError("--ranges", "needs --samples N")
        if samples <= 0:
            raise InputError("--samples", f"count must be positive, got {samples}")
        if seed < 0:
            raise InputError("--seed", f"seed must be >= 0, got {seed}")
        if sampling not in SAMPLINGS:
            raise InputError("--sampling", f"unknown sampling '{sampling}' (choose from {', '.join(SAMPLINGS)})")
        params, where = parse_params(ranges, "--ranges", False), "--ranges"
        spec = SweepSpec(params, samples, sampling, seed)
    check_bounds(params, where, base, bounds)
    if spec.n_designs > limit and not force:
        raise InputError(where, f"{spec.n_designs} designs is more than the limit of {limit} (use --force)")
    return spec


def spec_digest(obj):
    """Stable short hash of a JSON-able object (the sweep's identity in its --out)."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:16]
