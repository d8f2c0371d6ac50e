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
from messages.telemetry import SIDES

# Sanity bounds on a template's commands: far beyond what a NAO can do, so only garbage
# trips them.
MAX_SPEED = 5.0  # m/s
MAX_TURN_RATE = 20.0  # rad/s
MAX_ZMP_SPEED = 50.0  # m/s: a ZMP jumps across a foot (0.1 m) in one 10 ms tick at 10 m/s
TEMPLATE_FIDELITIES: tuple[str, ...] = ("unicycle", "lip")


@message
class BodyVelocityCommand(Message):
    """`unicycle`: the driving and steering velocities (1)-(2) for one tick (agent → world)."""

    robot: str = wire(Name())
    tick: int = wire(Int(lo=0))  # the TemplateSensors tick this answers
    v: float = wire(Float(lo=-MAX_SPEED, hi=MAX_SPEED))  # m/s, forward
    omega: float = wire(Float(lo=-MAX_TURN_RATE, hi=MAX_TURN_RATE))  # rad/s


@message
class LipCommand(Message):
    """`lip`: the first ZMP-velocity sample of the MPC and, on the tick a swing foot lands,
    where it lands (agent → world). The world integrates the LIP (4) with it over one
    control period and places the foot kinematically."""

    robot: str = wire(Name())
    tick: int = wire(Int(lo=0))
    zmp_velocity: np.ndarray = wire(Array(2, lo=-MAX_ZMP_SPEED, hi=MAX_ZMP_SPEED))  # m/s, odometry frame
    heading: float = wire(Float(lo=-4 * math.pi, hi=4 * math.pi))  # rad, the torso's yaw (odometry frame)
    landing: np.ndarray | None = wire(Optional(Array(3)))  # planar pose of the foot that lands now
    landing_side: str | None = wire(Optional(Choice(SIDES)))

    def _check_invariants(self) -> None:
        if (self.landing is None) != (self.landing_side is None):
            raise self._reject("landing_side" if self.landing is not None else "landing",
                               "landing and landing_side come together")


@message
class TemplateSensors(Message):
    """What a template body reports at one tick (world → agent): its odometry. A unicycle
    knows its pose and velocities; a LIP also its CoM, ZMP and feet. A real robot would
    estimate these; the template world reports them exactly, in the robot's own frame."""

    robot: str = wire(Name())
    tick: int = wire(Int(lo=0))
    time: float = wire(Float(lo=0.0))  # s, sim time
    fidelity: str = wire(Choice(TEMPLATE_FIDELITIES))
    pose: np.ndarray = wire(Array(3))  # torso ground projection and yaw, odometry frame
    v: float = wire(Float())  # m/s, as applied over the last tick
    omega: float = wire(Float())  # rad/s
    com: np.ndarray | None = wire(Optional(Array(2)))  # lip: m
    com_velocity: np.ndarray | None = wire(Optional(Array(2)))  # lip: m/s
    zmp: np.ndarray | None = wire(Optional(Array(2)))  # lip: m
    left_foot: np.ndarray | None = wire(Optional(Array(3)))  # lip: planar pose of the left sole
    right_foot: np.ndarray | None = wire(Optional(Array(3)))  # lip: planar pose of the right sole

    def _check_invariants(self) -> None:
        lip_fields = ("com", "com_velocity", "zmp", "left_foot", "right_foot")
        for name in lip_fields:
            present = getattr(self, name) is not None
            if present != (self.fidelity == "lip"):
                raise self._reject(name, "missing for a lip body" if self.fidelity == "lip"
                                   else "only a lip body reports it")
