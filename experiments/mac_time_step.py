"""MAC's hybrid step against the time step: peak strap force per eighth of the simulated frames
(default cycle, paper design, 0.3 s lead-in). Measured: 1 ms and 0.5 ms agree (0.97 kN peak);
1.5 ms and 2 ms oscillate at 1.5-7 kN, hence exojax.studies.study.MAC_STABLE_DT.

Usage: python experiments/mac_time_step.py [--dt 0.002 0.0015 0.001 0.0005]
"""
import argparse
import warnings

import numpy as np

from exojax.exo.design import default_design
from exojax.human.subject import prepare
from exojax.studies.study import Study


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dt", type=float, nargs="+", default=[0.002, 0.0015, 0.001, 0.0005])
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    for dt in args.dt:
        study = Study(prepare(dt=dt, lead_in=0.3), dt)
        strap = np.abs(np.asarray(study.simulator("mac")(default_design(), study.inputs).strap)).max(axis=(1, 2))
        peaks = [round(float(c.max())) for c in np.array_split(strap, 8)]
        print(f"dt {dt * 1e3:.1f} ms: peak strap force per eighth of the run (N) {peaks}", flush=True)


if __name__ == "__main__":
    main()
