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


def site_arms(design, static, inputs):
    """M_SH as an affine function of the two cuff positions: (M at the design's, dM/d femur site,
    dM/d tibia site), each (T, 8, 12)."""
    M = frame_arms(design, static, inputs)
    slopes = []
    for seg in SITE_SEGMENTS:
        d = copy.deepcopy(design)
        d["strap_site"][seg] = jnp.asarray(d["strap_site"][seg]).at[1].add(0.1)
        slopes.append((frame_arms(d, static, inputs) - M) / 0.1)
    return M, *slopes


def mac_share(tau, strap, M):
    """(T, 6) half of the hip/knee torque total on MAC's rows, T / 2 with T = tau_M + M_SH f, from a
    MAC run's human torques at static.hip_knee_rows (T, 8), strap forces (T, 4, 3) and M_SH."""
    total = tau + np.einsum("tij,tj->ti", M, strap.reshape(len(strap), -1))
    return total[:, list(MAC_SEL)] / 2


def peak_bound(M, target, frames, limits=None, rtol=None):
    """Largest least_peak over the frames: no strap forces keep every strap within its limit at
    that multiple (M (T, 8, 12), target (T, 6)). With rtol, refined only on the frames whose
    polytope bound times RADIUS could still exceed the largest refined value."""
    lim = np.asarray(strap_limits(limits))
    one = lambda t, tol=None: least_peak(M[t][list(MAC_SEL)], target[t], lim, tol)  # noqa: E731
    coarse = {t: one(t) for t in frames}
    if rtol is None:
        return max(coarse.values())
    best = 0.0
    for t in sorted(coarse, key=coarse.get, reverse=True):
        if coarse[t] * RADIUS < best:
            break
        best = max(best, one(t, rtol))
    return best


def site_grid(arms, sites, target, frames, grid, limits=None):
    """peak_bound for every pair of cuff positions (femur, tibia) in grid (values of strap_site y);
    arms: site_arms' triple at the cuff positions ``sites`` (femur y, tibia y). (n, n) array."""
    M, dMf, dMt = arms
    out = np.empty((len(grid), len(grid)))
    for i, yf in enumerate(grid):
        for j, yt in enumerate(grid):
            out[i, j] = peak_bound(M + (yf - sites[0]) * dMf + (yt - sites[1]) * dMt, target, frames, limits)
    return out
