"""Fit the embedded default running cycle (exojax/data/default_running_cycle.json).

Reads the shared Hamner & Delp 2013 subject19 run400 IK and GRF files, finds left foot strikes from
the left vertical GRF, time-normalises every complete left-strike-to-left-strike cycle to the mean
period and fits x(t) = a0 + sum_k a_k cos(k w t) + b_k sin(k w t) (order 8) per coordinate by least
squares over all cycles, t = 0 at the left strike. pelvis_tx gets a linear term: the lab-frame drift on
the treadmill plus the belt speed (4.0 m/s), so the cycle runs overground; it starts at 0.

    .venv/bin/python experiments/fit_default_motion.py [--data DIR] [--out FILE]
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without installing

from exojax.default_motion import CYCLE_JSON, DEFAULT_MASS_KG, fourier_basis
from exojax.io.opensim import is_translational, read_grf, read_motion
from exojax.signal import foot_strikes_from_grf

SUBJECT19 = Path(__file__).resolve().parents[2] / "shared" / "data" / "hamner2013" / "subject19"
ORDER = 8
BELT_SPEED = 4.0  # m/s, trial run400
SOURCE = {
    "citation": "Hamner SR, Delp SL (2013) Muscle contributions to fore-aft and vertical body mass center "
                "accelerations over a range of running speeds. J Biomech 46(4):780-787",
    "reprocessing": "AddBiomechanics (Werling K et al. 2023), repository stanfordnmbl/addbiomechanics-paper, "
                    "Hamner2013Running/Processed/subject19/osim_results",
    "subject": "subject19", "trial": "run400 (treadmill, 4.0 m/s)",
    "files": ["IK/run400_ik.mot", "ID/run400_grf.mot"],
}


def cycles_from(strikes, t0, t1):
    """Consecutive strike pairs inside [t0, t1]."""
    s = strikes[(strikes >= t0) & (strikes <= t1)]
    return list(zip(s[:-1], s[1:]))


def normalised(time, cycles, period):
    """Per cycle: (sample mask, time mapped onto [0, period]) for samples in [start, end]."""
    out = []
    for a, b in cycles:
        m = (time >= a) & (time <= b)
        out.append((m, (time[m] - a) / (b - a) * period))
    return out


def fit(data_dir=SUBJECT19):
    ik = read_motion(data_dir / "IK" / "run400_ik.mot")
    grf = read_grf(data_dir / "ID" / "run400_grf.mot")
    strikes = foot_strikes_from_grf(grf.time, grf.force["l"][:, 1])
    cycles = cycles_from(strikes, ik.time[0], ik.time[-1])
    if not cycles:
        raise SystemExit(f"no complete left cycle in {data_dir} (strikes {strikes})")
    period = float(np.mean([b - a for a, b in cycles]))
    parts = normalised(ik.time, cycles, period)
    tau = np.concatenate([p[1] for p in parts])
    tglob = np.concatenate([k * period + p[1] for k, p in enumerate(parts)])  # for the pelvis_tx drift
    Y = np.concatenate([ik.data[p[0]] for p in parts])
    B = fourier_basis(tau, period, ORDER)

    coef, rms = {}, {}
    for j, name in enumerate(ik.columns):
        if name == "pelvis_tx":
            c, *_ = np.linalg.lstsq(np.hstack([B, tglob[:, None]]), Y[:, j], rcond=None)
            resid = Y[:, j] - np.hstack([B, tglob[:, None]]) @ c
            drift = float(c[-1])
            c = c[:-1].copy()
            c[0] = -np.sum(c[1:ORDER + 1])  # x(0) = 0
            entry = {"linear": BELT_SPEED + drift}
        else:
            c, *_ = np.linalg.lstsq(B, Y[:, j], rcond=None)
            resid = Y[:, j] - B @ c
            entry = {}
        entry.update(a0=float(c[0]), a=[float(v) for v in c[1:ORDER + 1]], b=[float(v) for v in c[ORDER + 1:]])
        coef[name] = {k: round(v, 12) if isinstance(v, float) else [round(x, 12) for x in v]
                      for k, v in entry.items()}
        # worst per-cycle RMS residual
        off = np.cumsum([0] + [int(p[0].sum()) for p in parts])
        rms[name] = max(float(np.sqrt(np.mean(resid[a:b] ** 2))) for a, b in zip(off[:-1], off[1:]))

    return {
        "description": "Default running cycle: Fourier series per coordinate, x(t) = a0 + sum_k a[k-1] cos(k w t) "
                       "+ b[k-1] sin(k w t) + linear * t, w = 2 pi / period_s; t = 0 at a left foot strike. "
                       "Rotations in radians, pelvis_t* in metres (OpenSim ground frame: x forward, y up). "
                       "Signs as in the source: knee flexion negative. pelvis_tx is overground "
                       "(treadmill lab frame + belt speed * t) and starts at 0.",
        "source": SOURCE,
        "period_s": round(period, 9),
        "speed_m_s": round(coef["pelvis_tx"]["linear"], 9),
        "belt_speed_m_s": BELT_SPEED,
        "order": ORDER,
        "mass_kg": DEFAULT_MASS_KG,
        "left_strikes_s": [round(float(s), 6) for s in strikes],
        "cycles_used": [[round(float(a), 6), round(float(b), 6)] for a, b in cycles],
        "units": {n: ("m" if is_translational(n) else "rad") for n in ik.columns},
        "fit_rms_max_over_cycles": {n: round(v, 9) for n, v in rms.items()},
        "coefficients": coef,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=SUBJECT19)
    ap.add_argument("--out", type=Path, default=Path(CYCLE_JSON))
    args = ap.parse_args()
    d = fit(args.data)
    tmp = args.out.with_name(args.out.name + ".tmp")
    tmp.write_text(json.dumps(d, indent=1) + "\n")
    tmp.replace(args.out)
    print(f"left strikes {d['left_strikes_s']}  cycles {d['cycles_used']}")
    print(f"period {d['period_s']:.4f} s  speed {d['speed_m_s']:.4f} m/s (belt {BELT_SPEED})")
    for n, v in d["fit_rms_max_over_cycles"].items():
        metres = d["units"][n] == "m"
        print(f"  {n:20s} rms {v if metres else np.degrees(v):8.4f} {'m' if metres else 'deg'}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
