"""Messages between a body (the simulated NAO in the world, or a real NAO's LoLA bridge) and
the robot's agent: what the body measured, and what the agent commands.

Arrays of joint values follow ``messages.robot.JOINT_NAMES`` (LoLA's order without the
hands and without RHipYawPitch, which always equals LHipYawPitch). Units are SI, angles in
radians. Frames: the torso frame has x forward, y left, z up; a sole frame has its origin
on the sole below the ankle, same axes as the foot.
"""

from __future__ import annotations

import math

import numpy as np

from messages.codec import Message, message
from messages.fields import Array, Float, Int, Name, Optional, wire
from messages.lola import JOINT_STATUS_MAX
from messages.robot import FSR_NAMES, N_JOINTS

# Sanity bounds, not joint limits (those are the safety layer's job): a value outside them
# is garbage, not a bad posture.
JOINT_ANGLE_BOUND = 2 * math.pi  # rad
JOINT_SPEED_BOUND = 100.0  # rad/s, four times the NAO's fastest joint
FOOT_FORCE_RANGE = (-100.0, 1000.0)  # N; a calibrated real FSR can read a little below zero
CENTER_OF_PRESSURE_BOUND = 0.5  # m from the ankle, three sole lengths


@message
class Proprioception(Message):
    """What a body measured at one control tick (body → agent).

    A real NAO's bridge fills it from LoLA's sensor packet, converting to SI (FSR kg × g),
    the accelerometer to this sign convention, and the centre of pressure from the FSRs.
    """

    robot: str = wire(Name())
    tick: int = wire(Int(lo=0))  # control tick this measurement opens
    time: float = wire(Float(lo=0.0))  # s on the session clock: sim time, or the body's own clock
    joint_position: np.ndarray = wire(Array(N_JOINTS, lo=-JOINT_ANGLE_BOUND, hi=JOINT_ANGLE_BOUND))  # rad
    joint_velocity: np.ndarray = wire(Array(N_JOINTS, lo=-JOINT_SPEED_BOUND, hi=JOINT_SPEED_BOUND))  # rad/s
    # Specific force in the torso frame: about (0, 0, +9.81) standing still. Real NAOs differ
    # in sign conventions; the bridge converts to this one.
    accelerometer: np.ndarray = wire(Array(3))  # m/s²
    gyroscope: np.ndarray = wire(Array(3))  # rad/s, torso frame
    torso_angles: np.ndarray = wire(Array(2, lo=-math.pi, hi=math.pi))  # rad, [roll, pitch] from the IMU's filter
    foot_force: np.ndarray = wire(Array(len(FSR_NAMES), lo=FOOT_FORCE_RANGE[0], hi=FOOT_FORCE_RANGE[1]))  # N, FSR_NAMES order
    # Rows left, right: [x, y] in that foot's sole frame; (0, 0) on a foot that carries no load.
    # A real NAO does not measure it (its bridge may compute it from the FSRs, or leave it out).
    center_of_pressure: np.ndarray | None = wire(
        Optional(Array(2, 2, lo=-CENTER_OF_PRESSURE_BOUND, hi=CENTER_OF_PRESSURE_BOUND)))  # m
    joint_stiffness: np.ndarray | None = wire(Optional(Array(N_JOINTS, lo=0.0, hi=1.0)))  # as applied
    joint_current: np.ndarray | None = wire(Optional(Array(N_JOINTS)))  # A
    joint_temperature: np.ndarray | None = wire(Optional(Array(N_JOINTS, lo=-50.0, hi=200.0)))  # °C
    # LoLA's per-joint status as whole numbers (0 normal … 3 critical); a simulated body has none.
    joint_status: np.ndarray | None = wire(Optional(Array(N_JOINTS, lo=0.0, hi=JOINT_STATUS_MAX)),
                                           doc="LoLA's motor status per joint, 0 normal … 3 critical")
    battery_charge: float | None = wire(Optional(Float(lo=0.0, hi=1.0)))  # fraction of full


@message
class JointCommand(Message):
    """The joint targets for one tick (agent → body). On a NAO the bridge sends
    joint_position and stiffness to LoLA; joint_velocity is a feed-forward for bodies
    that can use it (the simulated one)."""

    robot: str = wire(Name())
    tick: int = wire(Int(lo=0))  # the Proprioception tick this answers
    joint_position: np.ndarray = wire(Array(N_JOINTS, lo=-JOINT_ANGLE_BOUND, hi=JOINT_ANGLE_BOUND))  # rad
    joint_velocity: np.ndarray = wire(Array(N_JOINTS, lo=-JOINT_SPEED_BOUND, hi=JOINT_SPEED_BOUND))  # rad/s
    stiffness: np.ndarray = wire(Array(N_JOINTS, lo=0.0, hi=1.0))  # 0 limp … 1 full
