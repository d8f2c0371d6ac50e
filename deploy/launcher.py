"""`pursuit run`: a whole session on this machine, every piece its own OS process.

    router   python -m deploy.cli router --listen tcp/127.0.0.1:<free port>
    world    python -m deploy.cli world  --fidelity F --connect ... (lockstep or real time)
    agents   python -m deploy.cli agent  --name R --role ... one per robot of the scenario
    recorder python -m deploy.cli record ... unless RunOptions.record is false
    per external robot of the scenario (``external = true``), its body instead of the world's:
    lola-sim python -m deploy.cli lola-sim --robot R --socket DIR/lola-R.sock --scenario ...
             (a MuJoCo NAO at the robot's start pose; its ground truth is the pose source)
    bridge   python -m deploy.cli nao-bridge --robot R --socket DIR/lola-R.sock ...
    (lockstep runs both in lockstep: lola-sim waits for the bridge, the bridge for the agent,
    and the world keeps pace with the robot's poses; see world_sim.process)
    pose     python -m deploy.cli pose-relay --odometry --robot R ... with pose_source="odometry":
             the robot's odometry is its pose source instead of lola-sim's ground truth, and
             the summary reports its drift against that truth (lola-sim's trace)

Each child runs in its own process group (its own session), so Ctrl-C in the terminal
reaches only the launcher, which then stops the children in order: the world first (it
announces the end and closes its session), then the agents and the recorder, the router
last; whatever does not exit after a grace period is killed by its process group's id.
Children's stdout and stderr go to `DIR/logs/<name>.out|.log`, and their process ids to
`DIR/pids.json` as soon as they are started.

Every fault is reported: a world, router or agent that exits before the episode's end is
named in the summary's `failure` with its exit status ("world killed by SIGKILL"), and so
is one that had to be killed at the stop; the run then ends (the world's end is
`failure` if it left no summary: `end` is always set). Once the episode has started, a
recorder that dies does not end the run: it is named in `failure` too, and the launcher
starts another (up to `RECORDER_RESTARTS` times) into the next file, `session.1.rrd`,
`session.2.rrd`, ..., which asks the world for the episode and goes on from the current
tick. Nor does an agent that crashes or is killed then: named in `failure`, it is started
again (up to `AGENT_RESTARTS` times per robot, as `agent-<robot>.1`, ...) and rejoins at
the world's current tick, the world holding its last command meanwhile; the summary's
agent figures are then the last one's. The summary's `recording.files` lists the files,
and its counts add up theirs; `lossless` is claimed only when every process left its
counts and they match.

Secure by default (``topology="star"``): the launcher makes fresh credentials for the run in
`DIR/credentials/` (deploy.access: a password per process, the router's access rules, see
deploy/zenoh/README.md), gives each process its own config, and deletes them when the run
is over. ``open-star`` (the same star with no authentication and no access control) and
``peer`` (processes talking directly, which no router can police) are open, for a trusted
machine and for measuring what security costs; the launcher says so in a warning.

The launcher is a client of the router too. It subscribes to the world's progress, the
events and the agents' status (it is not an agent) to show a progress line and to compute
`DIR/summary.json` (see `deploy.metrics`); for `pursuit report` it also writes the tracks
(`DIR/tracks.npz`) and a copy of the scenario file (`DIR/scenario.toml`). It reads no world
state: the world publishes its progress (`world/progress`: the tick, the sim time, the
closest distance) every `RunOptions.progress_every` ticks and at the last, and keeps the
track of every world state itself, written at the end (`--tracks`, world_sim.track_log),
so that the launcher's cost does not grow with the tick rate. The progress and the
statuses wait in Zenoh's channels and the launcher's loop reads them in batches every
`DRAIN_EVERY_S`, instead of a Python callback thread waking for each; the events (a few
per run) come on a callback.

The progress is the launcher's clock of the session (`messages.runtime.TickWindow`): a
status or an event for a tick beyond what the world can have reached is refused. The world
puts the progress of tick k·N (N = `progress_every`) before the sensors of tick k·N + 1 go
out, so whatever is true of a tick t follows a progress of at least t − N: the limit is the
clock's own (its newest progress, the transport's slack and the catch-up allowance) plus N,
the launcher's own setting and never anything read off the wire.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, TextIO

import zenoh

from deploy.access.credentials import Credentials, make_credentials
from deploy.metrics import RunMetrics
from deploy.paths import CLIENT_CONFIG, PEER_CONFIG, PEER_ROUTER_CONFIG, REPO, ROUTER_CONFIG, counts_path
from deploy.pose_relay import odometry_drift
from deploy.toml_writer import toml_text
from messages.errors import WireError
from messages.keys import Keys, Kind
from messages.runtime import TickWindow, stop_on_signals
from messages.telemetry import Status
from messages.world import EpisodeEvent, WorldProgress
from world_sim.clock import MAX_DELAY_TICKS
from world_sim.process import PROGRESS_EVERY, check_progress_every
from world_sim.scenario import Scenario
from world_sim.track_log import load_track_arrays
from world_sim.zenoh_session import load_config, open_session

log = logging.getLogger("launcher")

# "star" (the default) has per-run credentials (deploy.access); the open topologies use the
# shipped configs of the router and of the session's processes (the launcher's own observer
# stays a client of the router).
SECURE_TOPOLOGY = "star"
OPEN_TOPOLOGY_CONFIGS = {"open-star": (ROUTER_CONFIG, CLIENT_CONFIG), "peer": (PEER_ROUTER_CONFIG, PEER_CONFIG)}
TOPOLOGIES = (SECURE_TOPOLOGY, *OPEN_TOPOLOGY_CONFIGS)
CREDENTIALS_DIR = "credentials"
STOP_GRACE_S = 5.0
RECORDER_RESTARTS = 5
AGENT_RESTARTS = 3  # per robot
LONG_STOP_GRACE_S = 20.0
RECORDER_WAIT_S = 60.0  # for a recorder to announce itself before the NAOs' bodies start
BRIDGE_LOCKSTEP_DEADLINE_MS = 2000.0
PROGRESS_EVERY_S = 0.5
# How often the loop wakes: to drain the channels, look at its children and write the
# progress line. The end (an event) wakes it at once; a stop or a dead child is seen
# within this. Each wake-up costs CPU whatever the tick rate, hence not more often.
DRAIN_EVERY_S = 0.2
# Per channel: room for many seconds of a fast lockstep run between two drains. A full
# channel would make Zenoh wait (it does not drop), so the loop must keep draining.
TELEMETRY_CAPACITY = 8192
POSE_SOURCES = ("sim", "odometry")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass(frozen=True)
class RunOptions:
    scenario: Scenario
    scenario_path: Path
    fidelity: str
    out: Path
    clock: str = "lockstep"
    session: str | None = None
    deadline_ms: float = 100.0
    sensor_rate_hz: float = 50.0
    wait_agents_s: float = 60.0
    progress: TextIO | None = sys.stderr
    record: bool = True  # also start the recorder (the session's .rrd)
    topology: str = SECURE_TOPOLOGY  # one of TOPOLOGIES
    view: str | None = None  # the URL of a viewer the recorder also streams into, live
    lola_trace: bool = True  # external robots: lola-sim writes its ground truth to DIR/lola-<robot>.npz
    pose_source: str = "sim"  # external robots' poses: "sim" (lola-sim's ground truth) or "odometry"
    progress_every: int = PROGRESS_EVERY  # the world's progress every N ticks: the launcher's clock
    # Ticks the simulated NAOs apply each command late (world_sim.clock), the world and their
    # agents told alike; None: 1 in real time at mujoco (a NAO's LoLA cycle, which gives the
    # agents a whole period to answer), else 0.
    actuation_delay: int | None = None

    @property
    def body_delay(self) -> int:
        """The simulated bodies' actuation delay in ticks (see `actuation_delay`)."""
        if self.actuation_delay is not None:
            return self.actuation_delay
        return 1 if self.clock == "realtime" and self.fidelity == "mujoco" else 0

    def __post_init__(self) -> None:
        if self.topology not in TOPOLOGIES:
            raise ValueError(f"topology must be one of {', '.join(TOPOLOGIES)}, got {self.topology!r}")
        if self.view is not None and not self.record:
            raise ValueError("a live view needs the recorder")
        if self.pose_source not in POSE_SOURCES:
            raise ValueError(f"pose_source must be one of {', '.join(POSE_SOURCES)}, got {self.pose_source!r}")
        check_progress_every(self.progress_every)
        if self.actuation_delay is not None and not 0 <= self.actuation_delay <= MAX_DELAY_TICKS:
            raise ValueError(f"actuation_delay must be 0 to {MAX_DELAY_TICKS} ticks, got {self.actuation_delay!r}")


