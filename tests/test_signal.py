"""exojax.signal: zero-lag low-pass, quintic spline, foot strikes."""
import numpy as np
import pytest
from conftest import SUBJECT19, needs_shared
from scipy.signal import butter, sosfreqz

from exojax.signal import foot_strikes_from_grf, lowpass, one_cycle, resample_uniform, spline


def sine_fit(t, y, f):
    """Amplitude and phase (rad) of the f-Hz component of y by least squares."""
    A = np.stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)], axis=1)
    (s, c), *_ = np.linalg.lstsq(A, y, rcond=None)
    return np.hypot(s, c), np.arctan2(c, s)


def test_lowpass_keeps_5hz_removes_40hz():
    fs = 1000.0
    t = np.arange(2000) / fs
    clean = np.sin(2 * np.pi * 5 * t)
    y = lowpass(clean + 0.5 * np.sin(2 * np.pi * 40 * t + 0.3), fs, cutoff_hz=12.0)
    # forward-backward of a 2nd-order design: gain |H(f)|^2, -6 dB at the cutoff, zero phase
    sos = butter(2, 12.0 / (fs / 2), output="sos")
    gain = lambda f: np.abs(sosfreqz(sos, worN=[f], fs=fs)[1][0]) ** 2
    assert gain(12.0) == pytest.approx(0.5, abs=1e-6)
    inner = slice(200, -200)
    amp, phase = sine_fit(t[inner], y[inner], 5.0)
    assert amp == pytest.approx(gain(5.0), rel=1e-3)  # 0.971: the 5 Hz sine loses ~3 % at order 4 / 12 Hz
    assert abs(phase) < 1e-3  # zero lag (1e-3 rad = 0.03 ms at 5 Hz)
    assert np.sqrt(np.mean((y[inner] - gain(5.0) * clean[inner]) ** 2)) < 0.01  # 40 Hz noise down to <1 %
    amp40, _ = sine_fit(t[inner], y[inner], 40.0)
    assert amp40 < 0.5 * 0.01


def test_lowpass_axis_and_short_signals():
    x = np.random.default_rng(0).normal(size=(300, 3))
    np.testing.assert_allclose(lowpass(x, 120.0)[:, 1], lowpass(x[:, 1], 120.0))
    np.testing.assert_allclose(lowpass(x.T, 120.0, axis=1), lowpass(x, 120.0).T)
    assert lowpass(np.ones(6), 120.0) == pytest.approx(np.ones(6))  # shorter than the default padding
    with pytest.raises(ValueError, match="Nyquist"):
        lowpass(x, 120.0, cutoff_hz=60.0)
    with pytest.raises(ValueError, match="at least 5"):
        lowpass(np.ones(4), 120.0)
    with pytest.raises(ValueError, match="even"):
        lowpass(x, 120.0, order=3)
    with pytest.raises(ValueError, match="NaN"):
        lowpass(np.r_[np.ones(20), np.nan], 120.0)


def test_spline_derivatives_of_sine():
    t = np.linspace(0, 2, 241)
    x = np.stack([np.sin(3 * t), np.cos(3 * t)], axis=1)
    tn = np.linspace(0.1, 1.9, 500)
    v, d, dd = spline(t, x, tn)
    np.testing.assert_allclose(v[:, 0], np.sin(3 * tn), atol=1e-9)
    np.testing.assert_allclose(d[:, 0], 3 * np.cos(3 * tn), atol=1e-7)
    np.testing.assert_allclose(dd[:, 0], -9 * np.sin(3 * tn), atol=1e-5)
    np.testing.assert_allclose(dd[:, 1], -9 * np.cos(3 * tn), atol=1e-5)
    assert spline(t, x[:, 0], 1.0, deriv=1) == pytest.approx(3 * np.cos(3.0), abs=1e-7)
    with pytest.raises(ValueError, match="outside"):
        spline(t, x, [2.5])


def test_resample_uniform():
    t = np.sort(np.random.default_rng(1).uniform(0, 1, 200))
    tn, xn = resample_uniform(t, np.sin(2 * t), 0.01)
    assert tn[0] == t[0] and tn[-1] <= t[-1] and np.allclose(np.diff(tn), 0.01)
    np.testing.assert_allclose(xn, np.sin(2 * tn), atol=1e-8)


def test_foot_strikes_synthetic():
    fs = 100.0
    t = np.arange(300) / fs
    fy = np.where((t % 1.0) < 0.3, 1500 * np.sin(np.pi * (t % 1.0) / 0.3), 0.0)  # stance at 0, 1, 2 s
    fy[10] = 40.0  # one-sample dip in stance: fewer than 3 samples off, not a new strike
    s = foot_strikes_from_grf(t, fy)
    # the rise at t=0 has no samples below before it: not counted
    assert len(s) == 2
    expected = np.arcsin(50 / 1500) * 0.3 / np.pi
    np.testing.assert_allclose(s, [1 + expected, 2 + expected], atol=2e-3)
    assert one_cycle(s) == pytest.approx((s[0], s[1]))
    with pytest.raises(ValueError, match="at least 2"):
        one_cycle(s[:1])


def _strikes_from_raw_file(path, column, threshold=50.0, off=3):
    """Reference: the file parsed by numpy (not read_grf), loaded runs found by array logic, and
    each rise through the threshold after >= ``off`` unloaded samples located by np.interp."""
    lines = path.read_text().splitlines()
    skip = [ln.strip() for ln in lines].index("endheader") + 1
    raw = np.genfromtxt(path, names=True, skip_header=skip, delimiter="\t")
    t, fy = raw["time"], raw[column]
    on = fy >= threshold
    rises = np.flatnonzero(on[1:] & ~on[:-1]) + 1
    rises = [i for i in rises if i >= off and not on[i - off:i].any()]
    return np.array([np.interp(threshold, fy[i - 1:i + 1], t[i - 1:i + 1]) for i in rises])


@needs_shared
@pytest.mark.shared
def test_foot_strikes_shared_grf():
    from exojax.io.opensim import read_grf

    path = SUBJECT19 / "ID" / "run400_grf.mot"
    g = read_grf(path)
    left = foot_strikes_from_grf(g.time, g.force["l"][:, 1])
    right = foot_strikes_from_grf(g.time, g.force["r"][:, 1])
    ref_l = _strikes_from_raw_file(path, "ground_force_calcn_l_vy")
    ref_r = _strikes_from_raw_file(path, "ground_force_calcn_r_vy")
    assert len(ref_l) == 3 and len(ref_r) == 2      # the rise at the first sample is not counted
    np.testing.assert_allclose(left, ref_l, rtol=0, atol=1e-9)
    np.testing.assert_allclose(right, ref_r, rtol=0, atol=1e-9)
    periods = np.diff(left)
    assert np.all((0.6 < periods) & (periods < 0.8))
    start, end = one_cycle(left)
    assert 0.6 < end - start < 0.8
    assert np.all(np.abs((right[:2] - left[:2]) / periods - 0.5) < 0.02)  # right strike ~ half a stride later
