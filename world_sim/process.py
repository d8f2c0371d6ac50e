"""The world process: MuJoCo bodies, the sensing oracle and the episode, over Zenoh.

Per tick k (keys from `messages.keys.Keys`):
    world/state         WorldState k        ground truth: for the recorder and metrics only.
                                            No agent may subscribe to it: an agent knows only
                                            its own sensors and the sensing replies.
    world/progress      WorldProgress k     every `progress_every`-th tick and the last: the
                                            sim time and the closest pursuer-evader distance,
                                            for a run's progress line (its launcher)
    sensors/<robot>     Proprioception k    every robot's own measurements (TemplateSensors
                                            at the unicycle and lip fidelities)
    command/<robot>     JointCommand k      awaited (lockstep) or taken as it comes (real time);
                                            BodyVelocityCommand (unicycle) or LipCommand (lip)
    los/<robot>, obstacle/<robot>           queryables: the oracle's answer in the asker's frame,
                                            from the snapshot of the tick the request names
                                            (the last 100 ticks are held; see world_sim.sensing)
    episode             EpisodeInfo         at the start, and as a queryable for late joiners
    world/events        EpisodeEvent        start, deadline_miss, robot_lost, pose_lost, pose_found,
                                            capture, fall, end
    pose/<robot>        TrackedPose         read: an external robot's pose (see below)
    alive/world/<name>  liveliness token while the world runs

Order within a tick: the sensors first (the agents, hence the tick, wait for them), then the
sensing answers the agents will ask for, computed while they work; the world state and the
obstacle bookkeeping once their commands are in, just before the step, and the progress on
its ticks (so whatever an agent or the world says of a tick comes after a progress at most
`progress_every` ticks older). The recorder is then woken while the world steps, when a CPU
is free, instead of while both agents compute.

Before tick 0 the world waits (up to `wait_agents_s`) for every robot's agent to announce
itself with the token `alive/agent/<robot>`: an agent declares it after its subscribers,
so that tick 0 does not go unheard. The episode ends when its duration is reached, a
pursuer comes within the capture radius of an evader, a robot falls, or on SIGINT/SIGTERM;
the session is closed in every case.

The commands of every robot come into one `Inbox` (Zenoh's channel, `command/*`), taken by
the world's own loop while it waits for them: no Python callback thread and no second
wake-up between a command's arrival and the loop (see messages.inbox.Inbox). The
sensing questions (queries) wait in Zenoh's channels too and the loop answers them itself,
after each command it takes and whenever it looks for one it expects, mostly from answers
computed already, right after the tick's sensors went out (`_prepare_answers`).

External robots (``external = true`` in the scenario: a real NAO, or lola-sim) are not
simulated: their bodies publish their own sensors and take their own commands, and their
pose comes from `pose/<robot>` (world_sim.tracked, world_sim.external). The world answers
their questions from its newest snapshot (their ticks are their bodies', not the world's),
counts them in line of sight, and publishes them in the world state. A pose stream that
stops, jumps or comes from the future leaves the robot lost (events `pose_lost` and
`pose_found`): its questions are refused with the reason and the episode goes on. In
lockstep the world keeps pace with them: before each tick it waits (up to the pose
deadline; before tick 0 up to the agents' wait, so that a slow start does not leave them
lost) until each tracked external robot's newest pose has reached the tick's time, and it holds
an external robot's question until its newest snapshot is within one period of that
robot's newest pose, so that neither side runs ahead by more than its pose source's lag
(hence, in lockstep, a pose counts as from the future only beyond `LOCKSTEP_FUTURE_S`). The
world waits before tick 0 for a first pose of every external robot too.

Nothing from the wire is trusted: commands and requests are decoded with the schema's
validation; a malformed one is dropped (a request gets `reply_err` with the reason) and
counted, with a log line for the first few of each kind, and the world keeps running. A
well-formed command is checked against the world's clock: one for a tick not published
yet, for a tick its robot has answered already, or older than the one held is refused and
counted with its reason (`dropped`), never applied.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import queue
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Mapping

import numpy as np
import zenoh

from messages.errors import WireError
from messages.inbox import Inbox
from messages.keys import Keys, Kind
from messages.runtime import MSGPACK, TICKS_AHEAD, CountedPublishers, DropCounter, Samples, percentiles, ready, stop_on_signals
from messages.sensing import LineOfSightRequest, ObstacleRequest
from messages.world import (MAX_DETAIL_TEXT, EpisodeEvent, EpisodeInfo, Obstacle as WireObstacle, RobotEntry,
                            WorldProgress, WorldState)
from world_sim.clock import Arrival, LockstepClock, RealtimeClock, TickOutcome
from world_sim.oracle import Pose
from world_sim.templates import make_physics
from world_sim.scenario import Scenario
from world_sim.external import TrackLimits
from world_sim.track_log import TrackLog
from world_sim.sensing import SensingError, SensingService, TickNotHeld
from world_sim.tracked import NoBodies, TrackedRobots
from world_sim.zenoh_session import load_config, open_session

log = logging.getLogger("world")

WORLD_NAME = "world"
# Before closing the session: lets the last events leave the process.
FLUSH_GRACE_S = 0.2
STOP_POLL_S = 0.05  # while waiting for commands, how often the world looks at its stop flag
# How often it looks for an expected question that is late (the common case: the agents ask
# after their commands, and the world has often stepped on by then): every QUESTION_POLL_S
# for the first QUESTION_POLL_FAST_S of a tick's wait, then every QUESTION_POLL_MAX_S.
QUESTION_POLL_S = 0.0001
QUESTION_POLL_FAST_S = 0.003
QUESTION_POLL_MAX_S = 0.002
QUESTIONS_HELD = 256  # per kind; the loop answers them at least every STOP_POLL_S
LOCKSTEP_FUTURE_S = 3.0  # lockstep: how far ahead of the world an external robot's pose may be
# The world's progress goes out every this many ticks (10 Hz at 100 Hz ticks), and at the last.
# At most TICKS_AHEAD: a reader's clock (messages.runtime.TickWindow) takes each step at once.
PROGRESS_EVERY = 10
MAX_PROGRESS_EVERY = TICKS_AHEAD


# The commands the clock refuses (world_sim.clock), and why, for the drop counts.
_REFUSED_ARRIVALS = {Arrival.EARLY: "a tick not published yet", Arrival.DUPLICATE: "a tick this robot answered already",
                     Arrival.STALE: "older than the command held", Arrival.UNKNOWN: "not a robot of this episode"}


@dataclass(frozen=True)
class WorldOptions:
    scenario: Scenario
    session: str
    config: Path | None = None  # a JSON5 zenoh config; None: Zenoh's defaults (a peer)
    connect: tuple[str, ...] = ()  # replaces the config's connect endpoints
    listen: tuple[str, ...] = ()  # replaces the config's listen endpoints
    clock: str = "lockstep"  # or "realtime"
    deadline_s: float = 0.1  # lockstep: how long a tick waits for the commands
    # Lockstep: how long a tick waits for the external robots' poses (None: deadline_s). Their
    # bodies keep pace with their agents, not with the world, so a slow agent tick delays them.
    pose_deadline_s: float | None = None
    wait_agents_s: float = 30.0  # before tick 0; 0 starts at once
    wait_recorder: bool = False  # also wait (as long) for a recorder, so it misses no tick
    connect_retry_s: float = 10.0
    state_every: int = 1  # publish the world state every n-th tick
    # Ticks the simulated bodies apply each command late (world_sim.clock): 1 plays a NAO's
    # LoLA and gives the agents a whole cycle in real time; their controllers must be told.
    actuation_delay: int = 0
    progress_every: int = PROGRESS_EVERY  # publish the progress every n-th tick (and at the last)
    name: str = WORLD_NAME
    fidelity: str = "mujoco"  # or "unicycle", "lip": see world_sim.templates
    track_limits: TrackLimits = field(default_factory=TrackLimits)  # external robots' pose sources
    tracks: Path | None = None  # where to write the ground truth's track at the end (world_sim.track_log)
    keep_track: bool = False  # keep that track in `World.track_log` even with no file to write

    def __post_init__(self) -> None:
        check_progress_every(self.progress_every)


def check_progress_every(n: int) -> None:
    """Refuse a progress interval the readers' tick windows could not follow (ValueError)."""
    if not 1 <= n <= MAX_PROGRESS_EVERY:
        raise ValueError(f"progress_every must be 1 to {MAX_PROGRESS_EVERY} ticks, got {n!r}")


