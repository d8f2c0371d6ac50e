"""The world's ground truth and the episode around it (world → recorder, metrics), and how
far the episode has come (world → a run's launcher, at a low rate).

Only these messages hold world coordinates; no agent may use them to act. World frame:
z up, origin and x axis as the scenario defines them. A base pose is
[x, y, z, qw, qx, qy, qz] (m, unit quaternion, scalar first as MuJoCo's); a planar pose is
[x, y, theta] (m, m, rad; theta is the yaw).
"""

from __future__ import annotations

import math

import numpy as np

from messages.codec import Message, Record, message, record
from messages.fields import Array, Choice, Float, Int, Name, Nested, Optional, Text, TupleOf, wire
from messages.frames import PLANAR_POSE, PLANAR_POSE_UNITS, SPATIAL_POSE, SPATIAL_POSE_UNITS, XYZ
from messages.telemetry import ROLES

FIDELITIES: tuple[str, ...] = ("unicycle", "lip", "mujoco")
CLOCK_MODES: tuple[str, ...] = ("lockstep", "realtime")
OBSTACLE_KINDS: tuple[str, ...] = ("box", "cylinder")
# What an EpisodeEvent may report, and what each means.
EVENT_KINDS: dict[str, str] = {
    "start": "the episode's first tick",
    "capture": "a pursuer came within the capture radius of an evader",
    "fall": "a robot fell",
    "evasion_start": "an evader saw a pursuer and began running",
    "evasion_end": "an evader stopped running",
    "deadline_miss": "lockstep: a robot's command did not arrive in time",
    "robot_lost": "a robot's process disappeared (its liveliness token went away)",
    "pose_lost": "an external robot's pose is not known: its pose source stopped, jumped or came from the future",
    "pose_found": "an external robot's pose is trusted again",
    "end": "the episode's last tick",
}

MAX_ROBOTS = 8
MAX_LINKS = 64
MAX_OBSTACLES = 256
MAX_DETAIL_TEXT = 256
QUATERNION_NORM_TOLERANCE = 1e-6


@record
class RobotState(Record):
    """One robot's ground truth in a WorldState."""

    name: str = wire(Name(), doc="the robot")
    base_pose: np.ndarray = wire(Array(7), unit=SPATIAL_POSE_UNITS, frame="world", axes=(SPATIAL_POSE,),
                                 doc="the torso's position and orientation")
    com: np.ndarray = wire(Array(3), unit="m", frame="world", axes=(XYZ,), doc="the whole-body centre of mass")
    left_sole: np.ndarray = wire(Array(3), unit=PLANAR_POSE_UNITS, frame="world", axes=(PLANAR_POSE,),
                                 doc="planar pose of the left sole")
    right_sole: np.ndarray = wire(Array(3), unit=PLANAR_POSE_UNITS, frame="world", axes=(PLANAR_POSE,),
                                  doc="planar pose of the right sole")
    # The link names are static, so they travel once (EpisodeInfo) rather than every tick.
    link_poses: np.ndarray | None = wire(
        Optional(Array(None, 7, max_rows=MAX_LINKS)), unit=SPATIAL_POSE_UNITS, frame="world",
        axes=(None, SPATIAL_POSE), doc="every link's pose like base_pose, one row per EpisodeInfo.link_names entry")

    def _check_invariants(self) -> None:
        """base_pose's quaternion has norm 1 (within 1e-6)."""
        norm = math.sqrt(sum(q * q for q in self.base_pose[3:].tolist()))
        if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
            raise self._reject("base_pose[3:7]", f"quaternion of norm {norm:.6g}, expected 1")


@message
class WorldState(Message):
    """The ground truth of one tick: every robot where it really is."""

    tick: int = wire(Int(lo=0), doc="the control tick")
    time: float = wire(Float(lo=0.0), unit="s", doc="sim time")
    robots: tuple[RobotState, ...] = wire(TupleOf(Nested(RobotState), MAX_ROBOTS), doc="every robot of the episode")

    def _check_invariants(self) -> None:
        """No two robots have the same name."""
        _reject_duplicates(self, "robots", [robot.name for robot in self.robots])


