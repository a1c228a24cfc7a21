"""Exoskeleton design parameters: one pytree (nested dict of float arrays), paper defaults.

Geometry is expressed relative to the human it is fitted to (``exojax.exo.model.human_fit``): lateral
offsets of the exo joints from the human hip and knee centres, link length changes, strap and
actuator attachment points in segment frames (OpenSim axes: x forward, y up, z right; left-side
z values are mirrored). Masses and inertias: Table 1; strap constants: Table 2.
"""
from __future__ import annotations

import copy
import json

import numpy as np

from exojax.errors import InputError

PARTS = ("load_support", "pelvis", "femur", "tibia")
STRAPS = ("femur", "tibia")


def default_design():
    f = lambda *v: np.array(v if len(v) > 1 else v[0], dtype=float)
    return {
        "mass": {"load_support": f(3.0), "pelvis": f(5.0), "femur": f(3.0), "tibia": f(2.0)},
        # principal moments (kg m^2) about each part's COM, axes x fore-aft, y vertical, z lateral
        "inertia": {"load_support": f(0.150, 0.050, 0.110), "pelvis": f(0.0181, 0.0311, 0.0172),
                    "femur": f(0.0640, 0.0011, 0.0640), "tibia": f(0.0420, 0.0007, 0.0420)},
        "strap": {
            s: {"k": f(160000.0, 1600.0, 1600.0), "c": f(400.0, 40.0, 40.0)} for s in STRAPS},
        "geometry": {
            # load support COM relative to the pelvis origin (pelvis frame)
            "load_support_com": f(-0.16, 0.06, 0.0),
            # exo-pelvis (ab/adduction) hinge relative to the hip centre: (x, y up, lateral)
            "pelvis_hinge": f(0.0, 0.14, 0.13),
            "hip_lateral": f(0.13),          # exo hip axis: lateral of the hip centre, on its axis
            "knee_lateral": f(0.11),         # exo knee axis: lateral of the knee centre
            "femur_length": f(0.0),          # change of the exo hip-knee distance from the human's
            "pelvis_com": f(0.0, 0.06, 0.0),   # relative to the exo-pelvis hinge
            "femur_com": f(0.0, -0.5, 0.0),    # y as a fraction of the exo femur length
            "tibia_com": f(0.0, -0.35, 0.0),   # y as a fraction of the human tibia length
        },
        # strap points on the human segment axis (segment frame; y as a fraction of segment length):
        # a cuff transmits its load to the bone axis, so fore-aft loads make no axial-rotation
        # torque. Distal thigh and lower shank cuffs (~8 cm above the knee / ankle centres): the
        # knee is assisted through the tibia strap alone, so its lever arm about the knee sets
        # the fore-aft force a knee torque needs, and the femur strap's lever about the hip the
        # force that balances that force's hip moment (at 0.55 / 0.30 the MAC knee assist needed
        # ~2-3x the paper's 838 N femur / ~500 N tibia strap forces).
        "strap_site": {"femur": f(0.0, -0.80, 0.0), "tibia": f(0.0, -0.80, 0.0)},
        # actuator end points in the parent / child part frames (relative to the joint spanned)
        "actuator_site": {
            "pelvis": {"parent": f(0.0, 0.10, -0.10), "child": f(0.0, 0.10, 0.0)},  # load support -> exo-pelvis
            "hip": {"parent": f(0.10, 0.02, 0.0), "child": f(0.06, -0.20, 0.0)},     # exo-pelvis -> exo-femur
            # exo-femur -> exo-tibia, behind the knee: moment arm 0.07 m at 20 deg flexion, 0.10 at
            # 40, 0.17 at 100-120, 0.13 at 140 (running swing reaches ~140 deg; with the child point
            # at (-0.07, -0.12) the line of action crossed the knee axis at 133 deg)
            "knee": {"parent": f(-0.06, 0.24, 0.0), "child": f(-0.025, -0.17, 0.0)},
        },
        "actuator_limit": f(4000.0),
        # first-order lag of the actuator force behind the controller's command (s); 0 = ideal
        "actuator_time_constant": f(0.0),
    }


def stack_designs(design, n):
    """n copies of a design on a new leading axis, for ``jax.vmap`` over designs."""
    import jax
    import jax.numpy as jnp
    return jax.tree_util.tree_map(lambda a: jnp.broadcast_to(jnp.asarray(a), (n,) + np.shape(a)), design)


def _flatten(tree, prefix=""):
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _flatten(v, f"{prefix}{k}.")
    else:
        yield prefix[:-1], tree


# limits of a design that can be built (all lengths in metres)
STRAP_AXIS_RADIUS = 0.10   # strap points within this distance of the segment axis (thigh, shank radius 5-9 cm)
MIN_LINK = 0.05            # shortest exo femur link (hip axis to knee axis, along the thigh)


def _positive(name):
    return name.startswith(("mass.", "inertia.")) or name in ("actuator_limit", "geometry.hip_lateral",
                                                                "geometry.knee_lateral")


