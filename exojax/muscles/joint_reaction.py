"""Knee joint reaction force: the force the femur transmits to the tibia (Newton on the shank).

F_joint = sum m (a - g) over tibia, talus, calcaneus and toes  -  external forces on them (GRF on
the calcaneus, strap on the tibia)  -  muscle forces on them (tension times the direction in which
each muscle pulls the shank subtree, from the HumanTrack). Axial component along the tibia's long
axis; compression negative.
"""
from __future__ import annotations

import jax.numpy as jnp

SIDE_INDEX = {"r": 0, "l": 1}


def knee_force(shank_inertial, muscle_dir, muscle_force, grf_force, strap_force=None):
    """(T, 3) world force on the shank subtree from the femur.

    shank_inertial (T, 3), muscle_dir (T, M, 3), muscle_force (T, M), grf_force (T, 3) on this
    foot, strap_force (T, 3) on this tibia (human side) or None.
    """
    F = shank_inertial - grf_force - jnp.einsum("tmi,tm->ti", muscle_dir, muscle_force)
    return F if strap_force is None else F - strap_force


def axial(force, tibia_R):
    """Component along the tibia's y axis (pointing to the knee): compression is negative."""
    return jnp.einsum("ti,ti->t", force, tibia_R[:, :, 1])
