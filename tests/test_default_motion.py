"""The embedded default running cycle (Fourier fit to Hamner & Delp 2013 subject19 run400)."""
import importlib.util
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import SUBJECT19, needs_shared

from exojax.human.default_motion import (CYCLE_JSON, DEFAULT_MASS_KG, default_cycle_period, default_motion, evaluate,
                                   load_cycle)
from exojax.errors import InputError
from exojax.io.opensim import is_translational, read_grf, read_motion, write_sto
from exojax.signal import foot_strikes_from_grf, lowpass, spline

SAGITTAL = [f"{j}_{s}" for j in ("hip_flexion", "knee_angle", "ankle_angle") for s in "rl"]


def test_json_contents():
    d = load_cycle()
    assert d["mass_kg"] == DEFAULT_MASS_KG == 66.24
    assert "Hamner" in d["source"]["citation"] and "AddBiomechanics" in d["source"]["reprocessing"]
    assert d["order"] == 12 and 0.6 < d["period_s"] < 0.8 and default_cycle_period() == d["period_s"]
    assert d["lowpass_hz"] == 12.0
    assert 3.9 < d["speed_m_s"] < 4.1
    c = d["coefficients"]
    assert len(c) == 37 and all(len(v["a"]) == len(v["b"]) == 12 for v in c.values())
    assert set(k for k, v in c.items() if "linear" in v) == {"pelvis_tx"}


def test_default_motion_table(tmp_path):
    m = default_motion()
    T = default_cycle_period()
    assert m.path == "<default running cycle>" and m.in_degrees is False and len(m.columns) == 37
    assert m.time[0] == 0 and m.time[-1] <= 3 * T and m.time[-1] > 3 * T - 1 / 120
    np.testing.assert_allclose(np.diff(m.time), 1 / 120)
    assert m.column("pelvis_tx")[0] == pytest.approx(0, abs=1e-9)
    # periodic rotations, steady forward progression
    names, one = evaluate([0.1, 0.1 + T])
    rot = [j for j, n in enumerate(names) if not is_translational(n)]
    np.testing.assert_allclose(one[0, rot], one[1, rot], atol=1e-12)
    speed = load_cycle()["speed_m_s"]
    assert m.column("pelvis_tx")[-1] == pytest.approx(speed * m.time[-1], abs=0.02)
    # running kinematics, knee flexion negative: ~130 deg knee flexion in swing, hip flexed at left strike
    assert -140 < math.degrees(m.column("knee_angle_l").min()) < -110
    assert m.column("knee_angle_l").max() < 0.05
    assert 0.3 < m.column("hip_flexion_l")[0] < 0.8
    assert m.column("hip_flexion_r")[0] < 0.0  # the other leg trails at left strike
    # reopens as an OpenSim motion file
    p = tmp_path / "default.mot"
    write_sto(p, m.time, m.columns, m.data, name="default_running_cycle")
    r = read_motion(p)
    np.testing.assert_allclose(r.data, m.data, rtol=1e-7, atol=1e-12)
    assert len(default_motion(n_cycles=1, fs=200.0).time) == int(T * 200) + 1


def test_default_motion_bad_args():
    for kw in ({"n_cycles": 0}, {"n_cycles": 1.5}, {"fs": 0.0}):
        with pytest.raises(InputError, match="default_motion"):
            default_motion(**kw)
    with pytest.raises(InputError, match="no coordinates"):
        evaluate([0.0], ["not_a_coordinate"])


def measured_cycles():
    ik = read_motion(SUBJECT19 / "IK" / "run400_ik.mot")
    g = read_grf(SUBJECT19 / "ID" / "run400_grf.mot")
    s = foot_strikes_from_grf(g.time, g.force["l"][:, 1])
    return ik, list(zip(s[:-1], s[1:]))


@needs_shared
@pytest.mark.shared
def test_fit_matches_each_measured_cycle():
    ik, cycles = measured_cycles()
    T = default_cycle_period()
    assert len(cycles) == 2
    worst = {}
    for a, b in cycles:
        m = (ik.time >= a) & (ik.time <= b)
        tau = (ik.time[m] - a) / (b - a) * T  # each cycle time-normalised to the mean period
        names = [n for n in ik.columns if n != "pelvis_tx"]
        _, model = evaluate(tau, names)
        for j, n in enumerate(names):
            rms = float(np.sqrt(np.mean((model[:, j] - ik.column(n)[m]) ** 2)))
            worst[n] = max(worst.get(n, 0.0), rms)
    # measured: hip/knee/ankle worst 2.99 deg (knee_angle_l), other rotations <= 2.07 deg (pro_sup_r),
    # pelvis_ty/tz <= 9 mm. The residual is cycle-to-cycle variability plus the closure: each measured
    # cycle against their mean is already 1.6 deg RMS (knee_angle_l), and the cycles do not close -
    # knee_angle_l at the last strike is 6.8 deg and 104 deg/s off the first - which a periodic cycle
    # must absorb (a linear + quadratic spread over the cycle, not a kink at the strike: that kink is
    # what put 1.2 body weights into the required force). Order does not matter (10..24 identical).
    for n in SAGITTAL:
        assert math.degrees(worst[n]) < 3.5, (n, math.degrees(worst[n]))
    for n in names:
        assert worst[n] < (0.012 if is_translational(n) else math.radians(3.5 if n in SAGITTAL else 2.5)), n


