"""Proprioceptive estimation: exact on exact kinematic data, odometry carried across support
switches, ZMP from the FSRs, and against MuJoCo's ground truth for a NAO standing and one
shifting its weight under the kinematic controller."""

import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from messages import nao
from messages.robot import FOOT_NAMES, N_JOINTS
from robot_agent.estimator import ComFilter, ProprioceptiveEstimator, ProprioceptiveReading
from robot_agent.kinematics import Configuration, FlatPose, KinematicController, KinematicTargets
from robot_agent.kinematics.frames import rebase, roll_pitch_of, rotation_from_euler, yaw_of, yaw_rotation
from robot_agent.params import EstimatorSettings
from robot_agent.robot_model import load_robot_model, other_foot
from world_sim.contacts import foot_pressures, fsr_values
from world_sim.scene import RobotHandles, RobotPlacement, build_scene, initial_data

DT = 0.01


@pytest.fixture(scope="module")
def robot():
    return load_robot_model()


def true_configuration(robot, joints, foot, sole_pose: pin.SE3) -> Configuration:
    """The configuration whose `foot` sole is exactly at `sole_pose`."""
    configuration = Configuration(robot, robot.configuration(joints), jacobians=False)
    base = rebase(configuration.torso_pose(), configuration.sole_pose(foot), sole_pose)
    return configuration.update(robot.configuration(joints, base), jacobians=False)


def reading_of(configuration, forces=np.zeros(8)) -> ProprioceptiveReading:
    return ProprioceptiveReading(configuration.joints, np.array(roll_pitch_of(configuration.torso_pose().rotation)), forces)


def random_joints(robot, rng, spread=0.25):
    return np.clip(robot.stand + rng.uniform(-spread, spread, N_JOINTS), robot.lower, robot.upper)


# --- exact kinematic data ---------------------------------------------------------------


@pytest.mark.parametrize("foot", FOOT_NAMES)
@pytest.mark.parametrize("tilt", [0.0, 0.06])
def test_exact_readings_give_the_exact_state(robot, foot, tilt):
    """Flat support sole: kinematics alone is exact. Tilted sole: the IMU angles carry
    the tilt, and the estimate is still exact."""
    rng = np.random.default_rng(7)
    for _ in range(5):
        anchor = FlatPose(*rng.uniform(-1, 1, 2), rng.uniform(-math.pi, math.pi))
        sole = anchor.se3()
        sole.rotation = sole.rotation @ rotation_from_euler(tilt, -0.7 * tilt, 0.0)
        truth = true_configuration(robot, random_joints(robot, rng), foot, sole)
        state = ProprioceptiveEstimator(robot).reset(reading_of(truth), foot, anchor)
        relative = state.com - state.sole(foot).translation
        np.testing.assert_allclose(relative, truth.com() - truth.sole_pose(foot).translation, atol=1e-6)
        np.testing.assert_allclose(state.com, truth.com(), atol=1e-9)
        assert state.torso.isApprox(truth.torso_pose(), 1e-9)
        for name in FOOT_NAMES:
            assert state.sole(name).isApprox(truth.sole_pose(name), 1e-9)


def controller_reading(controller) -> ProprioceptiveReading:
    return ProprioceptiveReading(controller.joints, np.array(roll_pitch_of(controller.torso_pose().rotation)), np.zeros(8))


