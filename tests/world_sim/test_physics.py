"""The MuJoCo backend: what the bodies sense standing, stiffness, falls, ground truth,
obstacle contacts and clearance, and indifference to where the world is put."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from messages import nao
from messages.body import JointCommand, Proprioception
from messages.robot import FOOT_NAMES, N_JOINTS
from messages.sensing import LineOfSightRequest, ObstacleRequest
from messages.world import WorldState
from world_sim.contacts import foot_pressures, fsr_values
from world_sim.physics import MujocoWorld
from world_sim.scenario import scenario_from_mapping
from world_sim.scene import Obstacle
from world_sim.sensing import SensingService

STAND = np.array(nao.stand_pose())


def scenario(obstacles=(), **changes):
    data = {
        "name": "physics", "duration_s": 1.0, "capture_radius_m": 0.2,
        "obstacles": list(obstacles),
        "robots": [{"name": "red", "role": "pursuer", "x": 0.0, "y": 0.0, "yaw": 0.0},
                   {"name": "blue", "role": "evader", "x": 1.5, "y": 0.5, "yaw": 2.0}],
    }
    data.update(changes)
    return scenario_from_mapping(data)


def hold(world: MujocoWorld, robot: str, stiffness: float = 1.0, tick: int = 0) -> None:
    world.apply(robot, JointCommand(robot=robot, tick=tick, joint_position=STAND, joint_velocity=np.zeros(N_JOINTS),
                                    stiffness=np.full(N_JOINTS, stiffness)))


@pytest.fixture(scope="module")
def standing():
    world = MujocoWorld(scenario())
    for tick in range(20):
        for robot in world.robots:
            hold(world, robot, tick=tick)
        world.step()
    return world


def test_a_standing_body_senses_what_a_nao_would(standing):
    sensed = standing.proprioception("blue", 20)
    assert Proprioception.decode(sensed.encode()) == sensed
    assert sensed.tick == 20 and sensed.time == pytest.approx(0.2)
    np.testing.assert_allclose(sensed.joint_position, STAND, atol=0.03)
    np.testing.assert_allclose(sensed.accelerometer, [0.0, 0.0, 9.81], atol=0.3)
    assert np.abs(sensed.torso_angles).max() < 0.05 and np.abs(sensed.gyroscope).max() < 0.1
    weight = standing.model.body_subtreemass[standing.handles["blue"].torso_body] * 9.81
    assert sensed.foot_force.sum() == pytest.approx(weight, rel=0.1)
    assert (sensed.foot_force >= 0).all() and np.abs(sensed.center_of_pressure).max() < 0.05
    np.testing.assert_array_equal(sensed.joint_stiffness, np.ones(N_JOINTS))


def test_ground_truth_poses_and_world_state(standing):
    red, blue = standing.robot_pose("red"), standing.robot_pose("blue")
    assert (red.x, red.y, red.yaw) == pytest.approx((0.0, 0.0, 0.0), abs=0.01)
    assert (blue.x, blue.y, blue.yaw) == pytest.approx((1.5, 0.5, 2.0), abs=0.01)
    state = standing.world_state(20)
    assert WorldState.decode(state.encode()) == state
    assert [r.name for r in state.robots] == ["red", "blue"]
    assert standing.link_names[0] == "torso" and len(standing.link_names) == 25
    blue_state = state.robots[1]
    np.testing.assert_allclose(blue_state.link_poses[0], blue_state.base_pose)
    assert blue_state.base_pose[:2] == pytest.approx([blue.x, blue.y])
    assert blue_state.com[2] == pytest.approx(0.26, abs=0.03)
    assert blue_state.left_sole[2] == pytest.approx(2.0, abs=0.02)  # soles turned like the robot
    assert standing.fall_reason("red") is None and standing.fall_reason("blue") is None


def test_torso_angles_are_roll_and_pitch_whatever_the_heading():
    world = MujocoWorld(scenario())
    for robot, yaw in (("red", 0.0), ("blue", 2.0)):
        h = world.handles[robot]
        pitch = np.array([math.cos(0.1), 0.0, math.sin(0.1), 0.0])  # 0.2 rad about y: leaning forward
        heading = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
        quat = np.empty(4)
        mujoco.mju_mulQuat(quat, heading, pitch)
        world.data.qpos[h.root_qpos_adr + 3:h.root_qpos_adr + 7] = quat
    mujoco.mj_forward(world.model, world.data)
    for robot in world.robots:
        roll, pitch = world.proprioception(robot, 0).torso_angles
        assert roll == pytest.approx(0.0, abs=0.01) and pitch == pytest.approx(0.2, abs=0.01)


def test_zero_stiffness_goes_limp_and_falls():
    world = MujocoWorld(scenario())
    for tick in range(200):
        hold(world, "red", stiffness=0.0, tick=tick)
        hold(world, "blue", stiffness=1.0, tick=tick)
        world.step()
        if world.fall_reason("red"):
            break
    assert world.fall_reason("red") is not None and world.fall_reason("blue") is None
    np.testing.assert_array_equal(world.proprioception("red", tick).joint_stiffness, np.zeros(N_JOINTS))
    red_command = JointCommand(robot="red", tick=0, joint_position=STAND, joint_velocity=np.zeros(N_JOINTS),
                               stiffness=np.ones(N_JOINTS))
    with pytest.raises(ValueError, match="cannot drive"):
        world.apply("blue", red_command)


def test_obstacle_contacts_and_clearance():
    far = MujocoWorld(scenario([{"kind": "box", "x": 0.0, "y": 3.0, "half_x": 0.2, "half_y": 0.2}]))
    assert far.obstacle_clearance("red") == far.clearance_horizon
    assert far.obstacle_contacts() == {"red": 0, "blue": 0}
    # A cylinder 0.4 m ahead of red's torso: the toes (about 0.1 m ahead) leave ~0.15 m.
    near = MujocoWorld(scenario([{"kind": "cylinder", "x": 0.4, "y": 0.0, "radius": 0.15}]))
    assert 0.05 < near.obstacle_clearance("red") < 0.25
    assert near.obstacle_contacts()["red"] == 0
    # One standing on red's left foot (the torso point itself stays outside it). A scenario
    # file may not start a robot there, so the obstacle is put into a loaded scenario.
    touching = MujocoWorld(dataclasses.replace(scenario(), obstacles=(Obstacle("cylinder", 0.05, 0.09, radius=0.05),)))
    assert touching.obstacle_clearance("red") < 0.0
    contacts = touching.obstacle_contacts()
    assert contacts["red"] > 0 and contacts["blue"] == 0
    assert MujocoWorld(scenario()).obstacle_clearance("red") == math.inf


def test_moving_the_whole_world_changes_nothing_a_robot_senses():
    base = scenario([{"kind": "cylinder", "x": 0.8, "y": -0.3, "radius": 0.2}])
    worlds = [MujocoWorld(base), MujocoWorld(base.transformed(3.0, -2.0, 1.1))]
    services = [SensingService(w.scenario) for w in worlds]
    for tick in range(30):
        for world, service in zip(worlds, services):
            service.update(tick, world.time, world.poses())
            for robot in world.robots:
                hold(world, robot, tick=tick)
            world.step()
    a, b = (w.proprioception("red", 30) for w in worlds)
    for field in ("joint_position", "joint_velocity", "accelerometer", "gyroscope", "torso_angles", "foot_force"):
        np.testing.assert_allclose(getattr(a, field), getattr(b, field), atol=1e-5, err_msg=field)
    for robot in ("red", "blue"):
        s, t = (service.line_of_sight(LineOfSightRequest(robot=robot, tick=29)) for service in services)
        assert s.visible == t.visible and s.bearing == pytest.approx(t.bearing, abs=1e-6)
        c, d = (service.closest_obstacle(ObstacleRequest(robot=robot, tick=29)) for service in services)
        assert c.found == d.found and c.range == pytest.approx(d.range, abs=1e-6)
    assert worlds[0].obstacle_clearance("red") == pytest.approx(worlds[1].obstacle_clearance("red"), abs=1e-6)


def test_the_control_period_must_be_whole_physics_steps():
    with pytest.raises(ValueError, match="whole number of physics steps"):
        MujocoWorld(scenario(control_period_s=0.005))


def test_proprioception_feet_agree_with_the_contacts_module(standing):
    # The body reads the soles through its own float path; the public one must agree.
    for robot in standing.robots:
        sensed = standing.proprioception(robot, 20)
        pressures = foot_pressures(standing.data, standing.handles[robot])
        np.testing.assert_allclose(sensed.foot_force, fsr_values(standing.data, standing.handles[robot]), atol=1e-12)
        np.testing.assert_allclose(sensed.center_of_pressure, [pressures[f].cop_sole for f in FOOT_NAMES], atol=1e-12)
