"""What an agent reports about itself (agent → recorder, launcher): its plan and its state.

Poses are in the agent's own odometry frame, named by ``Plan.frame``: an agent never knows
world coordinates. Planar poses are [x, y, theta] in m, m, rad.
"""

from __future__ import annotations

import math

import numpy as np

from messages.codec import Message, message
from messages.fields import Array, Bool, Choice, Float, Int, Name, Optional, Text, wire
from messages.frames import PLANAR_POSE, PLANAR_POSE_UNITS, XY, XYZ

ROLES: tuple[str, ...] = ("pursuer", "evader")
SIDES: tuple[str, ...] = ("left", "right")

MAX_FOOTSTEPS = 64
# Generous against the MPC's preview (a few seconds at the control period), small enough
# that one plan stays a few tens of kB.
MAX_PREVIEW_SAMPLES = 1000
MAX_STATE_TEXT = 64


MAX_REGION_CORNERS = 16


@message
class Plan(Message):
    """The agent's plan at one tick, for the recorder to draw."""

    robot: str = wire(Name(), doc="the planning robot (the robot of its key)")
    tick: int = wire(Int(lo=0), doc="the control tick of the plan")
    time: float = wire(Float(lo=0.0), unit="s", doc="of the Proprioception this plan answers")
    frame: str = wire(Name(), doc="id of the odometry frame every pose below is expressed in")
    footsteps: np.ndarray = wire(Array(None, 3, max_rows=MAX_FOOTSTEPS), unit=PLANAR_POSE_UNITS, frame="odometry",
                                 axes=(None, PLANAR_POSE), doc="planned sole poses, in stepping order")
    support_foot: np.ndarray = wire(Array(3), unit=PLANAR_POSE_UNITS, frame="odometry", axes=(PLANAR_POSE,),
                                    doc="pose of the current support sole")
    support_side: str = wire(Choice(SIDES), doc="which foot supports")
    com_prediction: np.ndarray = wire(Array(None, 2, max_rows=MAX_PREVIEW_SAMPLES), unit="m", frame="odometry",
                                      axes=(None, XY), doc="the MPC's preview of the centre of mass, one row per sample")
    zmp_prediction: np.ndarray = wire(Array(None, 2, max_rows=MAX_PREVIEW_SAMPLES), unit="m", frame="odometry",
                                      axes=(None, XY), doc="the MPC's preview of the ZMP, one row per sample")
    com_estimate: np.ndarray = wire(Array(3), unit="m", frame="odometry", axes=(XYZ,),
                                    doc="the estimated centre of mass")
    measured_zmp: np.ndarray | None = wire(Optional(Array(2)), unit="m", frame="odometry", axes=(XY,),
                                           doc="the ZMP from the foot forces, when the body measures them")
    forbidden_half_plane: np.ndarray | None = wire(
        Optional(Array(4)), unit="1, 1, m, m", frame="odometry", axes=(("normal_x", "normal_y", "point_x", "point_y"),),
        doc="the obstacle constraint (9) of this tick, when an obstacle is sensed: "
            "footsteps f must satisfy normal · (f − point) ≥ 0")
    support_region: np.ndarray | None = wire(
        Optional(Array(None, 2, max_rows=MAX_REGION_CORNERS)), unit="m", frame="odometry", axes=(None, XY),
        doc="corners of the support polygon: the support sole, or both soles' hull in double support")


@message
class Status(Message):
    """The agent's health and behaviour at one tick (a few Hz is enough for a launcher)."""

    robot: str = wire(Name(), doc="the reporting robot (the robot of its key)")
    tick: int = wire(Int(lo=0), doc="the control tick reported on")
    time: float = wire(Float(lo=0.0), unit="s", doc="of that tick, on the session clock")
    role: str = wire(Choice(ROLES), doc="the robot's role in the game")
    evading: bool = wire(Bool(), doc="an evader currently running from a pursuer in sight")
    commanded_speed: float = wire(Float(), unit="m/s", doc="the driving velocity v of laws (1)-(2), forward (negative: backwards)")
    commanded_turn_rate: float = wire(Float(), unit="rad/s", doc="the steering velocity omega of laws (1)-(2), about z")
    heading_error: float = wire(Float(lo=-math.pi, hi=math.pi), unit="rad",
                                doc="the desired heading minus the robot's heading (θdes − θ), wrapped")
    tick_ms: float = wire(Float(lo=0.0), unit="ms", doc="how long the last control tick took")
    mpc_solve_ms: float = wire(Float(lo=0.0), unit="ms", doc="how long the last MPC solve took")
    qp_fallbacks: int = wire(Int(lo=0), doc="solves that failed and fell back, since start")
    late_ticks: int = wire(Int(lo=0), doc="commands sent after their deadline, since start")
    missed_ticks: int = wire(Int(lo=0), doc="ticks that got no command at all, since start")
    fell: bool = wire(Bool(), doc="whether the robot has fallen")
    state: str = wire(Text(MAX_STATE_TEXT), doc='a short label for humans, e.g. "walking"')
