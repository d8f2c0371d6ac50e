"""Kinematic control: the robot model's index maps and coupling, every task's Jacobian and
feed-forward against finite differences, and the controller tracking CoM and swing-foot
references from the stand pose within joint position and speed limits."""

import math

import numpy as np
import pinocchio as pin
import pytest

from messages.robot import COUPLED_JOINT, COUPLED_TO, JOINT_NAMES, N_JOINTS
from robot_agent.kinematics import (
    ARM_AND_HEAD_JOINTS, ComTask, Configuration, FlatPose, FootTask, KinematicController, KinematicTargets,
    PostureTask, TorsoTask,
)
from robot_agent.kinematics.frames import roll_pitch_of, rotation_from_euler, yaw_of
from robot_agent.kinematics.solver import solve_box_least_squares
from robot_agent.params import KinematicSettings
from robot_agent.robot_model import BASE_DOF, REDUCED_DOF, load_robot_model

DT = 0.01
RIGHT_POSE = FlatPose(0.0, -0.05, 0.0)


@pytest.fixture(scope="module")
def robot():
    return load_robot_model()


def random_configuration(robot, rng, spread=0.3):
    joints = np.clip(robot.stand + rng.uniform(-spread, spread, N_JOINTS), robot.lower, robot.upper)
    base = pin.SE3(rotation_from_euler(*rng.uniform(-0.3, 0.3, 2), rng.uniform(-math.pi, math.pi)), rng.uniform(-1, 1, 3))
    return robot.configuration(joints, base)


def smoothstep(t, duration):
    """Cubic 0 -> 1 over `duration` starting and ending at rest: (value, rate)."""
    s = min(max(t / duration, 0.0), 1.0)
    return 3 * s * s - 2 * s**3, (6 * s - 6 * s * s) / duration


# --- the robot model -------------------------------------------------------------------


def test_wire_order_maps_onto_pinocchio(robot):
    model = robot.model
    assert len(robot.q_index) == N_JOINTS and REDUCED_DOF == BASE_DOF + N_JOINTS
    for i, name in enumerate(JOINT_NAMES):
        j = model.getJointId(name)
        assert robot.q_index[i] == model.idx_qs[j] and robot.v_index[i] == model.idx_vs[j]
        assert robot.lower[i] == pytest.approx(model.lowerPositionLimit[model.idx_qs[j]])
    assert robot.speed[JOINT_NAMES.index("LKneePitch")] == pytest.approx(6.4)
    assert robot.speed[JOINT_NAMES.index("LHipRoll")] == pytest.approx(4.16)
    assert np.all(robot.lower < robot.stand) and np.all(robot.stand < robot.upper)


def test_coupled_hip_yaw_pitch_follows_its_twin(robot):
    rng = np.random.default_rng(3)
    joints = robot.stand.copy()
    joints[JOINT_NAMES.index(COUPLED_TO)] = 0.3
    q = robot.configuration(joints)
    assert q[robot.coupled_q_index] == 0.3
    u = rng.normal(size=REDUCED_DOF)
    v = robot.expand(u)
    np.testing.assert_array_equal(v, robot.selection @ u)
    assert v[robot.coupled_v_index] == v[robot.v_index[JOINT_NAMES.index(COUPLED_TO)]]
    jacobian = rng.normal(size=(4, robot.nv))
    np.testing.assert_allclose(robot.reduce(jacobian), jacobian @ robot.selection)
    assert COUPLED_JOINT not in JOINT_NAMES


# --- tasks: Jacobian and feed-forward by finite differences ------------------------------


