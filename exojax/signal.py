"""Signal helpers for gait data: zero-lag low-pass, quintic splines, foot-strike detection."""
import numpy as np
from scipy.interpolate import make_interp_spline
from scipy.signal import butter, sosfiltfilt


def lowpass(x, fs, cutoff_hz=12.0, order=4, axis=0):
    """Zero-lag Butterworth low-pass.

    ``order`` is the effective order of the zero-lag filter, as biomechanics labs report it: a
    Butterworth of order ``order // 2`` is designed at ``cutoff_hz`` and run forward then backward
    (sosfiltfilt), which squares its magnitude response: zero phase, -6 dB at ``cutoff_hz`` (no
    cutoff correction is applied). Padding is ``min(scipy default, n - 1)`` samples.
    ValueError for a cutoff outside (0, Nyquist), an odd/non-positive order, a signal with
    fewer than ``order + 1`` samples, or non-finite values.
    """
    x = np.asarray(x, dtype=np.float64)
    if not 0 < cutoff_hz < fs / 2:
        raise ValueError(f"cutoff {cutoff_hz} Hz must be in (0, Nyquist={fs / 2:g} Hz)")
    if order < 2 or order % 2:
        raise ValueError(f"order must be a positive even number (forward-backward), got {order}")
    n = x.shape[axis]
    if n < order + 1:
        raise ValueError(f"signal has {n} samples, need at least {order + 1} for order {order}")
    if not np.all(np.isfinite(x)):
        raise ValueError("signal contains NaN or inf")
    sos = butter(order // 2, cutoff_hz / (fs / 2), output="sos")
    default_pad = 3 * (2 * len(sos) + 1 - min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum()))
    return sosfiltfilt(sos, x, axis=axis, padlen=min(default_pad, n - 1))


def spline(t, x, t_new, deriv=(0, 1, 2)):
    """Quintic interpolating spline (continuous accelerations) of x(t) along axis 0, evaluated at t_new.

    Returns one array per entry of ``deriv`` (a tuple), or a single array if ``deriv`` is an int.
    ValueError if t is not strictly increasing, has fewer than 6 samples, or t_new leaves [t[0], t[-1]].
    """
    t = np.asarray(t, dtype=np.float64)
    t_new = np.asarray(t_new, dtype=np.float64)
    if t.ndim != 1 or t.size < 6:
        raise ValueError(f"need at least 6 samples for a quintic spline, got {t.size}")
    if np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing")
    tol = 1e-9 * (t[-1] - t[0])
    if t_new.size and (t_new.min() < t[0] - tol or t_new.max() > t[-1] + tol):
        raise ValueError(f"t_new [{t_new.min():g}, {t_new.max():g}] outside data range [{t[0]:g}, {t[-1]:g}]")
    bs = make_interp_spline(t, np.asarray(x, dtype=np.float64), k=5, axis=0)
    t_new = np.clip(t_new, t[0], t[-1])
    if isinstance(deriv, (int, np.integer)):
        return bs(t_new, nu=int(deriv))
    return tuple(bs(t_new, nu=int(d)) for d in deriv)


def resample_uniform(t, x, dt):
    """Resample x(t) onto t[0], t[0]+dt, ... <= t[-1] with the quintic spline. Returns (t_new, x_new)."""
    t = np.asarray(t, dtype=np.float64)
    if not dt > 0:
        raise ValueError(f"dt must be positive, got {dt}")
    n = int(np.floor((t[-1] - t[0]) / dt + 1e-9)) + 1
    t_new = t[0] + dt * np.arange(n)
    return t_new, spline(t, x, t_new, deriv=0)


def foot_strikes_from_grf(time, fy, threshold_N=50.0, min_off_samples=3):
    """Times where vertical force rises through ``threshold_N`` after >= ``min_off_samples`` samples below it.

    The foot counts as off only while below threshold; the crossing time is interpolated linearly.
    A rise at the start of the record (too few samples seen below) is not counted.
    """
    time = np.asarray(time, dtype=np.float64)
    fy = np.asarray(fy, dtype=np.float64)
    if time.shape != fy.shape or time.ndim != 1:
        raise ValueError(f"time {time.shape} and fy {fy.shape} must be equal 1-D shapes")
    strikes, below = [], 0
    for i in range(fy.size):
        if fy[i] < threshold_N:
            below += 1
            continue
        if below >= min_off_samples:
            f0, f1 = fy[i - 1], fy[i]
            strikes.append(time[i - 1] + (threshold_N - f0) / (f1 - f0) * (time[i] - time[i - 1]))
        below = 0
    return np.asarray(strikes)


def one_cycle(strike_times):
    """First complete cycle (start, end) from successive strikes of one foot."""
    s = np.asarray(strike_times, dtype=np.float64)
    if s.size < 2:
        raise ValueError(f"need at least 2 foot strikes for a complete cycle, got {s.size}")
    return float(s[0]), float(s[1])