class Child:
    def __init__(self, name: str, argv: list[str], logs: Path) -> None:
        self.name = name
        self.killed_at_stop = False  # it ignored SIGTERM at the stop
        self.stdout_path = logs / f"{name}.out"
        self.stderr_path = logs / f"{name}.log"
        with open(self.stdout_path, "w") as out, open(self.stderr_path, "w") as err:
            self.process = subprocess.Popen(argv, cwd=REPO, stdout=out, stderr=err, stdin=subprocess.DEVNULL,
                                            start_new_session=True)

    @property
    def pid(self) -> int:
        return self.process.pid

    def running(self) -> bool:
        return self.process.poll() is None

    def stop(self, grace: float = STOP_GRACE_S, own_accord_s: float = 0.0) -> int:
        """Up to ``own_accord_s`` for it to exit by itself, then SIGTERM, wait, then SIGKILL
        of its whole process group; the exit code."""
        if own_accord_s > 0 and self.running():
            try:
                self.process.wait(own_accord_s)
            except subprocess.TimeoutExpired:
                pass
        if self.running():
            with _suppress_lookup():
                self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(grace)
            except subprocess.TimeoutExpired:
                log.warning("launcher: %s (pid %d) ignored SIGTERM; killing it", self.name, self.pid)
                self.killed_at_stop = True
        with _suppress_lookup():
            os.killpg(self.pid, signal.SIGKILL)  # anything of it that is left
        return self.process.wait()

    def last_json(self) -> dict[str, Any] | None:
        try:
            lines = self.stdout_path.read_text().strip().splitlines()
            return json.loads(lines[-1]) if lines else None
        except (OSError, ValueError):
            return None