def tasks_at(robot, configuration, rng):
    # Orientation references within a radian of the frame: log3 loses precision near a half
    # turn, which says nothing about the Jacobians.
    left = configuration.sole_pose("left").rotation @ pin.exp3(rng.uniform(-0.6, 0.6, 3))
    return [
        ComTask(rng.normal(size=3), rng.normal(size=3), 2.0),
        FootTask(robot.sole_frame("left"), rng.normal(size=3), left, rng.normal(size=3), rng.normal(size=3)),
        FootTask.flat(robot.sole_frame("right"), rng.normal(size=3), 0.4, rng.normal(size=3), 0.7),
        TorsoTask(rng.uniform(-3, 3), rng.normal(), np.array([1.0, 1.0, 0.1])),
        PostureTask.from_pose(ARM_AND_HEAD_JOINTS, robot.stand, 0.1),
    ]


def test_task_jacobians_match_finite_differences(robot):
    rng = np.random.default_rng(11)
    eps = 1e-5
    for _ in range(4):
        configuration = Configuration(robot, random_configuration(robot, rng))
        probe = Configuration(robot, configuration.q, jacobians=False)
        for task in tasks_at(robot, configuration, rng):
            jacobian = task.jacobian(configuration)
            numeric = np.empty_like(jacobian)
            for k in range(REDUCED_DOF):
                step = np.zeros(REDUCED_DOF)
                step[k] = eps
                plus = task.error(probe.update(configuration.integrate(step, 1.0), jacobians=False))
                minus = task.error(probe.update(configuration.integrate(-step, 1.0), jacobians=False))
                numeric[:, k] = (plus - minus) / (2 * eps)
            np.testing.assert_allclose(jacobian, numeric, atol=1e-6, err_msg=type(task).__name__)


def test_terms_are_error_jacobian_and_feedforward_at_once(robot):
    """The solver reads `terms`; the finite-difference tests above check each on its own."""
    rng = np.random.default_rng(13)
    configuration = Configuration(robot, random_configuration(robot, rng))
    for task in tasks_at(robot, configuration, rng):
        error, jacobian, feedforward = task.terms(configuration)
        name = type(task).__name__
        np.testing.assert_allclose(error, task.error(configuration), atol=1e-12, err_msg=name)
        np.testing.assert_allclose(jacobian, task.jacobian(configuration), atol=1e-12, err_msg=name)
        np.testing.assert_allclose(feedforward, task.feedforward(configuration), atol=1e-12, err_msg=name)
        assert error.shape == feedforward.shape == task.row_weights().shape == (jacobian.shape[0],), name


def advanced(task, dt):
    """The same task with its reference moved on by dt at its own rates."""
    if isinstance(task, ComTask):
        return ComTask(task.position + task.velocity * dt, task.velocity)
    if isinstance(task, FootTask):
        turn = pin.exp3(task.angular_velocity * dt)
        return FootTask(task.frame, task.position + task.linear_velocity * dt, turn @ task.rotation)
    if isinstance(task, TorsoTask):
        return TorsoTask(task.yaw + task.yaw_rate * dt)
    return task


def test_feedforward_is_the_reference_rate_in_error_coordinates(robot):
    rng = np.random.default_rng(12)
    eps = 1e-6
    configuration = Configuration(robot, random_configuration(robot, rng))
    for task in tasks_at(robot, configuration, rng):
        numeric = -(advanced(task, eps).error(configuration) - advanced(task, -eps).error(configuration)) / (2 * eps)
        np.testing.assert_allclose(task.feedforward(configuration), numeric, atol=1e-6, err_msg=type(task).__name__)


def test_box_least_squares_respects_bounds_and_optimality():
    rng = np.random.default_rng(5)
    for _ in range(20):
        jacobian, rate = rng.normal(size=(12, 8)), rng.normal(size=12) * 3
        weights = rng.uniform(0.1, 10, 12)
        lower, upper = -rng.uniform(0.0, 0.5, 8), rng.uniform(0.0, 0.5, 8)
        u = solve_box_least_squares(jacobian, rate, weights, 1e-3, lower, upper)
        assert np.all(u >= lower) and np.all(u <= upper)
        gradient = jacobian.T @ (weights * (jacobian @ u - rate)) + 1e-3 * u
        inside = (u > lower + 1e-12) & (u < upper - 1e-12)
        np.testing.assert_allclose(gradient[inside], 0.0, atol=1e-9)
        assert np.all(gradient[u >= upper - 1e-12] <= 1e-9) and np.all(gradient[u <= lower + 1e-12] >= -1e-9)


