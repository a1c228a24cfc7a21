"""The embedded default running cycle.

A Fourier series per coordinate (radians for rotations, metres for pelvis_t*), fitted by
experiments/fit_default_motion.py to public treadmill running data: Hamner SR & Delp SL (2013),
"Muscle contributions to fore-aft and vertical body mass center accelerations over a range of running
speeds", J Biomech 46(4):780-787, subject 19, trial run400 (4.0 m/s), as reprocessed by AddBiomechanics
(Werling et al. 2023, stanfordnmbl/addbiomechanics-paper). t = 0 is a left foot strike. Coordinate
names and signs follow the source (Rajagopal-style; knee flexion is negative). pelvis_tx is expressed
overground: the periodic lab-frame motion plus belt speed * t, starting at 0.

The fit low-passes the IK at 12 Hz (as the pipeline does), averages the left-strike cycles on a
normalised phase grid, makes the average exactly periodic (its end mismatch in value and slope is
removed as a linear trend plus a uniform acceleration offset, not left as a kink at the strike) and
keeps its first ``order`` Fourier harmonics. So the series is smooth through t = 0 and its second
derivatives follow the measured, filtered ones: the whole-body force the motion requires stays
within what the measured trial needs (fore-aft <= 0.36 body weights, lateral <= 0.12).
"""
import functools
import json
import os

import numpy as np

from exojax.errors import InputError
from exojax.io.opensim import Table

CYCLE_JSON = os.path.join(os.path.dirname(__file__), "data", "default_running_cycle.json")
DEFAULT_MASS_KG = 66.24  # subject 19 after AddBiomechanics mass fitting
SOURCE_NAME = "<default running cycle>"


def fourier_basis(t, period, order):
    """Design matrix [1, cos(k w t), sin(k w t)] (k = 1..order, w = 2 pi / period), shape (N, 1 + 2 order)."""
    wt = 2 * np.pi / period * np.asarray(t, dtype=np.float64)[:, None] * np.arange(1, order + 1)
    return np.hstack([np.ones((wt.shape[0], 1)), np.cos(wt), np.sin(wt)])


@functools.lru_cache(maxsize=1)
def load_cycle(path=CYCLE_JSON):
    """The fitted cycle as a dict (period_s, speed_m_s, order, mass_kg, coefficients, source, ...)."""
    try:
        with open(path, encoding="utf-8") as f:
            d = json.load(f)
    except (OSError, ValueError) as e:
        raise InputError(path, f"cannot load default running cycle ({e.__class__.__name__}: {e})") from None
    for key in ("period_s", "order", "coefficients"):
        if key not in d:
            raise InputError(path, f"missing key '{key}'")
    return d


def default_cycle_period():
    """Stride period of the default cycle in seconds (left strike to left strike)."""
    return float(load_cycle()["period_s"])


def evaluate(t, names=None):
    """Coordinates at times t (s, t = 0 at a left foot strike). Returns (columns, data (N, C))."""
    d = load_cycle()
    coef = d["coefficients"]
    names = list(coef) if names is None else list(names)
    missing = [n for n in names if n not in coef]
    if missing:
        raise InputError(CYCLE_JSON, f"no coordinates {missing}")
    t = np.asarray(t, dtype=np.float64)
    B = fourier_basis(t, d["period_s"], d["order"])
    cols = []
    for n in names:
        c = coef[n]
        cols.append(B @ np.concatenate([[c["a0"]], c["a"], c["b"]]) + c.get("linear", 0.0) * t)
    return names, np.stack(cols, axis=1)


def default_motion(n_cycles=3, fs=120.0):
    """The default running cycle repeated n_cycles times, sampled at fs, as a Table in radians."""
    if int(n_cycles) != n_cycles or n_cycles < 1:
        raise InputError("default_motion", f"n_cycles must be a positive integer, got {n_cycles}")
    if not fs > 0:
        raise InputError("default_motion", f"fs must be positive, got {fs}")
    d = load_cycle()
    n = int(np.floor(n_cycles * d["period_s"] * fs + 1e-9)) + 1
    t = np.arange(n) / fs
    names, data = evaluate(t)
    header = {"source": d["source"]["citation"], "period_s": str(d["period_s"]), "inDegrees": "no"}
    return Table(SOURCE_NAME, t, names, data, False, header)
