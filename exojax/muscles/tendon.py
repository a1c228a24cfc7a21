"""Muscle capacity with compliant tendons (De Groote et al. 2016 tendon curve) on MyoLeg's muscles.

MyoLeg's MuJoCo muscles keep the Rajagopal model's optimal fibre length and tendon slack length
in their length range: L0 = (lengthrange1 - lengthrange0) / (range1 - range0),
LT = lengthrange0 - range0 L0 (soleus of the unscaled model: 4.4 cm, 27.7 cm). MuJoCo itself
treats the tendon as rigid: fibre length l_MT - LT, fibre velocity v_MT. Here, for a tendon force
F(t), the tendon stretches to l_T = LT (c2 + ln((F/F0 + c3)/c1) / kT) (the De Groote-Fregly
curve inverted; 4.7 % strain at F0) and

    fibre length   l_M = l_MT - l_T(F),    fibre velocity   v_M = v_MT - dl_T/dt,

with MuJoCo's own force-length, force-velocity and passive curves (mju_muscleGain/Bias,
re-implemented in jnp; tests compare). MyoLeg has no pennation angles, so none is applied.
"""
from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from exojax.stored import serializable

C1, C2, C3, KT = 0.200, 0.995, 0.250, 35.0   # De Groote et al. 2016 tendon force-length curve


@serializable
class MuscleParams(NamedTuple):
    F0: np.ndarray      # (M,) peak isometric force, N
    L0: np.ndarray      # optimal fibre length, m
    LT: np.ndarray      # tendon slack length, m
    lmin: np.ndarray    # force-length curve support, L0
    lmax: np.ndarray
    vmax: np.ndarray    # L0 / s
    fpmax: np.ndarray
    fvmax: np.ndarray


def muscle_params(model):
    """MuJoCo muscle parameters (gainprm layout) of every actuator of ``model``."""
    g, lr = np.asarray(model.actuator_gainprm), np.asarray(model.actuator_lengthrange)
    F0 = np.where(g[:, 2] < 0, g[:, 3] / np.maximum(np.asarray(model.actuator_acc0), 1e-15), g[:, 2])
    L0 = (lr[:, 1] - lr[:, 0]) / (g[:, 1] - g[:, 0])
    return MuscleParams(F0, L0, lr[:, 0] - g[:, 0] * L0, g[:, 4], g[:, 5], g[:, 6], g[:, 7], g[:, 8])


def force_length(L, lmin, lmax):
    a, b = 0.5 * (lmin + 1), 0.5 * (1 + lmax)
    f = jnp.where(L <= a, 0.5 * ((L - lmin) / (a - lmin)) ** 2,
                  jnp.where(L <= 1, 1 - 0.5 * ((1 - L) / (1 - a)) ** 2,
                            jnp.where(L <= b, 1 - 0.5 * ((L - 1) / (b - 1)) ** 2,
                                      0.5 * ((lmax - L) / (lmax - b)) ** 2)))
    return jnp.where((L >= lmin) & (L <= lmax), f, 0.0)


def force_velocity(V, fvmax):
    y = fvmax - 1
    return jnp.where(V <= -1, 0.0, jnp.where(V <= 0, (V + 1) ** 2,
                                             jnp.where(V <= y, fvmax - (y - V) ** 2 / y, fvmax)))


def force_passive(L, lmax, fpmax):
    b = 0.5 * (1 + lmax)
    return fpmax * jnp.where(L <= 1, 0.0, jnp.where(L <= b, 0.5 * ((L - 1) / (b - 1)) ** 2,
                                                     0.5 + (L - b) / (b - 1)))


def tendon_length(f):
    """Tendon length / LT at normalized tendon force f (floored at 0): the inverse DGF curve."""
    return C2 + jnp.log((jnp.maximum(f, 0.0) + C3) / C1) / KT


def fibre_state(p, l_mt, v_mt, tendon_force=None, dt=None, compliant=None):
    """(l_M, v_M) (T, M): rigid tendon when tendon_force is None, else the compliant tendon at
    that force history (dl_T/dt by central differences of l_T over frames, step dt) for the muscles
    where ``compliant`` (M,) is true (all when None)."""
    if tendon_force is None:
        return l_mt - p.LT, v_mt
    lt = p.LT * tendon_length(tendon_force / p.F0)
    # differences of l_T itself, not of the force times dl_T/dF: continuous where the force
    # leaves zero (the curve is floored there), so the fibre velocity is continuous in the inputs
    dlt = jnp.gradient(lt, dt, axis=0)
    if compliant is not None:
        lt, dlt = jnp.where(compliant, lt, p.LT), jnp.where(compliant, dlt, 0.0)
    return l_mt - lt, v_mt - dlt


def capacity(p, l_m, v_m, force_velocity_on=True):
    """(fmax, fpassive) (T, M): F0 FL FV (F0 FL without force-velocity) and F0 FP."""
    L, V = l_m / p.L0, v_m / (p.L0 * p.vmax)
    fl = force_length(L, p.lmin, p.lmax)
    fv = force_velocity(V, p.fvmax) if force_velocity_on else 1.0
    return p.F0 * fl * fv, p.F0 * force_passive(L, p.lmax, p.fpmax)