# --- the controller --------------------------------------------------------------------


class Run:
    """Drive a controller from the stand pose on the right foot and record what it did."""

    def __init__(self, robot, settings=None):
        self.robot = robot
        self.controller = KinematicController(robot, settings)
        first = self.controller.reset(robot.stand, "right", RIGHT_POSE)
        self.commands = [first]
        self.com0 = self.controller.com()
        self.left0 = self.controller.sole_pose("left")
        self.right0 = self.controller.sole_pose("right")
        self.max_support_motion = 0.0
        self.max_tilt = 0.0

    def step(self, targets):
        command = self.controller.step(targets)
        self.commands.append(command)
        support = self.controller.sole_pose(targets.support)
        start = self.right0 if targets.support == "right" else self.left0
        self.max_support_motion = max(self.max_support_motion, np.linalg.norm(support.translation - start.translation),
                                      np.linalg.norm(pin.log3(support.rotation @ start.rotation.T)))
        self.max_tilt = max(self.max_tilt, *np.abs(roll_pitch_of(self.controller.torso_pose().rotation)))
        q = self.controller.q
        assert q[self.robot.coupled_q_index] == q[self.robot.q_index[JOINT_NAMES.index(COUPLED_TO)]]
        return command

    def check_limits(self):
        settings = self.controller.settings
        speed = settings.limits.speed_fraction * self.robot.speed
        previous = self.commands[0].position
        for command in self.commands:
            assert np.all(command.position >= self.robot.lower) and np.all(command.position <= self.robot.upper)
            assert np.all(np.abs(command.velocity) <= speed + 1e-12)
            assert np.all(np.abs(command.position - previous) <= speed * self.controller.dt + 1e-12)
            previous = command.position


def test_com_shift_with_both_feet_fixed(robot):
    run = Run(robot)
    shift = np.array([0.0, 0.03, 0.0])
    for k in range(150):
        s, rate = smoothstep(k * DT, 1.0)
        run.step(KinematicTargets(
            "right", RIGHT_POSE, run.com0 + shift * s, run.left0.translation, 0.0, 0.0,
            com_velocity=shift * rate, double_support=True,
        ))
    assert np.linalg.norm(run.controller.com() - (run.com0 + shift)) < 1e-3
    assert run.max_support_motion < 1e-4
    assert np.linalg.norm(run.controller.sole_pose("left").translation - run.left0.translation) < 1e-4
    assert run.max_tilt < 1e-3
    run.check_limits()


def test_swing_foot_lift_and_forward_move(robot):
    run = Run(robot)
    move = np.array([0.05, 0.0, 0.02])
    worst = 0.0
    for k in range(150):
        s, rate = smoothstep(k * DT, 1.0)
        run.step(KinematicTargets(
            "right", RIGHT_POSE, run.com0, run.left0.translation + move * s, 0.0, 0.0, swing_velocity=move * rate,
        ))
        reached, _ = smoothstep((k + 1) * DT, 1.0)
        worst = max(worst, np.linalg.norm(run.controller.sole_pose("left").translation - run.left0.translation - move * reached))
    final = run.controller.sole_pose("left")
    assert np.linalg.norm(final.translation - (run.left0.translation + move)) < 1e-4
    assert np.linalg.norm(pin.log3(final.rotation)) < 1e-4
    assert worst < 1e-3  # tracks all along, not only at the end
    assert np.linalg.norm(run.controller.com() - run.com0) < 1e-3
    assert run.max_support_motion < 1e-4 and run.max_tilt < 1e-3
    run.check_limits()