def exit_status(code: int) -> str:
    """A child's exit as words: "exited with 1", "killed by SIGKILL"."""
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with {code}"


def _sample(sample: zenoh.Sample) -> tuple[str, bytes]:
    """A Zenoh sample's key and payload."""
    return str(sample.key_expr), sample.payload.to_bytes()


class _suppress_lookup:
    def __enter__(self) -> None:
        return None

    def __exit__(self, kind, value, tb) -> bool:
        return kind is not None and issubclass(kind, (ProcessLookupError, PermissionError))


class Launcher:
    def __init__(self, options: RunOptions, stop: threading.Event | None = None) -> None:
        self.options = options
        self.stop = stop or threading.Event()
        scenario = options.scenario
        self.session_name = options.session or f"run-{os.getpid()}-{int(time.time()) % 100000}"
        self.keys = Keys(self.session_name)
        self.roles = {r.name: r.role for r in scenario.robots}
        self.metrics = RunMetrics(self.roles)
        self.events: list[EpisodeEvent] = []
        self.ended = threading.Event()
        self.started_at: float | None = None  # wall clock of the start event (or the first progress)
        self.ended_at: float | None = None
        self.bad_payloads = 0
        # The progress' ticks are the session's clock here; a status or an event ahead of it
        # (by more than `progress_every`: see the module's docstring) is refused.
        self.clock = TickWindow(scenario.control_period_s)
        self.progress_received = 0
        self.refused: dict[str, int] = {}  # well-formed telemetry refused, by reason's kind
        self._status_ticks: dict[str, int] = {}  # per robot, the tick of its last status
        self.children: dict[str, Child] = {}
        self._lock = threading.Lock()
        self._next_plain_line = 0.0
        self.failures: list[str] = []  # every child that died or had to be killed, with its exit status
        self.reported: set[str] = set()  # the children named in failures
        self.recordings: list[Path] = []  # the recorders' files, in order
        self.retired: list[Child] = []  # recorders that died and were replaced
        self._recorder_argv: list[str] = []
        self._agent_argv: dict[str, list[str]] = {}  # per agent-<robot>, to start it again
        self._body_start: tuple[str, dict[str, Path], Path] | None = None  # the NAOs' bodies, until started
        self._agent_starts: dict[str, int] = {}  # per agent-<robot>, how often it was started again
        self.credentials: Credentials | None = None  # the secure star's, while the run goes on

    # --- processes -------------------------------------------------------------------------------

    @property
    def world_tracks(self) -> Path:
        """Where the world writes the ground truth's track (merged into tracks.npz)."""
        return self.options.out / "world-tracks.npz"

    @property
    def external_deadline_ms(self) -> float:
        """Lockstep: how long an external robot's bridge waits for its agent, and the world
        for its pose. It guards against a hung agent only: a short one turns a loaded
        machine's slow tick into late commands (the safety layer then holds and stops the
        robot as if it were real) and into a robot the world has lost."""
        return max(self.options.deadline_ms, BRIDGE_LOCKSTEP_DEADLINE_MS)

    def _cli(self, *args: str) -> list[str]:
        return [sys.executable, "-m", "deploy.cli", *args]

    def start(self, endpoint: str) -> None:
        o, logs = self.options, self.options.out / "logs"
        logs.mkdir(parents=True, exist_ok=True)
        params = o.out / "controller.toml"
        params.write_text(toml_text(dict(o.scenario.controller)))
        router_config, configs = self.zenoh_configs(endpoint)
        self.children["router"] = Child("router", self._cli("router", "--config", str(router_config), "--listen", endpoint), logs)
        zenoh_config = ["--config", str(configs["world"])]
        world = ["world", *zenoh_config, "--scenario", str(o.scenario_path), "--session", self.session_name, "--connect", endpoint,
                 "--fidelity", o.fidelity, f"--{o.clock}", "--seed", str(o.scenario.seed),
                 "--duration", repr(o.scenario.duration_s), "--deadline-ms", repr(o.deadline_ms),
                 "--wait-agents", repr(o.wait_agents_s), "--tracks", str(self.world_tracks),
                 "--progress-every", str(o.progress_every), "--actuation-delay", str(o.body_delay)]
        if o.scenario.external_robots and o.clock == "lockstep":
            # An external robot's pose keeps pace with its bridge, which waits that long for its agent.
            world += ["--pose-deadline-ms", repr(self.external_deadline_ms)]
        if o.record:
            world.append("--wait-recorder")  # lossless: the first tick waits for the recorder too
            self._recorder_argv = ["record", "--config", str(configs["recorder"]), "--session", self.session_name,
                                   "--connect", endpoint, "--scenario", str(o.scenario_path)]
            if o.view is not None:
                self._recorder_argv += ["--view", o.view]
            self._start_recorder()
        self.children["world"] = Child("world", self._cli(*world), logs)
        for robot in o.scenario.robots:
            # An external robot's body is a NAO: its agent runs the joint-level controller.
            fidelity = "mujoco" if robot.external else o.fidelity
            # Its period and delay are LoLA's (--body lola); a simulated one ticks with the world.
            body = (["--body", "lola"] if robot.external else
                    ["--control-period", repr(o.scenario.control_period_s), "--actuation-delay", str(o.body_delay)])
            agent = ["agent", "--config", str(configs[f"agent-{robot.name}"]), "--name", robot.name, "--role", robot.role, "--session", self.session_name,
                     "--connect", endpoint, "--fidelity", fidelity, "--params", str(params),
                     "--sensor-rate", repr(o.sensor_rate_hz), *body]
            self._agent_argv[f"agent-{robot.name}"] = self._cli(*agent)
            self.children[f"agent-{robot.name}"] = Child(f"agent-{robot.name}", self._cli(*agent), logs)
        self._body_start = (endpoint, configs, logs)
        if not o.record:
            self._start_bodies()
        self._write_pids()

    def _start_bodies(self) -> None:
        """The external robots' bodies. A NAO's body runs on its own cycle from the moment
        it starts, world or not, so with a recording they start once the recorder is up
        (`run`): the recording then misses none of their messages."""
        if self._body_start is None:
            return
        endpoint, configs, logs = self._body_start
        self._body_start = None
        for robot in self.options.scenario.external_robots:
            self._start_body(robot, endpoint, configs, logs)
        self._write_pids()

    def _start_body(self, robot: str, endpoint: str, configs: dict[str, Path], logs: Path) -> None:
        """An external robot's body: lola-sim serving a LoLA socket (its ground truth the
        robot's pose source) and the NAO bridge on that socket. The bridge is listed first,
        so that it stops first (it ramps the robot down while lola-sim still serves)."""
        o = self.options
        socket_path = o.out / f"lola-{robot}.sock"
        clock = "--lockstep" if o.clock == "lockstep" else "--realtime"
        bridge = ["nao-bridge", "--robot", robot, "--session", self.session_name, "--socket", str(socket_path),
                  "--config", str(configs[f"body-{robot}"]), "--connect", endpoint, "--connect-timeout", "60"]
        if o.clock == "lockstep":
            bridge += ["--lockstep", "--deadline-ms", repr(self.external_deadline_ms)]
        sim = ["lola-sim", "--robot", robot, "--session", self.session_name, "--socket", str(socket_path), clock,
               "--scenario", str(o.scenario_path), "--seed", str(o.scenario.seed),
               "--config", str(configs[f"pose-{robot}"]), "--connect", endpoint]
        if o.lola_trace or o.pose_source == "odometry":
            sim += ["--trace", str(o.out / f"lola-{robot}.npz")]
        if o.pose_source == "odometry":
            sim.append("--no-pose")
            relay = ["pose-relay", "--robot", robot, "--session", self.session_name, "--odometry",
                     "--scenario", str(o.scenario_path), "--record", str(o.out / f"odometry-{robot}.npz"),
                     "--source", "odometry", "--config", str(configs[f"pose-{robot}"]), "--connect", endpoint]
            self.children[f"pose-{robot}"] = Child(f"pose-{robot}", self._cli(*relay), logs)
        self.children[f"bridge-{robot}"] = Child(f"bridge-{robot}", self._cli(*bridge), logs)
        self.children[f"lola-sim-{robot}"] = Child(f"lola-sim-{robot}", self._cli(*sim), logs)

    def _await_recorder(self, session: zenoh.Session) -> None:
        """Until a recorder of the session announces itself (at most `RECORDER_WAIT_S`), when
        there are bodies to start after it."""
        if self._body_start is None or not self.options.record:
            return
        up = threading.Event()
        watch = session.liveliness().declare_subscriber(  # noqa: F841 (held while waiting)
            self.keys.tokens_of("recorder"), lambda sample: up.set(), history=True)
        give_up = time.monotonic() + RECORDER_WAIT_S
        while not up.wait(0.1) and not self.stop.is_set() and time.monotonic() < give_up:
            if self._failed_child() is not None:
                self.stop.set()  # the run's loop ends it, as for a failure it finds itself
                return
        if not up.is_set():
            log.warning("launcher: no recorder announced itself within %.0f s; starting the NAOs' bodies anyway",
                        RECORDER_WAIT_S)
        watch.undeclare()

    def _start_recorder(self) -> None:
        """A recorder into the next file: session.rrd, then session.1.rrd, session.2.rrd, ..."""
        n = len(self.recordings)
        out = self.options.out / ("session.rrd" if n == 0 else f"session.{n}.rrd")
        self.recordings.append(out)
        name = "recorder" if n == 0 else f"recorder.{n}"
        argv = [*self._recorder_argv, "--out", str(out)] + (["--name", f"recorder-{n}"] if n else [])
        self.children["recorder"] = Child(name, self._cli(*argv), self.options.out / "logs")

    def _write_pids(self) -> None:
        pids = {name: child.pid for name, child in self.children.items()}
        pids.update({f"{child.name} (retired)": child.pid for child in self.retired})
        (self.options.out / "pids.json").write_text(json.dumps(pids, indent=2) + "\n")

    def zenoh_configs(self, endpoint: str) -> tuple[Path, dict[str, Path]]:
        """The router's config and each participant's (world, agent-<robot>, recorder,
        launcher): fresh credentials for the secure star, the shipped open files otherwise."""
        o = self.options
        external = o.scenario.external_robots
        names = ["world", *(f"agent-{r.name}" for r in o.scenario.robots), *(f"body-{r}" for r in external),
                 *(f"pose-{r}" for r in external), "recorder", "launcher"]
        if o.topology == SECURE_TOPOLOGY:
            self.credentials = make_credentials(o.out / CREDENTIALS_DIR, self.session_name,
                                                [r.name for r in o.scenario.robots], nao=external, listen=[endpoint],
                                                connect=[endpoint], replace=True, scenario=o.scenario.name)
            return self.credentials.router, {name: self.credentials.client(name) for name in names}
        log.warning("launcher: topology %s is OPEN: no authentication, no access control; any process that "
                    "reaches %s reads every robot's sensors and the ground truth and can command the robots. "
                    "The default star is secure.", o.topology, endpoint)
        router_config, process_config = OPEN_TOPOLOGY_CONFIGS[o.topology]
        return router_config, {name: CLIENT_CONFIG if name == "launcher" else process_config for name in names}

    def _forget_credentials(self) -> None:
        """The run's passwords are worthless once its router has gone: none is left behind."""
        if self.credentials is not None:
            shutil.rmtree(self.credentials.directory, ignore_errors=True)
            self.credentials = None

    def _fault(self, name: str, child: Child, what: str = "") -> None:
        """Name a dead child in the failures, once, with its exit status and its last words."""
        if name in self.reported:
            return
        self.reported.add(name)
        try:
            tail = child.stderr_path.read_text().strip().splitlines()[-3:]
        except OSError:
            tail = []
        text = f"{child.name} {exit_status(child.process.returncode)}{what}"
        log.error("launcher: %s: %s", text, " | ".join(tail))
        self.failures.append(text)

    def _failed_child(self) -> str | None:
        """A child other than the world that has died while the run goes on: once the
        episode has started, a recorder, or an agent that failed, is named and replaced (the
        run goes on: None); any other failure ends the run (its name)."""
        for name, child in list(self.children.items()):
            if name == "world" or child.running():
                continue
            if name == "recorder" and self.started_at is not None:  # before the start: a failure, as any other
                restart = len(self.recordings) <= RECORDER_RESTARTS
                self._fault(child.name, child, f"; recording goes on in session.{len(self.recordings)}.rrd"
                            if restart else "; no more restarts: the rest of the run is not recorded")
                if restart:
                    self.retired.append(child)
                    self._start_recorder()
                    self._write_pids()
                else:
                    self.retired.append(self.children.pop("recorder"))
                continue
            # Mid-episode only: an agent that fails before the start (a bad option) would again.
            if name in self._agent_argv and child.process.returncode != 0 and self.started_at is not None:
                again = self._agent_starts.get(name, 0) + 1
                if again <= AGENT_RESTARTS:  # it rejoins: the world holds its last command meanwhile
                    self._agent_starts[name] = again
                    self._fault(child.name, child, f"; started again as {name}.{again}")
                    self.retired.append(child)
                    self.children[name] = Child(f"{name}.{again}", self._agent_argv[name], self.options.out / "logs")
                    self._write_pids()
                    continue
            if child.process.returncode == 0:
                continue  # it left by itself (an agent whose world went away): not a fault
            self._fault(child.name, child)
            return name
        return None

    def stop_all(self) -> dict[str, int]:
        codes = {}
        world = self.children.get("world")
        if world is not None:
            codes["world"] = world.stop(grace=15.0)
        for name, child in self.children.items():
            if name not in ("world", "router", "recorder"):
                # A body's bridge ramps the robot down on SIGTERM (about 2 s of LoLA cycles) and
                # then closes its session: more grace than the others (a loaded machine took
                # more than 5 s); lola-sim stops after the bridge. Agents leave by themselves
                # once the world has gone: give them a moment.
                grace = LONG_STOP_GRACE_S if name.startswith("bridge-") else STOP_GRACE_S
                codes[child.name] = child.stop(grace=grace, own_accord_s=2.0 if name.startswith("agent-") else 0.0)
        # The recorder last but the router: a robot's bridge and its agent go on publishing
        # after the world's end (the ramp down), and the recording keeps all of it. It
        # writes the file's end on SIGTERM: as much grace as a bridge.
        recorder = self.children.get("recorder")
        if recorder is not None:
            codes[recorder.name] = recorder.stop(grace=LONG_STOP_GRACE_S)
        router = self.children.get("router")
        if router is not None:
            codes["router"] = router.stop()
        for child in self.retired:
            codes[child.name] = child.stop()
        return codes

    # --- listening ---------------------------------------------------------------------------------

    # The handlers take what came off the wire: a sample's key and payload (`_sample`).

    def on_progress(self, key: str, payload: bytes) -> None:
        try:
            progress = WorldProgress.decode(payload)
        except WireError:
            self.bad_payloads += 1
            return
        if self.clock.check(progress.tick) is not None:
            self._refuse("progress off the clock")
            return
        self.progress_received += 1
        if self.started_at is None:
            self.started_at = time.monotonic()
        self.metrics.on_progress(progress)

    def future_limit(self) -> int:
        """The newest tick a status or an event may be for now: the clock's limit plus the
        ticks between two progress messages (see the module's docstring)."""
        return self.clock.limit() + self.options.progress_every

    def _drain(self, channels: list[tuple[object, Any]]) -> None:
        """Everything the telemetry channels hold now, each sample to its channel's handler,
        in order (the progress first: the clock the statuses are checked by)."""
        for channel, handle in channels:
            while (sample := channel.try_recv()) is not None:  # type: ignore[attr-defined]
                handle(*_sample(sample))

    def on_event(self, key: str, payload: bytes) -> None:
        try:
            event = EpisodeEvent.decode(payload)
        except WireError:
            self.bad_payloads += 1
            return
        if event.tick > self.future_limit():
            self._refuse("event from the future")
            return
        with self._lock:
            self.events.append(event)
        if event.kind == "start" and self.started_at is None:
            self.started_at = time.monotonic()  # put just before the first progress
        if event.kind == "end":
            self.ended_at = time.monotonic()
            self.ended.set()

    def _refuse(self, why: str) -> None:
        with self._lock:
            count = self.refused[why] = self.refused.get(why, 0) + 1
        if count == 1:
            log.warning("launcher: refused a %s (counted in the summary's refused)", why)

    def on_status(self, key: str, payload: bytes) -> None:
        try:
            status = Status.decode(payload)
        except WireError:
            self.bad_payloads += 1
            return
        if key != self.keys.status(status.robot):
            self._refuse("status on another robot's key")
            return
        if status.tick > self.future_limit():  # the launcher runs simulated robots: on the world's clock
            self._refuse("status from the future")
            return
        if status.tick <= self._status_ticks.get(status.robot, -1):  # one status per tick at most
            self._refuse("status for a tick reported already")
            return
        self._status_ticks[status.robot] = status.tick
        self.metrics.on_status(status)

    def _progress(self, final: bool = False) -> None:
        out = self.options.progress
        if out is None:
            return
        sim = self.metrics.latest_time
        wall = (time.monotonic() - self.started_at) if self.started_at is not None else 0.0
        rtf = sim / wall if wall > 0 else 0.0
        distance = self.metrics.latest_distance
        text = (f"\rsim {sim:7.2f} s / {self.options.scenario.duration_s:g} s   {rtf:5.2f}x real time   "
                f"distance {'-' if distance is None else f'{distance:.2f} m'}   ")
        if out.isatty():
            out.write(text + ("\n" if final else ""))
        elif final or time.monotonic() >= self._next_plain_line:  # a log file: a line now and then
            out.write(text.strip() + "\n")
            self._next_plain_line = time.monotonic() + 5.0
        out.flush()

    # --- the run -------------------------------------------------------------------------------------

    def run(self) -> dict[str, Any]:
        o = self.options
        o.out.mkdir(parents=True, exist_ok=True)
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        wall_start = time.monotonic()
        session = None
        try:
            self.start(endpoint)
            observer = self.credentials.client("launcher") if self.credentials is not None else CLIENT_CONFIG
            config = load_config(observer, connect=[endpoint])
            session = open_session(config, retry_s=20.0, stop=self.stop)
            k = self.keys
            channel = zenoh.handlers.FifoChannel
            telemetry = [(session.declare_subscriber(k.world_progress(), channel(TELEMETRY_CAPACITY)), self.on_progress),
                         (session.declare_subscriber(k.every(Kind.STATUS), channel(TELEMETRY_CAPACITY)), self.on_status)]
            held = [session.declare_subscriber(k.world_events(), lambda sample: self.on_event(*_sample(sample))),
                    session.liveliness().declare_token(k.liveliness("launcher", "launcher"))]  # noqa: F841 (held until close)
            self._await_recorder(session)
            if not self.stop.is_set():  # a run stopped meanwhile starts no robot's body
                self._start_bodies()
            world = self.children["world"]
            next_progress = 0.0
            while world.running() and not self.stop.is_set():
                ended = self.ended.wait(DRAIN_EVERY_S)
                self._drain(telemetry)
                if ended:
                    break
                if self._failed_child() is not None:
                    self.stop.set()
                    break
                now = time.monotonic()
                if now >= next_progress:
                    self._progress()
                    next_progress = now + PROGRESS_EVERY_S
            if self.stop.is_set() and world.running():
                log.info("launcher: interrupted; stopping the world")
                with _suppress_lookup():
                    world.process.send_signal(signal.SIGTERM)
            try:
                world.process.wait(20.0)
            except subprocess.TimeoutExpired:
                log.warning("launcher: the world did not exit in time")
            if not world.running() and world.process.returncode != 0:
                self._fault("world", world, " before the end of the episode" if not self.ended.is_set() else "")
            self.ended.wait(1.0)
            self._drain(telemetry)
            self._progress(final=True)
        finally:
            if session is not None:
                session.close()
            codes = self.stop_all()
            self._forget_credentials()
        every = {child.name: child for child in (*self.children.values(), *self.retired)}
        for name, code in codes.items():  # one that failed at the stop, or was killed: it did not stop when told
            child = every.get(name)
            if code != 0 and child is not None:
                self._fault(child.name, child, " at the stop (it ignored SIGTERM)" if child.killed_at_stop else "")
        self._take_world_tracks()
        summary = self.summary(codes, time.monotonic() - wall_start)
        (o.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        self.save_figure_inputs()
        return summary

    def _take_world_tracks(self) -> None:
        """The world's own track of every world state; a world that died wrote none, and
        the tracks are then empty (the closest distance is the progress')."""
        path = self.world_tracks
        if not path.exists():
            log.warning("launcher: the world wrote no track (%s); no tracks, the distance is the progress'", path)
            return
        try:
            self.metrics.use_world_tracks(load_track_arrays(path))
        except (OSError, ValueError, KeyError) as exc:
            log.warning("launcher: the world's track %s is unreadable (%s); no tracks, the distance is the progress'",
                        path, exc)
            return
        path.unlink()

    def save_figure_inputs(self) -> None:
        save_figure_inputs(self.options, self.metrics)

    def summary(self, codes: dict[str, int], total_wall_s: float) -> dict[str, Any]:
        o = self.options
        world = self.children["world"].last_json() or {}
        agents = {name: (self.children.get(f"agent-{name}").last_json() or {}) if f"agent-{name}" in self.children
                  else {} for name in self.roles}
        with self._lock:
            events = list(self.events)
        # An external robot's body may fall where the world does not see it (lost, or after the end).
        falls = {r for r in o.scenario.external_robots if self._last_json(f"lola-sim-{r}").get("fell")}
        wall = (self.ended_at or time.monotonic()) - self.started_at if self.started_at is not None else None
        return {
            **episode_summary(o, o.topology, self.session_name, self.metrics, events, world, agents, wall,
                              self.failures, falls),
            "failure": "; ".join(self.failures) or None, "exit_codes": codes,
            "pids": {**{name: child.pid for name, child in self.children.items()},
                     **{child.name: child.pid for child in self.retired}},
            "launcher_wall_time_s": round(total_wall_s, 3),
            "bad_payloads": self.bad_payloads, "refused": dict(self.refused), "progress_messages": self.progress_received,
            "recording": self.recording_counts(world, agents, {
                f"bridge-{r}": self._last_json(f"bridge-{r}") for r in o.scenario.external_robots}),
            "external": self.external_summary(world),
        }

    def external_summary(self, world: dict[str, Any]) -> dict[str, Any]:
        """Per external robot: how the world tracked its pose, what its body saw (lola-sim:
        a fall, the largest tilt; the bridge: its states and every intervention)."""
        tracked = world.get("external") or {}
        out = {}
        for robot in self.options.scenario.external_robots:
            sim, bridge = self._last_json(f"lola-sim-{robot}"), self._last_json(f"bridge-{robot}")
            drift = None
            if self.options.pose_source == "odometry":
                drift = odometry_drift(self.options.out / f"odometry-{robot}.npz", self.options.out / f"lola-{robot}.npz")
            out[robot] = {
                "pose_source": self.options.pose_source, "odometry_drift": drift,
                "pose": tracked.get(robot),
                "lola_sim": {key: sim.get(key) for key in ("cycles", "answered", "missed", "poses", "fell",
                                                           "max_tilt_deg", "sim_time_s")},
                "bridge": {key: bridge.get(key) for key in ("cycles", "states", "interventions", "error")},
            }
        return out

    def _last_json(self, name: str) -> dict[str, Any]:
        """A child's summary line ({} if it printed none, or was never started: a run stopped
        before its NAOs' bodies were)."""
        child = self.children.get(name)
        return (child.last_json() or {}) if child is not None else {}

    def recording_counts(self, world: dict[str, Any], agents: dict[str, dict[str, Any]],
                         bridges: dict[str, dict[str, Any]] | None = None) -> dict[str, Any] | None:
        """Per key: what the world, the agents and the NAO bridges (by process name) published,
        what the recorder wrote to the file (logged, less what it refused: a recorder that
        fell behind and could not drain counts the rest as unlogged). Lossless only when
        every one of them counted: a process that died left no counts (``missing`` names
        it), and nothing is claimed."""
        if not self.recordings:
            return None
        published: dict[str, int] = dict(world.get("published") or {})
        missing = [] if world.get("published") is not None else ["world"]
        for name, agent in agents.items():
            published.update(agent.get("published") or {})
            if agent.get("published") is None:
                missing.append(f"agent-{name}")
        for name, bridge in (bridges or {}).items():
            published.update(bridge.get("published") or {})
            if bridge.get("published") is None:
                missing.append(name)
        files = [str(path.relative_to(self.options.out)) for path in self.recordings]
        logged: dict[str, int] = {}
        refused: dict[str, int] = {}
        for path in self.recordings:  # every recorder's counts, added up
            try:
                counts = json.loads(counts_path(path).read_text())
            except (OSError, ValueError):
                missing.append(f"{path.name}'s counts")
                continue
            for key, n in counts["logged"].items():
                logged[key] = logged.get(key, 0) + n
            for key, n in (counts.get("malformed") or {}).items():
                refused[key] = refused.get(key, 0) + n
        recorded = {key: logged.get(key, 0) - refused.get(key, 0) for key in published}
        return {"published": published, "recorded": recorded, "lossless": not missing and recorded == published,
                "malformed": refused, "missing": missing, "files": files}


def episode_summary(o: RunOptions, topology: str, session: str, metrics: RunMetrics, events: list[EpisodeEvent],
                    world: dict[str, Any], agents: dict[str, dict[str, Any]], wall: float | None,
                    failures: list[str], falls: Iterable[str] = ()) -> dict[str, Any]:
    """What `summary.json` says of the episode, whoever ran it (the launcher's processes,
    or deploy.inprocess): from the world's summary, the agents' summaries (by robot), the
    events and the metrics of the world states and statuses; ``wall``: seconds from the
    start to the end; ``falls``: robots known to have fallen beyond the world's events."""
    capture = next((e for e in events if e.kind == "capture"), None)
    falls = {e.robot for e in events if e.kind == "fall"} | set(falls)
    sim_time = world.get("sim_time_s", metrics.latest_time)
    robots = {}
    for name, role in metrics.roles.items():
        status = metrics.status_summary(name)
        agent = agents.get(name, {})
        commands = world.get("commands", {}).get(name, {})
        obstacles = world.get("obstacles", {}).get(name, {})
        robots[name] = {
            "role": role, "fell": name in falls,
            "obstacle_contacts": obstacles.get("contact_ticks"),
            "min_obstacle_clearance_m": obstacles.get("min_clearance_m"),
            "path_length_m": round(metrics.path_length(name), 4),
            "tick_ms": agent.get("tick_ms") or status["tick_ms"],
            "mpc_solve_ms": agent.get("mpc_solve_ms") or status["mpc_solve_ms"],
            "qp_fallbacks": max(agent.get("qp_fallbacks", 0), status["qp_fallbacks"]),
            "late_commands": commands.get("late"), "missed_commands": commands.get("missed"),
            "round_trip_ms": commands.get("round_trip_ms"),
            "evading_since_s": status["evading_since_s"],
            "agent": {key: agent.get(key) for key in ("ticks", "subscriptions", "queries", "dropped",
                                                      "skipped_sensors", "published", "cpu_per_tick_ms",
                                                      "controller_cpu_ms")},
        }
    min_distance = metrics.min_distance()
    return {
        "scenario": o.scenario.name, "fidelity": o.fidelity, "seed": o.scenario.seed, "clock": o.clock,
        "actuation_delay": o.body_delay, "topology": topology, "session": session,
        "end": world.get("end") or ("failure" if failures else "interrupted"),
        "sim_time_s": sim_time, "wall_time_s": None if wall is None else round(wall, 3),
        "real_time_factor": None if not wall else round(sim_time / wall, 3),
        "captured": capture is not None, "capture_time_s": None if capture is None else capture.time,
        "min_distance_m": None if min_distance is None else round(min_distance, 4),
        "pairs": [{**entry, "min_distance_m": None if entry["min_distance_m"] is None
                   else round(entry["min_distance_m"], 4)} for entry in metrics.pair_distances()],
        "limit_cycle": metrics.limit_cycle(),
        "robots": robots,
        "world": {"tick_cost_ms": world.get("tick_cost_ms"), "physics_cpu_ms": world.get("physics_cpu_ms"),
                  "dropped": world.get("dropped"), "queries": world.get("queries")},
        "events": [{"kind": e.kind, "time": e.time, "robot": e.robot, "detail": e.detail}
                   for e in events if e.kind != "deadline_miss"][:50],
    }


def save_figure_inputs(o: RunOptions, metrics: RunMetrics) -> None:
    """What `pursuit report` draws from: the tracks, and the scenario file as run."""
    metrics.save_tracks(o.out / "tracks.npz")
    copy = o.out / "scenario.toml"
    if not (copy.exists() and copy.samefile(o.scenario_path)):
        shutil.copyfile(o.scenario_path, copy)


def run_session(options: RunOptions) -> dict[str, Any]:
    """The whole run; SIGINT/SIGTERM stop it cleanly (the children in order, the summary
    still written)."""
    stop = threading.Event()
    with stop_on_signals(stop):
        return Launcher(options, stop).run()


__all__ = ["Launcher", "RunOptions", "run_session"]
