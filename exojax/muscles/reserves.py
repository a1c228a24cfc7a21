"""Reserve torques: the recruitment residual C = tau - R f, named per coordinate, as OpenSim and
Moco users read reserve actuators; and per muscle, the demand beyond capacity."""
from __future__ import annotations

import numpy as np


def reserve_names(human, coords):
    """Coordinate names of independent-coordinate indices ``coords`` (>= 6: after the root)."""
    return [human.coords[i - 6] for i in coords]


def reserve_torques(human, coords, residual):
    """{coordinate: (T,) reserve torque, Nm} from the (T, J) recruitment residual."""
    r = np.asarray(residual)
    return {n: r[:, j] for j, n in enumerate(reserve_names(human, coords))}


def reserve_peaks(human, coords, residual):
    """{coordinate: peak |reserve torque|, Nm}."""
    return {n: float(np.abs(v).max()) for n, v in reserve_torques(human, coords, residual).items()}


def demand_beyond_capacity(activation, fmax, R, residual, w=100.0):
    """(T, M) force (N) each muscle at a = 1 would add if it had no upper bound, to first order:
    one Newton step of the recruitment cost in that muscle alone from the bound,
    max(0, w B_i.C - 1) / (1 + w |B_i|^2) * fmax_i with B_i = R_i fmax_i (0 where a < 1)."""
    a, fmax, R, C = (np.asarray(x) for x in (activation, fmax, R, residual))
    B = R * fmax[:, None, :]
    grad = w * np.einsum("tjm,tj->tm", B, C) - a
    step = np.maximum(grad, 0.0) / (1.0 + w * np.sum(B * B, axis=1))
    return np.where(a >= 1.0 - 1e-9, step * fmax, 0.0)
