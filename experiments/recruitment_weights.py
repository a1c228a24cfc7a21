"""Subject 19, noexo, dynamic recruitment: saturated muscles / largest reserve (Nm) / peak axial
knee JRF (body weights, left and right) for given reserve weights w, knee weights K and limits
(README, Muscle recruitment).

    python experiments/recruitment_weights.py [--dt 0.002] [--tendon compliant|rigid] [W,K[,RL[,KL]] ...]

Each row is w, K and optionally --reserve-limit RL (Nm) and --knee-limit KL (BW; 'inf': none).
"""
import argparse

import numpy as np
from subject19 import noexo_cycle

from exojax.muscles.recruitment import muscle_recruitment
from exojax.studies.study import knee_jrf

ROWS = ["0.3,10,32", "0.3,30,32", "1,30,32", "0.1,100,32"]


def row(text):
    v = [float(x) for x in text.split(",")]
    if not 2 <= len(v) <= 4:
        raise argparse.ArgumentTypeError(f"{text}: give W,K[,RESERVE_LIMIT[,KNEE_LIMIT]]")
    v += [np.inf] * (4 - len(v))
    return v[0], v[1], None if np.isinf(v[2]) else v[2], None if np.isinf(v[3]) else v[3]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rows", nargs="*", type=row, default=[row(r) for r in ROWS])
    ap.add_argument("--dt", type=float, default=0.002)
    ap.add_argument("--tendon", choices=("compliant", "rigid"), default="compliant")
    args = ap.parse_args()
    sub, grf, tau = noexo_cycle(args.dt)
    print(f"{'w':>6} {'K':>6} {'RL':>6} {'KL':>6} | saturated / max reserve Nm / knee BW left, right")
    for w, K, rl, kl in args.rows:
        so = muscle_recruitment(sub, tau, method="dynamic", tendon=args.tendon, reserve_weight=w, knee_weight=K,
                                shank_external=grf.force, reserve_limit=rl, knee_limit=kl,
                                warn=lambda m: print("  warning:", m))
        a = np.asarray(so.activation)
        r = {"recruitment": so, "grf": grf, "exo": None}
        knees = [-float(np.min(knee_jrf(sub, r, s))) / sub.body_weight for s in "lr"]
        print(f"{w:6g} {K:6g} {rl or np.inf:6g} {kl or np.inf:6g} | {int(np.sum(a.max(0) >= 0.99))} / "
              f"{float(np.abs(np.asarray(so.residual)).max()):.1f} / {knees[0]:.1f}, {knees[1]:.1f}", flush=True)


if __name__ == "__main__":
    main()
