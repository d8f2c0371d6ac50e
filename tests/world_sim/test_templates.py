"""The unicycle and lip backends: integration, odometry frames, ground truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from messages.keys import Kind
from messages.schema import FIDELITIES, BodyVelocityCommand, JointCommand, LipCommand, TemplateSensors, WorldState
from world_sim.oracle import Pose
from world_sim.scenario import scenario_from_mapping
from world_sim.scene import Obstacle, signed_distance
from world_sim.templates import LipWorld, UnicycleWorld, compose, make_physics, relative


def scenario(**controller):
    return scenario_from_mapping({
        "name": "t", "duration_s": 5.0, "capture_radius_m": 0.3,
        "robots": [{"name": "red", "role": "pursuer", "x": 1.0, "y": 2.0, "yaw": 0.5},
                   {"name": "blue", "role": "evader", "x": 3.0, "y": 2.0, "yaw": 3.0}],
        "obstacles": [{"kind": "cylinder", "x": 2.0, "y": 0.0, "radius": 0.3},
                      {"kind": "box", "x": 2.0, "y": 4.0, "half_x": 0.5, "half_y": 0.2, "yaw": 0.4}],
        "controller": controller,
    })


def test_frames_compose_and_invert():
    frame = Pose(1.0, -2.0, 2.5)
    world = compose(frame, 0.3, -0.4, 1.0)
    assert relative(frame, world) == pytest.approx((0.3, -0.4, 1.0))


def test_unicycle_drives_an_exact_circle_in_its_own_frame():
    world = UnicycleWorld(scenario())
    v, omega = 0.1, math.pi / 10  # half a turn in exactly 1000 ticks
    for tick in range(int(round(math.pi / omega / 0.01))):  # half a turn
        world.apply("red", BodyVelocityCommand(robot="red", tick=tick, v=v, omega=omega))
        world.step()
    sensed = world.proprioception("red", 0)
    assert isinstance(sensed, TemplateSensors) and sensed.com is None
    # Half a circle of radius v/ω: at (0, 2r) facing backwards, in the odometry frame.
    np.testing.assert_allclose(sensed.pose[:2], [0.0, 2 * v / omega], atol=1e-9)
    assert abs(abs(sensed.pose[2]) - math.pi) < 1e-9 and sensed.v == v and sensed.omega == omega
    # In the world, the same displacement turned by the start yaw (0.5 rad) from (1, 2).
    pose = world.robot_pose("red")
    assert (pose.x, pose.y) == pytest.approx((1.0 - 2 * v / omega * math.sin(0.5), 2.0 + 2 * v / omega * math.cos(0.5)))
    assert world.robot_pose("blue") == Pose(3.0, 2.0, 3.0)  # never commanded: stands still


def test_what_a_body_reports_does_not_depend_on_the_world_frame():
    a, b = UnicycleWorld(scenario()), UnicycleWorld(scenario().transformed(5.0, -3.0, 1.2))
    for world in (a, b):
        for tick in range(50):
            world.apply("red", BodyVelocityCommand(robot="red", tick=tick, v=0.1, omega=-0.3))
            world.step()
    assert a.proprioception("red", 50) == b.proprioception("red", 50)
    assert a.world_state(50) != b.world_state(50)


def test_commands_of_another_fidelity_or_robot_are_refused():
    world = UnicycleWorld(scenario())
    with pytest.raises(TypeError, match="takes BodyVelocityCommand"):
        world.apply("red", LipCommand(robot="red", tick=0, zmp_velocity=np.zeros(2), heading=0.0))
    with pytest.raises(ValueError, match="cannot drive"):
        world.apply("red", BodyVelocityCommand(robot="blue", tick=0, v=0.0, omega=0.0))
    assert make_physics(scenario(), "lip").command_type is LipCommand
    assert make_physics(scenario(), "unicycle").command_type is BodyVelocityCommand
    for fidelity in FIDELITIES:  # what the world applies is what the key layout says agents send
        assert make_physics(scenario(), fidelity).command_type is Kind.COMMAND.type_at(fidelity)
    with pytest.raises(ValueError, match="fidelity"):
        make_physics(scenario(), "hover")
    assert make_physics(scenario(), "mujoco").command_type is JointCommand  # its physics: test_physics


def test_lip_integrates_the_pendulum_and_places_the_landing_foot():
    world = LipWorld(scenario(mpc={"com_height": 0.3, "step_width": 0.1}))
    sensed = world.proprioception("red", 0)
    np.testing.assert_allclose(sensed.left_foot, [0.0, 0.05, 0.0])
    np.testing.assert_allclose(sensed.right_foot, [0.0, -0.05, 0.0])
    # A ZMP moving at 0.1 m/s for 0.1 s: the ZMP goes 1 cm, the CoM falls behind it.
    for tick in range(10):
        world.apply("red", LipCommand(robot="red", tick=tick, zmp_velocity=np.array([0.1, 0.0]), heading=0.01 * tick))
        world.step()
    sensed = world.proprioception("red", 10)
    # The ZMP went 1 cm ahead; the pendulum, pushed from ahead, starts falling back.
    assert sensed.zmp[0] == pytest.approx(0.01) and sensed.com[0] < 0.0 and sensed.com_velocity[0] < 0.0
    assert sensed.pose[2] == pytest.approx(0.09) and world.fall_reason("red") is None
    world.apply("red", LipCommand(robot="red", tick=10, zmp_velocity=np.zeros(2), heading=0.1,
                                  landing=np.array([0.05, 0.05, 0.1]), landing_side="left"))
    world.step()
    sensed = world.proprioception("red", 11)
    np.testing.assert_allclose(sensed.left_foot, [0.05, 0.05, 0.1])
    # The ground truth has it in the world frame: from red's start (1, 2, 0.5).
    state = WorldState.decode(world.world_state(11).encode())
    expected = compose(Pose(1.0, 2.0, 0.5), 0.05, 0.05, 0.1)
    np.testing.assert_allclose(state.robots[0].left_sole, [expected.x, expected.y, expected.yaw])
    assert state.robots[0].com[2] == 0.3


def test_a_lip_body_without_a_new_command_plays_the_plan_the_last_one_carried():
    """The plan's next samples, one per tick of no new command (held, as the clock hands
    the last command again), then the ZMP held. Checked against a body given each sample
    as a command of its own."""
    plan = np.array([[0.1, 0.0], [0.2, 0.05], [0.3, -0.05]])
    held, fed = LipWorld(scenario()), LipWorld(scenario())
    first = LipCommand(robot="red", tick=0, zmp_velocity=np.array([0.05, 0.0]), heading=0.2, zmp_velocity_ahead=plan,
                       landing=np.array([0.02, 0.05, 0.1]), landing_side="left")
    for tick in range(6):
        held.apply("red", first)  # nothing new after tick 0
        u = first.zmp_velocity if tick == 0 else plan[tick - 1] if tick <= len(plan) else np.zeros(2)
        fed.apply("red", LipCommand(robot="red", tick=tick, zmp_velocity=u, heading=0.2))
        held.step()
        fed.step()
    a, b = held.proprioception("red", 6), fed.proprioception("red", 6)
    np.testing.assert_allclose([a.com, a.com_velocity, a.zmp], [b.com, b.com_velocity, b.zmp], rtol=0, atol=1e-15)
    assert a.zmp[0] == pytest.approx(0.01 * (0.05 + 0.1 + 0.2 + 0.3))  # then held for two ticks
    np.testing.assert_allclose(a.left_foot, [0.02, 0.05, 0.1])
    # The next command answers tick 1 (the one of tick 0 never reached the body): it names
    # the same foot landed last, so the footstep is not lost.
    skipped = LipWorld(scenario())
    skipped.apply("red", LipCommand(robot="red", tick=1, zmp_velocity=np.zeros(2), heading=0.2,
                                    landing=first.landing, landing_side="left"))
    skipped.step()
    np.testing.assert_allclose(skipped.proprioception("red", 1).left_foot, [0.02, 0.05, 0.1])
    late = LipWorld(scenario())  # a command applied a tick late (a delayed body) plays its plan's sample for now
    late.step()
    late.apply("red", first)
    late.step()
    assert late.proprioception("red", 2).zmp[0] == pytest.approx(0.01 * 0.1)


def test_a_lip_left_to_diverge_falls():
    world = LipWorld(scenario())
    world._state["red"][0] = [0.0, 0.05, 0.0]  # pushed, and the agent never answers
    for _ in range(300):
        world.step()
    assert "from its ZMP" in world.fall_reason("red")


def test_clearance_and_contacts():
    box = Obstacle("box", 0.0, 0.0, 0.0, half_x=1.0, half_y=0.5)
    assert signed_distance(box, 2.0, 0.0) == pytest.approx(1.0)
    assert signed_distance(box, 0.0, 0.2) == pytest.approx(-0.3)
    assert signed_distance(box, 2.0, 1.5) == pytest.approx(math.sqrt(2))
    world = UnicycleWorld(scenario())
    # red at (1, 2): the box (2, 4) is farther than the horizon; the cylinder too.
    assert world.obstacle_clearance("red") == 1.0
    assert world.obstacle_contacts() == {"red": 0, "blue": 0}
    world.starts["red"] = Pose(2.0, 0.35, 0.0)  # 5 cm from the cylinder: the disc touches it
    assert world.obstacle_clearance("red") == pytest.approx(-0.05)
    assert world.obstacle_contacts()["red"] == 1
