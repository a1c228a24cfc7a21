"""Limits a real device has: actuator force capacity and strap comfort, and their peak values.

Comfort limits for forces through soft thigh and shank cuffs: about 550-700 N on a first day,
870 +- 300 N (thigh) and 700 +- 220 N (shank) after habituation; the defaults are the first-day
values. The paper's actuators are ideal +-4000 N.
"""
from __future__ import annotations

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


def violations(exo, limits=None, actuator_limit=ACTUATOR_LIMIT_N):
    """Relative excess over each limit, max(0, peak / limit - 1): (4,) straps and (6,) actuators."""
    strap, actuator = peak_forces(exo)
    return (jnp.maximum(strap / strap_limits(limits) - 1.0, 0.0),
            jnp.maximum(actuator / actuator_limit - 1.0, 0.0))
