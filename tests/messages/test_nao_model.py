"""Our NAO MJCF: generated faithfully, published figures in, and it can stand."""

import math

import mujoco
import numpy as np
import pytest

from messages import nao
from messages.nao import build_mjcf
from messages.robot import COUPLED_JOINT, COUPLED_TO, FOOT_NAMES, FSR_NAMES, JOINT_NAMES, MODEL_JOINT_NAMES

# Published NAO H25 link masses (kg), hands included in the wrist links.
PUBLISHED_MASSES = {
    "torso": 1.04956, "Neck": 0.07842, "Head": 0.65973,
    "Pelvis": 0.06981, "Hip": 0.14053, "Thigh": 0.38968, "Tibia": 0.30142, "Ankle": 0.13416, "Foot": 0.17184,
    "Shoulder": 0.09304, "Biceps": 0.15777, "Elbow": 0.06483, "ForeArm": 0.07761, "Hand": 0.18533,
}
PUBLISHED_TOTAL = sum(m if k in ("torso", "Neck", "Head") else 2 * m for k, m in PUBLISHED_MASSES.items())

# Published ranges (rad), written out again here so a typo in the generator's table shows.
LEFT_AND_CENTRE_RANGES = {
    "HeadYaw": (-2.0857, 2.0857), "HeadPitch": (-0.6720, 0.5149),
    "LShoulderPitch": (-2.0857, 2.0857), "LShoulderRoll": (-0.3142, 1.3265),
    "LElbowYaw": (-2.0857, 2.0857), "LElbowRoll": (-1.5446, -0.0349), "LWristYaw": (-1.8238, 1.8238),
    "LHipYawPitch": (-1.145303, 0.740810), "LHipRoll": (-0.379472, 0.790477),
    "LHipPitch": (-1.535889, 0.484090), "LKneePitch": (-0.092346, 2.112528),
    "LAnklePitch": (-1.189516, 0.922747), "LAnkleRoll": (-0.397880, 0.769001),
    "RKneePitch": (-0.103083, 2.120198), "RAnklePitch": (-1.186448, 0.932056), "RAnkleRoll": (-0.768992, 0.397935),
}


def published_range(joint: str) -> tuple[float, float]:
    if joint in LEFT_AND_CENTRE_RANGES:
        return LEFT_AND_CENTRE_RANGES[joint]
    left = "L" + joint[1:]
    lo, hi = LEFT_AND_CENTRE_RANGES[left]
    if joint.endswith("Roll"):  # right-side roll limits mirror the left ones
        return (-hi, -lo)
    return (lo, hi)


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(nao.MODEL_PATH))


def on_floor() -> mujoco.MjModel:
    spec = mujoco.MjSpec()
    robot = mujoco.MjSpec.from_file(str(nao.MODEL_PATH))
    for option in ("timestep", "integrator", "cone", "impratio"):
        setattr(spec.option, option, getattr(robot.option, option))
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.1],
                            contype=nao.COLLIDE_ENVIRONMENT, conaffinity=nao.COLLIDE_BODY | nao.COLLIDE_FOOT)
    spec.attach(robot, prefix="nao/", frame=spec.worldbody.add_frame())
    return spec.compile()


def test_committed_xml_is_the_generator_output():
    assert nao.MODEL_PATH.read_text(encoding="utf-8") == build_mjcf.build_xml()


def test_model_path_is_inside_the_package():
    assert nao.MODEL_PATH.is_absolute() and nao.MODEL_PATH.parent.name == "nao" and nao.MODEL_PATH.exists()


def test_total_mass_is_the_published_sum(model):
    total = model.body_subtreemass[model.body(nao.TORSO_BODY).id]
    assert total == pytest.approx(PUBLISHED_TOTAL, rel=0.02)
    assert total == pytest.approx(5.36, rel=0.02)


def test_every_link_has_its_published_mass_and_a_valid_inertia(model):
    for body in range(1, model.nbody):
        name = model.body(body).name
        key = name if name in ("torso", "Neck", "Head") else name[1:]
        assert model.body_mass[body] == pytest.approx(PUBLISHED_MASSES[key], abs=1e-9), name
        a, b, c = model.body_inertia[body]
        assert min(a, b, c) > 0 and a + b >= c and b + c >= a and a + c >= b, name