def episode_info(scenario: Scenario, clock: str, link_names: tuple[str, ...], fidelity: str) -> EpisodeInfo:
    obstacles = []
    for o in scenario.obstacles:
        half = (o.radius, o.radius) if o.kind == "cylinder" else (o.half_x, o.half_y)
        obstacles.append(WireObstacle(kind=o.kind, pose=np.array([o.x, o.y, o.yaw]),
                                      half_extents=np.array([*half, o.height / 2])))
    return EpisodeInfo(
        scenario=scenario.name, seed=scenario.seed, fidelity=fidelity, clock=clock,
        control_period=scenario.control_period_s, capture_radius=scenario.capture_radius_m,
        robots=tuple(RobotEntry(name=r.name, role=r.role) for r in scenario.robots),
        obstacles=tuple(obstacles), link_names=link_names)


def judge(scenario: Scenario, tick: int, poses: Mapping[str, Pose],
          fall_reasons: Mapping[str, str | None]) -> tuple[str, str, str | None] | None:
    """Whether the episode ends at ``tick``: (event kind, detail, robot concerned), where
    the kind is "capture" (a pursuer within the capture radius of an evader, torso to
    torso in the floor plane), "fall", or "end" when the duration is reached; else None."""
    for pursuer, evader in chase_pairs(scenario):
        if pursuer not in poses or evader not in poses:  # an external robot lost
            continue
        a, b = poses[pursuer], poses[evader]
        distance = math.hypot(a.x - b.x, a.y - b.y)
        if distance < scenario.capture_radius_m:
            return "capture", f"{pursuer} caught {evader} at {distance:.2f} m", evader
    for robot, reason in fall_reasons.items():
        if reason is not None:
            return "fall", f"{robot} fell: {reason}", robot
    if tick >= scenario.n_ticks:
        return "end", "duration", None
    return None


