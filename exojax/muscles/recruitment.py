"""Muscle recruitment of a subject's joint torques (the moving leg coordinates, all 80 muscles)."""
from __future__ import annotations

import jax.numpy as jnp

from exojax.muscles.static_optimization import recruit


def muscle_recruitment(subject, tau, force_velocity=True, frames=None):
    """Static optimization over the moving leg coordinates (both legs, all 80 muscles), on the
    reported cycle (or the track ``frames`` slice); tau has one row per frame.

    force_velocity=False uses the isometric capacity F0*FL(l): with a rigid tendon the whole
    muscle-tendon velocity is attributed to the fibres, which understates the force of
    long-tendon muscles (soleus, gastrocnemii) in running push-off.
    """
    tr, idx = subject.track, subject.so_coords
    cyc = subject.cycle if frames is None else frames
    fmax = tr.fmax if force_velocity else tr.fmax_isometric
    return recruit(tau[:, idx], jnp.asarray(tr.moment_arm[cyc][:, idx]), jnp.asarray(fmax[cyc]),
                   jnp.asarray(tr.fpassive[cyc]))
