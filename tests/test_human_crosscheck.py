"""HumanTrack and the JAX inverse dynamics against MuJoCo C on the same model, and kinematic consistency."""
import warnings

import mujoco
import numpy as np
import pytest

FRAMES = (3, 17, 40)


@pytest.fixture(scope="module")
def setup():
    from exojax.human.default_motion import DEFAULT_MASS_KG, default_motion
    from exojax.human.model import build_human
    from exojax.human.track import build_track
    from exojax.human.motion import build_motion
    table = default_motion(n_cycles=1)
    human = build_human(mass=DEFAULT_MASS_KG)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        motion = build_motion(table, (0.05, 0.55), 12.0)
    t = motion.times(0.01, 0.05, 0.55)
    q = motion.evaluate(t)
    return human, motion, t, q, build_track(human, t, *q)


def _data(human, track, k):
    from exojax.human.track import ID_DISABLE
    m = human.model
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:], d.qacc[:] = track.qpos[k], track.qvel[k], track.qacc[k]
    return m, d, ID_DISABLE


def test_joint_torques_match_mj_inverse_with_applied_grf(setup):
    """tau(ours, JAX) == P (qfrc_inverse - J^T wrench) with the wrench applied by mj_applyFT."""
    import jax.numpy as jnp
    from exojax.human.inverse_dynamics import joint_torques
    human, _, _, _, track = setup
    rng = np.random.default_rng(0)
    T = len(track.time)
    F = rng.normal(0, 400, (T, 2, 3))
    cop = track.foot_pos + rng.normal(0, 0.05, (T, 2, 3))
    free = rng.normal(0, 5, (T, 2, 3))
    M = np.cross(cop, F) + free
    ours = np.asarray(joint_torques(track, jnp.asarray(F), jnp.asarray(M)))
    for k in FRAMES:
        m, d, flags = _data(human, track, k)
        saved = m.opt.disableflags
        m.opt.disableflags = saved | flags
        mujoco.mj_inverse(m, d)
        m.opt.disableflags = saved
        ext = np.zeros(m.nv)
        for i, s in enumerate("rl"):
            mujoco.mj_applyFT(m, d, F[k, i], free[k, i], cop[k, i], human.body(f"calcn_{s}"), ext)
        ref = track.P[k] @ (d.qfrc_inverse - ext)
        np.testing.assert_allclose(ours[k], ref, rtol=1e-6, atol=1e-6 * np.abs(ref).max())


def test_projection_preserves_power(setup):
    """Coupled knee DOFs: tau_ind . qd_ind == tau_full . qvel for any full-DOF force."""
    human, _, _, q, track = setup
    rng = np.random.default_rng(1)
    for k in FRAMES:
        qfull = rng.normal(size=human.nv)
        qd_ind = np.concatenate([track.qvel[k, :6], track.qvel[k, human.coord_dof]])
        np.testing.assert_allclose(track.P[k].T @ qd_ind, track.qvel[k], rtol=0, atol=1e-12)
        assert (track.P[k] @ qfull) @ qd_ind == pytest.approx(qfull @ track.qvel[k], rel=1e-10)


def test_moment_arms_match_tendon_jacobians_and_length_changes(setup):
    from exojax.human.kinematics import to_mujoco
    human, _, _, q, track = setup
    m = human.model
    d = mujoco.MjData(m)
    for k in FRAMES:
        d.qpos[:] = track.qpos[k]
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(track.muscle_length[k], d.actuator_length, rtol=1e-12)
        tenJ = np.zeros((m.ntendon, m.nv))
        mujoco.mju_sparse2dense(tenJ, d.ten_J, m.ten_J_rownnz, m.ten_J_rowadr, m.ten_J_colind)
        tendon = m.actuator_trnid[:, 0]
        ref = -track.P[k] @ tenJ[tendon].T
        scale = np.abs(ref).max()
        np.testing.assert_allclose(track.moment_arm[k], ref, rtol=1e-6, atol=1e-9 * scale)
        # knee moment arm = -dL/dq_knee with the coupled DOFs following their polynomials
        j = human.coords.index("knee_angle_l")
        h = 1e-6
        lens = []
        for sgn in (1, -1):
            qq = q[0][k:k + 1].copy()
            qq[0, 6 + j] += sgn * h * human.coord_sign[j]
            d.qpos[:] = to_mujoco(human, qq, 0 * qq, 0 * qq)[0][0]
            mujoco.mj_fwdPosition(m, d)
            lens.append(d.actuator_length.copy())
        fd = -(lens[0] - lens[1]) / (2 * h)
        np.testing.assert_allclose(track.moment_arm[k, 6 + j], fd, rtol=0, atol=1e-7)


def test_muscle_capacity_matches_mujoco_curves(setup):
    human, _, _, _, track = setup
    m = human.model
    for k in FRAMES:
        for a in range(0, m.nu, 7):
            args = (track.muscle_length[k, a], m.actuator_lengthrange[a], m.actuator_acc0[a],
                    m.actuator_gainprm[a, :9])
            gain = mujoco.mju_muscleGain(args[0], track.muscle_velocity[k, a], *args[1:])
            bias = mujoco.mju_muscleBias(args[0], m.actuator_lengthrange[a], m.actuator_acc0[a],
                                         m.actuator_biasprm[a, :9])
            assert track.fmax[k, a] == pytest.approx(-gain, rel=1e-12, abs=1e-9)
            assert track.fpassive[k, a] == pytest.approx(-bias, rel=1e-12, abs=1e-9)


def test_velocities_consistent_on_rotation_manifold(setup):
    """qvel (incl. free-joint angular velocity) == finite difference of qpos; qacc likewise."""
    from exojax.human.kinematics import to_mujoco
    human, motion, t, _, track = setup
    m = human.model
    h = 1e-5
    for k in FRAMES:
        qp, qv, _ = to_mujoco(human, *motion.evaluate([t[k] + h]))
        qm, vm, _ = to_mujoco(human, *motion.evaluate([t[k] - h]))
        fd = np.zeros(m.nv)
        mujoco.mj_differentiatePos(m, fd, 2 * h, qm[0], qp[0])
        np.testing.assert_allclose(track.qvel[k], fd, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(track.qacc[k], (qv[0] - vm[0]) / (2 * h), rtol=1e-4, atol=1e-3)


def test_required_wrench_standing_is_body_weight():
    """Analytic case: a motionless subject needs exactly m g from the ground, at the COM's x, y."""
    from exojax.human.model import build_human
    from exojax.human.track import build_track
    from exojax.human.motion import motion_coordinates
    human = build_human(mass=70.0)
    n = len(motion_coordinates())
    q = np.zeros((2, n))
    q[:, 4] = 1.0
    tr = build_track(human, np.array([0.0, 0.01]), q, 0 * q, 0 * q)
    W = tr.wrench[0]
    np.testing.assert_allclose(W[:3], [0, 0, 70.0 * 9.81], rtol=1e-9, atol=1e-9)
    # moment about the origin = com x (m g)
    np.testing.assert_allclose(W[3:], np.cross(tr.com[0], W[:3]), rtol=1e-9, atol=1e-9)