@message
class WorldProgress(Message):
    """How far the episode has come, every few ticks and at its last: what a run's progress
    line shows, so that its launcher needs no ground truth per tick."""

    tick: int = wire(Int(lo=0), doc="the control tick")
    time: float = wire(Float(lo=0.0), unit="s", doc="sim time")
    distance: float | None = wire(
        Optional(Float(lo=0.0)), unit="m",
        doc="the closest any pursuer is to any evader at that tick, torso to torso in the floor plane "
            "(the capture rule's distance); nil when no such pair is known")


@record
class RobotEntry(Record):
    """One robot of an episode."""

    name: str = wire(Name(), doc="the robot, as its keys name it")
    role: str = wire(Choice(ROLES), doc="its role in the game")


@record
class Obstacle(Record):
    """One obstacle of an episode: a box or an upright cylinder standing on the floor."""

    kind: str = wire(Choice(OBSTACLE_KINDS), doc="its shape")
    pose: np.ndarray = wire(Array(3), unit=PLANAR_POSE_UNITS, frame="world", axes=(PLANAR_POSE,),
                            doc="planar pose of its centre")
    half_extents: np.ndarray = wire(Array(3, lo=0.0), unit="m", frame="obstacle", axes=(XYZ,),
                                    doc="half sizes of its bounding box; a cylinder's are (radius, radius, half height)")

    def _check_invariants(self) -> None:
        """A cylinder's first two half extents are equal (its radius)."""
        if self.kind == "cylinder" and self.half_extents[0] != self.half_extents[1]:
            raise self._reject("half_extents", "a cylinder's first two half extents are its radius, twice")


@message
class EpisodeInfo(Message):
    """Everything static about an episode, published once at its start (and on request)."""

    scenario: str = wire(Text(64), doc="the scenario's name")
    seed: int = wire(Int(lo=0), doc="the scenario's seed (of the sensing noise, unless the scenario names another)")
    fidelity: str = wire(Choice(FIDELITIES), doc="what the world simulates: a unicycle, a LIP, or the NAO in MuJoCo")
    clock: str = wire(Choice(CLOCK_MODES), doc="lockstep (the world waits for every command) or realtime")
    control_period: float = wire(Float(lo=1e-4, hi=1.0), unit="s", doc="the time between two ticks")
    capture_radius: float = wire(Float(lo=1e-3, hi=100.0), unit="m",
                                 doc="a pursuer this close to an evader (torso to torso) captures it")
    robots: tuple[RobotEntry, ...] = wire(TupleOf(Nested(RobotEntry), MAX_ROBOTS), doc="every robot of the episode")
    obstacles: tuple[Obstacle, ...] = wire(TupleOf(Nested(Obstacle), MAX_OBSTACLES), doc="every obstacle")
    link_names: tuple[str, ...] = wire(TupleOf(Name(), MAX_LINKS), doc="the rows of RobotState.link_poses")

    def _check_invariants(self) -> None:
        """No two robots and no two link names are the same."""
        _reject_duplicates(self, "robots", [robot.name for robot in self.robots])
        _reject_duplicates(self, "link_names", list(self.link_names))


@message
class EpisodeEvent(Message):
    """Something that happened in the episode."""

    kind: str = wire(Choice(EVENT_KINDS), doc="what happened")
    tick: int = wire(Int(lo=0), doc="the tick it happened at")
    time: float = wire(Float(lo=0.0), unit="s", doc="sim time")
    detail: str = wire(Text(MAX_DETAIL_TEXT), doc='for humans, e.g. "red caught blue at 0.41 m"')
    robot: str | None = wire(Optional(Name()), doc="the robot it concerns, if any")


def _reject_duplicates(owner: Record, path: str, names: list[str]) -> None:
    seen: set[str] = set()
    for index, name in enumerate(names):
        if name in seen:
            raise owner._reject(f"{path}[{index}]", f"duplicate name {name!r}")
        seen.add(name)
