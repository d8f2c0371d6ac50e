"""`pursuit pose-relay`: a tracker's poses, as lines of text, onto the wire as `TrackedPose`.

A motion-capture system or an overhead camera rarely speaks Zenoh; most can write one line
per measurement. The relay reads such lines from stdin or from UDP datagrams (one or more
lines per datagram) and publishes each as `TrackedPose` on `pose/<robot>`:

    robot,t,x,y,z,qw,qx,qy,qz     the torso's full pose: position (m) and unit quaternion
    robot,t,x,y,yaw               a planar tracker: z is --torso-height, the torso upright

in the world frame (the scenario's: z up, x and origin where its file puts them), ``t``
the measurement's time in seconds on the tracker's clock (any origin: the world anchors it
at its first pose, see world_sim.external). An empty ``t`` stamps the line with the relay's
own clock when it reads it. Spaces around fields are ignored; so are blank lines and lines
starting with ``#``. A quaternion is normalised if its norm is within 1 % of 1.

Nothing read is trusted: a line that is not one of the two forms, has a value that is not
a finite number, names a robot the relay was not told to relay (``--robot``), or holds a
quaternion far from unit length is counted by its reason and logged (the first few), and
the relay goes on. With a planar tracker the world cannot see a fall in the pose (the torso
is taken as upright): the bridge's own fall detection still holds the robot.

Without a tracker (``--odometry``), the robot's own odometry is its pose source: the relay
reads the robot's `Plan` on `plan/<robot>` (its agent's odometry frame) and anchors that frame
at the robot's start pose from the scenario, at the first plan (`OdometryPoses`): the torso
is taken at the CoM estimate's ground point, headed as the support foot, at the CoM
estimate's height, upright. It drifts as odometry does; `odometry_drift` measures the drift
against a ground truth (lola-sim's trace) when there is one. ``record`` keeps every pose
published, for that.

Pure parsing here (`parse_line`, `OdometryPoses`); `run_relay` adds the I/O.
"""

from __future__ import annotations

import logging
import math
import os
import select
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

import numpy as np
import zenoh

from messages.angles import wrap_angle, yaw_of_quaternion
from messages.errors import WireError
from messages.keys import Keys
from messages.names import name_problem
from messages.runtime import MSGPACK, DropCounter, stop_on_signals
from messages.telemetry import Plan
from messages.tracking import MAX_SOURCE_TEXT, TrackedPose
from world_sim.oracle import Pose

log = logging.getLogger("pose-relay")

DEFAULT_TORSO_HEIGHT = 0.30  # m, a NAO's torso origin in the stand pose (knees bent)
QUATERNION_SLACK = 0.01
POLL_S = 0.1
DATAGRAM_BYTES = 65536


class LineError(ValueError):
    """A line that is not a pose; the text says why."""


@dataclass(frozen=True)
class RelayOptions:
    robots: tuple[str, ...]
    session: str
    source: str = "pose-relay"
    udp: str | None = None  # HOST:PORT to listen on; None: stdin (unless odometry)
    torso_height: float = DEFAULT_TORSO_HEIGHT
    odometry: Mapping[str, Pose] | None = None  # robot -> start pose: poses from its plan, not from lines
    record: Path | None = None  # write every pose published here (.npz) at the end

    def __post_init__(self) -> None:
        if not self.robots:
            raise ValueError("at least one robot to relay")
        for robot in self.robots:
            problem = name_problem(robot)
            if problem is not None:
                raise ValueError(f"robot {robot!r}: {problem}")
        if not 0.0 < len(self.source) <= MAX_SOURCE_TEXT:
            raise ValueError(f"source: 1 to {MAX_SOURCE_TEXT} characters")
        if not (math.isfinite(self.torso_height) and 0.0 < self.torso_height < 2.0):
            raise ValueError(f"torso_height must be in (0, 2) m, got {self.torso_height!r}")
        if self.odometry is not None and set(self.odometry) != set(self.robots):
            raise ValueError("odometry: a start pose for every robot relayed")
        if self.odometry is not None and self.udp is not None:
            raise ValueError("odometry or UDP, not both")


