"""Motion: measured coordinates filtered, splined and cut to one gait cycle.

Coordinates keep OpenSim names and units (radians, metres); the mapping onto MyoLeg's
generalized coordinates lives in ``exojax.human.kinematics``.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import make_interp_spline

from exojax.errors import InputError
from exojax.human.spec import (
    PELVIS_COORDS,
    SIDES,
    independent_coordinates,
    leg_coordinates,
)
from exojax.signal import lowpass

# Coordinates of the OpenSim models that MyoLeg + our trunk/arms do not carry.
IGNORED_OK = tuple(f"{c}_{s}" for s in SIDES for c in ("pro_sup", "wrist_flex", "wrist_dev"))


def required_coordinates():
    return PELVIS_COORDS + leg_coordinates()


def motion_coordinates():
    return PELVIS_COORDS + independent_coordinates()


@dataclass
class GroundForces:
    """Per-foot force and moment about the ground origin, OpenSim ground frame (y up)."""
    force: dict    # side -> (T,3)
    moment: dict   # side -> (T,3), about the origin (p x F + free moment)


@dataclass
class Motion:
    source: str
    names: tuple            # motion_coordinates()
    t_raw: np.ndarray
    q_filtered: np.ndarray  # (N_raw, n) after the low-pass filter
    cutoff_hz: float
    cycle: tuple            # (t_start, t_end), left foot strike to left foot strike
    measured_grf: object = None   # filtered measured GroundForces on t_raw, or None

    def __post_init__(self):
        self._spline = make_interp_spline(self.t_raw, self.q_filtered, k=5)

    @property
    def period(self):
        return self.cycle[1] - self.cycle[0]

    def times(self, dt, start=None, end=None):
        """Uniform times on [start, end) (defaults: the gait cycle) with step dt."""
        start = self.cycle[0] if start is None else start
        end = self.cycle[1] if end is None else end
        n = int(np.ceil((end - start) / dt - 1e-9))   # the next cycle's strike is not included
        return start + dt * np.arange(n)

    def evaluate(self, t):
        """Coordinates, velocities and accelerations at times t: three (T, n) arrays."""
        t = np.asarray(t, float)
        if t.min() < self.t_raw[0] - 1e-9 or t.max() > self.t_raw[-1] + 1e-9:
            raise ValueError("requested times outside the motion")
        return self._spline(t), self._spline(t, 1), self._spline(t, 2)

    def grf_at(self, t):
        """Measured GRF (filtered) interpolated at times t, or None."""
        if self.measured_grf is None:
            return None
        f = {s: _interp(self.t_raw, self.measured_grf.force[s], t) for s in SIDES}
        m = {s: _interp(self.t_raw, self.measured_grf.moment[s], t) for s in SIDES}
        return GroundForces(f, m)


def _interp(t, x, tn):
    return np.stack([np.interp(tn, t, x[:, k]) for k in range(x.shape[1])], axis=1)


def coordinates_from_table(table):
    """(t, q) with motion_coordinates() columns; optional trunk/arm columns default to zero."""
    src = table.path
    missing = [c for c in required_coordinates() if not table.has(c)]
    if missing:
        raise InputError(src, f"missing coordinate column(s): {', '.join(missing)}")
    names = motion_coordinates()
    absent = [c for c in names if not table.has(c)]
    if absent:
        warnings.warn(f"{src}: no data for {', '.join(absent)}; held at zero")
    unused = [c for c in table.columns if c not in names and c not in IGNORED_OK]
    dropped = [c for c in table.columns if c in IGNORED_OK]
    if unused or dropped:
        warnings.warn(f"{src}: coordinates with no place in the model (ignored): "
                      f"{', '.join(dropped + unused)}")
    q = np.stack([table.column(c) if table.has(c) else np.zeros_like(table.time) for c in names], 1)
    return np.asarray(table.time, float), q


def _uniform(src, t):
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise InputError(src, "time is not strictly increasing")
    if np.ptp(dt) > 0.05 * np.median(dt):
        raise InputError(src, "time steps are not uniform (resample the file first)")
    return 1.0 / float(np.median(dt))


def grf_from_file(grf, t_target, cutoff_hz):
    """Measured GRF on the motion's time base, filtered like the kinematics."""
    fs = _uniform(grf.path, grf.time)
    force, moment = {}, {}
    for s in SIDES:
        F = grf.force[s]
        M = np.cross(grf.point[s], F) + grf.moment[s]
        force[s] = _interp(grf.time, lowpass(F, fs, cutoff_hz), t_target)
        moment[s] = _interp(grf.time, lowpass(M, fs, cutoff_hz), t_target)
    return GroundForces(force, moment)


MIN_ROWS = 6              # the quintic spline's fewest samples (the filter needs 5)
MAX_PELVIS_SPEED = 15.0   # m/s; the fastest sprint is 12.4 m/s: beyond, the units are wrong (mm?)


def build_motion(table, cycle, cutoff_hz=12.0, grf=None):
    """Filter a motion table and attach the gait cycle (t_start, t_end)."""
    t, q = coordinates_from_table(table)
    if len(t) < MIN_ROWS:
        raise InputError(table.path, f"motion has {len(t)} rows; need at least {MIN_ROWS} "
                                     "(and one complete gait cycle)")
    fs = _uniform(table.path, t)
    if not 0 < cutoff_hz < fs / 2:
        raise InputError("--cutoff", f"cutoff {cutoff_hz} Hz must lie in (0, {fs / 2:g}) Hz")
    qf = lowpass(q, fs, cutoff_hz)
    names = motion_coordinates()
    for j in (names.index(c) for c in PELVIS_COORDS if c.startswith("pelvis_t")):
        v = float(np.max(np.abs(np.gradient(qf[:, j], t))))
        if v > MAX_PELVIS_SPEED:
            raise InputError(table.path, f"'{names[j]}' moves at {v:.4g} m/s (more than "
                                         f"{MAX_PELVIS_SPEED:g} m/s: wrong units?)")
    g = None if grf is None else grf_from_file(grf, t, cutoff_hz)
    return Motion(table.path, motion_coordinates(), t, qf, cutoff_hz, tuple(cycle), g)
