"""The walking controller's own pieces (robot_agent.walking, robot_agent.compliance) on
synthetic readings and one MuJoCo check of the servo loads; the walk itself is tested in
MuJoCo by tests/deploy/test_mujoco_walk*.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

from messages.robot import JOINT_NAMES
from robot_agent.compliance import ComplianceCompensation, servo_stiffness
from robot_agent.estimator import ProprioceptiveReading
from robot_agent.kinematics import Configuration, FlatPose
from robot_agent.params import ControllerParams, DcmCorrection, WalkingSettings
from robot_agent.robot_model import load_robot_model
from robot_agent.velocity import VelocityCommand
from robot_agent.walking import WalkingController

STAND_FORCES = np.full(8, 5.36 * 9.81 / 8)


@pytest.fixture(scope="module")
def robot():
    return load_robot_model()


def reading(joints, forces=STAND_FORCES):
    return ProprioceptiveReading(np.array(joints, dtype=float), np.zeros(2), forces, np.array([0.0, 0.0, 9.81]), np.zeros(3))


def test_the_gait_frame_starts_midway_between_the_footsteps(robot):
    controller = WalkingController(robot=robot)
    first = controller.reset(reading(robot.stand))
    np.testing.assert_allclose(first.position, robot.stand, atol=1e-12)
    timeline = controller.gait.timeline
    left, right = (timeline.support, timeline.previous) if timeline.support.side == "left" else (timeline.previous, timeline.support)
    offset = controller.settings.sole_offset
    assert left.x == pytest.approx(0.0, abs=1e-9) and right.x == pytest.approx(0.0, abs=1e-9)
    assert 0.5 * (left.y + right.y) == pytest.approx(0.0, abs=1e-12)
    assert left.y - right.y == pytest.approx(0.1, abs=1e-6)  # the stand pose's hip width
    # The footsteps are the soles' centres, `sole_offset` ahead of the sole frames.
    np.testing.assert_allclose(controller.kinematics.sole_pose("left").translation[:2], [-offset, 0.05], atol=1e-6)


def test_standing_commands_stay_near_the_stand_pose(robot):
    controller = WalkingController(robot=robot)
    controller.reset(reading(robot.stand))
    stop = VelocityCommand(0.0, 0.0, 0.0, False)
    for _ in range(60):
        out = controller.step(reading(robot.stand), stop)
    # The CoM went to the MPC's: height h, over the middle of the footsteps (2.5 cm ahead of
    # the ankles, 1.4 cm ahead of where the stand pose has it), hips straightening for it.
    np.testing.assert_allclose(controller.kinematics.com(), [0.0, 0.0, controller.params.mpc.com_height], atol=2e-3)
    legs = [JOINT_NAMES.index(n) for n in JOINT_NAMES if "Hip" in n or "Knee" in n or "Ankle" in n]
    assert np.abs(out.joints.position[legs] - robot.stand[legs]).max() < 0.25
    assert out.gait.touchdown is None and controller.gait.timeline.state == "standing"
    assert np.all(out.dcm_shift == 0.0)


def test_the_dcm_correction_ignores_errors_inside_its_deadband(robot):
    settings = WalkingSettings(correction=DcmCorrection(gain=0.5, deadband=(0.06, 0.035), bias_time_constant=1e6))
    controller = WalkingController(ControllerParams(walking=settings), robot=robot)
    controller.reset(reading(robot.stand))
    controller._bias = np.zeros(2)
    controller.ticks = 1
    predicted = controller._prediction.divergent_component(controller.params.mpc.eta)
    inside = predicted + np.array([0.05, 0.0])
    state, error, shift = controller._corrected_state(inside, np.zeros(2))
    np.testing.assert_allclose(error, [0.05, 0.0], atol=1e-6)
    assert np.all(shift == 0.0)
    beyond = predicted + np.array([0.0, 0.07])  # twice the lateral semi-axis
    state, error, shift = controller._corrected_state(beyond, np.zeros(2))
    np.testing.assert_allclose(shift, [0.0, 0.5 * 0.035], atol=1e-6)  # gain × what lies beyond
    eta = controller.params.mpc.eta
    assert state.divergent_component(eta)[1] - predicted[1] == pytest.approx(shift[1])
    np.testing.assert_allclose(state.zmp, controller._prediction.zmp)  # the ZMP stays the plan's


def test_the_bias_filter_absorbs_a_persistent_offset(robot):
    settings = WalkingSettings(correction=DcmCorrection(gain=0.5, deadband=(0.01, 0.01), bias_time_constant=0.5))
    controller = WalkingController(ControllerParams(walking=settings), robot=robot)
    controller.reset(reading(robot.stand))
    controller.ticks = 1
    controller._bias = np.zeros(2)
    predicted = controller._prediction.divergent_component(controller.params.mpc.eta)
    shifts = [controller._corrected_state(predicted + np.array([0.04, 0.0]), np.zeros(2))[2][0] for _ in range(300)]
    assert shifts[0] > 0.0 and shifts[-1] == 0.0  # 3 s = 6 time constants later it is the bias


def test_a_stop_asked_mid_swing_waits_for_the_touchdown(robot):
    controller = WalkingController(robot=robot)
    controller.reset(reading(robot.stand))
    walk, stop = VelocityCommand(0.1, 0.0, 0.0, False), VelocityCommand(0.0, 0.0, 0.0, False)
    while True:
        out = controller.step(reading(controller.kinematics.joints), walk)
        if out.gait.window.single_support and out.gait.window.swing_progress >= 0.5 and out.gait.touchdown is None:
            break
    target = out.gait.solution.footsteps[0].copy()
    landed = None
    while landed is None:
        out = controller.step(reading(controller.kinematics.joints), stop)
        landed = out.gait.touchdown
    # The footstep in flight landed where it was going, not beside the other foot.
    assert landed.x == pytest.approx(target[0], abs=0.01)
    controller.step(reading(controller.kinematics.joints), stop)  # the stop applies from here
    assert controller.gait.timeline.state == "stopping"


def test_servo_stiffness_is_read_from_the_model(robot):
    kp = servo_stiffness()
    assert kp.shape == (len(JOINT_NAMES),) and np.all(kp == 150.0)


def test_static_loads_hold_the_robot_against_gravity(robot):
    """All weight on one sole, ZMP under the CoM: the torques are the fixed-base gravity
    torques of the chain from that sole, which do no work for any motion keeping the sole
    still (checked by a finite difference of potential energy along the stance knee)."""
    compliance = ComplianceCompensation(robot)
    configuration = Configuration.standing(robot, robot.stand, "left", FlatPose(0.0, 0.0, 0.0), jacobians=True)
    com = configuration.com()
    with pytest.raises(ValueError, match="Jacobians"):
        compliance.torques(Configuration(robot, configuration.q, jacobians=False), com[:2], np.zeros(2), 1.0)
    torques = compliance.torques(configuration, com[:2], np.zeros(2), left_share=1.0)
    knee = JOINT_NAMES.index("LKneePitch")
    # Rotate the stance knee by ε with the sole held: the CoM rises by dh; τ·ε = m g dh.
    eps = 1e-5
    joints = robot.stand.copy()
    joints[knee] += eps
    moved = Configuration.standing(robot, joints, "left", FlatPose(0.0, 0.0, 0.0))
    work = compliance.mass * 9.81 * (moved.com()[2] - com[2])
    assert torques[knee] * eps == pytest.approx(work, rel=1e-3)
    assert abs(torques[knee]) > 1.0  # the stance knee carries the robot
    assert abs(torques[JOINT_NAMES.index("RKneePitch")]) < 0.2  # the other leg hangs
    offsets = compliance.offsets(configuration, com[:2], np.zeros(2), 1.0)
    assert offsets[knee] == pytest.approx(torques[knee] / 150.0)
    assert math.isfinite(float(np.sum(offsets)))
