"""The strap force law (Eq. 1) against an analytic case, the spring energy and finite differences."""
import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial.transform import Rotation

from exojax.exo.straps import displacement, strap_force

K = np.array([160000.0, 1600.0, 1600.0])   # Table 2, femur strap: fore-aft, along, lateral
C = np.array([400.0, 40.0, 40.0])


def _trajectory(t):
    """A segment rotating about a tilted axis at a varying rate, a human point on it and an exo
    point moving on its own: (R, p_h, p_e) at time t, and the exact velocities (w, v_h, v_e)."""
    axis = np.array([0.3, 1.0, -0.5]) / np.linalg.norm([0.3, 1.0, -0.5])
    angle, rate = 0.7 * t + 0.4 * t ** 2, 0.7 + 0.8 * t
    R = Rotation.from_rotvec(angle * axis).as_matrix() @ Rotation.from_euler("xyz", [0.2, -0.1, 0.3]).as_matrix()
    w = rate * axis
    o, vo = np.array([0.1, 0.9, 0.05]) + np.array([3.0, 0.2, -0.1]) * t, np.array([3.0, 0.2, -0.1])
    site = np.array([0.0, -0.33, 0.0])                   # on the segment, segment frame
    p_h = o + R @ site
    v_h = vo + np.cross(w, R @ site)
    p_e = np.array([0.12, 0.58, 0.07]) + np.array([2.9, 0.25, -0.05]) * t + np.array([0.0, 0.0, 0.3]) * t ** 2
    v_e = np.array([2.9, 0.25, -0.05]) + np.array([0.0, 0.0, 0.6]) * t
    return R, p_h, p_e, w, v_h, v_e


def test_analytic_translation():
    """Segment frame = world rotated 90 deg about z; exo point 1 mm behind and 2 cm below the strap
    point, closing at 0.1 m/s along the segment: f = k x + c xdot axis by axis."""
    R = Rotation.from_euler("z", 90, degrees=True).as_matrix()   # segment x = world y, y = -world x
    p_h = np.array([0.0, 0.0, 1.0])
    p_e = p_h - R @ np.array([0.001, 0.02, 0.0])
    v_e = R @ np.array([0.0, -0.1, 0.0])
    rel, rate = displacement(R, p_h, p_e, np.zeros(3), np.zeros(3), v_e)
    np.testing.assert_allclose(rel, [0.001, 0.02, 0.0], atol=1e-15)
    np.testing.assert_allclose(rate, [0.0, 0.1, 0.0], atol=1e-15)
    f = strap_force(K, C, rel, rate, 0.0)
    np.testing.assert_allclose(f, [160.0, 32.0 + 4.0, 0.0], rtol=1e-12)
    # rest displacement: no force at the initial assembly
    np.testing.assert_allclose(strap_force(K, C, rel, 0 * rate, rel), 0.0, atol=1e-12)


def test_rate_is_the_time_derivative_of_the_displacement():
    """rate = d/dt (R^T (p_h - p_e)) on a rotating, translating segment (central differences, float64)."""
    def rel(s):
        return np.asarray(displacement(*_trajectory(s))[0])
    h = 1e-5
    for t in (0.0, 0.37, 1.2):
        fd = (rel(t + h) - rel(t - h)) / (2 * h)
        _, rate = displacement(*_trajectory(t))
        np.testing.assert_allclose(np.asarray(rate), fd, rtol=1e-7, atol=1e-9 * np.abs(fd).max())
        assert np.abs(fd).max() > 0.1        # the segment rotation matters at this state


def test_elastic_force_is_minus_the_energy_gradient():
    """The elastic part on the exo point is -dU/dp_e, U = 1/2 sum k_i x_i^2 (x in the segment
    frame): world force R f with c = 0 equals the gradient of the spring energy."""
    R, p_h, p_e, w, v_h, v_e = _trajectory(0.37)

    def energy(pe):
        rel, _ = displacement(R, p_h, pe, w, v_h, v_e)
        return 0.5 * jnp.sum(K * rel ** 2)
    grad = np.asarray(jax.grad(energy)(jnp.asarray(p_e)))
    rel, rate = displacement(R, p_h, p_e, w, v_h, v_e)
    f = np.asarray(strap_force(K, 0 * C, rel, rate, 0.0))
    np.testing.assert_allclose(R @ f, -grad, rtol=1e-12)
    # and the damping part dissipates: the power of the damping force on the relative motion
    f_c = np.asarray(strap_force(0 * K, C, rel, rate, 0.0))
    assert float(f_c @ np.asarray(rate)) >= 0.0