@needs_shared
@pytest.mark.shared
def test_accelerations_match_filtered_measured_cycles():
    """Second derivatives of the series against the measured cycles low-passed at 12 Hz (as the pipeline
    does), time-normalised to the mean period, over the whole cycle including the strike boundary."""
    ik, cycles = measured_cycles()
    T = default_cycle_period()
    p = np.linspace(0, 1, 241)
    names = ["pelvis_tx", "pelvis_ty", "pelvis_tz", "pelvis_tilt"] + SAGITTAL
    idx = [ik.columns.index(n) for n in names]
    q = lowpass(ik.data[:, idx], fs=120.0, cutoff_hz=12.0)
    meas = [spline(ik.time, q, a + p * (b - a), deriv=2) * ((b - a) / T) ** 2 for a, b in cycles]
    mean = np.mean(meas, axis=0)
    h = 1e-4
    _, x0 = evaluate(p * T, names)
    _, xm = evaluate(p * T - h, names)
    _, xp = evaluate(p * T + h, names)
    acc = (xp - 2 * x0 + xm) / h ** 2
    dev = np.abs(acc - mean).max(axis=0)
    spread = np.abs(meas[0] - meas[1]).max(axis=0)
    # measured: pelvis_tx/ty/tz <= 0.37 m/s^2 (the old fit of order 8 to the raw cycles: 12.7 m/s^2 at
    # the boundary), pelvis_tilt and hip/knee/ankle <= 5.8 rad/s^2 (old: 69); the two measured cycles
    # differ from each other by up to 2.4 m/s^2 and 35 rad/s^2, so the default cycle lies well inside
    # the measured variability everywhere
    for j, n in enumerate(names):
        bound = 0.6 if is_translational(n) else 9.0
        assert dev[j] < bound, (n, dev[j])
        assert dev[j] < 0.5 * spread[j], (n, dev[j], spread[j])
    # the point that started it: pelvis_tx 0.033 s after the left strike (old fit -16 m/s^2, data -4.6)
    k = np.searchsorted(p, 0.033 / T)
    assert abs(acc[k, 0] - mean[k, 0]) < 0.5


@needs_shared
@pytest.mark.shared
def test_json_is_reproducible_from_shared_data():
    path = Path(__file__).resolve().parents[1] / "experiments" / "fit_default_motion.py"
    spec = importlib.util.spec_from_file_location("fit_default_motion", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    d = mod.fit(SUBJECT19)
    stored = load_cycle(CYCLE_JSON)
    assert d["period_s"] == pytest.approx(stored["period_s"], abs=1e-8)
    for n, c in stored["coefficients"].items():
        new = d["coefficients"][n]
        np.testing.assert_allclose(np.r_[c["a0"], c["a"], c["b"]], np.r_[new["a0"], new["a"], new["b"]],
                                   atol=1e-9, err_msg=n)


@pytest.fixture(scope="module")
def default_wrench():
    """Whole-body required external force of the default motion (3 cycles) through the pipeline, in body
    weights, world frame (x fore-aft, y lateral, z vertical). Needs no shared data."""
    from exojax.human.model import load_human
    from exojax.human.track import build_track
    from exojax.human.motion import build_motion
    tab = default_motion(n_cycles=3)
    human = load_human(mass=DEFAULT_MASS_KG)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # wrist coordinates with no place in the model
        mo = build_motion(tab, (tab.time[0], tab.time[-1]), 12.0)
    bw = DEFAULT_MASS_KG * 9.81
    t = mo.t_raw[10:-10]
    w = build_track(human, t, *mo.evaluate(t)).wrench[:, :3] / bw
    T = default_cycle_period()
    tc = 0.25 * T + np.arange(400) * (2 * T / 400)  # exactly two whole cycles, uniform (spectral mean)
    wc = build_track(human, tc, *mo.evaluate(tc)).wrench[:, :3] / bw
    return t, w, tc, wc


def test_default_motion_required_force_is_physical(default_wrench):
    """The measured trial (run400 IK through the same pipeline) needs max |fore-aft| 0.45 BW, max |lateral|
    0.12 BW, flight vertical >= -0.04..-0.06 BW and vertical peaks 2.86-2.98 BW. The default cycle gives
    0.36, 0.12, -0.08 and 2.90-2.91; the old fit (order 8, least squares to the raw cycles, which do not
    close) rang at the strike boundary: 1.24, 0.87 and -0.14."""
    t, w, tc, wc = default_wrench
    T = default_cycle_period()
    assert np.abs(w[:, 0]).max() <= 0.6, np.abs(w[:, 0]).max()
    assert np.abs(w[:, 1]).max() <= 0.2, np.abs(w[:, 1]).max()
    assert w[:, 2].min() >= -0.15, w[:, 2].min()  # flight: only gravity, nothing pulls down
    for k in range(int((t[-1] - t[0]) // T)):
        m = (t >= t[0] + k * T) & (t < t[0] + (k + 1) * T)
        assert 2.5 <= w[m, 2].max() <= 3.2, (k, w[m, 2].max())
    # periodic motion: the ground carries the weight on average, no net fore-aft or lateral impulse
    assert wc[:, 2].mean() == pytest.approx(1.0, abs=0.02)
    assert abs(wc[:, 0].mean()) < 0.02 and abs(wc[:, 1].mean()) < 0.02
    # no spike at the boundary: near each left strike (t = k T +- 0.05 s) the fore-aft force stays
    # within the range it has over the rest of the cycle
    near = np.abs((t + 0.5 * T) % T - 0.5 * T) < 0.05
    assert np.abs(w[near, 0]).max() <= np.abs(w[~near, 0]).max() + 0.1