def chase_pairs(scenario: Scenario) -> tuple[tuple[str, str], ...]:
    """Every (pursuer, evader) of the scenario, in its order."""
    return tuple((p.name, e.name) for p in scenario.robots for e in scenario.robots
                 if p.role == "pursuer" and e.role == "evader")


def closest_distance(pairs: Iterable[tuple[str, str]], state: WorldState) -> float | None:
    """The closest any pursuer is to its evader of ``pairs`` in ``state``, torso to torso in
    the floor plane (`judge`'s distance); None when no pair is in it."""
    where = {robot.name: robot.base_pose for robot in state.robots}
    distances = [math.hypot(where[p][0] - where[e][0], where[p][1] - where[e][1])
                 for p, e in pairs if p in where and e in where]
    return min(distances) if distances else None


@dataclass(frozen=True)
class Refusal:
    """A sensing question the world refuses to answer, and why (its error reply's text)."""

    reason: str


@dataclass
class _ObstacleMetrics:
    min_clearance_m: float = math.inf
    contact_ticks: int = 0
    max_contacts: int = 0


@dataclass
class _Presence:
    """Which robots' agents are up, fed by the liveliness callback thread."""

    robots: frozenset[str]
    up: set[str] = field(default_factory=set)
    changes: queue.SimpleQueue = field(default_factory=queue.SimpleQueue)
    all_up: threading.Event = field(default_factory=threading.Event)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def seen(self, robot: str, alive: bool) -> None:
        with self.lock:
            was = robot in self.up
            (self.up.add if alive else self.up.discard)(robot)
            if self.up >= self.robots:
                self.all_up.set()
            else:
                self.all_up.clear()
        if was != alive:
            self.changes.put((robot, alive))