def test_odometry_is_carried_across_announced_switches(robot):
    """Four steps walked by the kinematic controller, read back exactly: each landing
    anchors the new support sole where the estimate had it, so the estimator's odometry
    frame stays the controller's."""
    controller, estimator = KinematicController(robot), ProprioceptiveEstimator(robot)
    support, support_pose = "right", FlatPose(0.0, -0.05, 0.0)
    controller.reset(robot.stand, support, support_pose)
    estimator.reset(controller_reading(controller), support, support_pose)
    for step in range(4):
        swing = other_foot(support)
        start, com = controller.sole_pose(swing).translation, controller.com()
        swing_yaw, torso_yaw = yaw_of(controller.sole_pose(swing).rotation), yaw_of(controller.torso_pose().rotation)
        landing = FlatPose(start[0] + 0.04, start[1] + 0.005, 0.05 * (step + 1))
        travel = np.array([landing.x, landing.y, 0.0]) - start
        for k in range(60):
            s = min(k * DT / 0.4, 1.0)
            blend = 3 * s * s - 2 * s**3
            lift = np.array([0.0, 0.0, 0.02 * 16 * s * s * (1 - s) ** 2])
            controller.step(KinematicTargets(
                support, support_pose, com + 0.5 * travel * blend, start + travel * blend + lift,
                swing_yaw + (landing.yaw - swing_yaw) * blend,
                torso_yaw + (0.5 * (support_pose.yaw + landing.yaw) - torso_yaw) * blend,
            ))
            state = estimator.update(controller_reading(controller), support=support)
            # The controller's support sole is flat only to its task's residual.
            np.testing.assert_allclose(state.kinematic_com, controller.com(), atol=1e-5)
        support, support_pose = swing, landing
        state = estimator.update(controller_reading(controller), support=support)
        assert state.support == support
        # Exact but for the controller's task residuals (its soles land flat to ~1e-6).
        np.testing.assert_allclose(state.support_pose.as_array(), landing.as_array(), atol=1e-5)
        np.testing.assert_allclose(state.kinematic_com, controller.com(), atol=1e-5)
        for foot in FOOT_NAMES:
            np.testing.assert_allclose(state.sole(foot).homogeneous, controller.sole_pose(foot).homogeneous, atol=1e-5)


def test_support_is_detected_from_the_foot_forces(robot):
    truth = true_configuration(robot, robot.stand, "right", FlatPose(0, 0, 0).se3())
    estimator = ProprioceptiveEstimator(robot, EstimatorSettings(switch_fraction=0.8))
    both = np.full(8, 6.5)
    estimator.reset(reading_of(truth, both), "right", FlatPose(0, 0, 0))
    mostly_left = np.concatenate([np.full(4, 11.0), np.full(4, 1.0)])
    state = estimator.update(reading_of(truth, mostly_left))
    assert state.support == "left" and state.contact == {"left": True, "right": False}
    np.testing.assert_allclose(state.sole("left").translation, truth.sole_pose("left").translation, atol=1e-9)
    state = estimator.update(reading_of(truth, both))  # shared load: no switch back
    assert state.support == "left"
    quiet = ProprioceptiveEstimator(robot, EstimatorSettings(detect_support=False))
    quiet.reset(reading_of(truth, both), "right", FlatPose(0, 0, 0))
    assert quiet.update(reading_of(truth, mostly_left)).support == "right"
    assert quiet.update(reading_of(truth, both), support="left").support == "left"


def test_com_filter_is_the_matrix_kalman_filter():
    """The written-out 2x2 algebra against the textbook matrix form: x' = A x + B p,
    P' = A P A^T + Q, K = P' H^T / (H P' H^T + R), x += K (z - H x'), P = (I - K H) P'."""
    rng = np.random.default_rng(3)
    dt, r, w = DT, 1e-3, 1.0
    f = ComFilter(dt, r, w)
    start = np.array([0.01, -0.02, 0.26])
    f.reset(start)
    x = np.array([start, np.zeros(3)])  # rows: position, velocity
    g = np.array([0.5 * dt * dt, dt])
    q = np.outer(g, g) * w**2
    h = np.array([[1.0, 0.0]])
    coast = np.array([[1.0, dt], [0.0, 1.0]])
    p_h = p_v = np.diag([r**2, 0.05**2])
    for k in range(400):
        measured = start + rng.normal(scale=0.01, size=3)
        zmp = None if k % 5 == 0 else np.array([*rng.normal(scale=0.03, size=2), 0.0])
        f.update(measured, zmp)
        if zmp is None:
            a, b = coast, np.zeros((2, 1))
        else:
            eta = math.sqrt(nao.GRAVITY / (x[0, 2] - zmp[2]))
            ch, sh = math.cosh(eta * dt), math.sinh(eta * dt)
            a, b = np.array([[ch, sh / eta], [eta * sh, ch]]), np.array([[1.0 - ch], [-eta * sh]])
        for axes, model, drive, p in ((slice(0, 2), a, b, p_h), (slice(2, 3), coast, np.zeros((2, 1)), p_v)):
            zmp_axes = np.zeros(x[:, axes].shape[1]) if zmp is None or axes.start == 2 else zmp[axes]
            x[:, axes] = model @ x[:, axes] + drive @ zmp_axes[None, :]
            p = model @ p @ model.T + q
            gain = p @ h.T / (h @ p @ h.T + r**2)
            x[:, axes] += gain @ (measured[axes] - x[0, axes])[None, :]
            p = (np.eye(2) - gain @ h) @ p
            if axes.start == 0:
                p_h = p
            else:
                p_v = p
        np.testing.assert_allclose(f.state, x, atol=1e-12, rtol=1e-9)
    assert np.abs(f.state[1, :2]).max() > 1e-3  # the ZMP drove the velocities: not a trivial run


