"""MocoInverse on Hamner & Delp subject 19 (run400, one left gait cycle): a reference for exojax's
muscle recruitment. Not a project dependency: run it with OpenSim from its own venv, e.g.

    python3 -m venv /tmp/osim-venv && /tmp/osim-venv/bin/pip install opensim==4.6 numpy scipy
    nice /tmp/osim-venv/bin/python experiments/moco_inverse_reference.py solve --tendon rigid
    /tmp/osim-venv/bin/python experiments/moco_inverse_reference.py analyze --tendon rigid
    .venv/bin/python experiments/moco_inverse_reference.py compare --tendon rigid   # exojax's venv

`solve` writes the MocoInverse solution (.sto) and its wall time to --work; `analyze` reads it back
and writes a small JSON (activations of the reported muscles, saturation count, reserves per
coordinate, axial knee joint reaction force in the tibia frame, solve time) to
tests/data/moco_inverse_subject19_<tendon>.json, which the tests compare against without
re-solving; `compare` runs exojax's recruitments on the same cycle against it. Model: the
subject's own final.osim (92 Thelen muscles) with DeGrooteFregly2016 muscles, passive fibre
forces off, active force-length width x1.5, reserves of optimal force 1 Nm on every coordinate
(as in OpenSim's exampleMocoInverse), measured GRF as external loads, kinematics low-passed at
12 Hz (exojax's default cutoff), 0.02 s mesh. --tendon rigid: every tendon rigid; --tendon
compliant: soleus and gastrocnemii compliant (implicit tendon dynamics, fibre damping 0.01),
the others rigid.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
from subject19 import DATA, noexo_cycle

ROOT = Path(__file__).resolve().parents[1]
CYCLE = (1.006, 1.676)   # left strike to left strike, run400 (exojax.human.subject.find_cycle)
MUSCLES = {   # exojax's reported groups (left leg) -> gait2392 names in final.osim
    "bflh": ["bifemlh_l"], "bfsh": ["bifemsh_l"], "glmax": ["glut_max1_l", "glut_max2_l", "glut_max3_l"],
    "recfem": ["rect_fem_l"], "vaslat": ["vas_lat_l"], "vasmed": ["vas_med_l"], "soleus": ["soleus_l"],
    "gasmed": ["med_gas_l"]}
# --tendon compliant: the muscles (both sides) whose tendons are compliant, the others rigid, and
# the DeGrooteFregly2016 fibre damping. Soleus + gastrocnemii with damping 0.01 converged (688
# IPOPT iterations); without damping no set tried did (README, MocoInverse reference): every
# muscle; the 32 with tendon slack >= 2 optimal fibre lengths (exojax's rule); soleus +
# gastrocnemii; soleus.
COMPLIANT = "soleus,med_gas,lat_gas"
FIBER_DAMPING = 0.01
LEG_COORDS = [f"{c}_{s}" for s in "rl" for c in ("hip_flexion", "hip_adduction", "hip_rotation",
                                                 "knee_angle", "ankle_angle", "subtalar_angle", "mtp_angle")]


def external_loads_xml(path):
    forces = "".join(f"""
      <ExternalForce name="grf_{s}">
        <applied_to_body>calcn_{s}</applied_to_body>
        <force_expressed_in_body>ground</force_expressed_in_body>
        <point_expressed_in_body>ground</point_expressed_in_body>
        <force_identifier>ground_force_calcn_{s}_v</force_identifier>
        <point_identifier>ground_force_calcn_{s}_p</point_identifier>
        <torque_identifier>ground_force_calcn_{s}_m</torque_identifier>
      </ExternalForce>""" for s in "rl")
    path.write_text(f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
  <ExternalLoads name="grf">
    <objects>{forces}
    </objects>
    <datafile>{DATA / 'ID' / 'run400_grf.mot'}</datafile>
  </ExternalLoads>
</OpenSimDocument>
""")


def model_processor(osim, work, tendon, compliant=COMPLIANT, fiber_damping=0.0):
    loads = work / "external_loads.xml"
    external_loads_xml(loads)
    model = osim.Model(str(DATA / "Models" / "final.osim"))
    for c in model.getCoordinateSet():   # locked coordinates break MocoInverse; the motion holds them
        c.set_locked(False)
    mp = osim.ModelProcessor(model)
    mp.append(osim.ModOpAddExternalLoads(str(loads)))
    if tendon == "rigid":
        mp.append(osim.ModOpIgnoreTendonCompliance())
    mp.append(osim.ModOpReplaceMusclesWithDeGrooteFregly2016())
    mp.append(osim.ModOpIgnorePassiveFiberForcesDGF())
    mp.append(osim.ModOpScaleActiveFiberForceCurveWidthDGF(1.5))
    if fiber_damping:
        mp.append(osim.ModOpFiberDampingDGF(fiber_damping))
    if tendon == "compliant":
        mp.append(osim.ModOpUseImplicitTendonComplianceDynamicsDGF())
    mp.append(osim.ModOpAddReserves(1.0))
    if tendon == "rigid" or compliant == "all":
        return mp
    model = mp.process()
    names = compliant.split(",")
    for m in model.getMuscles():
        osim.DeGrooteFregly2016Muscle.safeDownCast(m).set_ignore_tendon_compliance(m.getName()[:-2] not in names)
    return osim.ModelProcessor(model)


