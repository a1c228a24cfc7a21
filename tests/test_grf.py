"""GRF assignment, analytic cases (no data needed)."""
import numpy as np

from exojax.human.grf import FREE_MOMENT_RADIUS, predict_grf


def _case(Mz):
    """One foot in contact under 800 N with a COP inside the foot, and a vertical moment Mz."""
    T = len(Mz)
    cop = np.array([0.1, 0.05, 0.0])
    F = np.tile([30.0, -10.0, 800.0], (T, 1))
    M = np.cross(cop, F)
    M[:, 2] += Mz
    contact = np.tile([0.0, 1.0], (T, 1))
    foot = np.tile([[0.5, 0.5], cop[:2]], (T, 1, 1))
    return predict_grf(np.concatenate([F, M], 1), contact, foot, 0.0)


def test_free_moment_is_friction_limited_and_the_rest_is_residual():
    Mz = np.array([-200.0, -30.0, -2.0, 0.0, 1.0, 10.0, 500.0])
    g = _case(Mz)
    tz = np.asarray(g.free_moment)[:, 1]
    cap = FREE_MOMENT_RADIUS * 800.0
    assert np.all(np.abs(tz) <= cap + 1e-9)
    # small moments pass through (tanh ~ identity), large ones saturate at the cap
    np.testing.assert_allclose(tz[2:5], Mz[2:5], rtol=3e-3)
    np.testing.assert_allclose(np.abs(tz[[0, -1]]), cap, rtol=1e-6)
    # nothing is lost: what the foot does not supply is the reported residual
    np.testing.assert_allclose(np.asarray(g.residual)[:, 5], Mz - tz, atol=1e-9)
    np.testing.assert_allclose(np.asarray(g.residual)[:, :5], 0.0, atol=1e-9)
