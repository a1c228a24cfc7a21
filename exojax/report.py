"""Case results -> summary.json, OpenSim .sto (+ CSV) time series and figures."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from exojax import metrics
from exojax.human_model import SIDES
from exojax.io.opensim import write_csv, write_sto
from exojax.plots import plot_panels

TORQUE_PANELS = {"hip flexion (+) / extension": "hip_flexion_l", "hip adduction (+) / abduction": "hip_adduction_l",
                 "hip rotation": "hip_rotation_l", "knee extension (+) / flexion": "knee_angle_l"}


def grf_table(grf):
    """Ground-frame GRF columns in the layout of OpenSim external-load files, plus residuals."""
    cols, data = [], []
    g = lambda v: metrics.ground_frame(np.asarray(v))  # noqa: E731
    F, P = g(grf.force), g(grf.cop)
    free = np.zeros_like(F)
    free[..., 1] = np.asarray(grf.free_moment)        # vertical (world z) is ground y
    for k, s in enumerate(SIDES):
        for q, arr in (("v", F), ("p", P)):
            for i, ax in enumerate("xyz"):
                cols.append(f"ground_force_calcn_{s}_{q}{ax}")
                data.append(arr[:, k, i])
        for i, ax in enumerate("xyz"):
            cols.append(f"ground_torque_calcn_{s}_{ax}")
            data.append(free[:, k, i])
    res = np.asarray(grf.residual)
    for name, part in (("F", res[:, :3]), ("M", res[:, 3:])):
        gp = g(part)
        for i, ax in enumerate("xyz"):
            cols.append(f"residual_{name}{ax}")
            data.append(gp[:, i])
    return cols, np.stack(data, axis=1)


def case_summary(subject, result):
    human = subject.human
    grf, tau, so = result["grf"], result["tau"], result["recruitment"]
    res = np.asarray(so.residual)
    peak = np.abs(np.asarray(tau)[:, subject.so_coords]).max()
    return {"peak_torque_Nm": metrics.peak_torques(human, tau),
            "peak_grf_N": metrics.peak_grf(grf.force),
            "peak_activation": metrics.peak_activation(human, so.activation),
            "peak_flight_residual_N": float(np.abs(np.asarray(grf.residual)[:, :3]).max()),
            "static_optimization": {"max_residual_Nm": float(np.abs(res).max()),
                                    "mean_abs_residual_Nm": float(np.abs(res).mean()),
                                    "frames_residual_below_2pct_peak": float(
                                        np.mean(np.all(np.abs(res) < 0.02 * peak, axis=1)))}}


def _write_both(out, stem, t, cols, data):
    write_sto(out / f"{stem}.sto", t, cols, data, name=stem)
    write_csv(out / f"{stem}.csv", t, cols, data)


def write_case(out, case, subject, result):
    out = Path(out)
    human, t = subject.human, subject.cycle_time
    _write_both(out, f"{case}_grf", t, *grf_table(result["grf"]))
    _write_both(out, f"{case}_torques", t, [f"{c}_moment" for c in human.coords],
                metrics.osim_torques(human, result["tau"]))
    _write_both(out, f"{case}_activations", t, list(human.muscles), np.asarray(result["recruitment"].activation))


def cycle_percent(t):
    return 100.0 * (t - t[0]) / (t[-1] - t[0])


def figures(out, subject, results):
    """GRF, left hip/knee torques and the six muscle activations, all cases overlaid."""
    out = Path(out)
    human, x = subject.human, cycle_percent(subject.cycle_time)
    grf = {name: {} for name in metrics.GRF_AXES}
    for case, r in results.items():
        g = metrics.ground_frame(np.asarray(r["grf"].force)).sum(axis=1)
        for name, i in metrics.GRF_AXES.items():
            grf[name][case] = g[:, i]
    if subject.measured is not None:
        m = metrics.ground_frame(subject.measured_force().sum(axis=1))
        for name, i in metrics.GRF_AXES.items():
            grf[name]["measured"] = m[:, i]
    plot_panels(out / "grf.png", x, grf, "Ground reaction force (both feet)", "force (N)")
    torques = {p: {} for p in TORQUE_PANELS}
    acts = {k: {} for k in metrics.PAPER_MUSCLES}
    for case, r in results.items():
        T = metrics.osim_torques(human, r["tau"])
        for p, c in TORQUE_PANELS.items():
            torques[p][case] = T[:, human.coords.index(c)]
        for k, v in metrics.muscle_groups(human, r["recruitment"].activation).items():
            acts[k][case] = v
    plot_panels(out / "torques.png", x, torques, "Left hip and knee joint torques", "torque (Nm)", ncols=2)
    plot_panels(out / "activations.png", x, acts, "Left leg muscle activations", "activation")
