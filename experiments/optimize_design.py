"""Design optimization on the default cycle and on subject 19, and each design run on the other motion.

    .venv/bin/python experiments/optimize_design.py --steps 300 --out results/opt_study

Runs ``exojax optimize`` (MAC, the paper's design as start) on both motions, then ``exojax run
--case mac`` with the paper's design and with each optimized design on both motions, and prints
the mean true peak activation of the six reported muscles, the worst per-muscle rise and the
peak strap force magnitudes (from the runs' summary.json and mac_exo.csv).
"""
import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
S19 = ROOT.parent / "shared" / "data" / "hamner2013" / "subject19"
MOTIONS = {"default": [], "subject19": ["--motion", str(S19 / "IK" / "run400_ik.mot"), "--grf",
                                        str(S19 / "ID" / "run400_grf.mot"), "--model", str(S19 / "Models" / "final.osim")]}
MUSCLES = ("bflh", "bfsh", "glmax", "recfem", "vaslat", "vasmed")


def cli(*args):
    r = subprocess.run([sys.executable, "-m", "exojax.cli", *args], cwd=ROOT, check=False)
    if r.returncode:
        sys.exit(r.returncode)


def mac(out):
    s = json.loads((out / "summary.json").read_text())["cases"]["mac"]
    exo = np.genfromtxt(out / "mac_exo.csv", delimiter=",", names=True)
    straps = [float(np.sqrt(sum(exo[f"strap_{n}_{a}"] ** 2 for a in ("fore_aft", "vertical", "lateral"))).max())
              for n in ("femur_l", "tibia_l", "femur_r", "tibia_r")]
    return np.array([s["peak_activation"][m] for m in MUSCLES]), straps


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--lr", type=float, default=0.1)
    ap.add_argument("--out", type=Path, default=Path("results/opt_study"))
    args = ap.parse_args()
    motions = {k: v for k, v in MOTIONS.items() if k == "default" or S19.is_dir()}
    for m, human in motions.items():
        if not (args.out / m / "design.json").is_file():
            cli("optimize", *human, "--steps", str(args.steps), "--lr", str(args.lr),
                "--out", str(args.out / m))
    rows = []
    for m, human in motions.items():
        base, _ = None, None
        for d in ["paper"] + list(motions):
            out = args.out / "runs" / f"{m}_with_{d}"
            if not (out / "summary.json").is_file():
                cli("run", "--case", "mac", "--out", str(out), *human,
                    *([] if d == "paper" else ["--design", str(args.out / d / "design.json")]))
            peaks, straps = mac(out)
            base = peaks if d == "paper" else base
            rows.append(f"| {m} | {d} | {peaks.mean():.3f} ({100 * (peaks.mean() / base.mean() - 1):+.1f} %) | "
                        f"{(peaks - base).max():+.3f} | " + " / ".join(f"{v:.0f}" for v in straps) + " |")
    print("| motion | design | mean true peak (6 muscles) | worst rise | strap peaks femur_l/tibia_l/femur_r/tibia_r (N) |")
    print("|---|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
