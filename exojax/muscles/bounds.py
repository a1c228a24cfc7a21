"""What any recruitment can reach, for a given muscle capacity: linear programs (scipy, HiGHS).

For capacity F_max,t and passive force F_p,t (rigid tendons: F0 FL FV of the path; or the
compliant-tendon capacity of the dynamic recruitment), every recruitment 0 <= a <= amax leaves
reserve torques C_t = tau_t - R_t (a_t F_max,t + F_p,t). The least largest |C| over a set of
frames bounds what any cost function can achieve there: if it exceeds a reserve target with
amax = 1, no recruitment meets that target; if it is within the target with amax = 0.99, one
exists in which no muscle saturates (a >= 0.99). Fewer frames only loosen the constraints, so a
bound on a subset of frames holds for the whole cycle. Activation dynamics only restrict a further.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from exojax.muscles.joint_reaction import axial, knee_force


def _check(r, what):
    if r.status != 0:
        raise RuntimeError(f"{what}: {r.message}")
    return r


def min_max_reserve(R, fmax, fp, tau, amax=1.0):
    """The least max_t,j |C_tj| of any recruitment 0 <= a <= amax (Nm): R (T, J, M), fmax and fp
    (T, M), tau (T, J)."""
    T, J, M = R.shape
    B = sp.block_diag([R[t] * fmax[t] for t in range(T)], format="csr")
    d = (tau - np.einsum("tjm,tm->tj", R, fp)).ravel()
    one = sp.csr_matrix(np.ones((T * J, 1)))
    A = sp.vstack([sp.hstack([B, -one]), sp.hstack([-B, -one])])
    c = np.zeros(T * M + 1)
    c[-1] = 1.0
    r = _check(linprog(c, A_ub=A, b_ub=np.concatenate([d, -d]), bounds=[(0, amax)] * (T * M) + [(0, None)],
                       method="highs"), "min_max_reserve")
    return float(r.x[-1])


def knee_floor(R, fmax, fp, tau, shank_inertial, muscle_dir, tibia_R, grf_force, reserve, amax=1.0):
    """The least peak axial knee compression (N, positive) of any recruitment with 0 <= a <= amax
    and every |C| <= reserve: an LP per frame (the compression is linear in the muscle forces,
    exojax.muscles.joint_reaction). Per frame: R (J, M), fmax, fp (M,), tau (J,), shank_inertial
    (3,), muscle_dir (M, 3), tibia_R (3, 3), grf_force (3,) on this foot; leading axis T."""
    worst = 0.0
    for t in range(len(R)):
        B, d = R[t] * fmax[t], tau[t] - R[t] @ fp[t]
        c = (muscle_dir[t] @ tibia_R[t][:, 1]) * fmax[t]      # axial force per unit activation
        r = _check(linprog(c, A_ub=np.vstack([B, -B]), b_ub=np.concatenate([d + reserve, reserve - d]),
                           bounds=(0, amax), method="highs"), f"knee_floor, frame {t}")
        F = knee_force(shank_inertial[t][None], muscle_dir[t][None], (r.x * fmax[t] + fp[t])[None],
                       grf_force[t][None])
        worst = min(worst, float(axial(F, tibia_R[t][None])[0]))
    return -worst