def parse_line(line: str, robots: tuple[str, ...], now: float, source: str,
               torso_height: float = DEFAULT_TORSO_HEIGHT) -> TrackedPose | None:
    """The pose in ``line`` (see the module's docstring), None for a blank line or a comment;
    `LineError` for anything else. ``now``: the time of a line with an empty ``t``."""
    text = line.strip()
    if not text or text.startswith("#"):
        return None
    fields = [part.strip() for part in text.split(",")]
    if len(fields) not in (5, 9):
        raise LineError(f"{len(fields)} fields, expected 5 (robot,t,x,y,yaw) or 9 (robot,t,x,y,z,qw,qx,qy,qz)")
    robot = fields[0]
    if robot not in robots:
        raise LineError(f"robot {robot!r} is not relayed here (relaying {', '.join(robots)})")
    t = now if fields[1] == "" else _number("t", fields[1])
    if t < 0:
        raise LineError(f"t: {t!r} is negative")
    values = [_number(name, value) for name, value in zip(("x", "y", "z", "qw", "qx", "qy", "qz")
                                                          if len(fields) == 9 else ("x", "y", "yaw"), fields[2:])]
    if len(fields) == 5:
        x, y, yaw = values
        pose = np.array([x, y, torso_height, math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    else:
        pose = np.array(values)
        norm = float(np.linalg.norm(pose[3:]))
        if abs(norm - 1.0) > QUATERNION_SLACK:
            raise LineError(f"quaternion of norm {norm:.4g}, expected 1")
        pose[3:] /= norm
    try:
        return TrackedPose(robot=robot, time=t, base_pose=pose, source=source)
    except WireError as exc:
        raise LineError(str(exc)) from None


def _number(name: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise LineError(f"{name}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise LineError(f"{name}: {text!r} is not finite")
    return value


class OdometryPoses:
    """One robot's odometry as world poses, anchored at its start pose by its first plan."""

    def __init__(self, robot: str, start: Pose, source: str) -> None:
        self.robot, self.start, self.source = robot, start, source
        self.frame: str | None = None
        self.anchor: Pose | None = None  # the odometry frame's origin in the world

    def pose(self, plan: Plan) -> TrackedPose:
        x, y = float(plan.com_estimate[0]), float(plan.com_estimate[1])
        yaw = float(plan.support_foot[2])
        if self.anchor is None or plan.frame != self.frame:  # a new frame (the agent restarted): anchor again
            self.frame = plan.frame
            theta = wrap_angle(self.start.yaw - yaw)
            c, s = math.cos(theta), math.sin(theta)
            self.anchor = Pose(self.start.x - (c * x - s * y), self.start.y - (s * x + c * y), theta)
            log.info("pose-relay: %s's odometry frame %r anchored at its start (%.3f, %.3f, %.3f)", self.robot,
                     plan.frame, self.start.x, self.start.y, self.start.yaw)
        a = self.anchor
        c, s = math.cos(a.yaw), math.sin(a.yaw)
        heading = wrap_angle(a.yaw + yaw)
        base = np.array([a.x + c * x - s * y, a.y + s * x + c * y, float(plan.com_estimate[2]),
                         math.cos(heading / 2), 0.0, 0.0, math.sin(heading / 2)])
        return TrackedPose(robot=self.robot, time=plan.time, base_pose=base, source=self.source)


def odometry_drift(odometry: Path, truth: Path) -> dict[str, float] | None:
    """How far the odometry poses (a relay's ``record``) were from the truth (lola-sim's
    trace, on the same body clock: the bridge stamps cycle k with lola-sim's time of cycle
    k): position error at the end, its largest and mean (m), heading error at the end (rad),
    and the end error per metre walked. None when either file has no poses."""
    try:
        odo, true = np.load(odometry), np.load(truth)
    except OSError:
        return None
    t, poses = odo["time"], odo["pose"]
    truth_t, truth_poses = true["time"], true["base_pose"]
    if not len(t) or not len(truth_t):
        return None
    rows = np.clip(np.searchsorted(truth_t, t), 0, len(truth_t) - 1)
    error = np.hypot(*(poses[:, :2] - truth_poses[rows, :2]).T)
    walked = float(np.sum(np.hypot(*np.diff(truth_poses[rows, :2], axis=0).T))) if len(rows) > 1 else 0.0
    heading = abs(wrap_angle(yaw_of_quaternion(poses[-1, 3:]) - yaw_of_quaternion(truth_poses[rows[-1], 3:])))
    return {"end_m": round(float(error[-1]), 4), "max_m": round(float(error.max()), 4),
            "mean_m": round(float(error.mean()), 4), "end_heading_rad": round(heading, 4),
            "walked_m": round(walked, 4), "end_per_m_walked": round(float(error[-1]) / walked, 4) if walked > 0 else None,
            "poses": int(len(t))}


@dataclass
class Relay:
    """Lines in, poses out, on an open session."""

    options: RelayOptions
    publish: Callable[[TrackedPose], None]
    clock: Callable[[], float] = time.monotonic
    counts: dict[str, int] = field(default_factory=lambda: {"lines": 0, "published": 0, "refused": 0})

    def __post_init__(self) -> None:
        self.drops = DropCounter(log, "pose-relay")
        self.kept: list[tuple[float, np.ndarray]] = []

    def write_record(self) -> None:
        path = self.options.record
        if path is None:
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, time=np.array([t for t, _ in self.kept]),
                 pose=np.array([p for _, p in self.kept]).reshape(-1, 7))

    def published(self, pose: TrackedPose) -> None:
        self.publish(pose)
        self.counts["published"] += 1
        if self.options.record is not None:
            self.kept.append((pose.time, pose.base_pose))

    def line(self, text: str) -> None:
        self.counts["lines"] += 1
        try:
            pose = parse_line(text, self.options.robots, self.clock(), self.options.source, self.options.torso_height)
        except LineError as exc:
            self.counts["refused"] += 1
            self.drops.drop("line", text.strip()[:60], str(exc))
            return
        if pose is not None:
            self.published(pose)

    def summary(self) -> dict[str, object]:
        return {**self.counts, "dropped": self.drops.counts()}


def _read_stdin(relay: Relay, stop: threading.Event, fd: int = 0) -> None:
    """Lines from ``fd`` until it ends or ``stop``; read in chunks (a signal is noticed
    between two, whether or not a line is coming)."""
    pending = b""
    while not stop.is_set():
        ready, _, _ = select.select([fd], [], [], POLL_S)
        if not ready:
            continue
        data = os.read(fd, DATAGRAM_BYTES)
        if not data:
            break
        *lines, pending = (pending + data).split(b"\n")
        for line in lines:
            relay.line(line.decode("utf-8", errors="replace"))
    if pending and not stop.is_set():
        relay.line(pending.decode("utf-8", errors="replace"))


def _read_udp(relay: Relay, address: str, stop: threading.Event) -> None:
    host, _, port = address.rpartition(":")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((host or "0.0.0.0", int(port)))
        log.info("pose-relay: reading UDP on %s:%s", host or "0.0.0.0", port)
        while not stop.is_set():
            ready, _, _ = select.select([sock], [], [], POLL_S)
            if not ready:
                continue
            data, _ = sock.recvfrom(DATAGRAM_BYTES)
            for text in data.decode("utf-8", errors="replace").splitlines():
                relay.line(text)
    finally:
        sock.close()


def run_relay(options: RelayOptions, session: zenoh.Session, stop: threading.Event | None = None) -> dict[str, object]:
    """Relay until the input ends (stdin) or ``stop`` (a signal); the summary."""
    stop = stop or threading.Event()
    keys = Keys(options.session)
    publishers = {robot: session.declare_publisher(keys.pose(robot), encoding=MSGPACK,
                                                   congestion_control=zenoh.CongestionControl.DROP)
                  for robot in options.robots}
    relay = Relay(options, lambda pose: publishers[pose.robot].put(pose.encode()))
    with stop_on_signals(stop, log):
        if options.odometry is not None:
            _relay_odometry(relay, session, keys, options.odometry, stop)
        elif options.udp is not None:
            _read_udp(relay, options.udp, stop)
        else:
            _read_stdin(relay, stop)
    relay.write_record()
    return relay.summary()


def _relay_odometry(relay: Relay, session: zenoh.Session, keys: Keys, starts: Mapping[str, Pose],
                    stop: threading.Event) -> None:
    """Each robot's plans → its odometry poses, until ``stop``."""
    sources = {keys.plan(robot): OdometryPoses(robot, start, relay.options.source) for robot, start in starts.items()}
    channels = [session.declare_subscriber(key, zenoh.handlers.FifoChannel(256)) for key in sources]
    while not stop.is_set():
        idle = True
        for channel in channels:
            sample = channel.try_recv()
            if sample is None:
                continue
            idle = False
            key = str(sample.key_expr)
            try:
                plan = Plan.decode(sample.payload.to_bytes())
                if plan.robot != sources[key].robot:
                    raise WireError("Plan", "robot", f"names {plan.robot!r}")
                relay.published(sources[key].pose(plan))
            except WireError as exc:
                relay.counts["refused"] += 1
                relay.drops.drop("plan", key, str(exc))
        if idle:
            time.sleep(0.002)


__all__ = ["LineError", "Relay", "RelayOptions", "parse_line", "run_relay"]
