"""Messages between a template body and its agent, for the `unicycle` and `lip` fidelities
(the world simulates a template model of the robot instead of the NAO's joints).

Same keys as the full body (`sensors/<robot>`, `command/<robot>`): a fidelity changes the
message types on them, not the layout. Everything here is in the robot's own odometry
frame, anchored at the pose where the robot started (x forward, y left, theta
counter-clockwise; the start pose is (0, 0, 0)): the world converts from and to its own
frame, and no world coordinate ever reaches an agent. Planar poses are [x, y, theta].
"""

from __future__ import annotations

import math

import numpy as np

from messages.codec import Message, message
from messages.fields import Array, Choice, Float, Int, Name, Optional, wire
from messages.frames import PLANAR_POSE, PLANAR_POSE_UNITS, XY
from messages.telemetry import SIDES

# Sanity bounds on a template's commands: far beyond what a NAO can do, so only garbage
# trips them.
MAX_SPEED = 5.0  # m/s
MAX_TURN_RATE = 20.0  # rad/s
MAX_ZMP_SPEED = 50.0  # m/s: a ZMP jumps across a foot (0.1 m) in one 10 ms tick at 10 m/s
TEMPLATE_FIDELITIES: tuple[str, ...] = ("unicycle", "lip")
LIP_AHEAD = 20  # rows of a LipCommand's zmp_velocity_ahead at most: 0.2 s at 10 ms


@message
class BodyVelocityCommand(Message):
    """`unicycle`: the driving and steering velocities (1)-(2) for one tick (agent → world)."""

    robot: str = wire(Name(), doc="the robot commanded (the robot of its key)")
    tick: int = wire(Int(lo=0), doc="the TemplateSensors tick this answers")
    v: float = wire(Float(lo=-MAX_SPEED, hi=MAX_SPEED), unit="m/s", doc="driving velocity, forward")
    omega: float = wire(Float(lo=-MAX_TURN_RATE, hi=MAX_TURN_RATE), unit="rad/s",
                        doc="steering velocity, counter-clockwise")


@message
class LipCommand(Message):
    """`lip`: the first ZMP-velocity sample of the MPC and where the last swing foot landed
    (agent → world). The world integrates the LIP (4) with it over one
    control period and places the foot kinematically. The plan's next samples come along,
    so that a body that gets no new command for a few ticks plays them, as a robot's
    walking engine plays its plan, instead of holding the ZMP where it is."""

    robot: str = wire(Name(), doc="the robot commanded (the robot of its key)")
    tick: int = wire(Int(lo=0), doc="the TemplateSensors tick this answers")
    zmp_velocity: np.ndarray = wire(Array(2, lo=-MAX_ZMP_SPEED, hi=MAX_ZMP_SPEED), unit="m/s", frame="odometry",
                                    axes=(XY,), doc="the ZMP's velocity over the next control period")
    heading: float = wire(Float(lo=-4 * math.pi, hi=4 * math.pi), unit="rad", frame="odometry",
                          doc="the torso's yaw")
    landing: np.ndarray | None = wire(
        Optional(Array(3)), unit=PLANAR_POSE_UNITS, frame="odometry", axes=(PLANAR_POSE,),
        doc="planar pose of the sole that landed last (none before the first landing): sent on every command "
            "from the tick it lands until the next, so that a command the body never applies loses no footstep")
    landing_side: str | None = wire(Optional(Choice(SIDES)), doc="which foot that is")
    zmp_velocity_ahead: np.ndarray | None = wire(
        Optional(Array(None, 2, lo=-MAX_ZMP_SPEED, hi=MAX_ZMP_SPEED, max_rows=LIP_AHEAD)), unit="m/s",
        frame="odometry", axes=(None, XY),
        doc="the MPC's next ZMP velocities, one per control period after this one: what the body plays, in "
            "order, through the ticks that bring it no new command (then it holds the ZMP)")

    def _check_invariants(self) -> None:
        """landing and landing_side come together, or neither."""
        if (self.landing is None) != (self.landing_side is None):
            raise self._reject("landing_side" if self.landing is not None else "landing",
                               "landing and landing_side come together")


@message
class TemplateSensors(Message):
    """What a template body reports at one tick (world → agent): its odometry. A unicycle
    knows its pose and velocities; a LIP also its CoM, ZMP and feet. A real robot would
    estimate these; the template world reports them exactly, in the robot's own frame."""

    robot: str = wire(Name(), doc="the robot measured (the robot of its key)")
    tick: int = wire(Int(lo=0), doc="the control tick this measurement opens")
    time: float = wire(Float(lo=0.0), unit="s", doc="sim time")
    fidelity: str = wire(Choice(TEMPLATE_FIDELITIES), doc="which template the world simulates")
    pose: np.ndarray = wire(Array(3), unit=PLANAR_POSE_UNITS, frame="odometry", axes=(PLANAR_POSE,),
                            doc="the torso's ground projection and yaw")
    v: float = wire(Float(), unit="m/s", doc="driving velocity as applied over the last tick")
    omega: float = wire(Float(), unit="rad/s", doc="steering velocity as applied over the last tick")
    com: np.ndarray | None = wire(Optional(Array(2)), unit="m", frame="odometry", axes=(XY,),
                                  doc="lip only: the centre of mass")
    com_velocity: np.ndarray | None = wire(Optional(Array(2)), unit="m/s", frame="odometry", axes=(XY,),
                                           doc="lip only: the centre of mass's velocity")
    zmp: np.ndarray | None = wire(Optional(Array(2)), unit="m", frame="odometry", axes=(XY,),
                                  doc="lip only: the zero-moment point")
    left_foot: np.ndarray | None = wire(Optional(Array(3)), unit=PLANAR_POSE_UNITS, frame="odometry",
                                        axes=(PLANAR_POSE,), doc="lip only: planar pose of the left sole")
    right_foot: np.ndarray | None = wire(Optional(Array(3)), unit=PLANAR_POSE_UNITS, frame="odometry",
                                         axes=(PLANAR_POSE,), doc="lip only: planar pose of the right sole")

    def _check_invariants(self) -> None:
        """com, com_velocity, zmp, left_foot and right_foot are present exactly when fidelity is lip."""
        lip_fields = ("com", "com_velocity", "zmp", "left_foot", "right_foot")
        for name in lip_fields:
            present = getattr(self, name) is not None
            if present != (self.fidelity == "lip"):
                raise self._reject(name, "missing for a lip body" if self.fidelity == "lip"
                                   else "only a lip body reports it")