def test_joints_have_the_published_names_and_ranges(model):
    hinges = [model.joint(j).name for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    assert sorted(hinges) == sorted(MODEL_JOINT_NAMES)
    for name in MODEL_JOINT_NAMES:
        joint = model.joint(name)
        assert model.jnt_limited[joint.id]
        assert tuple(joint.range) == pytest.approx(published_range(name), abs=1e-12), name
        assert joint.armature[0] == pytest.approx(0.005)


def test_hip_yaw_pitch_axes_are_published(model):
    half = math.sqrt(0.5)
    assert model.joint("LHipYawPitch").id >= 0
    np.testing.assert_allclose(model.jnt_axis[model.joint("LHipYawPitch").id], [0, half, -half], atol=1e-15)
    np.testing.assert_allclose(model.jnt_axis[model.joint("RHipYawPitch").id], [0, half, half], atol=1e-15)


def test_hip_yaw_pitch_joints_are_one_motor(model):
    assert model.neq == 1
    assert model.eq_type[0] == mujoco.mjtEq.mjEQ_JOINT
    tied = {model.joint(int(model.eq_obj1id[0])).name, model.joint(int(model.eq_obj2id[0])).name}
    assert tied == {COUPLED_JOINT, COUPLED_TO}
    np.testing.assert_allclose(model.eq_data[0, :5], [0, 1, 0, 0, 0])


def test_23_joints_are_actuated_by_a_position_and_a_velocity_servo(model):
    assert model.nu == 2 * len(JOINT_NAMES) == 46
    actuated = {model.joint(int(model.actuator_trnid[a, 0])).name for a in range(model.nu)}
    assert actuated == set(JOINT_NAMES) and COUPLED_JOINT not in actuated
    for i, name in enumerate(JOINT_NAMES):
        pos, vel = model.actuator(nao.position_actuator_name(name)), model.actuator(nao.velocity_actuator_name(name))
        assert (pos.id, vel.id) == (i, len(JOINT_NAMES) + i)
        assert pos.gainprm[0] == pytest.approx(150) and vel.gainprm[0] == pytest.approx(2.5)
        assert tuple(pos.ctrlrange) == pytest.approx(published_range(name))
        joint = model.joint(name)
        assert model.jnt_actfrclimited[joint.id]
        low, limit = model.jnt_actfrcrange[joint.id]
        assert low == -limit and 0.3 < limit < 3.4
    assert model.jnt_actfrcrange[model.joint("LKneePitch").id, 1] == pytest.approx(3.02)
    assert model.jnt_actfrcrange[model.joint("LHipRoll").id, 1] == pytest.approx(3.35)


def test_options_follow_the_simulation_notes(model):
    assert model.opt.timestep == 0.002
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and model.opt.impratio > 1


def test_sites_sit_at_the_published_positions(model):
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)  # zero pose, torso at the origin
    np.testing.assert_allclose(data.site(nao.IMU_SITE).xpos, [-0.008, 0.00606, 0.027])
    for foot, y in zip(FOOT_NAMES, (0.05, -0.05)):
        np.testing.assert_allclose(data.site(nao.sole_site_name(foot)).xpos, [0, y, -0.085 - 0.2029 - 0.04519], atol=1e-12)
    for name in FSR_NAMES:
        foot = name.split("_")[0]
        sole = data.site(nao.sole_site_name(foot)).xpos
        offset = data.site(nao.fsr_site_name(name)).xpos - sole
        assert offset[2] == pytest.approx(0, abs=1e-12)
        assert tuple(offset[:2]) in [pytest.approx(p, abs=1e-12) for p in nao.FSR_POSITIONS[foot]]


def test_sole_box_has_the_published_extent(model):
    for foot in FOOT_NAMES:
        geom = model.geom(nao.sole_geom_name(foot))
        half = geom.size
        assert 2 * half[0] == pytest.approx(0.150) and 2 * half[1] == pytest.approx(0.08879)
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        centre = data.geom(geom.id).xpos - data.site(nao.sole_site_name(foot)).xpos
        x_min, x_max, y_min, y_max = nao.sole_rectangle(foot)
        assert centre[0] - half[0] == pytest.approx(x_min) and centre[0] + half[0] == pytest.approx(x_max)
        assert centre[1] - half[1] == pytest.approx(y_min) and centre[1] + half[1] == pytest.approx(y_max)
        assert centre[2] - half[2] == pytest.approx(0, abs=1e-12)


def test_only_sole_and_contact_worthy_geoms_collide(model):
    for g in range(model.ngeom):
        contype, conaffinity = model.geom_contype[g], model.geom_conaffinity[g]
        if model.geom(g).name in [nao.sole_geom_name(f) for f in FOOT_NAMES]:
            assert (contype, conaffinity) == (nao.COLLIDE_FOOT, nao.COLLIDE_FOOT | nao.COLLIDE_ENVIRONMENT)
        else:
            assert (contype, conaffinity) in [(0, 0), (nao.COLLIDE_BODY, nao.COLLIDE_ENVIRONMENT)]
    body_collides = {model.body(model.geom_bodyid[g]).name for g in range(model.ngeom) if model.geom_contype[g]}
    assert {"torso", "Head", "LTibia", "RTibia", "LHand", "RHand", "LFoot", "RFoot"} <= body_collides


def test_sensors_are_declared(model):
    for name in (nao.IMU_ACCELEROMETER, nao.IMU_GYRO, nao.IMU_ORIENTATION):
        assert model.sensor(name).id >= 0
    for foot in FOOT_NAMES:
        assert model.sensor(nao.foot_contact_sensor_name(foot)).dim[0] == 10  # found, force, torque, pos


