"""Read an OpenSim model file (.osim XML): bodies, joints, coordinates and joint functions.

Supports OpenSim 4 (joints in ``<JointSet>`` whose ``socket_parent_frame`` /
``socket_child_frame`` name PhysicalOffsetFrames in the joint's ``<frames>``, or a
body/ground directly) and OpenSim 3 (joints nested in ``<Body><Joint>`` or listed
in a JointSet, with ``parent_body``, ``location_in_parent``, ``orientation_in_parent``,
``location`` and ``orientation``).

Orientations are x-y-z body-fixed Euler angles in radians, as OpenSim writes them.
CustomJoint SpatialTransform functions are evaluable; translations are expressed in
the joint's parent offset frame (Simbody FunctionBased mobilizer convention).

Spline note: OpenSim's SimmSpline is an interpolating cubic spline whose end
conditions match the third derivative of a cubic through the first/last four knots
(Forsythe-Malcolm-Moler). Here SimmSpline and NaturalCubicSpline are both evaluated
with scipy's natural cubic spline: identical at the knots, and within a small
fraction of the knot-to-knot change between them (largest in the end intervals).
Outside the knot range both extrapolate linearly with the end slope, as OpenSim does.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

from exojax.errors import InputError

_SPLINES = ("SimmSpline", "NaturalCubicSpline")
MAX_MASS_KG = 1000.0   # no human segment comes near; beyond it a value is corrupt or in grams
_AXES = tuple(f"{k}{i}" for k in ("rotation", "translation") for i in (1, 2, 3))
_FUNCTIONS = ("LinearFunction", "Constant", "MultiplierFunction", "PolynomialFunction") + _SPLINES


# ---------------------------------------------------------------- functions

@dataclass
class LinearFunction:
    slope: float
    intercept: float

    def evaluate(self, q):
        return self.slope * np.asarray(q, float) + self.intercept


@dataclass
class Constant:
    value: float

    def evaluate(self, q):
        return np.full(np.shape(q), self.value, float) if np.ndim(q) else float(self.value)


@dataclass
class PolynomialFunction:
    coefficients: np.ndarray  # highest order first, as OpenSim stores them

    def evaluate(self, q):
        return np.polyval(self.coefficients, np.asarray(q, float))


@dataclass
class Spline:
    """SimmSpline / NaturalCubicSpline knots, evaluated as a natural cubic spline."""
    kind: str
    x: np.ndarray
    y: np.ndarray
    _cs: CubicSpline = field(init=False, repr=False)
    _slopes: tuple = field(init=False, repr=False)

    def __post_init__(self):
        self._cs = CubicSpline(self.x, self.y, bc_type="natural")
        d = self._cs.derivative()
        self._slopes = (float(d(self.x[0])), float(d(self.x[-1])))

    def evaluate(self, q):
        q = np.asarray(q, float)
        lo, hi = self.x[0], self.x[-1]
        inner = self._cs(np.clip(q, lo, hi))
        # linear extrapolation with the end slopes, like OpenSim
        s0, s1 = self._slopes
        out = np.where(q < lo, self.y[0] + (q - lo) * s0,
                       np.where(q > hi, self.y[-1] + (q - hi) * s1, inner))
        return float(out) if out.ndim == 0 else out


@dataclass
class MultiplierFunction:
    scale: float
    function: object

    def evaluate(self, q):
        return self.scale * self.function.evaluate(q)


# ---------------------------------------------------------------- model records

class Offset(NamedTuple):
    translation: np.ndarray  # (3,) m, in the parent body frame
    orientation: np.ndarray  # (3,) rad, x-y-z body-fixed


class OsimCoordinate(NamedTuple):
    joint: str
    range: np.ndarray  # (2,)
    default: float


@dataclass
class OsimBody:
    mass: float
    com: np.ndarray      # (3,) in the body frame
    inertia: np.ndarray  # (6,) [Ixx Iyy Izz Ixy Ixz Iyz] about the COM


@dataclass
class TransformAxis:
    name: str            # rotation1..3, translation1..3
    axis: np.ndarray     # (3,)
    coordinates: list
    function: object

    def value(self, q: dict):
        """Displacement along the axis (rad or m) for coordinate values ``q``.

        Only one-argument functions are supported: the first listed coordinate drives it.
        """
        if not self.coordinates:
            return float(self.function.evaluate(0.0))
        return self.function.evaluate(q[self.coordinates[0]])


@dataclass
class OsimJoint:
    type: str
    parent: str          # body name or 'ground'
    child: str
    parent_offset: Offset
    child_offset: Offset
    coordinates: list
    coordinate_defaults: dict = field(default_factory=dict)
    transform: list = field(default_factory=list)  # TransformAxis, CustomJoint only

    def _q(self, q):
        vals = dict(self.coordinate_defaults)
        if isinstance(q, dict):
            vals.update(q)
        elif q is not None:
            for name in self.coordinates:
                vals[name] = q
        return vals

    def translation(self, q=None) -> np.ndarray:
        """Child frame origin in the parent offset frame: sum of translation axes × function.

        ``q`` is one value for the joint's coordinates, a dict name->value, or None for defaults.
        Returns shape (3,) for scalar q, (len(q), 3) for an array.
        """
        vals = self._q(q)
        out = 0.0
        for ax in self.transform:
            if ax.name.startswith("translation"):
                out = out + np.multiply.outer(ax.value(vals), ax.axis)
        return np.asarray(out + np.zeros(3), float)

    def rotations(self, q=None) -> list:
        """[(axis, angle)] of rotation1..3 in order (applied body-fixed)."""
        vals = self._q(q)
        return [(ax.axis, ax.value(vals)) for ax in self.transform if ax.name.startswith("rotation")]


@dataclass
class OsimModel:
    path: Path
    name: str
    bodies: dict
    joints: dict
    coordinates: dict

    @property
    def total_mass(self) -> float:
        return float(sum(b.mass for b in self.bodies.values()))


# ---------------------------------------------------------------- parsing helpers

def _floats(src, elem, tag, n=None, default=None, finite=True):
    node = elem.find(tag)
    if node is None or node.text is None or not node.text.strip():
        if default is not None:
            return np.array(default, float)
        raise InputError(src, f"<{elem.tag} name={elem.get('name')!r}> has no <{tag}>")
    try:
        vals = np.array([float(t) for t in node.text.split()])
    except ValueError:
        raise InputError(src, f"<{tag}> of {elem.get('name')!r} is not numeric: {node.text.strip()!r}") from None
    if n is not None and vals.size != n:
        raise InputError(src, f"<{tag}> of {elem.get('name')!r} has {vals.size} values, expected {n}")
    if finite and not np.all(np.isfinite(vals)):
        raise InputError(src, f"<{tag}> of {elem.get('name')!r} is not finite: {node.text.strip()!r}")
    return vals


def _parse_function(src, elem):
    tag = elem.tag
    if tag == "function":  # OpenSim 3 wrapper, or MultiplierFunction's inner slot
        inner = [c for c in elem if c.tag in _FUNCTIONS]
        if not inner:
            raise InputError(src, f"empty or unsupported <function> ({[c.tag for c in elem]})")
        return _parse_function(src, inner[0])
    if tag == "LinearFunction":
        c = _floats(src, elem, "coefficients", 2)
        return LinearFunction(c[0], c[1])
    if tag == "Constant":
        return Constant(float(_floats(src, elem, "value", 1)[0]))
    if tag == "PolynomialFunction":
        return PolynomialFunction(_floats(src, elem, "coefficients"))
    if tag in _SPLINES:
        x, y = _floats(src, elem, "x"), _floats(src, elem, "y")
        if x.size != y.size or x.size < 2 or np.any(np.diff(x) <= 0):
            raise InputError(src, f"{tag} needs >= 2 increasing x with matching y (got {x.size}, {y.size})")
        return Spline(tag, x, y)
    if tag == "MultiplierFunction":
        inner = elem.find("function")
        if inner is None:
            raise InputError(src, "MultiplierFunction without <function>")
        return MultiplierFunction(float(_floats(src, elem, "scale", 1, [1.0])[0]), _parse_function(src, inner))
    raise InputError(src, f"unsupported function type {tag}")


def _parse_transform(src, joint):
    st = joint.find("SpatialTransform")
    if st is None:
        return []
    axes = []
    for ta in st.findall("TransformAxis"):
        fn = [c for c in ta if c.tag in _FUNCTIONS or c.tag == "function"]
        if not fn:
            raise InputError(src, f"TransformAxis {ta.get('name')} of joint {joint.get('name')} has no function")
        coords = (ta.findtext("coordinates") or "").split()
        name, axis = ta.get("name"), _floats(src, ta, "axis", 3)
        where = f"TransformAxis {name!r} of joint {joint.get('name')!r}"
        if name not in _AXES:
            raise InputError(src, f"{where}: name must be one of {', '.join(_AXES)}")
        if not np.linalg.norm(axis) > 0:
            raise InputError(src, f"{where}: zero axis")
        axes.append(TransformAxis(name, axis, coords, _parse_function(src, fn[0])))
    return axes


def _parse_coordinates(joint):
    node = joint.find("coordinates")
    if node is None:  # OpenSim 3
        node = joint.find("CoordinateSet/objects")
    return [] if node is None else node.findall("Coordinate")


def _compose(a: Offset, b: Offset) -> Offset:
    """Frame b expressed in frame a, returned relative to a's parent."""
    ra = Rotation.from_euler("XYZ", a.orientation)
    rot = ra * Rotation.from_euler("XYZ", b.orientation)
    return Offset(a.translation + ra.apply(b.translation), rot.as_euler("XYZ"))


