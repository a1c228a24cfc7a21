"""Compliant-tendon muscle capacity: MuJoCo's muscle curves re-implemented in jnp (checked against
mju_muscleGain / mju_muscleBias), the De Groote-Fregly tendon curve, MyoLeg's Rajagopal fibre
and tendon lengths, and the fibre kinematics of a compliant tendon."""
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import exojax  # noqa: F401  (x64)
from exojax.muscles.tendon import (
    C1,
    C2,
    C3,
    KT,
    capacity,
    fibre_state,
    muscle_params,
    tendon_length,
)


@pytest.fixture(scope="module")
def myoleg():
    from exojax.human.model import load_human
    human = load_human(mass=75.0)   # generic MyoLeg geometry (mass scaling keeps lengths)
    return human, muscle_params(human.model)


def test_capacity_matches_mujoco(myoleg):
    """Rigid tendon: F0 FL FV and F0 FP equal MuJoCo's mju_muscleGain / mju_muscleBias for every
    muscle over lengths beyond its range and velocities up to 2 vmax either way."""
    human, p = myoleg
    m = human.model
    rng = np.random.default_rng(0)
    n = 40
    lr = m.actuator_lengthrange
    L = lr[:, 0] + rng.uniform(-0.6, 1.6, (n, m.nu)) * (lr[:, 1] - lr[:, 0])
    V = rng.uniform(-2, 2, (n, m.nu)) * p.L0 * p.vmax
    fmax, fp = (np.asarray(x) for x in capacity(p, *fibre_state(p, jnp.asarray(L), jnp.asarray(V))))
    gain = np.array([[-mujoco.mju_muscleGain(L[k, i], V[k, i], lr[i], m.actuator_acc0[i], m.actuator_gainprm[i, :9])
                      for i in range(m.nu)] for k in range(n)])
    bias = np.array([[-mujoco.mju_muscleBias(L[k, i], lr[i], m.actuator_acc0[i], m.actuator_biasprm[i, :9])
                      for i in range(m.nu)] for k in range(n)])
    np.testing.assert_allclose(fmax, gain, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(fp, bias, rtol=1e-12, atol=1e-9)
    assert (gain == 0).mean() < 0.5 and (bias > 0).mean() > 0.1   # all curve branches visited


def test_rajagopal_lengths(myoleg):
    """Unscaled MyoLeg keeps Rajagopal et al. (2016)'s soleus: optimal fibre 4.4 cm, tendon slack 27.7 cm."""
    human, p = myoleg
    i = human.muscles.index("soleus_l")
    assert p.L0[i] == pytest.approx(0.044, abs=0.0015)
    assert p.LT[i] == pytest.approx(0.277, abs=0.003)


def test_tendon_curve():
    """tendon_length inverts De Groote et al.'s f_T = c1 exp(kT (l - c2)) - c3; ~4.7 % strain at F0."""
    f = np.linspace(0.0, 1.5, 31)
    lt = np.asarray(tendon_length(jnp.asarray(f)))
    np.testing.assert_allclose(C1 * np.exp(KT * (lt - C2)) - C3, f, atol=1e-13)
    assert float(tendon_length(1.0)) - 1 == pytest.approx(0.0474, abs=5e-4)
    assert np.all(np.diff(lt) > 0)


def test_compliant_fibre_kinematics(myoleg):
    """Fibre velocity from fibre_state equals the time derivative of its fibre length (central
    differences of l_M on a fine grid), and a zero tendon force gives the slack tendon."""
    _, p = myoleg
    dt = 1e-4
    t = np.arange(0, 0.2, dt)[:, None]
    l_mt = p.LT + p.L0 + 0.02 * np.sin(2 * np.pi * 3 * t)
    v_mt = 0.02 * 2 * np.pi * 3 * np.cos(2 * np.pi * 3 * t)
    F = p.F0 * (0.5 + 0.4 * np.sin(2 * np.pi * 5 * t))
    l_m, v_m = (np.asarray(x) for x in fibre_state(p, jnp.asarray(l_mt), jnp.asarray(v_mt), jnp.asarray(F), dt))
    fd = np.gradient(l_m, dt, axis=0)
    inner = slice(5, -5)
    np.testing.assert_allclose(v_m[inner], fd[inner], rtol=1e-4, atol=1e-6)
    # tendon shortening as the force falls makes the fibre slower than the muscle-tendon unit
    l0, _ = fibre_state(p, jnp.asarray(l_mt), jnp.asarray(v_mt), jnp.zeros_like(jnp.asarray(F)), dt)
    np.testing.assert_allclose(np.asarray(l0), l_mt - p.LT * float(tendon_length(0.0)), rtol=1e-14)


def test_fibre_velocity_continuous_where_the_force_leaves_zero(myoleg):
    """A muscle that is off (tendon force 0) on one frame while its neighbours pull: the fibre
    velocity follows the tendon length's own central difference, so a force of eps instead of 0
    on that frame changes it by O(eps) (the slope of l_T at zero force times eps / 2 dt), not by
    a jump."""
    _, p = myoleg
    dt = 1e-3
    l_mt, v_mt = np.tile(p.LT + p.L0, (3, 1)), np.zeros((3, len(p.F0)))
    F = np.stack([np.zeros_like(p.F0), np.zeros_like(p.F0), 0.2 * p.F0])
    v = [np.asarray(fibre_state(p, jnp.asarray(l_mt), jnp.asarray(v_mt), jnp.asarray(F + e), dt)[1])
         for e in (np.zeros(3)[:, None], np.array([0.0, 1e-6, 0.0])[:, None] * p.F0)]
    lt = p.LT * np.array([float(tendon_length(f)) for f in (0.0, 0.2)])[:, None]
    # frame 1: -(l_T(0.2) - l_T(0)) / (2 dt), the same with eps on frame 1 (it only enters frames 0 and 2)
    np.testing.assert_allclose(v[0][1], -(lt[1] - lt[0]) / (2 * dt), rtol=1e-12)
    np.testing.assert_allclose(v[1][1], v[0][1], rtol=1e-12)
    slope = p.LT / (KT * C3)          # d l_T / dF at zero force, per unit F / F0
    np.testing.assert_allclose(v[1][0] - v[0][0], -slope * 1e-6 / dt, rtol=1e-4)
