"""First-order activation dynamics as linear bounds on the activation trajectory.

De Groote et al. (2016) and OpenSim Moco's DeGrooteFregly2016Muscle: activation rises with
tau_act = 15 ms and falls with tau_deact = 60 ms. Any excitation u in [0, 1] gives

    -a / tau_deact  <=  da/dt  <=  (1 - a) / tau_act,

and every trajectory inside these bounds is reached by some excitation. Recruitment works on a
mesh coarser than the simulation step (nodes every ``mesh`` s, like Moco's 0.01-0.02 s mesh);
the activation of a frame interpolates linearly between its two nodes. Between nodes n, n+1
(spacing h) we impose the implicit-Euler bounds

    a_{n+1} - a_n <= h (1 - a_{n+1}) / tau_act,      a_n - a_{n+1} <= h a_{n+1} / tau_deact,

linear in a (a convex QP). Because the interpolant moves monotonically between nodes, its rise
on any sub-step dt is (a_{n+1} - a_n) dt / h <= dt (1 - a_{n+1}) / tau_act <= dt (1 - a_t) / tau_act
(and likewise for the fall): the explicit-Euler bounds hold on every simulation frame and the
continuous bounds at every instant. Implicit Euler is more restrictive than the exact solution
for u = 1 / u = 0 (1/(1 + h/tau) <= exp(-h/tau)), i.e. conservative.
"""
from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from exojax.stored import serializable

TAU_ACT = 0.015     # s, activation
TAU_DEACT = 0.060   # s, deactivation
MESH = 0.010        # s, default recruitment node spacing


@serializable
class Mesh(NamedTuple):
    node: np.ndarray     # (T,) left node of each frame
    theta: np.ndarray    # (T,) weight of the right node
    step: np.ndarray     # (N-1,) node spacing, s
    frames: np.ndarray   # (N,) frame index of each node


def make_mesh(n_frames, dt, mesh=MESH):
    """Nodes every round(mesh / dt) frames (at least 1), and always on the last frame."""
    k = max(1, round(mesh / dt))
    frames = np.arange(0, n_frames, k)
    if frames[-1] != n_frames - 1:
        frames = np.append(frames, n_frames - 1)
    if len(frames) < 2:
        frames = np.array([0, max(n_frames - 1, 1)])
    t = np.arange(n_frames)
    node = np.clip(np.searchsorted(frames, t, side="right") - 1, 0, len(frames) - 2)
    theta = (t - frames[node]) / (frames[node + 1] - frames[node])
    return Mesh(node, theta, np.diff(frames) * dt, frames)


def to_frames(mesh, x):
    """(N, ...) node values -> (T, ...) frame values (linear interpolation)."""
    th = jnp.asarray(mesh.theta).reshape((-1,) + (1,) * (x.ndim - 1))
    return (1 - th) * x[mesh.node] + th * x[mesh.node + 1]


def to_nodes(mesh, v):
    """Transpose of ``to_frames``: (T, ...) -> (N, ...)."""
    th = jnp.asarray(mesh.theta).reshape((-1,) + (1,) * (v.ndim - 1))
    out = jnp.zeros((len(mesh.frames),) + v.shape[1:], v.dtype)
    return out.at[mesh.node].add((1 - th) * v).at[mesh.node + 1].add(th * v)


def rate_coefficients(mesh, tau_act=TAU_ACT, tau_deact=TAU_DEACT):
    """(p, q) per interval: p a_{n+1} - a_n <= p - 1 (rise), a_n - q a_{n+1} <= 0 (fall)."""
    h = jnp.asarray(mesh.step)
    return 1.0 + h / tau_act, 1.0 + h / tau_deact


def violation(activation, dt, tau_act=TAU_ACT, tau_deact=TAU_DEACT):
    """(rise, fall) (T-1, M): how far each frame-to-frame change exceeds the explicit-Euler bounds
    a_{t+1} <= a_t + dt (1 - a_t) / tau_act and a_{t+1} >= a_t (1 - dt / tau_deact); <= 0 holds."""
    a = np.asarray(activation)
    rise = a[1:] - a[:-1] - dt * (1.0 - a[:-1]) / tau_act
    fall = a[:-1] * (1.0 - dt / tau_deact) - a[1:]
    return rise, fall
