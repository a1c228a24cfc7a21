"""OpenSim 4.6 inverse dynamics + static optimization over one gait cycle of the shared trial
(Hamner & Delp subject 19, run400), timed; prints one JSON line. Run with an interpreter that has
``opensim`` (not an exojax dependency), e.g. /tmp/osim-venv/bin/python bench_opensim.py T0 T1 WORK.

Inputs as for exojax's noexo case with measured GRF: the subject's final.osim, IK coordinates
low-passed at 12 Hz, measured GRF as external loads. Static optimization: OpenSim's default
(sum of squared activations, force-length-velocity), with a reserve actuator (optimal force 1)
on every coordinate so every frame is solvable.
"""
import json
import sys
import time
from pathlib import Path

import opensim as osim

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "hamner2013" / "subject19"


def external_loads(path):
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
  <ExternalLoads name="grf"><objects>{forces}
  </objects><datafile>{DATA / 'ID' / 'run400_grf.mot'}</datafile></ExternalLoads>
</OpenSimDocument>
""")


def with_reserves(model_path, out):
    model = osim.Model(str(model_path))
    for c in model.getCoordinateSet():
        a = osim.CoordinateActuator(c.getName())
        a.setName(f"reserve_{c.getName()}")
        a.setOptimalForce(1.0)
        a.setMinControl(-1e6)
        a.setMaxControl(1e6)
        model.addForce(a)
    model.finalizeConnections()
    model.printToXML(str(out))
    return out


def main():
    t0, t1, work = float(sys.argv[1]), float(sys.argv[2]), Path(sys.argv[3])
    work.mkdir(parents=True, exist_ok=True)
    osim.Logger.setLevelString("error")
    loads = work / "external_loads.xml"
    external_loads(loads)
    ik = str(DATA / "IK" / "run400_ik.mot")

    t, c = time.perf_counter(), time.process_time()
    idt = osim.InverseDynamicsTool()
    id_model = osim.Model(str(DATA / "Models" / "final.osim"))   # kept alive: the tool holds a pointer
    idt.setModel(id_model)
    idt.setCoordinatesFileName(ik)
    idt.setExternalLoadsFileName(str(loads))
    idt.setLowpassCutoffFrequency(12.0)
    idt.setStartTime(t0)
    idt.setEndTime(t1)
    idt.setResultsDir(str(work))
    idt.setOutputGenForceFileName("id.sto")
    idt.run()
    id_s, id_cpu = time.perf_counter() - t, time.process_time() - c

    model = with_reserves(DATA / "Models" / "final.osim", work / "model_reserves.osim")
    t, c = time.perf_counter(), time.process_time()
    tool = osim.AnalyzeTool()
    tool.setModelFilename(str(model))
    tool.setCoordinatesFileName(ik)
    tool.setExternalLoadsFileName(str(loads))
    tool.setLowpassCutoffFrequency(12.0)
    tool.setInitialTime(t0)
    tool.setFinalTime(t1)
    tool.setResultsDir(str(work))
    tool.setName("so")
    so = osim.StaticOptimization()
    so.setStartTime(t0)
    so.setEndTime(t1)
    tool.getAnalysisSet().cloneAndAppend(so)
    setup = work / "so_setup.xml"
    tool.printToXML(str(setup))
    tool = osim.AnalyzeTool(str(setup), True)    # loads the model and the coordinates as states
    tool.run()
    so_s, so_cpu = time.perf_counter() - t, time.process_time() - c
    act = osim.TimeSeriesTable(str(work / "so_StaticOptimization_activation.sto"))
    print(json.dumps({"opensim": osim.__version__, "id_s": id_s, "so_s": so_s, "id_cpu_s": id_cpu,
                      "so_cpu_s": so_cpu, "frames": act.getNumRows(),
                      "window_s": [t0, t1]}))


if __name__ == "__main__":
    main()
