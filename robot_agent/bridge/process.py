"""The bridge process: LoLA on one side, the robot's Zenoh session on the other, the safety
layer between them. One loop, one LoLA cycle per turn:

    LoLA sensor packet k ──► Proprioception k ──► sensors/<robot>
                         ──► Reading k ─┐
    command/<robot> ──► newest JointCommand ──► SafetyLayer ──► targets ──► LoLA actuator packet
    every `status_every` cycles, and at once when the state changes: BodyStatus ──► body/<robot>

Real time (the robot's mode): LoLA applies the actuator packet written in cycle k from
cycle k+1 on. After publishing cycle k's sensors the bridge waits up to `answer_wait_s`
after the packet came (while an agent of this robot is alive) for the command answering
tick k, so that the motors get it one cycle after the sensors it answers, the delay the
agent's controller is built for (`--body lola`). The rest of the cycle is the bridge's
own work and LoLA's margin. A command that does not come in time is not waited for: the
cycle uses the newest there is (answering k−1: counted in `answers_late`), and one
answering an older tick is late for the safety layer (see `safety`). With
`answer_wait_s = 0` the loop never waits and commands reach the motors two cycles on.

Lockstep (`lockstep=True`, for simulation only): after publishing tick k's sensors the
bridge waits, up to `deadline_s`, for the command answering tick k, but only while an agent
of this robot is alive (its liveliness token `alive/agent/<robot>`). With `pursuit lola-sim
--lockstep` the whole chain then runs cycle by cycle, deterministically, as fast as it can;
once the agent is gone the bridge stops waiting, and its safety layer sees the silence.

Nothing from the wire is trusted: a command that does not decode, names another robot or
answers a tick not sensed yet is refused and counted (`bad_commands`); a LoLA packet that
is not the documented one is counted (`bad_packets`) and that cycle the robot keeps its
last targets. Signals (installed by `run_bridge`): SIGINT/SIGTERM ramp down and then end
the loop; SIGUSR1 resets a latched fall or safe stop.

The session publishes `sensors/<robot>` and `body/<robot>`, subscribes `command/<robot>`
(and in lockstep the agent's liveliness), and declares `alive/body/<robot>` last.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import signal
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator

import numpy as np
import zenoh

from messages.body import JointCommand
from messages.errors import WireError
from messages.inbox import Inbox
from messages.keys import Keys
from messages.lola import SOCKET_PATH, LolaConfig, SensorPacket, pack_actuators, sensors_from_map
from messages.runtime import MSGPACK, percentiles
from messages.safety import INTERVENTIONS, BodyStatus
from robot_agent.bridge.convert import Converter, hottest, worst_status
from robot_agent.bridge.lola_client import LolaClient, LolaGone
from robot_agent.bridge.safety import SafetyLayer, SafetySettings, Targets

log = logging.getLogger("bridge")

STATUS_EVERY = 10  # ~8 Hz at the LoLA rate
LOGGED_FIRST = 5  # of each kind of intervention, then every LOGGED_EVERY-th
LOGGED_EVERY = 100
TIMING_SAMPLES = 200_000
IMU_CHECK_CYCLES = 25  # the first cycles, averaged to check the accelerometer's signs
IMU_CHECK_TOLERANCE = 0.5  # rad between the accelerometer's and the angles' vertical
CHECK_PRINT_EVERY = 42  # check mode: one line every ~0.5 s


@dataclass(frozen=True)
class BridgeOptions:
    robot: str
    session: str
    socket_path: str = SOCKET_PATH
    lola: LolaConfig = field(default_factory=LolaConfig)
    safety: SafetySettings = field(default_factory=SafetySettings)
    lockstep: bool = False
    deadline_s: float = 0.2  # lockstep: how long a cycle waits for the agent's command
    answer_wait_s: float = 0.008  # real time: how long after a sensor packet the cycle waits for its answer
    status_every: int = STATUS_EVERY
    connect_timeout_s: float = 10.0
    read_timeout_s: float = 1.0  # LoLA silent this long: the bridge gives up
    check: bool = False  # only read and report, never stiffen (the once-per-robot checks)

    def __post_init__(self) -> None:
        if self.status_every < 1:
            raise ValueError("status_every must be at least 1")
        if not self.deadline_s > 0 or not self.read_timeout_s > 0:
            raise ValueError("deadline_s and read_timeout_s must be positive")
        if not 0.0 <= self.answer_wait_s < self.safety.cycle_s:
            raise ValueError(f"answer_wait_s must be in [0, {self.safety.cycle_s}) s, the LoLA cycle")


def gravity_from_angles(roll: float, pitch: float) -> np.ndarray:
    """The specific force (m/s²) an accelerometer at rest reads in the torso frame for the
    torso's roll and pitch (Z-Y-X angles): gravity's reaction, the world's z axis."""
    return 9.81 * np.array([-math.sin(pitch), math.cos(pitch) * math.sin(roll), math.cos(pitch) * math.cos(roll)])


