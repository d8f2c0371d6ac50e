"""The world's side of its external robots: their poses off the wire, and what it publishes
and answers about them.

`TrackedRobots` subscribes to `pose/*` (the poses wait in a Zenoh channel; the world's loop
drains it once per tick and while it waits), checks every pose (`world_sim.external`), and
gives the world per tick: the planar pose of each robot that is tracked (for the sensing
snapshot and the capture test), the reason each other one is lost, falls seen in the
tracked torso pose, and a `RobotState` per robot with a pose for the world state.

An external robot's `RobotState` has what a tracker measures: the torso's pose. Like the
template bodies' (world_sim.templates), its centre of mass is the torso's ground point at
the torso's height and its soles are drawn either side of the torso, half the nominal step
width out; it has no link poses (the recorder draws the torso). A robot that is lost keeps
its last pose in the world state (where it was last seen); before its first pose it is
not in it.

`NoBodies` is the physics of a world that simulates no robot at all (every robot external):
it keeps the time and the obstacles' bookkeeping, which is empty.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import zenoh

from messages import nao
from messages.body import JointCommand
from messages.errors import WireError
from messages.keys import Keys, Kind
from messages.runtime import DropCounter, ready
from messages.tracking import TrackedPose
from messages.world import RobotState, WorldState
from world_sim.external import PoseTrack, TrackLimits
from world_sim.oracle import Pose
from world_sim.scenario import Scenario

log = logging.getLogger("world")

POSES_HELD = 4096  # in the channel between two drains: many seconds of every source at 83 Hz


class TrackedRobots:
    """Every external robot's `PoseTrack`, fed from `pose/*`."""

    def __init__(self, robots: tuple[str, ...], limits: TrackLimits, drops: DropCounter) -> None:
        self.robots = robots
        self.tracks = {robot: PoseTrack(robot, limits) for robot in robots}
        self.drops = drops
        self._channel = None
        self._robot_of_key: dict[str, str] = {}
        self.started = False  # poses count from the episode's start: before it, they are only noted
        self.seen_before_start: set[str] = set()
        self.lost_ticks = dict.fromkeys(robots, 0)

    def declare(self, session: zenoh.Session, keys: Keys) -> None:
        if not self.robots:
            return
        self._robot_of_key = {keys.pose(robot): robot for robot in self.robots}
        self._channel = session.declare_subscriber(keys.every(Kind.POSE), zenoh.handlers.FifoChannel(POSES_HELD))

    def drain(self, world_time: float) -> None:
        """Every pose that has come, checked against its robot's track at ``world_time``."""
        if self._channel is None:
            return
        for sample in ready(self._channel):
            self._take(sample, world_time)

    def _take(self, sample: zenoh.Sample, world_time: float) -> None:
        key = str(sample.key_expr)
        robot = self._robot_of_key.get(key)
        if robot is None:
            self.drops.drop("pose", key, "no external robot of this episode has this key")
            return
        try:
            pose = TrackedPose.decode(sample.payload.to_bytes())
        except WireError as exc:
            self.drops.drop("pose", key, str(exc))
            return
        if not self.started:
            self.seen_before_start.add(robot)
            return
        refusal = self.tracks[robot].offer(pose, world_time)
        if refusal is not None:
            self.drops.drop("pose", key, refusal)

    def all_seen(self) -> bool:
        """Before the start: whether every external robot's source has sent a pose."""
        return self.seen_before_start >= set(self.robots)

    def newest_time(self, robot: str) -> float:
        """The world time of ``robot``'s newest accepted pose (−inf before the first)."""
        return self.tracks[robot].last_world_time

    def update(self, world_time: float) -> tuple[dict[str, Pose], dict[str, str]]:
        """At ``world_time``: the pose of every tracked robot and the reason of every lost one."""
        poses, lost = {}, {}
        for robot, track in self.tracks.items():
            reason = track.update(world_time)
            if reason is None:
                poses[robot] = track.pose()  # type: ignore[assignment]
            else:
                lost[robot] = reason
                self.lost_ticks[robot] += 1
        return poses, lost

    def fall_reasons(self, tracked: dict[str, Pose]) -> dict[str, str | None]:
        return {robot: self.tracks[robot].fall_reason() for robot in tracked}

    def states(self) -> tuple[RobotState, ...]:
        states = []
        for robot, track in self.tracks.items():
            if track.last is None:
                continue
            base = track.last.base_pose
            pose = track.pose()
            assert pose is not None
            c, s = math.cos(pose.yaw), math.sin(pose.yaw)
            half = nao.STEP_WIDTH / 2
            states.append(RobotState(
                name=robot, base_pose=base, com=np.array([pose.x, pose.y, float(base[2])]),
                left_sole=np.array([pose.x - s * half, pose.y + c * half, pose.yaw]),
                right_sole=np.array([pose.x + s * half, pose.y - c * half, pose.yaw])))
        return tuple(states)

    def summary(self, world_time: float) -> dict[str, object]:
        return {robot: {**track.summary(), "lost_ticks": self.lost_ticks[robot],
                        "lost_at_end": track.lost_reason(world_time)} for robot, track in self.tracks.items()}


class NoBodies:
    """The physics of a world whose robots are all external: time only."""

    fidelity = "mujoco"
    link_names: tuple[str, ...] = ()
    robots: tuple[str, ...] = ()

    def __init__(self, scenario: Scenario, fidelity: str) -> None:
        self.fidelity = fidelity
        self.period = scenario.control_period_s
        self.ticks = 0
        self.command_type = JointCommand  # never decoded: no robot's command comes to this world

    @property
    def time(self) -> float:
        return self.ticks * self.period

    def step(self) -> None:
        self.ticks += 1

    def poses(self) -> dict[str, Pose]:
        return {}

    def world_state(self, tick: int) -> WorldState:
        return WorldState(tick=tick, time=self.time, robots=())

    def obstacle_contacts(self) -> dict[str, int]:
        return {}

    def obstacle_clearance(self, robot: str) -> float:
        raise KeyError(robot)

    def fall_reason(self, robot: str) -> str | None:
        raise KeyError(robot)


__all__ = ["NoBodies", "TrackedRobots"]
