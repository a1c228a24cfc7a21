"""Ground reaction forces predicted from motion alone (equivalent-force method, running).

The whole-body external wrench the motion requires (minus any other external loads, e.g. the
exoskeleton's) is assigned to the foot in contact; in flight the GRF is zero and what the motion
still requires is reported as the residual at the pelvis. Per foot: force, centre of pressure on
the ground plane and free (vertical) moment. All in the MuJoCo world frame (z up).
"""
from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

# below this vertical force the centre of pressure is ill-defined: blend it to the foot's low point
COP_BLEND_N = 50.0
COP_MAX_OFFSET = 0.25   # m, COP kept within this horizontal distance of the foot's lowest point
# torsional friction: |free moment| <= FREE_MOMENT_RADIUS * Fz (measured running: <= 0.027 m)
FREE_MOMENT_RADIUS = 0.03


class GRF(NamedTuple):
    force: jnp.ndarray        # (T, 2, 3) world, feet (r, l)
    cop: jnp.ndarray          # (T, 2, 3) on the ground plane
    free_moment: jnp.ndarray  # (T, 2) about the vertical
    moment: jnp.ndarray       # (T, 2, 3) moment about the world origin (cop x F + free moment)
    residual: jnp.ndarray     # (T, 6) required wrench not supplied by the ground (F, M about origin)


def detect_contact(required_fz, foot_low, body_weight, threshold_bw=0.05):
    """(T, 2) 0/1 contact from motion alone: the lower foot, while the motion needs support.

    Running has no double support: in single stance the lower foot carries the load; in flight
    the required vertical force is ~0 (below ``threshold_bw`` body weights).
    """
    lower = np.argmin(foot_low, axis=1)
    c = np.zeros_like(foot_low)
    c[np.arange(len(lower)), lower] = required_fz > threshold_bw * body_weight
    return c


def ground_height(foot_low, contact):
    """Ground plane height: the median lowest foot point over contact frames."""
    on = contact.sum(1) > 0
    return float(np.median(np.min(foot_low[on], axis=1))) if on.any() else float(foot_low.min())


def point_wrench(force, point, free=None):
    """Moment about the origin of forces applied at points (plus a free moment)."""
    m = jnp.cross(point, force)
    return m if free is None else m + free


def _torsional_limit(tz, fz):
    """Smooth saturation of the free moment at FREE_MOMENT_RADIUS * Fz."""
    cap = FREE_MOMENT_RADIUS * jnp.maximum(fz, 0.0) + 1e-9
    return cap * jnp.tanh(tz / cap)


def predict_grf(required, contact, foot_point, ground_z):
    """required (T, 6): wrench the motion needs (world force, moment about origin).

    contact (T, 2): contact weights; foot_point (T, 2, 2): horizontal (x, y) of each foot's low point.
    """
    F, M = required[:, :3], required[:, 3:]
    Fz = F[:, 2]
    h = ground_z
    safe = jnp.where(Fz > 1e-6, Fz, 1.0)
    cx = (h * F[:, 0] - M[:, 1]) / safe
    cy = (M[:, 0] + h * F[:, 1]) / safe
    raw = jnp.stack([cx, cy], axis=1)[:, None, :]                # (T, 1, 2)
    off = raw - foot_point
    dist = jnp.sqrt(jnp.sum(off ** 2, axis=-1, keepdims=True) + 1e-12)
    off = off * jnp.minimum(1.0, COP_MAX_OFFSET / dist)
    w = jnp.clip(Fz / COP_BLEND_N, 0.0, 1.0)[:, None, None]
    xy = foot_point + w * off
    cop = jnp.concatenate([xy, jnp.full(xy.shape[:2] + (1,), h)], axis=-1)
    force = contact[:, :, None] * F[:, None, :]
    mom_cop = jnp.cross(cop, force)
    tz = contact * _torsional_limit(M[:, None, 2] - mom_cop[..., 2], Fz[:, None])
    moment = mom_cop.at[..., 2].add(tz)
    supplied = jnp.concatenate([force.sum(1), moment.sum(1)], axis=1)
    return GRF(force, cop, tz, moment, required - supplied)