class _NoteLog:
    """The bridge's log of interventions: each kind's first few, then every hundredth;
    state changes and resets always."""

    ALWAYS = frozenset(("state", "reset", "stop", "fall", "safe_stop", "imu"))

    def __init__(self, robot: str) -> None:
        self.robot = robot
        self.counts: dict[str, int] = {}

    def __call__(self, tick: int, kind: str, text: str) -> None:
        count = self.counts[kind] = self.counts.get(kind, 0) + 1
        if kind in self.ALWAYS or count <= LOGGED_FIRST or count % LOGGED_EVERY == 0:
            level = logging.WARNING if kind not in ("state", "resume") else logging.INFO
            log.log(level, "bridge %s: cycle %d: %s: %s (%d so far)", self.robot, tick, kind, text, count)


class Bridge:
    def __init__(self, options: BridgeOptions, session: zenoh.Session, stop: threading.Event) -> None:
        self.options = options
        self.session = session
        self.stop = stop  # set: ramp down, then leave
        self.keys = Keys(options.session)
        self.robot = options.robot
        self.safety = SafetyLayer(options.safety)
        self.converter = Converter(options.robot, options.lola, cycle_s=options.safety.cycle_s)
        self.notes = _NoteLog(options.robot)
        self.counts = dict.fromkeys(("bad_commands", "bad_packets", "skipped_packets", "slow_cycles",
                                     "stale_commands", "failed_puts", "answers_late"), 0)
        self.published: dict[str, int] = {}
        self.cycles = 0
        self.tick = -1
        self.cycle_ms: list[float] = []
        self.wait_ms: list[float] = []
        self.states: dict[str, int] = {}
        self._newest: JointCommand | None = None
        self._agent_alive = threading.Event()
        self._stop_seen = False
        self._last_state = ""
        self._last_packet: SensorPacket | None = None
        self._malformed_seen = 0
        self._imu_samples: list[tuple[np.ndarray, np.ndarray]] = []
        self._declared: list[object] = []
        self._token = None

    # --- wiring ------------------------------------------------------------------------------

    def declare(self) -> None:
        s, k, robot = self.session, self.keys, self.robot
        # The sensors are what the agent waits for: sent at once, at the highest priority.
        # Dropped rather than waited for when the network backs up: the loop must keep
        # LoLA's cycle whatever the network does (the agent then answers late, and the
        # safety layer holds the robot). In lockstep (simulation only) nothing is dropped:
        # the chain waits anyway, and its recording is whole.
        congestion = zenoh.CongestionControl.BLOCK if self.options.lockstep else zenoh.CongestionControl.DROP
        self._sensors = s.declare_publisher(k.sensors(robot), encoding=MSGPACK, congestion_control=congestion,
                                            priority=zenoh.Priority.REAL_TIME, express=True)
        self._status = s.declare_publisher(k.body(robot), encoding=MSGPACK, congestion_control=congestion)
        command_key = k.command(robot)
        self._commands = Inbox(s, command_key, command_key)
        self._declared.append(s.liveliness().declare_subscriber(
            k.liveliness("agent", robot), self._on_agent_token, history=True))
        self._token = s.liveliness().declare_token(k.liveliness("body", robot))

    def _on_agent_token(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self._agent_alive.set()
        else:
            self._agent_alive.clear()

    # --- the loop ----------------------------------------------------------------------------

    def run(self, lola: LolaClient) -> dict[str, Any]:
        cpu_start, wall_start = time.process_time(), time.perf_counter()
        try:
            while not self.safety.finished:
                if self.stop.is_set() and not self._stop_seen:
                    self._stop_seen = True
                    self.safety.request_stop()
                    if self.options.check:
                        break
                raw, arrived = lola.read(self.options.read_timeout_s)
                self._cycle(lola, raw, arrived)
        except LolaGone as exc:
            log.error("bridge %s: %s; leaving (the robot keeps whatever LoLA last applied)", self.robot, exc)
            return self.summary(cpu_start, wall_start, error=str(exc))
        return self.summary(cpu_start, wall_start)

    def _cycle(self, lola: LolaClient, raw: Any, arrived: float) -> None:
        skipped = lola.skipped - self.counts["skipped_packets"]
        self.counts["skipped_packets"] = lola.skipped
        self.tick += 1 + skipped  # LoLA's cycles, counting the ones not answered
        self.cycles += 1
        tick = self.tick
        packet = self._packet(raw, lola.malformed)
        if packet is not None:
            self._last_packet = packet
            self._put(self._sensors, lambda: self.converter.proprioception(packet, tick).encode())
            if len(self._imu_samples) < IMU_CHECK_CYCLES:
                self._check_imu(packet)
        waited = 0.0
        if packet is not None and self.options.lockstep:
            waited = self._wait_for_command(tick, self.options.deadline_s)
        elif packet is not None and self.options.answer_wait_s > 0:
            waited = self._wait_for_command(tick, self.options.answer_wait_s - (time.perf_counter() - arrived))
        self._take_commands(tick)
        if not self.options.lockstep and self._agent_alive.is_set() and (self._newest is None or self._newest.tick < tick):
            self.counts["answers_late"] += 1
        command = None if self._newest is None else Converter.command(self._newest)
        if self.options.check:
            targets = self._limp(packet)
        else:
            targets = self.safety.step(tick, None if packet is None else self.converter.reading(packet), command)
        state = "off" if self.options.check else self.safety.state
        battery = None if self._last_packet is None else self.options.lola.battery(self._last_packet.battery).charge
        lola.write(pack_actuators(Converter.actuators(targets, self._last_packet, state,
                                                      None if battery is None else min(max(battery, 0.0), 1.0))))
        cycle_ms = (time.perf_counter() - arrived) * 1e3 - waited
        if cycle_ms > self.options.safety.cycle_s * 1e3:
            self.counts["slow_cycles"] += 1
        if len(self.cycle_ms) < TIMING_SAMPLES:
            self.cycle_ms.append(cycle_ms)
            self.wait_ms.append(waited)
        for note in self.safety.take_notes():
            self.notes(*note)
        self.states[state] = self.states.get(state, 0) + 1
        if self.cycles % self.options.status_every == 0 or state != self._last_state:
            self._publish_status(tick, state, cycle_ms)
        self._last_state = state
        if self.options.check and packet is not None and self.cycles % CHECK_PRINT_EVERY == 1:
            self._print_check(packet)

    def _packet(self, raw: Any, malformed: int) -> SensorPacket | None:
        """The cycle's packet, checked; None (counted) when it is not a LoLA sensor packet.
        Byte runs that were not msgpack at all (counted by the client) count too."""
        if malformed > self._malformed_seen:
            self.counts["bad_packets"] += malformed - self._malformed_seen
            self.notes(self.tick, "bad_packet", "bytes from LoLA that were not msgpack, dropped")
            self._malformed_seen = malformed
        try:
            return sensors_from_map(raw)
        except WireError as exc:
            self.counts["bad_packets"] += 1
            self.notes(self.tick, "bad_packet", str(exc)[:200])
            return None

    def _limp(self, packet: SensorPacket | None) -> Targets:
        measured = self.converter.reading(packet).position if packet is not None else np.zeros(len(self.safety.limits.lower))
        return Targets(np.asarray(measured, dtype=float), np.zeros(len(measured)))

    def _wait_for_command(self, tick: int, budget_s: float) -> float:
        """Wait up to ``budget_s`` for the command answering ``tick`` while the agent is
        alive; the milliseconds waited."""
        started = time.perf_counter()
        give_up = time.monotonic() + budget_s
        while self._agent_alive.is_set() and (self._newest is None or self._newest.tick < tick):
            remaining = give_up - time.monotonic()
            if remaining <= 0:
                break
            sample = self._commands.take(min(remaining, 0.05))
            if sample is not None:
                self._accept(sample, tick)
        return (time.perf_counter() - started) * 1e3

    def _take_commands(self, tick: int) -> None:
        while (sample := self._commands.take_ready()) is not None:
            self._accept(sample, tick)

    def _accept(self, sample: zenoh.Sample, tick: int) -> None:
        """Keep ``sample``'s command if it is valid, for this robot, about a tick sensed
        already and newer than the one held."""
        try:
            if sample.kind != zenoh.SampleKind.PUT:
                raise WireError("JointCommand", "", "a DELETE, not a command")
            command = JointCommand.decode(sample.payload.to_bytes())
            if command.robot != self.robot:
                raise WireError("JointCommand", "robot", f"names robot {command.robot!r}")
            if command.tick > tick:
                raise WireError("JointCommand", "tick", f"answers tick {command.tick}, not sensed yet (now {tick})")
        except WireError as exc:
            self.counts["bad_commands"] += 1
            self.notes(tick, "bad_command", str(exc)[:200])
            return
        if self._newest is not None and command.tick <= self._newest.tick:
            self.counts["stale_commands"] += 1
            return
        self._newest = command

    def _check_imu(self, packet: SensorPacket) -> None:
        """Once, over the first cycles: does the converted accelerometer point where the
        IMU's angles say the vertical is? Logged, never acted on (the robot may be moving)."""
        roll, pitch = packet.angles.tolist()
        self._imu_samples.append((self.options.lola.accelerometer(packet.accelerometer), gravity_from_angles(roll, pitch)))
        if len(self._imu_samples) < IMU_CHECK_CYCLES:
            return
        measured = np.mean([m for m, _ in self._imu_samples], axis=0)
        expected = np.mean([e for _, e in self._imu_samples], axis=0)
        cos = float(measured @ expected / max(np.linalg.norm(measured) * np.linalg.norm(expected), 1e-9))
        angle = math.acos(max(-1.0, min(1.0, cos)))
        if angle > IMU_CHECK_TOLERANCE:
            self.notes(self.tick, "imu", f"the accelerometer {np.round(measured, 2).tolist()} is "
                                         f"{math.degrees(angle):.0f} deg from the vertical the IMU angles give "
                                         f"{np.round(expected, 2).tolist()}: check the accelerometer signs")

    def _print_check(self, packet: SensorPacket) -> None:
        """Check mode: what the bridge makes of the readings, for a human holding the robot."""
        roll, pitch = packet.angles.tolist()
        battery = self.options.lola.battery(packet.battery)
        forces = packet.fsr * 9.81
        print(json.dumps({
            "cycle": self.tick, "roll_deg": round(math.degrees(roll), 1), "pitch_deg": round(math.degrees(pitch), 1),
            "accelerometer": np.round(self.options.lola.accelerometer(packet.accelerometer), 2).tolist(),
            "expected_from_angles": np.round(gravity_from_angles(roll, pitch), 2).tolist(),
            "gyroscope": np.round(self.options.lola.gyroscope(packet.gyroscope), 3).tolist(),
            "battery": {"charge": battery.charge, "status": battery.status, "current": battery.current,
                        "temperature": battery.temperature},
            "foot_force_n": {"left": round(float(forces[:4].sum()), 1), "right": round(float(forces[4:].sum()), 1)},
            "chest_button": packet.chest_button > 0.5}), flush=True)

    # --- telemetry ---------------------------------------------------------------------------

    def _put(self, publisher: zenoh.Publisher, payload: Callable[[], bytes]) -> None:
        """Publish what ``payload`` makes; a failure (a bug, a closing session) is counted
        and logged, never raised: LoLA's answer must go out whatever happens here."""
        key = str(publisher.key_expr)
        try:
            publisher.put(payload())
        except Exception as exc:  # noqa: BLE001 - the loop must keep LoLA's cycle
            self.counts["failed_puts"] += 1
            self.notes(self.tick, "failed_put", f"{key}: {exc!r}"[:200])
            return
        self.published[key] = self.published.get(key, 0) + 1

    def counters(self) -> dict[str, int]:
        values = {**vars(self.safety.counters), **self.counts}
        return {name: values[name] for name in INTERVENTIONS}

    def _publish_status(self, tick: int, state: str, cycle_ms: float) -> None:
        packet = self._last_packet
        if packet is None:
            return  # nothing measured yet: no temperatures to report
        hot_joint, hot = hottest(packet)
        status_joint, status = worst_status(packet)
        battery = self.options.lola.battery(packet.battery)
        self._put(self._status, lambda: BodyStatus(
            robot=self.robot, tick=tick, time=tick * self.options.safety.cycle_s, state=state,
            reason=("check mode: reading only, no stiffness" if self.options.check else self.safety.reason)[:160],
            ramp=0.0 if self.options.check else self.safety.ramp,
            command_age=self.safety.command_age, cycle_ms=max(cycle_ms, 0.0), **self.counters(),
            hottest_joint=hot_joint, hottest_temperature=hot, worst_status_joint=status_joint, worst_status=status,
            battery_charge=min(max(battery.charge, 0.0), 1.0),
            battery_current=battery.current, battery_temperature=min(max(battery.temperature, -50.0), 200.0)).encode())

    def summary(self, cpu_start: float, wall_start: float, error: str | None = None) -> dict[str, Any]:
        cpu = time.process_time() - cpu_start
        return {
            "robot": self.robot, "cycles": self.cycles, "last_tick": self.tick, "final_state": self.safety.state,
            "states": dict(self.states), "interventions": self.counters(), "stale_commands": self.counts["stale_commands"],
            "failed_puts": self.counts["failed_puts"],
            "clipped_readings": self.converter.clipped, "published": dict(self.published),
            "cycle_ms": percentiles(self.cycle_ms), "answer_wait_ms": percentiles(self.wait_ms),
            "cpu_per_cycle_ms": round(1e3 * cpu / self.cycles, 4) if self.cycles else None,
            "wall_s": round(time.perf_counter() - wall_start, 3), "error": error,
        }


@contextlib.contextmanager
def bridge_signals(stop: threading.Event, reset: Callable[[], None]) -> Iterator[None]:
    """SIGINT/SIGTERM set ``stop`` (the bridge ramps down), SIGUSR1 calls ``reset``; main
    thread only (elsewhere this does nothing)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_stop(signum: int, _frame: object) -> None:
        log.warning("bridge: %s, ramping down", signal.Signals(signum).name)
        stop.set()

    def on_reset(_signum: int, _frame: object) -> None:
        reset()

    previous = {sig: signal.signal(sig, on_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    previous[signal.SIGUSR1] = signal.signal(signal.SIGUSR1, on_reset)
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def run_bridge(options: BridgeOptions, open_session: Callable[[threading.Event], zenoh.Session],
               stop: threading.Event | None = None) -> dict[str, Any]:
    """Open the session (``open_session(stop)``), connect to LoLA, run until ramped down
    (or LoLA goes away), close both; the bridge's summary."""
    stop = stop or threading.Event()
    session = open_session(stop)
    try:
        bridge = Bridge(options, session, stop)
        with bridge_signals(stop, bridge.safety.request_reset):
            bridge.declare()
            try:
                lola = LolaClient(options.socket_path, options.connect_timeout_s, stop)
            except LolaGone as exc:
                return {"robot": options.robot, "cycles": 0, "error": str(exc)}
            try:
                log.info("bridge %s: connected to LoLA at %s (%s)", options.robot, options.socket_path,
                         "lockstep" if options.lockstep else "real time")
                return bridge.run(lola)
            finally:
                lola.close()
    finally:
        session.close()


__all__ = ["Bridge", "BridgeOptions", "bridge_signals", "gravity_from_angles", "run_bridge"]