def kinematics(osim):
    tp = osim.TableProcessor(str(DATA / "IK" / "run400_ik.mot"))
    tp.append(osim.TabOpLowPassFilter(12))
    tp.append(osim.TabOpUseAbsoluteStateNames())
    return tp


def solve(args):
    import opensim as osim
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    inv = osim.MocoInverse()
    inv.setName(f"subject19_{args.tendon}")
    inv.setModel(model_processor(osim, work, args.tendon, args.compliant, args.fiber_damping))
    inv.setKinematics(kinematics(osim))
    inv.set_initial_time(CYCLE[0])
    inv.set_final_time(CYCLE[1])
    inv.set_mesh_interval(args.mesh)
    inv.set_kinematics_allow_extra_columns(True)
    t0 = time.perf_counter()
    sol = inv.solve()
    wall = time.perf_counter() - t0
    moco = sol.getMocoSolution()
    moco.unseal()
    moco.write(str(work / f"solution_{args.tendon}.sto"))
    (work / f"solve_{args.tendon}.json").write_text(json.dumps(
        {"wall_s": wall, "mesh_interval_s": args.mesh, "success": bool(moco.success()),
         "status": moco.getStatus(), "iterations": int(moco.getNumIterations()),
         "threads": os.cpu_count(), "compliant": args.compliant if args.tendon == "compliant" else None,
         "fiber_damping": args.fiber_damping}))
    print(f"solved in {wall:.0f} s, status {moco.getStatus()}")


def analyze(args):
    import opensim as osim
    work = Path(args.work)
    meta = json.loads((work / f"solve_{args.tendon}.json").read_text())
    traj = osim.MocoTrajectory(str(work / f"solution_{args.tendon}.sto"))
    model = model_processor(osim, work, args.tendon, meta.get("compliant") or COMPLIANT,
                            meta.get("fiber_damping", 0.0)).process()   # as solved
    model.initSystem()
    kin = kinematics(osim).process(model)
    model.addComponent(osim.PositionMotion.createFromTable(model, kin, False))
    model.finalizeConnections()
    model.initSystem()
    t = np.asarray(traj.getTimeMat())
    names = list(traj.getStateNames())
    act = {n.split("/")[2]: np.asarray(traj.getStateMat(n)) for n in names if n.endswith("/activation")}
    ctrl = {n: np.asarray(traj.getControlMat(n)) for n in traj.getControlNames()}
    reserves = {}
    for c in LEG_COORDS:
        key = [n for n in ctrl if n.endswith(f"_{c}")]
        if key:
            reserves[c] = ctrl[key[0]]   # optimal force 1 Nm: control = torque in Nm
    joint = "knee_l"
    tab = osim.analyzeMocoTrajectorySpatialVec(model, traj, [f".*{joint}\\|reaction_on_child"])
    rot = osim.analyzeMocoTrajectoryRotation(model, traj, [".*tibia_l\\|rotation"])
    flat_f, flat_r = tab.flatten(), rot.flatten()     # kept alive: getMatrix() is a view into them
    F = flat_f.getMatrix().to_numpy()[:, 3:]                 # SpatialVec: (moment, force)
    R = flat_r.getMatrix().to_numpy().reshape(-1, 3, 3)      # row-major rotation matrices
    axial = np.einsum("ti,ti->t", F, R[:, :, 1])                    # along the tibia's y axis
    bw = model.getTotalMass(model.getWorkingState()) * 9.81
    out = {
        "source": "experiments/moco_inverse_reference.py (OpenSim " + osim.__version__ + ")",
        "tendon": args.tendon, "cycle_s": list(CYCLE), "solve": meta, "time": t.tolist(),
        "body_weight_n": bw, "n_muscles": len(act),
        "saturated_099": int(sum(a.max() >= 0.99 for a in act.values())),
        "activation": {g: np.max([act[m] for m in ms], axis=0).tolist() for g, ms in MUSCLES.items()},
        "reserve_nm": {c: v.tolist() for c, v in reserves.items()},
        "reserve_peak_nm": {c: float(np.abs(v).max()) for c, v in reserves.items()},
        "knee_axial_l_bw": (axial / bw).tolist(),
        "knee_axial_peak_bw": float(np.abs(axial).max() / bw)}
    dest = ROOT / "tests" / "data" / f"moco_inverse_subject19_{args.tendon}.json"
    dest.parent.mkdir(exist_ok=True)
    dest.write_text(json.dumps(out, indent=1))
    print(json.dumps({k: out[k] for k in ("saturated_099", "reserve_peak_nm", "knee_axial_peak_bw")}))


