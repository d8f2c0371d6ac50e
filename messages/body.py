"""Messages between a body (the simulated NAO in the world, or a real NAO's LoLA bridge) and
the robot's agent: what the body measured, and what the agent commands.

Arrays of joint values follow ``messages.robot.JOINT_NAMES`` (LoLA's order without the
hands and without RHipYawPitch, which always equals LHipYawPitch); foot forces follow
``FSR_NAMES``. Units are SI, angles in radians. Frames: the torso frame has x forward,
y left, z up; a sole frame has its origin on the sole below the ankle, same axes as the
foot.
"""

from __future__ import annotations

import math

import numpy as np

from messages.codec import Message, message
from messages.fields import Array, Float, Int, Name, Optional, wire
from messages.frames import ROLL_PITCH, XY, XYZ
from messages.lola import JOINT_STATUS_MAX
from messages.robot import FOOT_NAMES, FSR_NAMES, JOINT_NAMES, N_JOINTS

# Sanity bounds, not joint limits (those are the safety layer's job): a value outside them
# is garbage, not a bad posture.
JOINT_ANGLE_BOUND = 2 * math.pi  # rad
JOINT_SPEED_BOUND = 100.0  # rad/s, four times the NAO's fastest joint
FOOT_FORCE_RANGE = (-100.0, 1000.0)  # N; a calibrated real FSR can read a little below zero
CENTER_OF_PRESSURE_BOUND = 0.5  # m from the ankle, three sole lengths

# The specs both directions share (a spec holds no state).
JOINT_ANGLES = Array(N_JOINTS, lo=-JOINT_ANGLE_BOUND, hi=JOINT_ANGLE_BOUND)
JOINT_SPEEDS = Array(N_JOINTS, lo=-JOINT_SPEED_BOUND, hi=JOINT_SPEED_BOUND)
JOINT_STIFFNESS = Array(N_JOINTS, lo=0.0, hi=1.0)


@message
class Proprioception(Message):
    """What a body measured at one control tick (body → agent).

    A real NAO's bridge fills it from LoLA's sensor packet, converting to SI (FSR kg × g),
    the accelerometer to this sign convention, and the centre of pressure from the FSRs.
    """

    robot: str = wire(Name(), doc="the robot measured (the robot of its key)")
    tick: int = wire(Int(lo=0), doc="the control tick this measurement opens")
    time: float = wire(Float(lo=0.0), unit="s", doc="on the session clock: sim time, or the body's own clock")
    joint_position: np.ndarray = wire(JOINT_ANGLES, unit="rad", axes=(JOINT_NAMES,), doc="measured joint angles")
    joint_velocity: np.ndarray = wire(JOINT_SPEEDS, unit="rad/s", axes=(JOINT_NAMES,), doc="measured joint speeds")
    # Real NAOs differ in sign conventions; their bridge converts to this one.
    accelerometer: np.ndarray = wire(Array(3), unit="m/s^2", frame="torso", axes=(XYZ,),
                                     doc="specific force: about (0, 0, +9.81) standing still")
    gyroscope: np.ndarray = wire(Array(3), unit="rad/s", frame="torso", axes=(XYZ,), doc="the torso's angular velocity")
    torso_angles: np.ndarray = wire(Array(2, lo=-math.pi, hi=math.pi), unit="rad", axes=(ROLL_PITCH,),
                                    doc="the torso's roll and pitch against gravity, from the IMU's filter")
    foot_force: np.ndarray = wire(
        Array(len(FSR_NAMES), lo=FOOT_FORCE_RANGE[0], hi=FOOT_FORCE_RANGE[1]), unit="N", axes=(FSR_NAMES,),
        doc="the force each foot sensor (FSR) reads")
    center_of_pressure: np.ndarray | None = wire(
        Optional(Array(2, 2, lo=-CENTER_OF_PRESSURE_BOUND, hi=CENTER_OF_PRESSURE_BOUND)), unit="m", frame="sole",
        axes=(FOOT_NAMES, XY), doc="each foot's centre of pressure in its own sole frame, (0, 0) on a foot "
                                   "without load; a real NAO may compute it from its FSRs or leave it out")
    joint_stiffness: np.ndarray | None = wire(Optional(JOINT_STIFFNESS), unit="1", axes=(JOINT_NAMES,),
                                              doc="stiffness as applied: 0 limp, 1 full")
    joint_current: np.ndarray | None = wire(Optional(Array(N_JOINTS)), unit="A", axes=(JOINT_NAMES,),
                                            doc="motor currents")
    joint_temperature: np.ndarray | None = wire(Optional(Array(N_JOINTS, lo=-50.0, hi=200.0)), unit="degC",
                                                axes=(JOINT_NAMES,), doc="motor temperatures")
    joint_status: np.ndarray | None = wire(Optional(Array(N_JOINTS, lo=0.0, hi=JOINT_STATUS_MAX)), unit="1",
                                           axes=(JOINT_NAMES,), doc="LoLA's motor status per joint (whole numbers): "
                                                                    "0 normal … 3 critical; a simulated body has none")
    battery_charge: float | None = wire(Optional(Float(lo=0.0, hi=1.0)), unit="1", doc="fraction of a full charge")


@message
class JointCommand(Message):
    """The joint targets for one tick (agent → body). On a NAO the bridge sends
    joint_position and stiffness to LoLA; joint_velocity is a feed-forward for bodies
    that can use it (the simulated one)."""

    robot: str = wire(Name(), doc="the robot commanded (the robot of its key)")
    tick: int = wire(Int(lo=0), doc="the Proprioception tick this answers")
    joint_position: np.ndarray = wire(JOINT_ANGLES, unit="rad", axes=(JOINT_NAMES,), doc="target joint angles")
    joint_velocity: np.ndarray = wire(JOINT_SPEEDS, unit="rad/s", axes=(JOINT_NAMES,),
                                      doc="feed-forward joint speeds, for bodies that use them")
    stiffness: np.ndarray = wire(JOINT_STIFFNESS, unit="1", axes=(JOINT_NAMES,),
                                 doc="joint stiffness to apply: 0 limp, 1 full")