def test_unreachable_references_saturate_within_limits(robot):
    run = Run(robot)
    for k in range(60):
        s, _ = smoothstep(k * DT, 0.2)
        # Far too far and too fast: the joints must stop at their limits and speeds.
        run.step(KinematicTargets(
            "right", RIGHT_POSE, run.com0 + np.array([0.0, -0.05, 0.04]) * s,
            run.left0.translation + np.array([0.25, 0.1, 0.1]) * s, 0.8 * s, 0.5 * s,
            swing_velocity=np.array([1.0, 0.5, 0.5]),
        ))
        assert np.all(np.isfinite(run.commands[-1].position))
    at_limit = [(c.position <= robot.lower + 2e-4) | (c.position >= robot.upper - 2e-4) for c in run.commands]
    at_speed = [np.abs(c.velocity) >= robot.speed - 1e-9 for c in run.commands]
    assert np.any(at_limit) and np.any(at_speed)  # the test did push against both
    run.check_limits()


def test_support_switch_reanchors_without_moving_the_joints(robot):
    run = Run(robot)
    controller = run.controller
    targets = KinematicTargets("right", RIGHT_POSE, run.com0, run.left0.translation, 0.0, 0.0, double_support=True)
    before = run.step(targets).position
    left = FlatPose(0.004, 0.052, 0.01)  # where the caller says the left foot now stands
    # The odometry frame moves with the left foot: so do the other references.
    shift = left.se3() * controller.sole_pose("left").inverse()
    right = shift * controller.sole_pose("right")
    after = run.step(KinematicTargets("left", left, shift.act(controller.com()), right.translation,
                                      yaw_of(right.rotation), yaw_of((shift * controller.torso_pose()).rotation),
                                      double_support=True))
    sole = controller.sole_pose("left")
    np.testing.assert_allclose(sole.translation, [left.x, left.y, 0.0], atol=1e-6)
    assert yaw_of(sole.rotation) == pytest.approx(left.yaw, abs=1e-6)
    assert np.max(np.abs(after.position - before)) < 1e-6  # a rigid shift: the joints did not move


def test_misuse_is_refused(robot):
    controller = KinematicController(robot)
    targets = KinematicTargets("left", FlatPose(0, 0, 0), np.zeros(3), np.zeros(3), 0.0, 0.0)
    with pytest.raises(RuntimeError):
        controller.step(targets)
    with pytest.raises(ValueError):
        KinematicTargets("middle", FlatPose(0, 0, 0), np.zeros(3), np.zeros(3), 0.0, 0.0)
    with pytest.raises(ValueError):
        KinematicTargets("left", FlatPose(0, 0, 0), np.zeros(2), np.zeros(3), 0.0, 0.0)
    with pytest.raises(ValueError):
        KinematicTargets("left", FlatPose(0, 0, 0), np.array([0, 0, np.nan]), np.zeros(3), 0.0, 0.0)
    with pytest.raises(ValueError):
        KinematicController(robot, KinematicSettings(gain=200.0))  # K dt = 2: the discrete feedback would not converge
    with pytest.raises(ValueError):
        controller.reset(np.zeros(N_JOINTS - 1), "left", FlatPose(0, 0, 0))


def test_reset_lays_the_support_sole_flat_on_its_pose(robot):
    controller = KinematicController(robot)
    joints = robot.stand.copy()
    joints[JOINT_NAMES.index("RAnkleRoll")] = 0.1  # a measured pose with the torso leaning
    pose = FlatPose(1.0, 2.0, 0.5)
    command = controller.reset(joints, "right", pose)
    np.testing.assert_array_equal(command.position, joints)
    np.testing.assert_array_equal(command.velocity, 0.0)
    sole = controller.sole_pose("right")
    np.testing.assert_allclose(sole.translation, [1.0, 2.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(sole.rotation, pose.se3().rotation, atol=1e-12)
