"""Knee joint reaction force: analytic standing case and muscle pull directions vs MuJoCo C."""
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest


@pytest.fixture(scope="module")
def standing():
    from exojax.human.model import build_human
    from exojax.human.track import build_track
    from exojax.human.motion import motion_coordinates
    human = build_human(mass=70.0)
    q = np.zeros((2, len(motion_coordinates())))
    q[:, 4] = 1.0
    q[1, 6 + human.coords.index("knee_angle_l")] = -0.6      # second frame: knee flexed 34 deg
    return human, build_track(human, np.array([0.0, 0.01]), q, 0 * q, 0 * q)


@pytest.mark.parametrize("side", ["r", "l"])
def test_static_shank_load_is_compression(standing, side):
    from exojax.muscles.joint_reaction import SIDE_INDEX, axial, knee_force
    human, tr = standing
    k = SIDE_INDEX[side]
    shank = tuple(f"{b}_{side}" for b in ("tibia", "talus", "calcn", "toes"))
    m_shank = sum(human.model.body_mass[human.body(b)] for b in shank)
    np.testing.assert_allclose(tr.shank_inertial[0, k], [0, 0, m_shank * 9.81], rtol=1e-9, atol=1e-9)
    W = 0.5 * 70.0 * 9.81
    grf = jnp.array([[0.0, 0.0, W]])
    F = knee_force(jnp.asarray(tr.shank_inertial[:1, k]), jnp.asarray(tr.shank_muscle_dir[:1, k]),
                   jnp.zeros((1, human.model.nu)), grf)
    jrf = axial(F, jnp.asarray(tr.xmat[:1, human.body(f"tibia_{side}")]))
    tilt = tr.xmat[0, human.body(f"tibia_{side}")][2, 1]        # tibia long axis vs vertical
    assert float(jrf[0]) == pytest.approx(-(W - m_shank * 9.81) * tilt, rel=1e-9)


def test_muscle_pull_matches_tendon_jacobian(standing):
    """The pull on the shank along each knee slide axis equals MuJoCo's moment arm on that DOF."""
    human, tr = standing
    m = human.model
    d = mujoco.MjData(m)
    for k in range(2):
        d.qpos[:] = tr.qpos[k]
        mujoco.mj_forward(m, d)
        tenJ = np.zeros((m.ntendon, m.nv))
        mujoco.mju_sparse2dense(tenJ, d.ten_J, m.ten_J_rownnz, m.ten_J_rowadr, m.ten_J_colind)
        J = tenJ[m.actuator_trnid[:, 0]]
        for name in ("knee_angle_translation1_l", "knee_angle_translation2_l"):
            j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            axis = d.xaxis[j]
            pull = tr.shank_muscle_dir[k, 1] @ axis
            np.testing.assert_allclose(pull, -J[:, m.jnt_dofadr[j]], atol=1e-7)
        crossing = np.abs(tr.shank_muscle_dir[k, 1]).sum(1) > 1e-9
        names = {human.muscles[i] for i in np.nonzero(crossing)[0]}
        assert {"vaslat_l", "bfsh_l", "gasmed_l", "recfem_l", "semiten_l"} <= names
        assert not names & {"soleus_l", "tibant_l", "glmax1_l", "iliacus_l", "vaslat_r"}   # one side of the knee only