def _resolve_frame(src, jname, ref, frames, bodies, depth=0):
    """Resolve a socket path to (body name or 'ground', Offset from that body)."""
    name = ref.strip().rstrip("/").split("/")[-1] if ref else ""
    zero = Offset(np.zeros(3), np.zeros(3))
    if name in frames and depth < 10:
        parent, off = frames[name]
        body, base = _resolve_frame(src, jname, parent, frames, bodies, depth + 1)
        chained = base.translation.any() or base.orientation.any()
        return body, _compose(base, off) if chained else off
    if name == "ground" or name in bodies:
        return name, zero
    raise InputError(src, f"joint {jname}: cannot resolve frame {ref!r}")


def _joint_v4(src, elem, bodies):
    jname = elem.get("name")
    frames = {}
    for f in elem.findall("frames/PhysicalOffsetFrame"):
        frames[f.get("name")] = (f.findtext("socket_parent") or "",
                                 Offset(_floats(src, f, "translation", 3, [0, 0, 0]),
                                        _floats(src, f, "orientation", 3, [0, 0, 0])))
    pref, cref = elem.findtext("socket_parent_frame"), elem.findtext("socket_child_frame")
    if not pref or not cref:
        raise InputError(src, f"joint {jname} lacks socket_parent_frame/socket_child_frame")
    parent, poff = _resolve_frame(src, jname, pref, frames, bodies)
    child, coff = _resolve_frame(src, jname, cref, frames, bodies)
    return parent, child, poff, coff


