"""What any recruitment can reach, for a given muscle capacity: linear programs (scipy, HiGHS).

For capacity F_max,t and passive force F_p,t (rigid tendons: F0 FL FV of the path; or the
compliant-tendon capacity of the dynamic recruitment), every recruitment 0 <= a <= amax leaves
reserve torques C_t = tau_t - R_t (a_t F_max,t + F_p,t). The least largest |C| bounds what any
cost function can achieve: if it exceeds a reserve target with amax = 1, no recruitment meets
that target; if it is within the target with amax = 0.99, one exists in which no muscle
saturates (a >= 0.99). With ``mesh`` the activations are those of the dynamic recruitment (nodes,
linear between them) under its activation-dynamics bounds (exojax.muscles.activation_dynamics),
so the bound is the one that recruitment is subject to; without, every frame is free.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from exojax.muscles.activation_dynamics import rate_coefficients


def _activations(T, M, mesh):
    """(P, G, h): frame activations a = P x (T*M rows) of the variables x, and the
    activation-dynamics rows G x <= h (none without a mesh)."""
    if mesh is None:
        return sp.identity(T * M, format="csr"), sp.csr_matrix((0, T * M)), np.zeros(0)
    N = len(mesh.frames)
    th, node = np.asarray(mesh.theta), np.asarray(mesh.node)
    rows = np.arange(T * M)
    t, m = np.divmod(rows, M)
    P = sp.csr_matrix((np.concatenate([1 - th[t], th[t]]),
                       (np.concatenate([rows, rows]), np.concatenate([node[t] * M + m, (node[t] + 1) * M + m]))),
                      shape=(T * M, N * M))
    p, q = (np.asarray(c) for c in rate_coefficients(mesh))
    lo, hi = sp.eye(N - 1, N, format="csr"), sp.eye(N - 1, N, k=1, format="csr")
    eye = sp.identity(M, format="csr")
    rise = sp.kron(sp.diags(p) @ hi - lo, eye)         # p a_{n+1} - a_n <= p - 1
    fall = sp.kron(lo - sp.diags(q) @ hi, eye)         # a_n - q a_{n+1} <= 0
    return P, sp.vstack([rise, fall], format="csr"), np.concatenate([np.repeat(p - 1, M), np.zeros((N - 1) * M)])


def _reserve_rows(R, fmax, fp, tau, P):
    """(B, d) with C = d - B x: the reserve torques of every frame as rows over the variables."""
    T = len(R)
    B = sp.block_diag([R[t] * fmax[t] for t in range(T)], format="csr") @ P
    return B, (tau - np.einsum("tjm,tm->tj", R, fp)).ravel()


def _solve(c, A, b, n, amax, what):
    r = linprog(c, A_ub=A, b_ub=b, bounds=[(0, amax)] * n + [(None, None)], method="highs")
    if r.status != 0:
        raise RuntimeError(f"{what}: {r.message}")
    return r.x


def min_max_reserve(R, fmax, fp, tau, amax=1.0, mesh=None):
    """The least max_t,j |C_tj| of any recruitment 0 <= a <= amax (Nm): R (T, J, M), fmax and fp
    (T, M), tau (T, J); mesh: the dynamic recruitment's (activation dynamics) or None."""
    T, J, M = R.shape
    P, G, h = _activations(T, M, mesh)
    B, d = _reserve_rows(R, fmax, fp, tau, P)
    n, one = P.shape[1], sp.csr_matrix(np.ones((T * J, 1)))
    A = sp.vstack([sp.hstack([B, -one]), sp.hstack([-B, -one]), sp.hstack([G, sp.csr_matrix((G.shape[0], 1))])])
    c = np.zeros(n + 1)
    c[-1] = 1.0
    return float(_solve(c, A, np.concatenate([d, -d, h]), n, amax, "min_max_reserve")[-1])


def knee_floor(R, fmax, fp, tau, shank_inertial, muscle_dir, tibia_R, external, reserve, amax=1.0, mesh=None):
    """The least peak axial knee compression (N, positive) of any recruitment 0 <= a <= amax with
    every |C| <= reserve. The compression is linear in the muscle forces
    (exojax.muscles.joint_reaction): -axial_t = c_t.F_t - s_t with c_t the muscles' pull on the
    shank along the tibia axis and s_t = (shank inertial - external force).axis. One leg's
    arrays: R (T, J, M), fmax, fp (T, M), tau (T, J), shank_inertial (T, 3), muscle_dir
    (T, M, 3), tibia_R (T, 3, 3), external (T, 3) GRF (+ strap) on this shank."""
    T, J, M = R.shape
    P, G, h = _activations(T, M, mesh)
    B, d = _reserve_rows(R, fmax, fp, tau, P)
    y = tibia_R[:, :, 1]
    cm = np.einsum("tmi,ti->tm", muscle_dir, y)
    s = np.einsum("ti,ti->t", shank_inertial - external, y)
    K = sp.block_diag([(cm[t] * fmax[t])[None] for t in range(T)], format="csr") @ P
    k0 = np.einsum("tm,tm->t", cm, fp) - s                  # compression = K x + k0
    n = P.shape[1]
    z = sp.csr_matrix(np.ones((T, 1)))
    none = lambda rows: sp.csr_matrix((rows, 1))  # noqa: E731
    A = sp.vstack([sp.hstack([B, none(T * J)]), sp.hstack([-B, none(T * J)]), sp.hstack([K, -z]),
                   sp.hstack([G, none(G.shape[0])])])
    c = np.zeros(n + 1)
    c[-1] = 1.0
    b = np.concatenate([d + reserve, reserve - d, -k0, h])
    return float(_solve(c, A, b, n, amax, "knee_floor")[-1])
