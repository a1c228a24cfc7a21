"""Synthetic but realistic muscle-recruitment problems, for tests and benchmarks."""
import numpy as np


def make_problem(seed=0, T=12, M=40, J=7, sat_frames=3):
    """Random but realistic frames: each muscle spans 1-2 joints with arms of
    5-50 mm, F0 200-4000 N, FL*FV 0.3-1.3, some passive force; torques come from
    a sparse random activation (|tau| up to ~250 Nm), and the first sat_frames
    frames are scaled x4 beyond capacity (a = 1 saturation, large residuals)."""
    rng = np.random.default_rng(seed)
    R0 = np.zeros((J, M))
    for m in range(M):
        js = rng.choice(J, size=rng.integers(1, 3), replace=False)
        R0[js, m] = rng.choice([-1, 1], size=js.size) * rng.uniform(0.005, 0.05, size=js.size)
    R = R0[None] * (1 + 0.2 * rng.standard_normal((T, J, M)))
    F0 = rng.uniform(200, 4000, M)
    fmax = F0[None] * rng.uniform(0.3, 1.3, (T, M))
    fp = F0[None] * np.where(rng.random((T, M)) < 0.3, rng.uniform(0, 0.05, (T, M)), 0.0)
    a_true = np.where(rng.random((T, M)) < 0.5, rng.uniform(0, 0.6, (T, M)), 0.0)
    tau = np.einsum("tjm,tm->tj", R, a_true * fmax + fp) + 10 * rng.standard_normal((T, J))
    tau[:sat_frames] *= 4.0
    return tau, R, fmax, fp