def _joint_v3(src, elem, child):
    jname = elem.get("name")
    parent = elem.findtext("parent_body")
    child = elem.findtext("child_body") or child
    if not parent or not child:
        raise InputError(src, f"joint {jname} lacks parent_body/child body")
    z = [0, 0, 0]
    poff = Offset(_floats(src, elem, "location_in_parent", 3, z), _floats(src, elem, "orientation_in_parent", 3, z))
    coff = Offset(_floats(src, elem, "location", 3, z), _floats(src, elem, "orientation", 3, z))
    return parent.strip(), child.strip(), poff, coff


# ---------------------------------------------------------------- entry point

def read_osim(path) -> OsimModel:
    """Parse an OpenSim 3/4 .osim file. Raises InputError (naming the file) on bad input."""
    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise InputError(src, "file not found")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as err:
        raise InputError(src, f"not valid XML ({err})") from None
    model = root if root.tag == "Model" else root.find("Model")
    if model is None:
        raise InputError(src, f"no <Model> element (root is <{root.tag}>)")

    bodyset = model.find("BodySet/objects")
    if bodyset is None:
        raise InputError(src, "no BodySet")
    bodies, nested = {}, []
    for b in bodyset.findall("Body"):
        name = b.get("name")
        if b.find("mass") is None:
            raise InputError(src, f"body {name} has no <mass>")
        mass = float(_floats(src, b, "mass", 1)[0])
        if b.find("inertia") is not None:
            inertia = _floats(src, b, "inertia", 6)
        else:  # OpenSim 3 stores the six components separately
            inertia = np.array([float(_floats(src, b, f"inertia_{k}", 1, [0.0])[0])
                                for k in ("xx", "yy", "zz", "xy", "xz", "yz")])
        jnode = b.find("Joint")  # OpenSim 3 nests the body's parent joint here
        nested += [(name, j) for j in (jnode if jnode is not None else [])]
        if name == "ground":  # OpenSim 3 lists ground as a body
            continue
        _check_inertial(src, name, mass, inertia)
        bodies[name] = OsimBody(mass, _floats(src, b, "mass_center", 3, [0, 0, 0]), inertia)

    jointset = model.find("JointSet/objects")
    entries = [(None, j) for j in (jointset if jointset is not None else [])] + nested
    if jointset is None and not nested:
        raise InputError(src, "no JointSet")

    joints, coords = {}, {}
    for child_body, j in entries:
        jname = j.get("name")
        if j.find("parent_body") is not None:
            parent, child, poff, coff = _joint_v3(src, j, child_body)
        else:
            parent, child, poff, coff = _joint_v4(src, j, bodies)
        cnames, defaults = [], {}
        for c in _parse_coordinates(j):
            cname = c.get("name")
            default = float(_floats(src, c, "default_value", 1, [0.0])[0])
            rng = _floats(src, c, "range", 2, [-np.inf, np.inf], finite=False)
            cnames.append(cname)
            defaults[cname] = default
            coords[cname] = OsimCoordinate(jname, rng, default)
        transform = _parse_transform(src, j)
        for ax in transform:
            unknown = [c for c in ax.coordinates[:1] if c not in cnames]
            if unknown:
                raise InputError(src, f"joint {jname}: TransformAxis {ax.name} uses coordinate "
                                      f"{unknown[0]!r}, not one of the joint's {cnames}")
        joints[jname] = OsimJoint(j.tag, parent, child, poff, coff, cnames, defaults, transform)
    return OsimModel(path, model.get("name", ""), bodies, joints, coords)


def _check_inertial(src, name, mass, inertia):
    """Mass >= 0; inertia (about the COM) positive semi-definite with the triangle inequality."""
    if not 0 <= mass <= MAX_MASS_KG:
        raise InputError(src, f"body {name} has mass {mass:g} kg (need 0 to {MAX_MASS_KG:g} kg)")
    xx, yy, zz, xy, xz, yz = inertia
    e = np.linalg.eigvalsh(np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]))
    tol = 1e-9 * max(abs(e[-1]), 1e-300)
    if e[0] < -tol or e[0] + e[1] < e[2] - tol:
        raise InputError(src, f"body {name}: inertia {inertia.tolist()} is not physical "
                              f"(principal moments {e.tolist()} must be >= 0 and obey the triangle inequality)")
