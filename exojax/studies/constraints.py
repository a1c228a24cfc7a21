"""Limits a real device has: actuator force capacity and strap comfort, and their peak values.

Comfort limits for forces through soft thigh and shank cuffs: about 550-700 N on a first day,
870 +- 300 N (thigh) and 700 +- 220 N (shank) after habituation; the defaults are the first-day
values. The paper's actuators are ideal +-4000 N.
"""
from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from exojax.exo.hybrid import STRAPS

ACTUATOR_LIMIT_N = 4000.0
COMFORT_LIMITS_N = {"femur": 600.0, "tibia": 500.0}   # peak strap force magnitude per cuff


def strap_limits(limits=None):
    """(4,) comfort limit per strap, STRAPS order."""
    limits = {**COMFORT_LIMITS_N, **(limits or {})}
    return jnp.array([limits[name.split("_")[0]] for name in STRAPS])


def peak_forces(exo):
    """Peak strap force magnitude (4,) in STRAPS order and peak |actuator force| (6,) over the frames
    of a simulation output (StepOut with a leading time axis)."""
    strap = jnp.max(jnp.linalg.norm(exo.strap, axis=-1), axis=0)
    actuator = jnp.max(jnp.abs(exo.actuator), axis=0)
    return strap, actuator


def peak_displacements(exo):
    """Peak strap displacement magnitude (4,), STRAPS order: how far each cuff slides on the limb (m)."""
    return jnp.max(jnp.linalg.norm(exo.strap_displacement, axis=-1), axis=0)


def violations(exo, limits=None, actuator_limit=ACTUATOR_LIMIT_N):
    """Relative excess over each limit, max(0, peak / limit - 1): (4,) straps and (6,) actuators."""
    strap, actuator = peak_forces(exo)
    return (jnp.maximum(strap / strap_limits(limits) - 1.0, 0.0),
            jnp.maximum(actuator / actuator_limit - 1.0, 0.0))


# --- penalties for design optimization (exojax optimize) ----------------------------------

PENALTY_WEIGHT = 1e4       # per (relative violation)^2: enforces the limits where a design meets them
LIMIT_TEMPERATURE = 0.005  # smooth max of peak / limit: at most 0.5 % x log(frames) above the true peak
MUSCLE_RISE = 0.01         # largest rise of a muscle's peak activation over the start design
RISE_SCALE = 0.1           # activation scale of the muscle-rise penalty


class Limits(NamedTuple):
    """Configurable device limits of the optimizer (None: that limit is off)."""
    femur: float | None = COMFORT_LIMITS_N["femur"]      # N, peak strap force magnitude
    tibia: float | None = COMFORT_LIMITS_N["tibia"]
    actuator: float | None = ACTUATOR_LIMIT_N            # N, peak |actuator force|
    muscle_rise: float | None = MUSCLE_RISE              # activation, over the start design
    displacement: float | None = None                    # m, peak strap displacement magnitude (off)
    weight: float = PENALTY_WEIGHT


def as_numbers(limits):
    """Limits with every field a number (inf where a limit is off), for use as a jit argument."""
    return Limits(*(jnp.inf if v is None else v for v in limits))


def smooth_peaks(exo, limits):
    """Smooth (log-sum-exp, never below the true) peaks over time of strap force magnitude (4,),
    |actuator force| (6,) and strap displacement magnitude (4,), each relative to its limit
    (1 = at the limit); differentiable. A limit of None gives zeros."""
    from exojax.muscles.static_optimization import smooth_max
    limits = as_numbers(limits)
    strap_lim = jnp.stack([jnp.asarray(getattr(limits, n.split("_")[0]), float) for n in STRAPS])
    mag = jnp.sqrt(jnp.sum(exo.strap ** 2, axis=-1) + 1e-6)                 # (T, 4), N
    strap = smooth_max(mag / strap_lim, LIMIT_TEMPERATURE, axis=0)
    act = smooth_max(jnp.sqrt(exo.actuator ** 2 + 1e-6) / limits.actuator, LIMIT_TEMPERATURE, axis=0)
    slide = jnp.sqrt(jnp.sum(exo.strap_displacement ** 2, axis=-1) + 1e-12)   # (T, 4), m
    slide = smooth_max(slide / limits.displacement, LIMIT_TEMPERATURE, axis=0)
    return strap, act, slide


def penalty(exo, limits, smooth_muscle_peak=None, reference=None):
    """weight x sum of squared relative violations: smooth strap force, actuator and strap
    displacement peaks over their limits, and (with a reference) smooth muscle peaks over
    reference + muscle_rise."""
    v = sum(jnp.sum(jnp.maximum(p - 1.0, 0.0) ** 2) for p in smooth_peaks(exo, limits))
    limits = as_numbers(limits)
    if reference is not None:
        rise = smooth_muscle_peak - (jnp.asarray(reference) + limits.muscle_rise)
        v = v + jnp.sum(jnp.maximum(rise / RISE_SCALE, 0.0) ** 2)
    return limits.weight * v
