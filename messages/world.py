"""The world's ground truth and the episode around it (world → recorder, metrics).

Only these messages hold world coordinates; no agent may use them to act. World frame:
z up, origin and x axis as the scenario defines them. A base pose is
[x, y, z, qw, qx, qy, qz] (m, unit quaternion, scalar first as MuJoCo's); a planar pose is
[x, y, yaw] (m, m, rad).
"""

from __future__ import annotations

import math

import numpy as np

from messages.codec import Message, Record, message, record
from messages.fields import Array, Choice, Float, Int, Name, Nested, Optional, Text, TupleOf, wire
from messages.telemetry import ROLES

FIDELITIES: tuple[str, ...] = ("unicycle", "lip", "mujoco")
CLOCK_MODES: tuple[str, ...] = ("lockstep", "realtime")
OBSTACLE_KINDS: tuple[str, ...] = ("box", "cylinder")
EVENT_KINDS: tuple[str, ...] = (
    "start",  # the episode's first tick
    "capture",  # a pursuer came within the capture radius of an evader
    "fall",
    "evasion_start",  # an evader saw a pursuer and began running
    "evasion_end",
    "deadline_miss",  # lockstep: a robot's command did not arrive in time
    "robot_lost",  # a robot's process disappeared (its liveliness token went away)
    "end",
)

MAX_ROBOTS = 8
MAX_LINKS = 64
MAX_OBSTACLES = 256
MAX_DETAIL_TEXT = 256
QUATERNION_NORM_TOLERANCE = 1e-6


@record
class RobotState(Record):
    name: str = wire(Name())
    base_pose: np.ndarray = wire(Array(7))  # torso: [x, y, z, qw, qx, qy, qz]
    com: np.ndarray = wire(Array(3))  # m, whole-body centre of mass
    left_sole: np.ndarray = wire(Array(3))  # planar pose
    right_sole: np.ndarray = wire(Array(3))  # planar pose
    # (K, 7) rows like base_pose, in the order of EpisodeInfo.link_names; the names are
    # static, so they travel once rather than every tick.
    link_poses: np.ndarray | None = wire(Optional(Array(None, 7, max_rows=MAX_LINKS)))

    def _check_invariants(self) -> None:
        norm = math.sqrt(sum(q * q for q in self.base_pose[3:].tolist()))
        if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
            raise self._reject("base_pose[3:7]", f"quaternion of norm {norm:.6g}, expected 1")


@message
class WorldState(Message):
    tick: int = wire(Int(lo=0))
    time: float = wire(Float(lo=0.0))  # s, sim time
    robots: tuple[RobotState, ...] = wire(TupleOf(Nested(RobotState), MAX_ROBOTS))

    def _check_invariants(self) -> None:
        _reject_duplicates(self, "robots", [robot.name for robot in self.robots])


@record
class RobotEntry(Record):
    name: str = wire(Name())
    role: str = wire(Choice(ROLES))


@record
class Obstacle(Record):
    kind: str = wire(Choice(OBSTACLE_KINDS))
    pose: np.ndarray = wire(Array(3))  # planar pose of its centre, standing on the floor
    # Of its bounding box in its own frame (m); a cylinder's are (radius, radius, half height).
    half_extents: np.ndarray = wire(Array(3, lo=0.0))

    def _check_invariants(self) -> None:
        if self.kind == "cylinder" and self.half_extents[0] != self.half_extents[1]:
            raise self._reject("half_extents", "a cylinder's first two half extents are its radius, twice")


@message
class EpisodeInfo(Message):
    """Everything static about an episode, published once at its start (and on request)."""

    scenario: str = wire(Text(64))
    seed: int = wire(Int(lo=0))
    fidelity: str = wire(Choice(FIDELITIES))
    clock: str = wire(Choice(CLOCK_MODES))
    control_period: float = wire(Float(lo=1e-4, hi=1.0))  # s
    capture_radius: float = wire(Float(lo=1e-3, hi=100.0))  # m
    robots: tuple[RobotEntry, ...] = wire(TupleOf(Nested(RobotEntry), MAX_ROBOTS))
    obstacles: tuple[Obstacle, ...] = wire(TupleOf(Nested(Obstacle), MAX_OBSTACLES))
    link_names: tuple[str, ...] = wire(TupleOf(Name(), MAX_LINKS))  # rows of RobotState.link_poses

    def _check_invariants(self) -> None:
        _reject_duplicates(self, "robots", [robot.name for robot in self.robots])
        _reject_duplicates(self, "link_names", list(self.link_names))


@message
class EpisodeEvent(Message):
    kind: str = wire(Choice(EVENT_KINDS))
    tick: int = wire(Int(lo=0))
    time: float = wire(Float(lo=0.0))  # s, sim time
    detail: str = wire(Text(MAX_DETAIL_TEXT))  # for humans: "red caught blue at 0.41 m"
    robot: str | None = wire(Optional(Name()))  # the robot it concerns, if any


def _reject_duplicates(owner: Record, path: str, names: list[str]) -> None:
    seen: set[str] = set()
    for index, name in enumerate(names):
        if name in seen:
            raise owner._reject(f"{path}[{index}]", f"duplicate name {name!r}")
        seen.add(name)
