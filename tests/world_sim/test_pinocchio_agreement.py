"""MuJoCo and pinocchio read the same MJCF as the same robot: CoM, sole frames and their
Jacobians agree at random configurations.

Conventions bridged here: MuJoCo's free-joint quaternion is w, x, y, z and pinocchio's
x, y, z, w; MuJoCo's free-joint linear velocity is in the world frame, pinocchio's in the
base frame (angular velocity is in the base frame for both). With R the base rotation,
qvel_mujoco = T v_pinocchio where T = diag(R, I, permutation of the joints by name), so a
MuJoCo Jacobian J maps to pinocchio's as J T.
"""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from messages import nao
from messages.robot import FOOT_NAMES, MODEL_JOINT_NAMES

TOL = 1e-9
N_SAMPLES = 25
FRAMES = [nao.sole_site_name(foot) for foot in FOOT_NAMES] + [nao.IMU_SITE]


@pytest.fixture(scope="module")
def models():
    mj = mujoco.MjModel.from_xml_path(str(nao.MODEL_PATH))
    pm = pin.buildModelFromMJCF(str(nao.MODEL_PATH))
    return mj, pm


def random_configurations(mj: mujoco.MjModel, pm: pin.Model, rng: np.random.Generator):
    for _ in range(N_SAMPLES):
        position = rng.uniform(-3.0, 3.0, 3)
        quat_wxyz = rng.normal(size=4)
        quat_wxyz /= np.linalg.norm(quat_wxyz)
        angles = {name: rng.uniform(*mj.joint(name).range) for name in MODEL_JOINT_NAMES}

        qpos = np.zeros(mj.nq)
        qpos[0:3], qpos[3:7] = position, quat_wxyz
        q = np.zeros(pm.nq)
        q[0:3], q[3:6], q[6] = position, quat_wxyz[1:], quat_wxyz[0]
        for name, angle in angles.items():
            qpos[mj.joint(name).qposadr[0]] = angle
            q[pm.idx_qs[pm.getJointId(name)]] = angle
        yield qpos, q


def velocity_map(mj: mujoco.MjModel, pm: pin.Model, qpos: np.ndarray) -> np.ndarray:
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, qpos[3:7])
    t = np.zeros((mj.nv, pm.nv))
    t[0:3, 0:3] = rotation.reshape(3, 3)
    t[3:6, 3:6] = np.eye(3)
    for name in MODEL_JOINT_NAMES:
        t[mj.joint(name).dofadr[0], pm.idx_vs[pm.getJointId(name)]] = 1.0
    return t


def test_model_sizes_and_masses_agree(models):
    mj, pm = models
    assert (pm.nq, pm.nv) == (mj.nq, mj.nv)
    assert pm.names[1] == "root" and pm.joints[1].shortname() == "JointModelFreeFlyer"
    assert sum(inertia.mass for inertia in pm.inertias) == pytest.approx(mj.body_subtreemass[1], abs=1e-12)
    for name in MODEL_JOINT_NAMES:
        j = pm.getJointId(name)
        lo, hi = mj.joint(name).range
        assert pm.lowerPositionLimit[pm.idx_qs[j]] == pytest.approx(lo, abs=1e-12)
        assert pm.upperPositionLimit[pm.idx_qs[j]] == pytest.approx(hi, abs=1e-12)


def test_com_frames_and_jacobians_agree(models):
    mj, pm = models
    md, pd = mujoco.MjData(mj), pm.createData()
    torso = mj.body(nao.TORSO_BODY).id
    for qpos, q in random_configurations(mj, pm, np.random.default_rng(20240611)):
        md.qpos[:] = qpos
        mujoco.mj_kinematics(mj, md)
        mujoco.mj_comPos(mj, md)
        pin.forwardKinematics(pm, pd, q)
        pin.updateFramePlacements(pm, pd)
        pin.computeJointJacobians(pm, pd, q)
        com = pin.centerOfMass(pm, pd, q)
        t = velocity_map(mj, pm, qpos)

        np.testing.assert_allclose(md.subtree_com[torso], com, atol=TOL, rtol=0)
        jac_com = np.zeros((3, mj.nv))
        mujoco.mj_jacSubtreeCom(mj, md, jac_com, torso)
        np.testing.assert_allclose(jac_com @ t, pin.jacobianCenterOfMass(pm, pd, q), atol=TOL, rtol=0)

        for name in FRAMES:
            site = mj.site(name).id
            frame = pm.getFrameId(name)
            placement = pd.oMf[frame]
            np.testing.assert_allclose(md.site_xpos[site], placement.translation, atol=TOL, rtol=0)
            np.testing.assert_allclose(md.site_xmat[site].reshape(3, 3), placement.rotation, atol=TOL, rtol=0)

            jacp, jacr = np.zeros((3, mj.nv)), np.zeros((3, mj.nv))
            mujoco.mj_jacSite(mj, md, jacp, jacr, site)
            expected = pin.getFrameJacobian(pm, pd, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            np.testing.assert_allclose(jacp @ t, expected[:3], atol=TOL, rtol=0)
            np.testing.assert_allclose(jacr @ t, expected[3:], atol=TOL, rtol=0)
