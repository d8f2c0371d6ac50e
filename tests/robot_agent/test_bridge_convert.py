"""LoLA ⇄ the wire in the bridge: units, signs, the centre of pressure from the FSRs, the
velocity filter, the actuator packet; and that a LoLA body's Proprioception fills what the
world's simulated NAO fills, in the same frames."""

from __future__ import annotations

import numpy as np
import pytest

from messages import nao
from messages.body import Proprioception
from messages.lola import HANDS, LolaConfig, SensorPacket
from messages.robot import JOINT_NAMES, N_JOINTS
from robot_agent.bridge.convert import Converter
from robot_agent.bridge.safety import Targets

REAL_CONFIG = ("P0000073A03S83I00011", "6.0.0", "P0000074A03S84F00006", "6.0.0")


def packet(**changes) -> SensorPacket:
    fields = dict(position=np.linspace(-0.5, 0.5, 25), stiffness=np.full(25, 0.8), temperature=np.full(25, 40.0),
                  current=np.full(25, 0.2), status=np.zeros(25, dtype=int), battery=np.array([0.6, 128.0, -1.1, 33.0]),
                  accelerometer=np.array([0.3, 0.1, -9.8]), gyroscope=np.array([0.01, -0.02, 0.03]),
                  angles=np.array([0.02, -0.05]), sonar=np.array([1.0, 2.0]), fsr=np.zeros(8), touch=np.zeros(14),
                  robot_config=REAL_CONFIG)
    fields.update(changes)
    return SensorPacket(**fields)


def test_units_signs_and_the_battery_of_one_packet():
    fsr = np.array([1.0, 0.5, 0.25, 0.25, 0.0, 0.0, 0.0, 0.0])
    status = np.zeros(25, dtype=int)
    status[JOINT_NAMES.index("RKneePitch")] = 2
    sensed = Converter("red").proprioception(packet(fsr=fsr, status=status), tick=10)
    assert sensed.robot == "red" and sensed.tick == 10 and sensed.time == pytest.approx(0.12)
    np.testing.assert_allclose(sensed.foot_force, fsr * 9.81)  # kg → N
    np.testing.assert_allclose(sensed.accelerometer, [-0.3, 0.1, 9.8])  # the default signs: x, z negated
    np.testing.assert_allclose(sensed.gyroscope, [0.01, -0.02, 0.03])
    np.testing.assert_allclose(sensed.torso_angles, [0.02, -0.05])
    np.testing.assert_allclose(sensed.joint_position, np.linspace(-0.5, 0.5, 25)[:23])
    assert sensed.joint_stiffness.tolist() == [0.8] * N_JOINTS and sensed.joint_current.tolist() == [0.2] * N_JOINTS
    assert sensed.joint_status[JOINT_NAMES.index("RKneePitch")] == 2.0 and sensed.joint_status.sum() == 2.0
    assert sensed.battery_charge == pytest.approx(0.6)
    other = Converter("red", LolaConfig(battery_order=("current", "charge", "status", "temperature")))
    assert other.proprioception(packet(battery=np.array([-1.1, 0.45, 128.0, 33.0])), 0).battery_charge == 0.45


def test_the_centre_of_pressure_is_the_fsr_weighted_mean_of_their_positions():
    points = {foot: np.array(nao.FSR_POSITIONS[foot]) for foot in ("left", "right")}
    fsr = np.zeros(8)
    fsr[0] = 2.0  # left: all on the front-left FSR
    fsr[4:] = 1.0  # right: evenly on the four
    cop = Converter("red").proprioception(packet(fsr=fsr), 0).center_of_pressure
    np.testing.assert_allclose(cop[0], points["left"][0])
    np.testing.assert_allclose(cop[1], points["right"].mean(axis=0))
    unloaded = Converter("red").proprioception(packet(fsr=np.full(8, 0.01)), 0).center_of_pressure
    assert unloaded.tolist() == [[0.0, 0.0], [0.0, 0.0]]


def test_joint_velocities_are_filtered_differences_over_the_cycles_between_readings():
    converter = Converter("red")
    speed = 0.5  # rad/s on every joint
    for tick in range(60):
        sensed = converter.proprioception(packet(position=np.full(25, speed * 0.012 * tick)), tick)
    np.testing.assert_allclose(sensed.joint_velocity, speed, rtol=1e-9)
    # A cycle skipped: the difference spans two cycles, the speed stays.
    sensed = converter.proprioception(packet(position=np.full(25, speed * 0.012 * 61)), 61)
    np.testing.assert_allclose(sensed.joint_velocity, speed, rtol=1e-9)
    first = Converter("red").proprioception(packet(), 0)
    assert first.joint_velocity.tolist() == [0.0] * N_JOINTS


def test_broken_readings_are_clipped_to_the_wire_bounds_and_counted():
    converter = Converter("red")
    sensed = converter.proprioception(packet(fsr=np.array([500.0] + [0.0] * 7), temperature=np.full(25, 400.0)), 0)
    assert sensed.foot_force[0] == 1000.0 and sensed.joint_temperature.max() == 200.0
    assert converter.clipped == 2


def test_the_actuator_packet_keeps_the_hands_limp_and_shows_the_state():
    targets = Targets(np.linspace(-1, 1, N_JOINTS), np.full(N_JOINTS, 0.7))
    hands = np.linspace(-0.5, 0.5, 25)
    out = Converter.actuators(targets, packet(position=hands), "holding", battery_charge=0.56)
    np.testing.assert_allclose(out.position[:23], np.linspace(-1, 1, N_JOINTS))
    np.testing.assert_allclose(out.position[23:], hands[23:])  # LHand, RHand where they are
    assert out.stiffness[:23].tolist() == pytest.approx([0.7] * 23) and out.stiffness[23:].tolist() == [0.0] * len(HANDS)
    assert out.chest.tolist() == [1.0, 0.6, 0.0] and out.l_ear.sum() == 6.0 and out.sonar == (False, False)


def test_a_lola_bodys_proprioception_fills_what_the_worlds_does_in_the_same_frames():
    from world_sim.lola_body import LolaBody, SensorNoise, lola_scenario

    body = LolaBody("red", lola_scenario("red"), noise=SensorNoise.ideal())
    for _ in range(50):  # settled on its feet
        body.cycle()
    world = body.world.proprioception("red", body.cycles)  # the world's own body, standing still
    bridged = Converter("red").proprioception(body.sensor_packet(), body.cycles)
    for name, _ in Proprioception._specs:
        if getattr(world, name) is not None:
            assert getattr(bridged, name) is not None, name
            assert np.shape(getattr(bridged, name)) == np.shape(getattr(world, name)), name
    np.testing.assert_allclose(bridged.accelerometer, world.accelerometer, atol=1e-5)  # float32 on the way
    np.testing.assert_allclose(bridged.joint_position, world.joint_position, atol=1e-6)
    np.testing.assert_allclose(bridged.foot_force, world.foot_force, atol=1e-4)
    np.testing.assert_allclose(bridged.torso_angles, world.torso_angles, atol=1e-6)
    # The FSR centre of pressure is the contact centroid's within the FSR quadrilateral.
    np.testing.assert_allclose(bridged.center_of_pressure, world.center_of_pressure, atol=2e-3)
    assert world.accelerometer[2] == pytest.approx(9.81, abs=0.2) and world.foot_force.sum() > 45.0
