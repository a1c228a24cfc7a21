"""Fit the embedded default running cycle (exojax/human/data/default_running_cycle.json).

Reads the shared Hamner & Delp 2013 subject19 run400 IK and GRF files and finds left foot strikes from
the left vertical GRF. Then, for every coordinate:

1. low-pass the whole IK trial exactly as the pipeline does (zero-lag Butterworth, 12 Hz, 120 Hz);
2. resample every complete left-strike-to-left-strike cycle onto one normalised phase grid (phase 0..1,
   each cycle stretched to the mean period) and average the cycles;
3. make the average exactly periodic: it does not close (cycle-to-cycle variability, treadmill drift,
   time normalisation), so subtract dv B1(p) + ds B2(p) / 2 (Bernoulli polynomials, p = phase), where
   dv and ds are the end mismatches of value and slope: a linear trend (no acceleration) and a uniform
   acceleration offset ds / T^2 (knee_angle_l: 1.3 rad/s^2) instead of a kink at the boundary;
4. take the Fourier coefficients of the periodic average (FFT of N_PHASE samples), truncated at ORDER.

A truncated Fourier series of data that do not close rings at the cycle boundary, and the ringing is
amplified (2 pi f)^2 in acceleration (~5700x at 12 Hz): the old fit (least squares of order 8 to the
raw cycles) needed 1.24 body weights of fore-aft force there. pelvis_tx keeps its trend (dv / T) as
the "linear" term: the lab-frame drift on the treadmill plus the belt speed (4.0 m/s), so the cycle runs
overground; it starts at 0. dv / T is the mean drift velocity over the cycles used (first to last strike:
+3.6 mm/s); the subject also surges +-1.6..2 cm per stride, so cycle-mean positions would say 25 mm/s.

    .venv/bin/python experiments/fit_default_motion.py [--data DIR] [--out FILE]
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without installing

from exojax.human.default_motion import CYCLE_JSON, DEFAULT_MASS_KG, fourier_basis
from exojax.io.opensim import is_translational, read_grf, read_motion
from exojax.signal import foot_strikes_from_grf, lowpass, spline

SUBJECT19 = Path(__file__).resolve().parents[2] / "shared" / "data" / "hamner2013" / "subject19"
ORDER = 12
CUTOFF_HZ = 12.0  # as the pipeline (exojax.human.motion.build_motion default)
N_PHASE = 480     # phase grid samples per cycle (FFT length); >> 2 ORDER, so no aliasing to speak of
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


def average_cycle(time, q, cycles, n=N_PHASE):
    """Cycle average on the phase grid p = 0, 1/n, ..., 1 (n + 1 points, both ends).

    Returns (x, dx): value and derivative with respect to phase, each (n + 1, C); every cycle is
    stretched to phase 0..1 before averaging (its derivative scales by its period)."""
    x = dx = 0.0
    for a, b in cycles:
        v, d1 = spline(time, q, a + (b - a) * np.arange(n + 1) / n, deriv=(0, 1))
        x, dx = x + v, dx + (b - a) * d1
    return x / len(cycles), dx / len(cycles)


def periodic_correction(p, dv, ds):
    """c(p) = dv B1(p) + ds B2(p) / 2: c(1) - c(0) = dv, c'(1) - c'(0) = ds, c'' = ds uniform.

    Of all corrections with those end jumps it has the least integral of c''^2 (its c'' is constant), so
    removing it from a cycle that does not close costs the least acceleration. (Also matching the jump in
    c'' with B3 / 6 spreads a cubic over the cycle: knee_angle_l 1 deg more RMS, no better dynamics.)"""
    p = np.asarray(p, dtype=np.float64)[:, None]
    return dv * (p - 0.5) + ds * (p ** 2 - p + 1 / 6) / 2


def fourier_coefficients(x, order):
    """a0, a (order,), b (order,) of samples x on p = j / n, j = 0..n-1, per column of x (n, C)."""
    n = x.shape[0]
    X = np.fft.rfft(x, axis=0) / n
    return X[0].real, 2 * X[1:order + 1].real, -2 * X[1:order + 1].imag


def fit(data_dir=SUBJECT19, order=ORDER, cutoff_hz=CUTOFF_HZ):
    ik = read_motion(data_dir / "IK" / "run400_ik.mot")
    grf = read_grf(data_dir / "ID" / "run400_grf.mot")
    strikes = foot_strikes_from_grf(grf.time, grf.force["l"][:, 1])
    cycles = cycles_from(strikes, ik.time[0], ik.time[-1])
    if not cycles:
        raise SystemExit(f"no complete left cycle in {data_dir} (strikes {strikes})")
    period = float(np.mean([b - a for a, b in cycles]))
    dt = np.diff(ik.time)
    fs = 1.0 / float(np.median(dt))  # as the pipeline: 120 Hz (times are printed to 1e-6 s)
    if np.ptp(dt) > 0.05 * np.median(dt):
        raise SystemExit(f"{data_dir}: IK time steps are not uniform")
    q = lowpass(ik.data, fs, cutoff_hz)

    x, dx = average_cycle(ik.time, q, cycles)
    dv, ds = x[-1] - x[0], dx[-1] - dx[0]
    p = np.arange(N_PHASE + 1) / N_PHASE
    xp = x - periodic_correction(p, dv, ds)
    a0, a, b = fourier_coefficients(xp[:-1], order)

    coef, rms, mismatch = {}, {}, {}
    tx = ik.columns.index("pelvis_tx")
    for j, name in enumerate(ik.columns):
        entry = {}
        if j == tx:
            entry["linear"] = BELT_SPEED + float(dv[j]) / period  # lab-frame drift + belt
            a0j = -float(np.sum(a[:, j]))  # x(0) = 0
        else:
            a0j = float(a0[j])
        entry.update(a0=a0j, a=[float(v) for v in a[:, j]], b=[float(v) for v in b[:, j]])
        coef[name] = {k: round(v, 12) if isinstance(v, float) else [round(u, 12) for u in v]
                      for k, v in entry.items()}
        mismatch[name] = [float(dv[j]), float(ds[j]) / period]

    # worst per-cycle RMS of the series against the raw (unfiltered) measured cycles, each time-normalised
    # to the mean period; pelvis_tx in the lab frame (periodic part + drift), best constant offset
    for j, name in enumerate(ik.columns):
        worst = 0.0
        for k, (s0, s1) in enumerate(cycles):
            m = (ik.time >= s0) & (ik.time <= s1)
            tau = (ik.time[m] - s0) / (s1 - s0) * period
            c = coef[name]
            model = fourier_basis(tau, period, order) @ np.r_[c["a0"], c["a"], c["b"]]
            if j == tx:
                model = model + float(dv[j]) / period * (k * period + tau)
            r = ik.data[m, j] - model
            if j == tx:
                r = r - r.mean()
            worst = max(worst, float(np.sqrt(np.mean(r ** 2))))
        rms[name] = worst

    return {
        "description": "Default running cycle: Fourier series per coordinate, x(t) = a0 + sum_k a[k-1] cos(k w t) "
                       "+ b[k-1] sin(k w t) + linear * t, w = 2 pi / period_s; t = 0 at a left foot strike. "
                       "Rotations in radians, pelvis_t* in metres (OpenSim ground frame: x forward, y up). "
                       "Signs as in the source: knee flexion negative. pelvis_tx is overground "
                       "(treadmill lab frame + belt speed * t) and starts at 0. Fitted to the cycle average "
                       f"of the IK low-passed at {cutoff_hz:g} Hz, made exactly periodic (value and slope close at "
                       "the ends: dv B1 + ds B2 / 2 removed) before taking its Fourier coefficients.",
        "source": SOURCE,
        "period_s": round(period, 9),
        "speed_m_s": round(coef["pelvis_tx"]["linear"], 9),
        "belt_speed_m_s": BELT_SPEED,
        "order": order,
        "lowpass_hz": cutoff_hz,
        "phase_samples": N_PHASE,
        "mass_kg": DEFAULT_MASS_KG,
        "left_strikes_s": [round(float(s), 6) for s in strikes],
        "cycles_used": [[round(float(a), 6), round(float(b), 6)] for a, b in cycles],
        "units": {n: ("m" if is_translational(n) else "rad") for n in ik.columns},
        "end_mismatch_removed": {"about": "cycle average x(T) - x(0) and x'(T) - x'(0) (units, units/s), "
                                          "removed before the Fourier fit",
                                 **{n: [round(v, 9) for v in m] for n, m in mismatch.items()}},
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
    print(f"period {d['period_s']:.4f} s  speed {d['speed_m_s']:.4f} m/s (belt {BELT_SPEED})  order {d['order']}")
    for n, v in d["fit_rms_max_over_cycles"].items():
        metres = d["units"][n] == "m"
        print(f"  {n:20s} rms {v if metres else np.degrees(v):8.4f} {'m' if metres else 'deg'}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
