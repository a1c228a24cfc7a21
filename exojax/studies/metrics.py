"""Scalar results in the paper's terms (Table 3: left leg, one gait cycle) and validation statistics."""
from __future__ import annotations

import numpy as np

from exojax.human.kinematics import R_WG

# paper's six muscles -> MyoLeg actuator name prefixes (left leg)
PAPER_MUSCLES = {"bflh": ("bflh_l",), "bfsh": ("bfsh_l",), "glmax": ("glmax1_l", "glmax2_l", "glmax3_l"),
                 "recfem": ("recfem_l",), "vaslat": ("vaslat_l",), "vasmed": ("vasmed_l",)}
GRF_AXES = {"vertical": 1, "fore_aft": 0, "lateral": 2}   # ground frame (y up, x forward, z right)


def osim_torques(human, tau):
    """(T, n_coords) joint torques in OpenSim sign convention, columns human.coords."""
    return np.asarray(tau)[:, 6:] * human.coord_sign


def peak_torques(human, tau):
    """Table 3: peak left hip flexion/extension/abduction/rotation and knee extension torques (Nm)."""
    T = osim_torques(human, tau)
    col = lambda n: T[:, human.coords.index(n)]  # noqa: E731
    hf, ha, hr, kn = col("hip_flexion_l"), col("hip_adduction_l"), col("hip_rotation_l"), col("knee_angle_l")
    return {"hip_flexion": float(hf.max()), "hip_extension": float(-hf.min()),
            "hip_abduction": float(-ha.min()), "hip_rotation": float(np.abs(hr).max()),
            "knee_extension": float(kn.max())}


def ground_frame(v):
    """World (z up) vectors (..., 3) -> OpenSim ground frame (y up)."""
    return np.asarray(v) @ R_WG


def peak_grf(force):
    """force (T, 2, 3) world -> peak |component| over both feet, ground-frame names (N)."""
    g = ground_frame(force)
    return {k: float(np.abs(g[..., i]).max()) for k, i in GRF_AXES.items()}


def muscle_groups(human, activation):
    """(T, 6) activations of the paper's six muscles (glmax: the most active of its three parts)."""
    a = np.asarray(activation)
    idx = {k: [human.muscles.index(m) for m in v] for k, v in PAPER_MUSCLES.items()}
    return {k: a[:, i].max(axis=1) for k, i in idx.items()}


def peak_activation(human, activation):
    return {k: float(v.max()) for k, v in muscle_groups(human, activation).items()}


def compare(pred, meas, scale):
    """r, RMSE / scale and peak error (%) of a predicted series against a measured one."""
    pred, meas = np.ravel(pred), np.ravel(meas)
    r = float(np.corrcoef(pred, meas)[0, 1])
    rmse = float(np.sqrt(np.mean((pred - meas) ** 2)) / scale)
    pk_m = np.abs(meas).max()
    return {"r": r, "rmse_bw": rmse, "peak_error_pct": float(100 * (np.abs(pred).max() - pk_m) / pk_m)}


def grf_validation(pred_force, meas_force, body_weight):
    """Predicted vs measured GRF, both feet, per ground-frame component."""
    p, m = ground_frame(pred_force), ground_frame(meas_force)
    return {k: compare(p[..., i], m[..., i], body_weight) for k, i in GRF_AXES.items()}