def compare(args):
    """exojax's recruitments on the same cycle against the stored reference (project venv)."""
    import exojax  # noqa: F401
    from exojax.muscles.recruitment import muscle_recruitment
    from exojax.muscles.reserves import reserve_peaks
    from exojax.studies.metrics import PAPER_MUSCLES
    from exojax.studies.objectives import muscle_columns
    from exojax.studies.study import knee_jrf
    ref = json.loads((ROOT / "tests" / "data" / f"moco_inverse_subject19_{args.tendon}.json").read_text())
    sub, grf, tau = noexo_cycle()
    t_ref = np.asarray(ref["time"])
    rows = {"MocoInverse": {"saturated": ref["saturated_099"], "of": ref["n_muscles"],
                            "max_reserve_nm": max(ref["reserve_peak_nm"].values()),
                            "knee_bw": ref["knee_axial_peak_bw"], "reserve_peak_nm": ref["reserve_peak_nm"],
                            "peak_activation": {g: max(v) for g, v in ref["activation"].items()}}}
    for label, method, w, tendon in (("static", "static", 100.0, "rigid"),
                                     ("dynamic", "dynamic", 100.0, "compliant"),
                                     ("dynamic w=1", "dynamic", 1.0, "compliant"),
                                     ("dynamic, rigid tendons", "dynamic", 100.0, "rigid")):
        opts = dict(method=method, reserve_weight=w, tendon=tendon)
        so = muscle_recruitment(sub, tau, **opts)
        walls = []
        for _ in range(3):    # warm
            t0 = time.perf_counter()
            a = np.asarray(muscle_recruitment(sub, tau, **opts).activation)
            walls.append(time.perf_counter() - t0)
        wall = min(walls)
        knee = -float(np.min(knee_jrf(sub, {"recruitment": so, "grf": grf, "exo": None}, "l"))) / sub.body_weight
        corr, peak = {}, {}
        for g in ref["activation"]:
            cols = muscle_columns(sub.human, [g if g in PAPER_MUSCLES else f"{g}_l"]).popitem()[1]
            ours = np.interp(t_ref, sub.cycle_time, a[:, cols].max(axis=1))
            corr[g] = float(np.corrcoef(ours, ref["activation"][g])[0, 1])
            peak[g] = float(ours.max())
        rows[label] = {"saturated": int(np.sum(a.max(0) >= 0.99)), "of": a.shape[1],
                       "max_reserve_nm": max(reserve_peaks(sub.human, sub.so_coords, so.residual).values()),
                       "knee_bw": knee, "warm_s": wall, "moco_time_ratio": ref["solve"]["wall_s"] / wall,
                       "reserve_peak_nm": reserve_peaks(sub.human, sub.so_coords, so.residual),
                       "peak_activation": peak, "activation_r_vs_moco": corr}
        print(label, json.dumps(rows[label]), flush=True)
    print(json.dumps(rows["MocoInverse"]))
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("stage", choices=("solve", "analyze", "compare"))
    p.add_argument("--tendon", choices=("rigid", "compliant"), default="rigid")
    p.add_argument("--compliant", default=COMPLIANT,
                   help="solve --tendon compliant: gait2392 muscle names without the side, comma-separated, or 'all' (analyze takes the solve's)")
    p.add_argument("--mesh", type=float, default=0.02)
    p.add_argument("--fiber-damping", type=float,
                   help=f"solve: DeGrooteFregly2016 fibre damping (default {FIBER_DAMPING} with --tendon "
                        "compliant, 0 (Moco's default) with rigid tendons)")
    p.add_argument("--work", default="/tmp/moco_subject19")
    p.add_argument("--out", help="compare: JSON file for the comparison")
    args = p.parse_args()
    if args.fiber_damping is None:
        args.fiber_damping = FIBER_DAMPING if args.tendon == "compliant" else 0.0
    {"solve": solve, "analyze": analyze, "compare": compare}[args.stage](args)


if __name__ == "__main__":
    main()
