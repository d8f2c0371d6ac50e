"""`pursuit lola-sim`: a simulated NAO that speaks LoLA, the robot's side of the socket, so
that the bridge and the whole real-robot path run on a machine without a robot.

It serves the Unix socket a NAO v6 serves (`/tmp/robocup` by default) to one client at a
time, with one MuJoCo NAO (`world_sim.lola_body`) behind it. Per cycle k:

    sensor packet k (the robot now) ──► client
    12 ms of physics with the targets in force: the packet that answered cycle k−1
    the client's answer to cycle k ──► in force from cycle k+1 (one cycle late, as LoLA)

Real time (`clock="realtime"`): a cycle every 12 ms of wall time whether or not the client
answered. An answer that is late (it comes after its cycle's slot) or missing leaves the
previous targets in force, as on the robot; several in one slot: the newest wins. The
physics runs from the first client's connection on; when a client leaves, the robot keeps
its last targets and the physics keeps running until another connects.
Lockstep (`clock="lockstep"`): each cycle waits for the client's answer (at most
`answer_timeout_s`) before the next: deterministic, for tests. Without a client the
physics waits.

The ground truth (the torso's pose, as a tracker would measure it) goes out as
`TrackedPose` on `pose/<robot>` every `pose_every` cycles (by default every cycle:
83⅓ Hz, a motion-capture system's rate), unless another source has that key
(`publish_pose=False`, e.g. the robot's odometry: the trace still holds the truth). `trace` writes every cycle's truth at the end: the
targets and stiffness in force, the joints' true angles, the torso's tilt and pose, the
chest button, whether the client answered, and how far inside its sole the true CoP was
when the robot stood on one foot (NaN else); that is what tests check the bridge's safety
behaviour and the walk against. The summary says how often the CoP was inside the sole on
one foot (`cop_inside_fraction`, at least `COP_MARGIN` from its edges).
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import select
import socket
import stat
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zenoh

from messages.errors import WireError
from messages.keys import Keys
from messages.lola import (
    ACTUATOR_PACKET, CYCLE_S, SOCKET_PATH, LolaConfig, PacketStream, actuators_from_map, pack_sensors,
)
from messages.robot import FOOT_NAMES, N_JOINTS
from messages.tracking import TrackedPose
from world_sim.contacts import COP_MARGIN, TOUCH_FORCE, foot_pressures, sole_margin
from world_sim.lola_body import LolaBody, Press, Push, SensorNoise, lola_scenario
from messages.runtime import MSGPACK, stop_on_signals
from world_sim.scenario import Scenario
from world_sim.zenoh_session import load_config, open_session

log = logging.getLogger("lola-sim")

CLOCKS = ("realtime", "lockstep")
POLL_S = 0.05  # how often a wait looks at the stop flag
RECV_BYTES = 65536
SOURCE = "lola-sim"
MAX_LAG_CYCLES = 10  # real time: further behind than this, the schedule is re-anchored


@dataclass(frozen=True)
class LolaSimOptions:
    robot: str
    session: str
    socket_path: str = SOCKET_PATH
    clock: str = "realtime"
    scenario: Scenario | None = None  # obstacles and the robot's start; None: the origin, no obstacles
    seed: int = 0
    noise: SensorNoise = field(default_factory=SensorNoise)
    lola: LolaConfig = field(default_factory=LolaConfig)
    start_stiffness: float = 1.0  # in force before the first packet (a robot LoLA holds standing)
    hang_height: float | None = None  # m: the torso on a hanger at this height
    pushes: tuple[Push, ...] = ()
    presses: tuple[Press, ...] = ()
    duration_s: float | None = None  # of simulated time; None: until stopped
    answer_timeout_s: float = 10.0  # lockstep: how long a cycle waits for the answer
    pose_every: int = 1
    publish_pose: bool = True  # False: another pose source (the robot's odometry) has pose/<robot>
    trace: Path | None = None
    exit_when_client_leaves: bool = False
    config: Path | None = None
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    connect_retry_s: float = 10.0

    def __post_init__(self) -> None:
        if self.clock not in CLOCKS:
            raise ValueError(f"clock must be one of {', '.join(CLOCKS)}, got {self.clock!r}")
        if self.pose_every < 1:
            raise ValueError("pose_every must be at least 1")
        if not self.answer_timeout_s > 0:
            raise ValueError("answer_timeout_s must be positive")
        if self.duration_s is not None and not self.duration_s > 0:
            raise ValueError("duration_s must be positive")
        if not 0.0 <= self.start_stiffness <= 1.0:
            raise ValueError(f"start_stiffness must be in [0, 1], got {self.start_stiffness!r}")
        if self.hang_height is not None and not 0.0 < self.hang_height < 5.0:
            raise ValueError(f"the hanger's height must be in (0, 5) m, got {self.hang_height!r}")


class _Trace:
    """Every cycle's truth, kept in memory and written as one .npz at the end."""

    def __init__(self) -> None:
        self.rows: dict[str, list] = {name: [] for name in (
            "tick", "time", "target", "stiffness", "joint_position", "tilt", "base_pose", "chest", "answered",
            "cop_margin")}

    def add(self, **values: object) -> None:
        for name, value in values.items():
            self.rows[name].append(np.array(value, copy=True) if isinstance(value, np.ndarray) else value)

    def write(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {name: np.array(values) for name, values in self.rows.items()}
        if not len(arrays["tick"]):
            arrays["target"] = np.zeros((0, N_JOINTS))
            arrays["stiffness"] = np.zeros((0, N_JOINTS))
            arrays["joint_position"] = np.zeros((0, N_JOINTS))
            arrays["base_pose"] = np.zeros((0, 7))
        np.savez(path, **arrays)


class LolaSim:
    """The server on a bound socket and an open session, until ``stop``."""

    def __init__(self, options: LolaSimOptions, session: zenoh.Session, server: socket.socket | None,
                 stop: threading.Event) -> None:
        """``server``: the bound socket, or None to be set before `run`."""
        self.options = options
        self.stop = stop
        self.server = server
        scenario = lola_scenario(options.robot, options.scenario)
        self.body = LolaBody(options.robot, scenario, options.lola, options.noise, options.seed,
                             options.start_stiffness, options.hang_height, options.pushes, options.presses)
        self.keys = Keys(options.session)
        self._pose = session.declare_publisher(self.keys.pose(options.robot), encoding=MSGPACK,
                                               congestion_control=zenoh.CongestionControl.DROP)
        self.trace = _Trace() if options.trace is not None else None
        self.client: socket.socket | None = None
        self._stream = PacketStream(ACTUATOR_PACKET)
        self.counts = {"cycles": 0, "answered": 0, "missed": 0, "late_or_extra": 0, "bad_packets": 0,
                       "clients": 0, "poses": 0}
        self.max_tilt = 0.0
        self.fell: str | None = None
        self.one_foot = {"cycles": 0, "cop_inside": 0}  # the truth's single support (`_judge_contacts`)

    # --- clients -------------------------------------------------------------------------

    def _accept(self, wait_s: float) -> bool:
        """Take a waiting client (waiting up to ``wait_s``); whether one is connected."""
        if self.client is not None:
            return True
        ready, _, _ = select.select([self.server], [], [], wait_s)
        if not ready:
            return False
        self.client, _ = self.server.accept()
        self._stream = PacketStream(ACTUATOR_PACKET)
        self.counts["clients"] += 1
        log.info("lola-sim %s: a client connected (cycle %d)", self.options.robot, self.body.cycles)
        return True

    def _drop_client(self, why: str) -> None:
        if self.client is not None:
            log.info("lola-sim %s: the client left (%s) at cycle %d; the last targets stay in force",
                     self.options.robot, why, self.body.cycles)
            self.client.close()
            self.client = None
            if self.options.exit_when_client_leaves:
                self.stop.set()

    def _send(self, payload: bytes) -> None:
        try:
            self.client.sendall(payload)  # type: ignore[union-attr]
        except OSError as exc:
            self._drop_client(f"send failed: {exc.strerror or exc}")

    def _receive(self, deadline: float, first_only: bool) -> bool:
        """Read answers until ``deadline`` (monotonic), or the first one when ``first_only``
        (a refused packet is an answer too: the client has had its say); the newest valid
        one goes in force next cycle. Whether a valid one came."""
        answered = False
        while self.client is not None and not self.stop.is_set():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                break
            ready, _, _ = select.select([self.client], [], [], min(remaining, POLL_S))
            if not ready:
                continue
            try:
                data = self.client.recv(RECV_BYTES)
            except OSError as exc:
                self._drop_client(f"receive failed: {exc.strerror or exc}")
                break
            if not data:
                self._drop_client("closed")
                break
            packets, refused = self._packets(data)
            for packet in packets:
                if answered:
                    self.counts["late_or_extra"] += 1
                self.body.apply(packet)
                answered = True
            if first_only and (packets or refused):
                break
        return answered

    def _idle_until(self, deadline: float) -> None:
        """Real time: the cycle's slot lasts until ``deadline`` even without a client (one
        may connect meanwhile)."""
        while not self.stop.is_set():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return
            if self.client is None:
                self._accept(min(remaining, POLL_S))
            else:
                time.sleep(min(remaining, POLL_S))

    def _packets(self, data: bytes) -> tuple[list, int]:
        """The valid actuator packets completed by ``data``, and how many were refused."""
        try:
            self._stream.feed(data)
            raws = list(self._stream.packets())
        except WireError as exc:
            self._bad(str(exc))
            return [], 1
        packets, refused = [], 0
        for raw in raws:
            try:
                packets.append(actuators_from_map(raw))
            except WireError as exc:
                self._bad(str(exc))
                refused += 1
        return packets, refused

    def _bad(self, reason: str) -> None:
        self.counts["bad_packets"] += 1
        if self.counts["bad_packets"] <= 5:
            log.warning("lola-sim %s: refused an actuator packet: %s", self.options.robot, reason)

    # --- the loop --------------------------------------------------------------------------

    def run(self) -> dict[str, object]:
        o = self.options
        lockstep = o.clock == "lockstep"
        while not self.stop.is_set() and not self._accept(POLL_S):
            pass
        anchor = time.monotonic()
        slot = 0  # real time: cycles since the anchor
        while not self.stop.is_set():
            if o.duration_s is not None and self.body.time >= o.duration_s - 1e-9:
                break
            if self.client is None:
                if lockstep:
                    if not self._accept(POLL_S):
                        continue
                else:
                    self._accept(0.0)
            if self.client is not None:
                self._send(pack_sensors(self.body.sensor_packet()))
            self._record_before_step()
            self.body.cycle()
            if lockstep:
                answered = self._receive(time.monotonic() + o.answer_timeout_s, first_only=True)
            else:
                slot += 1
                deadline = anchor + slot * CYCLE_S
                if time.monotonic() - deadline > MAX_LAG_CYCLES * CYCLE_S:  # a stalled machine
                    anchor, slot = time.monotonic(), 0
                    deadline = anchor
                answered = self._receive(deadline, first_only=False)
                self._idle_until(deadline)
            self.counts["answered" if answered else "missed"] += 1
            if self.trace is not None:
                self.trace.rows["answered"].append(answered)
            self.counts["cycles"] += 1
            self._after_step()
        if self.client is not None:
            self.client.close()
        if self.trace is not None and o.trace is not None:
            self.trace.write(o.trace)
        return self.summary()

    def _record_before_step(self) -> None:
        body = self.body
        tilt = body.tilt()
        self.max_tilt = max(self.max_tilt, tilt)
        if self.trace is not None:
            self.trace.add(tick=body.cycles, time=body.time, target=body.targets, stiffness=body.stiffness,
                           joint_position=body.joint_positions(), tilt=tilt,
                           base_pose=self._base_pose(), chest=body.chest_pressed(body.time))

    def _base_pose(self) -> np.ndarray:
        h = self.body.world.handles[self.options.robot]
        pose = h.root_pose(self.body.world.data)
        pose[3:] /= np.linalg.norm(pose[3:])
        return pose

    def _after_step(self) -> None:
        body = self.body
        if self.fell is None and not body.hanging:
            self.fell = body.world.fall_reason(self.options.robot)
        margin = self._judge_contacts() if self.fell is None and not body.hanging else None
        if self.trace is not None:
            self.trace.rows["cop_margin"].append(math.nan if margin is None else margin)
        if self.options.publish_pose and body.cycles % self.options.pose_every == 0:
            pose = TrackedPose(robot=self.options.robot, time=body.time, base_pose=self._base_pose(), source=SOURCE)
            self._pose.put(pose.encode())
            self.counts["poses"] += 1

    def _judge_contacts(self) -> float | None:
        """After a cycle's physics, as the robot stands on the floor: on one foot (the other
        presses the floor with at most `TOUCH_FORCE`), is the true CoP inside that sole, at
        least `COP_MARGIN` from its edges (a CoP on an edge: the foot is tipping)? Its margin
        inside the sole (m), or None when not on one foot."""
        pressures = foot_pressures(self.body.world.data, self.body.world.handles[self.options.robot])
        loaded = [foot for foot in FOOT_NAMES if pressures[foot].normal_force > TOUCH_FORCE]
        if len(loaded) != 1:
            return None
        margin = sole_margin(pressures[loaded[0]].cop_sole, loaded[0])
        self.one_foot["cycles"] += 1
        self.one_foot["cop_inside"] += margin >= COP_MARGIN
        return margin

    def summary(self) -> dict[str, object]:
        one_foot = self.one_foot["cycles"]
        return {"robot": self.options.robot, "clock": self.options.clock, **self.counts,
                "sim_time_s": round(self.body.time, 6), "max_tilt_deg": round(math.degrees(self.max_tilt), 2),
                "one_foot_cycles": one_foot,
                "cop_inside_fraction": self.one_foot["cop_inside"] / one_foot if one_foot else None,
                "fell": self.fell, "hanging": self.body.hanging, "fsr_scale": self.body.fsr_scale.round(4).tolist()}


def bind_socket(path: str) -> socket.socket:
    """A listening Unix socket at ``path``; a stale socket file there is replaced, any other
    file is left alone (an error)."""
    with contextlib.suppress(FileNotFoundError):
        mode = os.stat(path).st_mode
        if not stat.S_ISSOCK(mode):
            raise FileExistsError(f"{path} exists and is not a socket: not touching it")
        os.unlink(path)
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    server.bind(path)
    server.listen(1)
    return server


def run_lola_sim(options: LolaSimOptions, stop: threading.Event | None = None) -> dict[str, object]:
    """Serve until stopped (a signal, the duration, or the client leaving when asked);
    the summary. The socket file is removed at the end."""
    stop = stop or threading.Event()
    with stop_on_signals(stop, log):
        config = load_config(options.config, connect=options.connect, listen=options.listen)
        session = open_session(config, options.connect_retry_s, stop)
        try:
            # The simulator first, then the socket: a client that can connect gets its packets
            # at once (building the MuJoCo body takes seconds on a busy machine, and a bridge
            # gives up on a LoLA silent for a second).
            sim = LolaSim(options, session, None, stop)
            server = sim.server = bind_socket(options.socket_path)
            try:
                log.info("lola-sim %s: serving LoLA at %s (%s)", options.robot, options.socket_path, options.clock)
                return sim.run()
            finally:
                server.close()
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(options.socket_path)
        finally:
            session.close()


__all__ = ["CLOCKS", "LolaSim", "LolaSimOptions", "bind_socket", "run_lola_sim"]
