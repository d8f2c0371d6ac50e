"""What an agent reports about itself (agent → recorder, launcher): its plan and its state.

Poses are in the agent's own odometry frame, named by ``Plan.frame``: an agent never knows
world coordinates. Planar poses are [x, y, theta] in m, m, rad.
"""

from __future__ import annotations

import math

import numpy as np

from messages.codec import Message, message
from messages.fields import Array, Bool, Choice, Float, Int, Name, Optional, Text, wire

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

    robot: str = wire(Name())
    tick: int = wire(Int(lo=0))
    time: float = wire(Float(lo=0.0))  # s, of the Proprioception this plan answers
    frame: str = wire(Name())  # id of the odometry frame every pose below is expressed in
    footsteps: np.ndarray = wire(Array(None, 3, max_rows=MAX_FOOTSTEPS))  # (M, 3) planned, in stepping order
    support_foot: np.ndarray = wire(Array(3))  # pose of the current support sole
    support_side: str = wire(Choice(SIDES))
    com_prediction: np.ndarray = wire(Array(None, 2, max_rows=MAX_PREVIEW_SAMPLES))  # (N, 2) m, MPC preview
    zmp_prediction: np.ndarray = wire(Array(None, 2, max_rows=MAX_PREVIEW_SAMPLES))  # (N, 2) m, MPC preview
    com_estimate: np.ndarray = wire(Array(3))  # m, [x, y, z]
    measured_zmp: np.ndarray | None = wire(Optional(Array(2)))  # m, from the foot forces when they exist
    # The obstacle constraint (9) of this tick, when an obstacle is sensed: footsteps must
    # satisfy normal · (f − point) ≥ 0; [normal x, normal y, point x, point y].
    forbidden_half_plane: np.ndarray | None = wire(Optional(Array(4)))
    # The support polygon of this tick (support sole, or both soles' hull in double support).
    support_region: np.ndarray | None = wire(Optional(Array(None, 2, max_rows=MAX_REGION_CORNERS)))


@message
class Status(Message):
    """The agent's health and behaviour at one tick (a few Hz is enough for a launcher)."""

    robot: str = wire(Name())
    tick: int = wire(Int(lo=0))
    time: float = wire(Float(lo=0.0))  # s
    role: str = wire(Choice(ROLES))
    evading: bool = wire(Bool())  # an evader currently running from a pursuer in sight
    commanded_speed: float = wire(Float())  # m/s, forward (v)
    commanded_turn_rate: float = wire(Float())  # rad/s, about z (omega)
    heading_error: float = wire(Float(lo=-math.pi, hi=math.pi))  # rad
    tick_ms: float = wire(Float(lo=0.0))  # ms the last control tick took
    mpc_solve_ms: float = wire(Float(lo=0.0))  # ms the last MPC solve took
    qp_fallbacks: int = wire(Int(lo=0))  # solves that failed and fell back, since start
    late_ticks: int = wire(Int(lo=0))  # commands sent after their deadline, since start
    missed_ticks: int = wire(Int(lo=0))  # ticks that got no command at all, since start
    fell: bool = wire(Bool())
    state: str = wire(Text(MAX_STATE_TEXT))  # short label for humans, e.g. "walking"