def test_stand_keyframe_puts_flat_soles_on_the_floor(model):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(nao.STAND_KEYFRAME).id)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.qpos[3:7], [1, 0, 0, 0])
    for foot in FOOT_NAMES:
        site = data.site(nao.sole_site_name(foot))
        assert site.xpos[2] == pytest.approx(0, abs=1e-7)
        np.testing.assert_allclose(site.xmat.reshape(3, 3), np.eye(3), atol=1e-12)
    for i, name in enumerate(JOINT_NAMES):
        assert data.ctrl[i] == pytest.approx(data.joint(name).qpos[0])
    assert data.joint("LShoulderPitch").qpos[0] > 1.3  # arms down


def test_robot_stands_still_for_five_seconds():
    model = on_floor()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("nao/" + nao.STAND_KEYFRAME).id)
    mujoco.mj_forward(model, data)
    torso = model.body("nao/" + nao.TORSO_BODY).id
    start = data.xpos[torso].copy()
    lowest = start[2]
    for _ in range(int(5.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        lowest = min(lowest, data.xpos[torso][2])
    assert abs(data.xpos[torso][2] - start[2]) < 0.01 and start[2] - lowest < 0.01
    assert data.xmat[torso].reshape(3, 3)[2, 2] > math.cos(math.radians(2))  # upright
    assert np.linalg.norm(data.xpos[torso][:2] - start[:2]) < 0.005

    weight = model.body_subtreemass[torso] * -model.opt.gravity[2]
    total = 0.0
    for foot in FOOT_NAMES:
        reading = data.sensor("nao/" + nao.foot_contact_sensor_name(foot)).data
        assert reading[0] > 0
        total += reading[3]  # world z of the force on the sole
        site = data.site("nao/" + nao.sole_site_name(foot))
        cop = site.xmat.reshape(3, 3).T @ (reading[7:10] - site.xpos)
        x_min, x_max, y_min, y_max = nao.sole_rectangle(foot)
        assert x_min < cop[0] < x_max and y_min < cop[1] < y_max, (foot, cop)
    assert total == pytest.approx(weight, rel=0.05)


def test_feet_touching_each_other_make_a_contact(model):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(nao.STAND_KEYFRAME).id)
    mujoco.mj_forward(model, data)
    assert data.ncon == 0  # no self-contact in the stand pose
    data.joint("LHipRoll").qpos = -0.3  # swing both legs inwards until the soles cross
    data.joint("RHipRoll").qpos = 0.3
    mujoco.mj_forward(model, data)
    soles = {model.geom(nao.sole_geom_name(f)).id for f in FOOT_NAMES}
    pairs = {frozenset((int(c.geom1), int(c.geom2))) for c in data.contact[: data.ncon]}
    assert frozenset(soles) in pairs
    assert all(pair == frozenset(soles) for pair in pairs)  # the crossed legs themselves do not collide


def test_the_stand_pose_in_wire_order_names_each_joint_it_bends():
    pose = nao.stand_pose()
    assert len(pose) == len(JOINT_NAMES) == 23
    by_name = dict(zip(JOINT_NAMES, pose))
    assert by_name["LKneePitch"] == by_name["RKneePitch"] == 1.10
    assert by_name["LHipPitch"] + by_name["LKneePitch"] + by_name["LAnklePitch"] == pytest.approx(0.0)
    assert by_name["RShoulderRoll"] == -0.15 and by_name["HeadYaw"] == 0.0 and by_name["LHipRoll"] == 0.0
    assert sum(1 for angle in pose if angle != 0.0) == 12


def test_the_footprint_radius_holds_the_whole_robot_standing():
    """Every geom of the MJCF in the stand keyframe, projected on the floor, lies within
    FOOTPRINT_RADIUS of the torso's vertical, and the radius is not much larger than the
    farthest one (computed here from the geoms' own shapes)."""
    model = mujoco.MjModel.from_xml_path(str(nao.MODEL_PATH))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(nao.STAND_KEYFRAME).id)
    mujoco.mj_forward(model, data)
    centre = data.xpos[model.body(nao.TORSO_BODY).id][:2]
    farthest = 0.0
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == 0:  # the world's (none in the robot's file, but to be sure)
            continue
        position, axes, size = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3), model.geom_size[g]
        kind = mujoco.mjtGeom(int(model.geom_type[g]))
        if kind in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
            ends = [position + side * size[1] * axes[:, 2] for side in (-1.0, 1.0)]
            reach = max(np.linalg.norm(end[:2] - centre) for end in ends) + size[0]
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            reach = np.linalg.norm(position[:2] - centre) + size[0]
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * size[:3]
            reach = np.max(np.linalg.norm((position + corners @ axes.T)[:, :2] - centre, axis=1))
        else:
            raise AssertionError(f"geom {g}: a shape this test does not measure ({kind})")
        farthest = max(farthest, float(reach))
    assert farthest <= nao.FOOTPRINT_RADIUS < farthest + 0.01, farthest
