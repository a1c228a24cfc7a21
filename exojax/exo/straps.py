"""Tri-directional linear damped springs between exo parts and human segments (Eq. 1).

Displacement and velocity are measured in the human segment frame (x fore-aft, y along the
segment, z lateral as OpenSim's z). The returned force acts on the exo part; the human segment
gets the opposite force. Rest displacement: where the straps are fitted (zero force there;
exojax.exo.hybrid.standing_pose).
"""
from __future__ import annotations

import jax.numpy as jnp


def displacement(R_seg, p_h, p_e, w_seg, v_h, v_e):
    """Human point relative to exo point in the segment frame, and its time derivative."""
    d = p_h - p_e
    rel = R_seg.T @ d
    rate = R_seg.T @ ((v_h - v_e) - jnp.cross(w_seg, d))
    return rel, rate


def strap_force(k, c, rel, rate, rest):
    """f = k (x - x0) + c xdot, per axis (segment frame): force on the exo point."""
    return k * (rel - rest) + c * rate
