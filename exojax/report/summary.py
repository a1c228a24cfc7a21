"""Case results -> summary.json, OpenSim .sto (+ CSV) time series and figures."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from exojax.exo.hybrid import STRAPS
from exojax.exo.model import ACTUATORS
from exojax.human.spec import SIDES
from exojax.io.opensim import write_csv, write_sto
from exojax.muscles.reserves import reserve_names, reserve_peaks
from exojax.report.plots import plot_panels
from exojax.studies import metrics

AXES = ("fore_aft", "vertical", "lateral")
TABLE3 = ("hip_flexion", "hip_extension", "hip_abduction", "hip_rotation", "knee_extension")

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
    out = {"peak_torque_Nm": metrics.peak_torques(human, tau),
            "peak_grf_N": metrics.peak_grf(grf.force),
            "peak_activation": metrics.peak_activation(human, so.activation),
            "peak_flight_residual_N": float(np.abs(np.asarray(grf.residual)[:, :3]).max()),
            "peak_knee_jrf_N": float(max(0.0, -np.asarray(result["knee_jrf"]).min())),   # left, as the paper
            "static_optimization": {"max_residual_Nm": float(np.abs(res).max()),
                                    "mean_abs_residual_Nm": float(np.abs(res).mean()),
                                    "frames_residual_below_2pct_peak": float(
                                        np.mean(np.all(np.abs(res) < 0.02 * peak, axis=1)))},
            "peak_reserve_Nm": reserve_peaks(human, subject.so_coords, res),
            "muscles_saturated": int(np.sum(np.asarray(so.activation).max(axis=0) >= 0.99)),
            "peak_knee_jrf_right_N": float(max(0.0, -np.asarray(result["knee_jrf_r"]).min()))}
    exo = result.get("exo")
    if exo is not None:
        act = np.abs(np.asarray(exo.actuator))
        out["peak_strap_force_N"] = _strap_axis_peaks(exo.strap)
        out["peak_strap_displacement_m"] = _strap_axis_peaks(exo.strap_displacement)
        out["peak_actuator_force_N"] = {n: float(act[:, ACTUATORS.index(n)].max()) for n in
                                        ("pelvis_l", "hip_l", "knee_l", "pelvis_r", "hip_r", "knee_r")}
    if "transient" in result:
        out["start_up_transient"] = result["transient"]
    return out


def _strap_axis_peaks(x):
    """{strap: {axis: peak |x|, "magnitude": peak |x| over the axes}} of a (T, 4, 3) strap time
    series (the magnitude is what exojax optimize's limits bound)."""
    x = np.asarray(x)
    mag = np.linalg.norm(x, axis=-1).max(axis=0)
    return {n: {**{a: float(np.abs(x[:, k, i]).max()) for i, a in enumerate(AXES)}, "magnitude": float(mag[k])}
            for k, n in enumerate(STRAPS)}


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
    _write_both(out, f"{case}_reserves", t, [f"{n}_reserve" for n in reserve_names(human, subject.so_coords)],
                np.asarray(result["recruitment"].residual))
    _write_both(out, f"{case}_knee_jrf", t, ["knee_l_axial_force", "knee_r_axial_force"],
                np.stack([np.asarray(result["knee_jrf"]), np.asarray(result["knee_jrf_r"])], axis=1))
    exo = result.get("exo")
    if exo is not None:
        cols = [f"strap_{n}_{a}" for n in STRAPS for a in AXES] + [f"actuator_{a}" for a in ACTUATORS]
        cols += [f"exo_{j}_{s}" for s in SIDES for j in ("pelvis", "hip", "knee")]
        cols += [f"strap_{n}_{a}_displacement" for n in STRAPS for a in AXES]
        data = np.concatenate([np.asarray(exo.strap).reshape(len(t), -1), np.asarray(exo.actuator),
                               np.asarray(exo.q), np.asarray(exo.strap_displacement).reshape(len(t), -1)], axis=1)
        _write_both(out, f"{case}_exo", t, cols, data)


def table3(summary, paper=None):
    """Markdown and CSV text of Table 3: peak torques with % vs noexo and vs passive."""
    cases = summary["cases"]
    head = ["case"] + list(TABLE3)
    rows_md, rows_csv = [], [",".join(head + [f"{c}_vs_noexo_pct" for c in TABLE3]
                                      + [f"{c}_vs_passive_pct" for c in TABLE3])]
    pct = lambda v, ref: None if ref is None else 100.0 * (v - ref) / ref  # noqa: E731
    for case, r in cases.items():
        pk = r["peak_torque_Nm"]
        vs_n = [pct(pk[k], cases["noexo"]["peak_torque_Nm"][k]) if "noexo" in cases and case != "noexo" else None
                for k in TABLE3]
        vs_p = [pct(pk[k], cases["passive"]["peak_torque_Nm"][k])
                if "passive" in cases and case not in ("noexo", "passive") else None for k in TABLE3]
        fmt = lambda v: "—" if v is None else f"{v:+.0f}%"  # noqa: E731
        cells = [f"{pk[k]:.0f} ({fmt(a)}, {fmt(b)})" for k, a, b in zip(TABLE3, vs_n, vs_p)]
        rows_md.append(f"| {case} | " + " | ".join(cells) + " |")
        num = lambda v: "" if v is None else f"{v:.2f}"  # noqa: E731
        rows_csv.append(",".join([case] + [f"{pk[k]:.2f}" for k in TABLE3] + [num(v) for v in vs_n + vs_p]))
    md = ["Peak left hip and knee joint torques (Nm) over one gait cycle; (% vs noexo, % vs passive).", "",
          "| case | hip flexion | hip extension | hip abduction | hip rotation | knee extension |",
          "|---|---|---|---|---|---|"] + rows_md
    if paper:
        md += ["", "Paper (Zhou & Chen, Table 3), for comparison:", "",
               "| case | hip flexion | hip extension | hip abduction | hip rotation | knee extension |",
               "|---|---|---|---|---|---|"]
        md += [f"| {c} | " + " | ".join(f"{v}" for v in vals) + " |" for c, vals in paper.items()]
    return "\n".join(md) + "\n", "\n".join(rows_csv) + "\n"


PAPER_TABLE3 = {"noexo": (101, 154, 106, 48, 243), "passive": (140, 203, 171, 67, 347),
                "mic": (122, 188, 145, 63, 350), "mac": (70, 95, 107, 58, 176)}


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
    plot_panels(out / "knee_jrf.png", x, {"left knee axial force (compression < 0)": {
        c: np.asarray(r["knee_jrf"]) for c, r in results.items()}}, "Knee joint reaction force", "force (N)",
        ncols=1)
    exo = {c: r["exo"] for c, r in results.items() if r.get("exo") is not None}
    if exo:
        for seg in ("femur", "tibia"):
            k = STRAPS.index(f"{seg}_l")
            panels = {a: {c: np.asarray(e.strap)[:, k, i] for c, e in exo.items()} for i, a in enumerate(AXES)}
            plot_panels(out / f"strap_{seg}.png", x, panels, f"Left {seg} strap force on the exo (segment frame)",
                        "force (N)")
        panels = {a: {c: np.asarray(e.actuator)[:, ACTUATORS.index(f"{a}_l")] for c, e in exo.items()}
                  for a in ("pelvis", "hip", "knee")}
        plot_panels(out / "actuators.png", x, panels, "Left actuator forces (pull +)", "force (N)")