def check_design(design, source="design"):
    """Raise InputError on physically impossible values (those that need no human to judge)."""
    for name, v in _flatten(design):
        v = np.asarray(v)
        if not np.all(np.isfinite(v)):
            raise InputError(source, f"parameter '{name}' is not finite, got {v.tolist()}")
        nonneg = _positive(name) or name.startswith("strap.") or name == "actuator_time_constant"
        if nonneg and np.any(v < 0):
            raise InputError(source, f"parameter '{name}' must not be negative, got {v.tolist()}")
        if _positive(name) and not np.all(v > 0):
            raise InputError(source, f"parameter '{name}' must be positive, got {v.tolist()}")
    for part, I in design["inertia"].items():
        a, b, c = np.sort(np.asarray(I, float))
        if a + b < c * (1 - 1e-9):
            raise InputError(source, f"parameter 'inertia.{part}' {np.asarray(I).tolist()} breaks the "
                                     "triangle inequality of principal moments (no rigid body has it)")
    for seg, p in design["strap_site"].items():
        x, y, z = np.asarray(p, float)
        if not -1.0 <= y <= 0.0 or max(abs(x), abs(z)) > STRAP_AXIS_RADIUS:
            raise InputError(source, f"parameter 'strap_site.{seg}' {np.asarray(p).tolist()} is off the "
                                     f"{seg}: y (fraction of its length) must lie in [-1, 0] and x, z "
                                     f"within {STRAP_AXIS_RADIUS} m of its axis")


def check_fit(design, fit, source="design"):
    """Raise InputError if the design cannot be built on this human (``exojax.exo.model.HumanFit``):
    the exo femur link (hip to knee axis, along the thigh) must stay at least MIN_LINK long."""
    dl = design["geometry"]["femur_length"]
    if not isinstance(dl, (np.ndarray, float, int)):
        return      # a traced value (inside jit / vmap / grad): checked where it is concrete
    dl = float(dl)
    for s in fit.hip:
        human = float(np.linalg.norm(np.asarray(fit.knee[s]) - np.asarray(fit.hip[s])))
        if human + dl < MIN_LINK:
            raise InputError(source, f"parameter 'geometry.femur_length' {dl:g} m leaves an exo femur "
                                     f"{human + dl:.3g} m long on this subject (thigh {human:.3f} m; "
                                     f"need >= {MIN_LINK} m)")


def _set(tree, path, value, source):
    node = tree
    for i, key in enumerate(path[:-1]):
        if not isinstance(node, dict) or key not in node:
            raise InputError(source, f"unknown design parameter '{'.'.join(path[:i + 1])}'")
        node = node[key]
    last = path[-1]
    if not isinstance(node, dict) or last not in node or isinstance(node[last], dict):
        raise InputError(source, f"unknown design parameter '{'.'.join(path)}'")
    old = np.asarray(node[last])
    new = _numbers(value, ".".join(path), source)
    if new.shape != old.shape:
        raise InputError(source, f"parameter '{'.'.join(path)}' needs shape {old.shape}, got {new.shape}")
    node[last] = new


def _numbers(value, name, source):
    """A JSON number or (nested) list of numbers as a float array; anything else is an InputError."""
    def numeric(v):
        if isinstance(v, list):
            return all(numeric(x) for x in v)
        return isinstance(v, (int, float)) and not isinstance(v, bool)
    if not numeric(value):
        text = json.dumps(value)
        raise InputError(source, f"parameter '{name}' must be a number or a list of numbers, got "
                                 f"{text if len(text) <= 40 else text[:37] + '...'}")
    try:
        return np.asarray(value, dtype=float)
    except OverflowError:
        raise InputError(source, f"parameter '{name}' is not finite (an integer beyond float range)") from None
    except ValueError:
        raise InputError(source, f"parameter '{name}' is a ragged list") from None


def apply_overrides(design, overrides, source="design"):
    """Override parameters from a nested dict or dotted names ({"strap.femur.k": [...]})."""
    design = copy.deepcopy(design)

    def walk(d, path):
        for k, v in d.items():
            p = path + str(k).split(".")
            if isinstance(v, dict):
                walk(v, p)
            else:
                _set(design, p, v, source)
    if not isinstance(overrides, dict):
        raise InputError(source, "design file must hold a JSON object")
    walk(overrides, [])
    check_design(design, source)
    return design


def load_design(path=None):
    """Paper design, overridden by a JSON file when given."""
    design = default_design()
    if path is None:
        return design
    try:
        with open(path, encoding="utf-8") as f:
            overrides = json.load(f)
    except OSError as e:
        raise InputError(path, f"cannot read design file ({e.strerror})") from None
    except ValueError as e:
        raise InputError(path, f"not valid JSON ({e})") from None
    except RecursionError:
        raise InputError(path, "not valid JSON (nested too deeply)") from None
    return apply_overrides(design, overrides, str(path))
