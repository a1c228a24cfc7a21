"""The embedded default running cycle (Fourier fit to Hamner & Delp 2013 subject19 run400)."""
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import SUBJECT19, needs_shared

from exojax.default_motion import (CYCLE_JSON, DEFAULT_MASS_KG, default_cycle_period, default_motion, evaluate,
                                   load_cycle)
from exojax.errors import InputError
from exojax.io.opensim import is_translational, read_grf, read_motion, write_sto
from exojax.signal import foot_strikes_from_grf

SAGITTAL = [f"{j}_{s}" for j in ("hip_flexion", "knee_angle", "ankle_angle") for s in "rl"]


def test_json_contents():
    d = load_cycle()
    assert d["mass_kg"] == DEFAULT_MASS_KG == 66.24
    assert "Hamner" in d["source"]["citation"] and "AddBiomechanics" in d["source"]["reprocessing"]
    assert d["order"] == 8 and 0.6 < d["period_s"] < 0.8 and default_cycle_period() == d["period_s"]
    assert 3.9 < d["speed_m_s"] < 4.1
    c = d["coefficients"]
    assert len(c) == 37 and all(len(v["a"]) == len(v["b"]) == 8 for v in c.values())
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
    # measured: hip/knee/ankle worst 1.77 deg (knee_angle_l); the residual is cycle-to-cycle variability
    # (order 20 only lowers it to 1.70 deg), so 2.5 deg bounds it with margin
    for n in SAGITTAL:
        assert math.degrees(worst[n]) < 2.5, (n, math.degrees(worst[n]))
    for n in names:
        assert worst[n] < (0.015 if is_translational(n) else math.radians(2.5)), n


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