class World:
    """One episode on an open session."""

    def __init__(self, options: WorldOptions, session: zenoh.Session | None, stop: threading.Event,
                 publishers: CountedPublishers | None = None) -> None:
        """``session`` None, with ``publishers`` given (anything with `put(name, payload)`
        and `published`): a world without Zenoh, driven tick by tick through `play` by an
        in-process runner (lockstep, simulated robots only), which hands it the commands
        (`take_command`) and the questions (`answer_request`) itself."""
        self.options = options
        self.session = session
        self.stop = stop
        self.keys = Keys(options.session)
        self.scenario = options.scenario
        simulated = self.scenario.simulated()
        self.physics = make_physics(simulated, options.fidelity) if simulated.robots else NoBodies(simulated, options.fidelity)
        self.external = self.scenario.external_robots
        self.command_type = self.physics.command_type  # what command/<robot> carries at this fidelity
        self.sensing = SensingService(self.scenario)
        self._pairs = chase_pairs(self.scenario)  # what the progress' distance is of
        robots = self.physics.robots
        if options.clock == "lockstep":
            self.clock = LockstepClock(robots, options.deadline_s, delay_ticks=options.actuation_delay)
        elif options.clock == "realtime":
            self.clock = RealtimeClock(robots, self.scenario.control_period_s, delay_ticks=options.actuation_delay)
        else:
            raise ValueError(f"clock must be lockstep or realtime, got {options.clock!r}")
        self.info = episode_info(self.scenario, self.clock.mode, self.physics.link_names, self.physics.fidelity)
        self.drops = DropCounter(log, "world")
        limits = options.track_limits
        if options.clock == "lockstep":
            # The world's clock trails a body's by as much as its pose source lags (the pacing
            # releases the body by the poses that have come): only a clock far off is refused.
            limits = dataclasses.replace(limits, future_s=max(limits.future_s, LOCKSTEP_FUTURE_S))
        self.tracked = TrackedRobots(self.external, limits, self.drops)
        self._lost: dict[str, str] = {}  # external robots lost at the last tick, and why
        self._command_robots = {self.keys.command(robot): robot for robot in self.physics.robots}
        self._external_commands = {self.keys.command(robot) for robot in self.external}  # their bodies take them
        every_robot = [r.name for r in self.scenario.robots]
        self._question_robots = {self.keys.los_query(robot): robot for robot in every_robot}
        self._question_robots.update({self.keys.obstacle_query(robot): robot for robot in every_robot})
        self._held_questions: list[tuple[str, zenoh.Query, str]] = []  # lockstep: external robots' questions held
        self._ended = False  # after the last tick: held questions are answered at once
        self._wall_start: float | None = None  # monotonic, at tick 0
        self._pose_wait_s = 0.0  # lockstep: this tick's wait for the external robots' poses
        # Every robot's agent, simulated or external: the episode starts when all are up.
        self.presence = _Presence(frozenset(r.name for r in self.scenario.robots))
        self.recorder_up = threading.Event()  # a recorder announced itself (see wait_recorder)
        # refused: every request answered with an error; not_held: of those, the ones naming
        # a tick outside the sensing history (an agent far behind, or ahead of, the world).
        self.queries = {"los": 0, "obstacle": 0, "episode": 0, "refused": 0, "not_held": 0}
        self._queries_lock = threading.Lock()
        self.tick_costs = Samples(100_000)
        # A track written to a file spools its rows beside it as they come: the world's memory
        # stays flat however long the run.
        spool = options.tracks.with_name(options.tracks.name + ".rows") if options.tracks is not None else None
        self.track_log = TrackLog(spool) if options.tracks is not None or options.keep_track else None
        self.physics_cpu_s = 0.0  # the simulator's step alone (this thread's CPU), beside tick_costs
        self.obstacle_metrics = {robot: _ObstacleMetrics() for robot in robots}
        self.publishers = publishers if publishers is not None else CountedPublishers(session)
        self._questions: list[tuple[object, str]] = []  # the sensing queryables (`declare`)
        self._asked: dict[tuple[str, str], tuple[int, int]] = {}  # (kind, robot) -> last two ticks asked
        self._awaited: dict[tuple[str, str], int] = {}  # (kind, robot) -> tick of a question expected, not come

    # --- wiring ----------------------------------------------------------------------------

    def declare(self) -> None:
        s, k = self.session, self.keys
        # Lockstep is lossless (every tick's sensors reach the agents and the recorder, a
        # full queue waits); real time keeps only what is current (a full queue drops).
        congestion = zenoh.CongestionControl.BLOCK if self.clock.mode == "lockstep" else zenoh.CongestionControl.DROP
        fast = dict(encoding=MSGPACK, congestion_control=congestion, priority=zenoh.Priority.REAL_TIME, express=True)
        # Rare and meaningful: wait for room rather than lose them.
        sure = dict(encoding=MSGPACK, congestion_control=zenoh.CongestionControl.BLOCK,
                    reliability=zenoh.Reliability.RELIABLE)
        self._commands = Inbox(s, k.every(Kind.COMMAND), k.command(self.scenario.robots[0].name))
        self.tracked.declare(s, k)
        for robot in self.physics.robots:
            self.publishers.declare(f"sensors/{robot}", k.sensors(robot), **fast)
        # The sensing questions wait in Zenoh's channels for the loop (see `_serve_questions`).
        self._questions = [(s.declare_queryable(k.every(Kind.LOS), zenoh.handlers.FifoChannel(QUESTIONS_HELD)), "los"),
                           (s.declare_queryable(k.every(Kind.OBSTACLE), zenoh.handlers.FifoChannel(QUESTIONS_HELD)),
                            "obstacle")]
        self.publishers.declare("state", k.world_state(), encoding=MSGPACK, congestion_control=congestion)
        self.publishers.declare("progress", k.world_progress(), **sure)
        self.publishers.declare("events", k.world_events(), **sure)
        self.publishers.declare("episode", k.episode(), **sure)
        s.declare_queryable(k.episode(), self._on_episode_query)
        s.liveliness().declare_subscriber(k.every_token(), self._on_token, history=True)
        # Held: a token is undeclared when its object goes, and agents leave when it does.
        self._token = s.liveliness().declare_token(k.liveliness("world", self.options.name))

    def _take_command(self, sample: zenoh.Sample) -> None:
        """One sample of `command/*`: to the clock if it is a valid command of the robot
        whose key it came on; else dropped, counted."""
        key = str(sample.key_expr)
        if sample.kind != zenoh.SampleKind.PUT and key in self._command_robots:
            self.drops.drop("command", key, "a DELETE, not a command")
            return
        self.take_command(key, sample.payload.to_bytes())

    def take_command(self, key: str, payload: bytes) -> None:
        """One command's bytes, as they came on ``key``: to the clock if they decode to a
        valid command of the robot whose key it is; else dropped, counted."""
        robot = self._command_robots.get(key)
        if robot is None:
            if key not in self._external_commands:
                self.drops.drop("command", key, "no robot of this episode has this key")
            return
        try:
            command = self.command_type.decode(payload)
        except WireError as exc:
            self.drops.drop("command", key, str(exc))
            return
        if command.robot != robot:
            self.drops.drop("command", key, f"names robot {command.robot!r}")
            return
        arrival = self.clock.offer(command)
        if arrival in _REFUSED_ARRIVALS:
            self.drops.drop("command", key, f"{arrival}: tick {command.tick}, {_REFUSED_ARRIVALS[arrival]} "
                                            f"(open tick {self.clock.tick})")

    def _collect_commands(self) -> None:
        """Take the commands as they come until the tick may close (lockstep: every robot
        answered, or the deadline; real time: the end of its slot) or the world stops; then
        whatever else is already there. The questions that came meanwhile are answered
        after each command; while an expected one is due (`_question_due`), the loop
        looks for it (every `QUESTION_POLL_S`, after `QUESTION_POLL_FAST_S` every
        `QUESTION_POLL_MAX_S`) instead of sleeping until the next command."""
        clock, inbox, stop = self.clock, self._commands, self.stop
        slow_from = time.monotonic() + QUESTION_POLL_FAST_S
        while not clock.complete():
            remaining = clock.remaining()
            if remaining <= 0.0 or stop.is_set():
                break
            if self._awaited and self._question_due():
                sample = inbox.take_ready()
                if sample is None:
                    slow = time.monotonic() >= slow_from  # long late: look less often
                    time.sleep(min(remaining, QUESTION_POLL_MAX_S if slow else QUESTION_POLL_S))
                    self._serve_questions()
                    continue
            else:
                sample = inbox.take(min(remaining, STOP_POLL_S))
            if sample is not None:
                self._take_command(sample)
            self._serve_questions()
        while (sample := inbox.take_ready()) is not None:
            self._take_command(sample)
        self._serve_questions()

    def _question_due(self) -> bool:
        """Whether an awaited question may come any moment: one about an earlier tick (its
        agent may be waiting for the answer before it computes this tick's command), or one
        from a robot that has sent this tick's command (agents ask right after it). Until
        then the loop sleeps in its inbox: a command wakes it, and polling would only take
        CPU from the agents while they compute."""
        tick, answered = self.clock.tick, self.clock.answered()
        return any(asked < tick or robot in answered for (_, robot), asked in self._awaited.items())

    def _serve_questions(self) -> None:
        """Answer every sensing question that has come (on this, the loop's, thread: no
        Python callback thread of Zenoh's competes with the loop for the interpreter)."""
        if self._held_questions:
            held, self._held_questions = self._held_questions, []
            for kind, query, robot in held:
                self._answer_external(kind, query, robot)
        for queryable, kind in self._questions:
            for query in ready(queryable):
                robot = self._question_robots.get(str(query.key_expr))
                if robot in self.external:
                    self._answer_external(kind, query, robot)
                else:
                    self._answer(kind, query)

    def _answer_external(self, kind: str, query: zenoh.Query, robot: str) -> None:
        """An external robot's question: in lockstep held until the world's newest snapshot
        is within one period of the robot's newest pose (while the robot is tracked and
        the world runs); then answered from that snapshot."""
        if self.clock.mode == "lockstep" and not self.stop.is_set() and not self._ended:
            newest = self.sensing.newest_time()
            ahead = self.tracked.newest_time(robot)
            if robot not in self._lost and (newest is None or newest < ahead - self.scenario.control_period_s - 1e-9):
                self._held_questions.append((kind, query, robot))
                return
        self._answer(kind, query, newest=True)

    def linger(self, seconds: float) -> None:
        """After the episode: keep answering questions for ``seconds`` (the last ticks'
        answers, and anyone still asking) while the last messages leave."""
        give_up = time.monotonic() + seconds
        while time.monotonic() < give_up:
            self._serve_questions()
            time.sleep(min(STOP_POLL_S / 5, max(0.0, give_up - time.monotonic())))

    def _answer(self, kind: str, query: zenoh.Query, newest: bool = False) -> None:
        key = str(query.key_expr)
        answer = self.answer_request(kind, key, None if query.payload is None else query.payload.to_bytes(), newest)
        try:
            if isinstance(answer, Refusal):
                query.reply_err(answer.reason)
            else:
                query.reply(key, answer, encoding=MSGPACK)
        except zenoh.ZError as exc:  # the asker gave up (timeout) or went away
            log.info("world: could not answer on %s: %s", key, exc)

    def answer_request(self, kind: str, key: str, payload: bytes | None, newest: bool = False) -> bytes | Refusal:
        """One sensing question's bytes as they came on ``key`` (``kind``: "los" or
        "obstacle"): the reply's bytes, from the snapshot of the tick the request names
        (``newest``: from the newest snapshot), or a `Refusal` with the reason; counted
        either way."""
        request_type = LineOfSightRequest if kind == "los" else ObstacleRequest
        try:
            robot = self._question_robots.get(key)
            if robot is None:
                raise SensingError(f"no robot of this episode is asked about on {key!r}")
            if payload is None:
                raise WireError(request_type.__name__, "", "no payload")
            request = request_type.decode(payload)
            if request.robot != robot:
                raise SensingError(f"{request.robot!r} asked on the key of {robot!r}: ask on your own")
            if newest:
                _, answer = self.sensing.answer_newest(request)
            else:
                _, answer = self.sensing.answer(request)
                self._note_question(kind, robot, request.tick)
        except (WireError, SensingError) as exc:
            with self._queries_lock:
                self.queries["refused"] += 1
                if isinstance(exc, TickNotHeld):
                    self.queries["not_held"] += 1
            self.drops.drop(f"{request_type.__name__}", key, str(exc))
            return Refusal(str(exc))
        with self._queries_lock:
            self.queries[kind] += 1
        return answer

    def _note_question(self, kind: str, robot: str, tick: int) -> None:
        """The last two ticks ``robot`` asked about (``kind``), for `_prepare_answers`; an
        awaited question has come."""
        last = self._asked.get((kind, robot))
        if last is None or tick > last[1]:
            self._asked[(kind, robot)] = (-1 if last is None else last[1], tick)
        awaited = self._awaited.get((kind, robot))
        if awaited is not None and tick >= awaited:
            del self._awaited[(kind, robot)]

    def _prepare_answers(self, tick: int) -> None:
        """Compute now the answers about ``tick`` that the agents are expected to ask for
        (each asks at a steady rate: its last question's tick plus the gap between its last
        two), while they work on this tick, so that answering them is a look-up; and await
        them (`_collect_commands`). A wrong guess costs the computing and, while the next
        tick's commands are awaited, some looking; an unexpected question is answered as
        any other, when the loop next looks (after a command, or every `STOP_POLL_S`)."""
        expected: dict[str, list[str]] = {"los": [], "obstacle": []}
        for (kind, robot), (before, last) in list(self._asked.items()):
            if before >= 0 and tick == 2 * last - before:
                expected[kind].append(robot)
                self._awaited[(kind, robot)] = tick
        for key, awaited in list(self._awaited.items()):
            if awaited < tick - 1:  # its agent went on without asking: no longer awaited
                del self._awaited[key]
        if expected["los"] or expected["obstacle"]:
            self.sensing.prepare(tick, tuple(expected["los"]), tuple(expected["obstacle"]))

    def _on_episode_query(self, query: zenoh.Query) -> None:
        with self._queries_lock:
            self.queries["episode"] += 1
        query.reply(self.keys.episode(), self.info.encode(), encoding=MSGPACK)

    def _on_token(self, sample: zenoh.Sample) -> None:
        try:
            participant, name = self.keys.parse_token(str(sample.key_expr))
        except ValueError as exc:
            self.drops.drop("liveliness token", str(sample.key_expr), str(exc))
            return
        if participant == "agent" and name in self.presence.robots:
            self.presence.seen(name, sample.kind == zenoh.SampleKind.PUT)
        elif participant == "recorder" and sample.kind == zenoh.SampleKind.PUT:
            self.recorder_up.set()

    # --- the episode -----------------------------------------------------------------------

    def wait_for_agents(self) -> None:
        wait = self.options.wait_agents_s
        if wait <= 0:
            return
        give_up = time.monotonic() + wait
        while not self.stop.is_set() and not (
            self.presence.all_up.is_set() and (self.recorder_up.is_set() or not self.options.wait_recorder)
            and self.tracked.all_seen()
        ):
            self.tracked.drain(self.physics.time)
            self._serve_questions()
            if time.monotonic() >= give_up:
                with self.presence.lock:
                    absent = sorted(self.presence.robots - self.presence.up)
                if absent:
                    log.warning("world: no agent for %s after %.1f s; starting anyway", ", ".join(absent), wait)
                if self.options.wait_recorder and not self.recorder_up.is_set():
                    log.warning("world: no recorder after %.1f s; starting anyway", wait)
                unseen = sorted(set(self.external) - self.tracked.seen_before_start)
                if unseen:
                    log.warning("world: no pose of %s after %.1f s; starting anyway", ", ".join(unseen), wait)
                return
            self.presence.all_up.wait(0.01 if self.external else 0.05)
        # Drain: arrivals before the start are not news.
        while not self.presence.changes.empty():
            self.presence.changes.get_nowait()

    def run(self) -> dict[str, object]:
        self.declare()
        log.info("world: session %s, scenario %s, %s, robots %s%s", self.options.session, self.scenario.name,
                 self.clock.mode, ", ".join(self.physics.robots) or "none simulated",
                 f", external {', '.join(self.external)}" if self.external else "")
        self.wait_for_agents()
        return self.play(self._advance)

    def play(self, advance: Callable[[int, float], None]) -> dict[str, object]:
        """The episode from tick 0 to its end; its summary. Per tick: `_observe` (the
        sensing snapshot in; is it over?), then ``advance(tick, started)``, which tells
        the bodies what they feel, collects the commands and ends with `conclude` (the
        Zenoh loop's `_advance`, or an in-process runner's own)."""
        self.tracked.started = True  # poses count from here: the sources' clocks are anchored at the start
        self._wall_start = time.monotonic()
        self.publishers.put("episode", self.info.encode())
        self._event("start", 0, f"{self.scenario.name}: {self.scenario.n_ticks} ticks of "
                                f"{self.scenario.control_period_s * 1e3:g} ms, {self.clock.mode}")
        verdict, tick = None, 0
        for tick in range(self.scenario.n_ticks + 1):
            started = time.perf_counter()
            verdict = self._observe(tick)
            if verdict is not None or self.stop.is_set():
                self._record(tick, last=True)
                break
            advance(tick, started)
        kind, detail, robot = verdict or ("end", "interrupted", None)
        if kind != "end":  # a capture or a fall: its own event, then the end
            self._event(kind, tick, detail, robot)
            detail = kind
        self._ended = True
        self._serve_questions()
        if self.options.tracks is not None:
            self._save_tracks(self.options.tracks)
        summary = self.summary(tick, detail)
        self._event("end", tick, self._end_text(summary))
        summary["published"] = dict(self.publishers.published)  # the end event included
        return summary

    def _save_tracks(self, path: Path) -> None:
        """Whole or not at all: a world killed while writing leaves no half file behind."""
        partial = path.with_name(path.name + ".partial")
        self.track_log.save(partial)  # type: ignore[union-attr]
        partial.replace(path)
        self.track_log.remove_spool()  # type: ignore[union-attr]

    def _observe(self, tick: int) -> tuple[str, str, str | None] | None:
        """The world at ``tick``: sensing snapshot in, is it over? (Its ground truth goes
        out in `_record`, after the commands: the agents wait for nothing of it.)"""
        poses = self.physics.poses()
        falls = {robot: self.physics.fall_reason(robot) for robot in self.physics.robots}
        if self.external:
            tracked = self._observe_external(tick)
            poses.update(tracked)
            falls.update(self.tracked.fall_reasons(tracked))
        self.sensing.update(tick, self.physics.time, poses, self._lost)
        self._report_presence(tick)
        return judge(self.scenario, tick, poses, falls)

    def _track_time(self) -> float:
        """The clock external robots' poses are judged by: lockstep, the world's time (the
        sources keep pace with it); real time, the wall clock since the start, which the
        sources keep to whether or not the world falls behind it."""
        if self.clock.mode == "lockstep" or self._wall_start is None:
            return self.physics.time
        return time.monotonic() - self._wall_start

    def _observe_external(self, tick: int) -> dict[str, Pose]:
        """The external robots at ``tick``: their poses (in lockstep waited for, up to the
        deadline, until the newest has reached the tick's time), the lost ones' reasons in
        `_lost`, and an event whenever one is lost or found again."""
        now = self.physics.time
        self.tracked.drain(self._track_time())
        if self.clock.mode == "lockstep":
            behind = [r for r in self.external if (r not in self._lost or tick == 0)
                      and self.tracked.newest_time(r) < now - 1e-9]
            waited = time.perf_counter()
            patience = self.options.pose_deadline_s or self.options.deadline_s
            if tick == 0:  # the first pose after the start comes after each chain's first tick
                patience = max(patience, self.options.wait_agents_s)
            give_up = time.monotonic() + patience
            while behind and not self.stop.is_set() and time.monotonic() < give_up:
                time.sleep(QUESTION_POLL_S * 5)
                self.tracked.drain(now)
                self._serve_questions()
                behind = [r for r in behind if self.tracked.newest_time(r) < now - 1e-9]
            self._pose_wait_s = time.perf_counter() - waited
        tracked, lost = self.tracked.update(self._track_time())
        for robot, reason in lost.items():
            if robot not in self._lost and (tick > 0 or self.tracked.tracks[robot].last is not None):
                self._event("pose_lost", tick, reason, robot)
        for robot in tracked:
            if robot in self._lost and self.tracked.tracks[robot].losses > 0:
                self._event("pose_found", tick, f"{robot}'s pose is trusted again", robot)
        self._lost = lost
        return tracked

    def _advance(self, tick: int, started: float) -> None:
        """Tell every body what it feels at ``tick``, collect the commands, step."""
        # The questions about the last tick that came while it stepped: answered before the
        # sensors go out, so that the agents have them when their next tick begins.
        self._serve_questions()
        # Open before publishing: a quick agent's answer may arrive before put returns.
        self.clock.open(tick)
        for robot in self.physics.robots:
            self.publishers.put(f"sensors/{robot}", self.physics.proprioception(robot, tick).encode())
        self._serve_questions()
        self._prepare_answers(tick)
        busy = time.perf_counter() - started
        self._collect_commands()
        outcome = self.clock.close()
        resumed = time.perf_counter()
        self.conclude(tick, outcome)
        # What the world itself spends per tick, without the waits for the agents and the poses.
        self.tick_costs.append(busy - self._pose_wait_s + time.perf_counter() - resumed)
        self._pose_wait_s = 0.0

    def conclude(self, tick: int, outcome: TickOutcome) -> None:
        """The end of ``tick`` once its commands are in (``outcome``, the clock's): its
        ground truth out, the misses reported, the commands applied, one step."""
        self._record(tick)
        for robot in outcome.started_missing:
            self._event("deadline_miss", tick, f"{robot} sent no command in time for tick {tick}; holding its "
                                               f"last ({self.clock.counts(robot).missed} missed so far)", robot)
        for robot, command in outcome.commands.items():
            if command is not None:
                self.physics.apply(robot, command)
        physics_from = time.thread_time()
        self.physics.step()
        self.physics_cpu_s += time.thread_time() - physics_from

    def _record(self, tick: int, last: bool = False) -> None:
        """The ground truth of ``tick`` out (every `state_every`-th tick, and the duration's
        last), the progress (every `progress_every`-th tick, and the ``last`` however the
        episode ends), and its obstacle contacts counted."""
        o = self.options
        publish_state = tick == self.scenario.n_ticks or tick % o.state_every == 0
        publish_progress = last or tick == self.scenario.n_ticks or tick % o.progress_every == 0
        if publish_state or publish_progress:
            state = self.physics.world_state(tick)
            if self.external:
                state = WorldState(tick=tick, time=state.time, robots=(*state.robots, *self.tracked.states()))
            if publish_state:
                self.publishers.put("state", state.encode())
                if self.track_log is not None:
                    self.track_log.add(state)
            if publish_progress:
                progress = WorldProgress(tick=tick, time=state.time, distance=closest_distance(self._pairs, state))
                self.publishers.put("progress", progress.encode())
        self._track_obstacles()

    def _track_obstacles(self) -> None:
        contacts = self.physics.obstacle_contacts()
        for robot, metrics in self.obstacle_metrics.items():
            metrics.min_clearance_m = min(metrics.min_clearance_m, self.physics.obstacle_clearance(robot))
            if contacts[robot]:
                metrics.contact_ticks += 1
                metrics.max_contacts = max(metrics.max_contacts, contacts[robot])

    def _report_presence(self, tick: int) -> None:
        while not self.presence.changes.empty():
            robot, alive = self.presence.changes.get_nowait()
            if alive:
                log.info("world: agent %s is back at tick %d", robot, tick)
            else:
                self._event("robot_lost", tick, f"the agent of {robot} went away", robot)

    def _event(self, kind: str, tick: int, detail: str, robot: str | None = None) -> None:
        if len(detail) > MAX_DETAIL_TEXT:
            detail = detail[: MAX_DETAIL_TEXT - 3] + "..."
        log.info("world: %s at tick %d: %s", kind, tick, detail)
        self.publishers.put("events", EpisodeEvent(kind=kind, tick=tick, time=self.physics.time,
                                         detail=detail, robot=robot).encode())

    def summary(self, tick: int, reason: str) -> dict[str, object]:
        with self._queries_lock:
            queries = dict(self.queries)
        obstacles = {}
        for robot, metrics in self.obstacle_metrics.items():
            clearance = metrics.min_clearance_m
            obstacles[robot] = {"min_clearance_m": None if math.isinf(clearance) else round(clearance, 4),
                                "contact_ticks": metrics.contact_ticks, "max_contacts": metrics.max_contacts}
        return {
            "scenario": self.scenario.name, "session": self.options.session, "clock": self.clock.mode,
            "actuation_delay": self.clock.delay_ticks, "end": reason, "last_tick": tick, "sim_time_s": round(self.physics.time, 6),
            "commands": self.clock.stats(), "dropped": self.drops.counts(), "queries": queries,
            "tick_cost_ms": percentiles(self.tick_costs, scale=1e3), "obstacles": obstacles,
            "physics_cpu_ms": round(1e3 * self.physics_cpu_s / tick, 4) if tick else None,
            "external": self.tracked.summary(self._track_time()),
            "published": dict(self.publishers.published),
        }

    @staticmethod
    def _end_text(summary: dict[str, object]) -> str:
        parts = [str(summary["end"])]
        for robot, counts in summary["commands"].items():
            parts.append(f"{robot}: {counts['on_time']} on time, {counts['late']} late, {counts['missed']} missed")
        return "; ".join(parts)


def run_world(options: WorldOptions, stop: threading.Event | None = None) -> dict[str, object]:
    """Run one episode; returns its summary (the command prints it as JSON)."""
    stop = stop or threading.Event()
    # SIGINT and SIGTERM end the episode cleanly: the loop sees ``stop``.
    with stop_on_signals(stop, log):
        config = load_config(options.config, connect=options.connect, listen=options.listen)
        session = open_session(config, options.connect_retry_s, stop)
        try:
            world = World(options, session, stop)
            summary = world.run()
            world.linger(FLUSH_GRACE_S)  # even when stopped by a signal: the end event matters
            return summary
        finally:
            session.close()