def test_zmp_is_the_force_weighted_fsr_point(robot):
    pose = FlatPose(0.5, 0.2, 0.4)
    truth = true_configuration(robot, robot.stand, "left", pose.se3())
    estimator = ProprioceptiveEstimator(robot)
    forces = np.zeros(8)
    forces[0] = 30.0  # left front-left alone
    state = estimator.reset(reading_of(truth, forces), "left", pose)
    x, y = nao.FSR_POSITIONS["left"][0]
    np.testing.assert_allclose(state.zmp, pose.se3().act(np.array([x, y, 0.0])), atol=1e-9)
    forces[:] = 5.0
    state = estimator.update(reading_of(truth, forces))
    corners = [state.sole(f).act(np.array([x, y, 0.0])) for f in FOOT_NAMES for x, y in nao.FSR_POSITIONS[f]]
    np.testing.assert_allclose(state.zmp, np.mean(corners, axis=0), atol=1e-9)
    state = estimator.update(reading_of(truth, np.zeros(8)))
    assert state.zmp is None and state.contact == {"left": False, "right": False}


# --- against MuJoCo ----------------------------------------------------------------------


def cross(a, b):
    return a[0] * b[1] - a[1] * b[0]


def convex_hull(points):
    """Counter-clockwise hull of 2D points (Andrew's monotone chain)."""
    points = sorted(map(tuple, points))

    def half(sequence):
        hull = []
        for p in sequence:
            while len(hull) >= 2 and cross(np.subtract(hull[-1], hull[-2]), np.subtract(p, hull[-2])) <= 0:
                hull.pop()
            hull.append(p)
        return hull[:-1]

    return np.array(half(points) + half(reversed(points)))


def margin(point, hull):
    """Signed distance from a point to the edges of a counter-clockwise hull (> 0 inside)."""
    edges = np.roll(hull, -1, axis=0) - hull
    rel = point - hull
    return float(np.min((edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0]) / np.linalg.norm(edges, axis=1)))


def support_polygon(state):
    corners = []
    for foot in FOOT_NAMES:
        x0, x1, y0, y1 = nao.sole_rectangle(foot)
        corners += [state.sole(foot).act(np.array([x, y, 0.0]))[:2] for x in (x0, x1) for y in (y0, y1)]
    return convex_hull(corners)


class Sim:
    def __init__(self):
        self.model = build_scene([RobotPlacement("nao", 0.3, -0.2, 0.4)])
        self.data = initial_data(self.model)
        self.handles = RobotHandles.find(self.model, "nao")
        self.steps = int(round(DT / self.model.opt.timestep))

    def advance(self, ticks=1):
        for _ in range(ticks * self.steps):
            mujoco.mj_step(self.model, self.data)

    def reading(self):
        rotation = np.zeros(9)
        mujoco.mju_quat2Mat(rotation, self.handles.orientation(self.data))
        h = self.handles
        return ProprioceptiveReading(h.joint_positions(self.data).copy(), np.array(roll_pitch_of(rotation.reshape(3, 3))),
                                     fsr_values(self.data, h), h.accelerometer(self.data), h.gyro(self.data))

    def sole(self, foot):
        site = self.handles.sole_sites[FOOT_NAMES.index(foot)]
        return self.data.site_xpos[site].copy(), self.data.site_xmat[site].reshape(3, 3).copy()

    def com(self):
        return self.data.subtree_com[self.handles.torso_body].copy()

    def cop(self):
        pressures = foot_pressures(self.data, self.handles).values()
        return sum(p.normal_force * p.cop_world for p in pressures) / sum(p.normal_force for p in pressures)


