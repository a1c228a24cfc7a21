"""The least strap force that carries MAC's share of the hip and knee torques, for every cuff
position of the design space: a linear program per frame.

MAC asks the straps for the muscles' hip and knee torques tau_M (exojax.exo.controllers); where
the actuators track that request, the straps carry half of the total, S = tau_M = T / 2 with
T = tau_M + M_SH f (M_SH: human hip/knee torque per unit strap force, f the strap forces). Strap
forces give S when M_SH f = S on MAC's six rows, and M_SH depends on the design only through the
cuff positions along the segments (``strap_site`` y), affinely. The least peak of |f_k| / limit_k
over all f with M_SH f = S is a linear program once each ball |f_k| <= s limit_k is replaced by
an outer polytope (26 tangent planes): its value bounds the true one from below, whatever the
strap stiffness, damping, link lengths, offsets or actuator sites. Cutting planes (tangent where
the solution leaves a ball) refine it to the ball's optimum.
"""
from __future__ import annotations

import copy
import itertools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import linprog

from exojax.exo.controllers import MAC_SEL
from exojax.exo.hybrid import human_strap_arms, strap_sites
from exojax.studies.constraints import strap_limits

# unit normals of the 26 planes tangent to the unit ball at the cube's faces, edges and corners
PLANES = np.array([v / np.linalg.norm(v) for v in itertools.product((-1.0, 0.0, 1.0), repeat=3) if any(v)])
# the polytope lies within RADIUS of the ball (its farthest vertex, 1.1281; tests/test_strap_bound.py)
RADIUS = 1.129
SITE_SEGMENTS = ("femur", "tibia")


def least_peak(M, target, limits, rtol=None):
    """Lower bound of min over f of max_k |f_k| / limits_k subject to M f = target.

    M (r, 12): torque per strap force component (4 straps x 3); target (r,); limits (4,).
    inf where no strap forces give the target. rtol: refine the polytopes with planes tangent
    where the solution leaves a ball (cutting planes; every polytope still holds its ball) until
    the solution is within rtol of feasible, so the bound is within rtol of the exact value."""
    n = M.shape[1]
    planes = [PLANES] * 4
    cost = np.zeros(n + 1)
    cost[-1] = 1.0
    A_eq = np.hstack([M, np.zeros((len(M), 1))])
    for _ in range(100):
        rows = np.zeros((sum(map(len, planes)), n + 1))
        r = 0
        for k, P in enumerate(planes):
            rows[r:r + len(P), 3 * k:3 * k + 3] = P
            rows[r:r + len(P), -1] = -limits[k]
            r += len(P)
        res = linprog(cost, A_ub=rows, b_ub=np.zeros(len(rows)), A_eq=A_eq, b_eq=target,
                      bounds=[(None, None)] * n + [(0.0, None)], method="highs")
        if res.status != 0:
            return np.inf
        f, s = res.x[:n].reshape(4, 3), res.fun
        norms = np.linalg.norm(f, axis=1)
        out = norms > s * limits * (1 + rtol) if rtol is not None else np.zeros(4, bool)
        if not out.any():
            return s
        planes = [np.vstack([P, f[k] / norms[k]]) if out[k] else P for k, P in enumerate(planes)]
    return s


def frame_arms(design, static, inputs):
    """(T, 8, 12) M_SH at every frame of inputs (static.hip_knee_rows order)."""
    sites = strap_sites(design, static)
    return np.asarray(jax.jit(jax.vmap(lambda x: human_strap_arms(static, x, sites)))(inputs))


class SiteArms(NamedTuple):
    """M_SH as an affine function of the two cuff positions (strap_site y, femur and tibia)."""
    M: np.ndarray        # (T, 8, 12) at the cuff positions ``sites``
    d_femur: np.ndarray  # d M / d femur cuff position
    d_tibia: np.ndarray
    sites: tuple         # (femur y, tibia y)

    def __call__(self, femur, tibia):
        """(T, 8, 12) M_SH with the cuffs at (femur, tibia)."""
        return self.M + (femur - self.sites[0]) * self.d_femur + (tibia - self.sites[1]) * self.d_tibia


def site_arms(design, static, inputs):
    """SiteArms of the design at the frames of inputs (three evaluations of M_SH)."""
    M = frame_arms(design, static, inputs)
    slopes = []
    for seg in SITE_SEGMENTS:
        d = copy.deepcopy(design)
        d["strap_site"][seg] = jnp.asarray(d["strap_site"][seg]).at[1].add(0.1)
        slopes.append((frame_arms(d, static, inputs) - M) / 0.1)
    return SiteArms(M, *slopes, tuple(float(np.asarray(design["strap_site"][s])[1]) for s in SITE_SEGMENTS))


def mac_run(study, design):
    """A MAC run's cycle: (the Inputs of its frames, numpy, and its StepOut frames)."""
    sub = study.subject
    exo = study.run("mac", design)["exo"]
    return jax.tree_util.tree_map(lambda a: np.asarray(a)[sub.cycle], study.inputs), exo


def strap_torques(M, strap):
    """(T, 6) the human hip/knee torques of strap forces (T, 4, 3) on MAC's rows."""
    return np.einsum("tij,tj->ti", M, strap.reshape(len(strap), -1))[:, list(MAC_SEL)]


def mac_share(tau, strap, M):
    """(T, 6) half of the hip/knee torque total on MAC's rows, T / 2 with T = tau_M + M_SH f, from a
    MAC run's human torques at static.hip_knee_rows (T, 8), strap forces (T, 4, 3) and M_SH."""
    return (tau[:, list(MAC_SEL)] + strap_torques(M, strap)) / 2


def frame_bounds(M, target, frames, limits=None, rtol=None):
    """least_peak at each of the frames (M (T, 8, 12), target (T, 6)): (len(frames),) array."""
    lim = np.asarray(strap_limits(limits))
    return np.array([least_peak(M[t][list(MAC_SEL)], target[t], lim, rtol) for t in frames])


def peak_bound(M, target, frames, limits=None, rtol=None):
    """Largest least_peak over the frames: no strap forces keep every strap within its limit at
    that multiple. With rtol, refined only on the frames whose polytope bound times RADIUS could
    still exceed the largest refined value."""
    frames = list(frames)
    coarse = frame_bounds(M, target, frames, limits)
    if rtol is None:
        return coarse.max()
    best = 0.0
    for k in np.argsort(-coarse):
        if coarse[k] * RADIUS < best:
            break
        best = max(best, frame_bounds(M, target, [frames[k]], limits, rtol)[0])
    return best


def site_grid(arms, target, frames, grid, limits=None):
    """peak_bound for every pair of cuff positions (femur, tibia) in grid (values of strap_site y);
    arms: SiteArms. (n, n) array."""
    return np.array([[peak_bound(arms(yf, yt), target, frames, limits) for yt in grid] for yf in grid])