def in_sole_frame(point, sole_position, sole_rotation):
    """A point relative to a sole, in that sole's heading frame (x forward, z up)."""
    heading = math.atan2(sole_rotation[1, 0], sole_rotation[0, 0])
    return yaw_rotation(heading).T @ (point - sole_position)


class Comparison:
    def __init__(self):
        self.com_error = 0.0
        self.kinematic_com_error = 0.0
        self.zmp_error = 0.0
        self.zmp_margin = math.inf

    def add(self, sim, state):
        foot = state.support
        truth = in_sole_frame(sim.com(), *sim.sole(foot))
        sole = state.sole(foot)
        estimate = in_sole_frame(state.com, sole.translation, sole.rotation)
        kinematic = in_sole_frame(state.kinematic_com, sole.translation, sole.rotation)
        self.com_error = max(self.com_error, np.linalg.norm(estimate - truth))
        self.kinematic_com_error = max(self.kinematic_com_error, np.linalg.norm(kinematic - truth))
        zmp = in_sole_frame(state.zmp, sole.translation, sole.rotation)
        self.zmp_error = max(self.zmp_error, np.linalg.norm((zmp - in_sole_frame(sim.cop(), *sim.sole(foot)))[:2]))
        self.zmp_margin = min(self.zmp_margin, margin(state.zmp[:2], support_polygon(state)))


def test_standing_in_mujoco(robot):
    sim = Sim()
    sim.advance(10)  # let the contacts settle
    estimator = ProprioceptiveEstimator(robot)
    state = estimator.reset(sim.reading(), "right", FlatPose(0.0, 0.0, 0.0))
    comparison = Comparison()
    for _ in range(100):
        sim.advance()
        state = estimator.update(sim.reading())
        comparison.add(sim, state)
    assert state.support == "right" and state.contact == {"left": True, "right": True}
    assert comparison.com_error < 5e-3 and comparison.kinematic_com_error < 5e-3
    assert comparison.zmp_margin > 0.0
    assert np.linalg.norm(state.com_velocity) < 0.01


def test_weight_shift_in_mujoco(robot):
    """The kinematic controller moves the CoM 3 cm towards the right foot over 1 s and holds
    it; servos get its angles and rates. The estimate follows MuJoCo's CoM."""
    sim = Sim()
    sim.advance(10)
    estimator = ProprioceptiveEstimator(robot)
    controller = KinematicController(robot)
    start = FlatPose(0.0, 0.0, 0.0)
    state = estimator.reset(sim.reading(), "right", start)
    controller.reset(sim.reading().joint_position, "right", start)
    com0, left = controller.com(), controller.sole_pose("left").translation
    shift = np.array([0.0, -0.03, 0.0])
    comparison = Comparison()
    velocity_error, previous = [], sim.com()
    for k in range(200):
        s = min(k * DT, 1.0)
        targets = KinematicTargets("right", start, com0 + shift * (3 * s * s - 2 * s**3), left, 0.0, 0.0,
                                   com_velocity=shift * (6 * s - 6 * s * s), double_support=True)
        command = controller.step(targets)
        sim.handles.command(sim.data, command.position, command.velocity)
        sim.advance()
        state = estimator.update(sim.reading(), support="right")
        comparison.add(sim, state)
        truth_velocity = (sim.com() - previous) / DT
        previous = sim.com()
        if k >= 20:  # past the first settling of the servos
            velocity_error.append(np.linalg.norm(_heading_velocity(state, truth_velocity, sim)))
    assert comparison.com_error < 5e-3 and comparison.kinematic_com_error < 5e-3
    assert comparison.zmp_margin > 0.0
    moved = in_sole_frame(sim.com(), *sim.sole("right")) - in_sole_frame(com0, np.zeros(3), np.eye(3))
    assert moved[1] == pytest.approx(shift[1], abs=3e-3)  # the weight did shift (servo sag aside)
    assert max(velocity_error) < 0.03


def _heading_velocity(state, truth_velocity, sim):
    """Estimated minus true CoM velocity, both turned into their support sole's heading."""
    sole = state.sole(state.support)
    _, rotation = sim.sole(state.support)
    estimated = in_sole_frame(state.com_velocity, np.zeros(3), sole.rotation)
    return in_sole_frame(truth_velocity, np.zeros(3), rotation) - estimated
