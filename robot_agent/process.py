"""The agent process: one robot's brain on its own Zenoh session.

Per control tick k, driven by the body (the world publishes tick k, and in lockstep waits
for the answer):

    sensors/<robot>  ──► proprioception k (the robot's odometry, in its own frame)
    line of sight, closest obstacle: the answers to the queries of the last sensor tick
                     ──► VelocityLaw (1)-(2) ──► (v, ω), held until the next measurement
    unicycle: command/<robot> ◄── BodyVelocityCommand(v, ω)
    lip:      GaitGenerator (3)-(9) on the reported LIP state ──► LipCommand(ZMP velocity
              and the plan's next ones, the footstep landed last, heading)
    mujoco:   WalkingController (robot_agent.joint_level) on the body's Proprioception, the
              same (v, ω) and closest obstacle ──► JointCommand(positions, velocities,
              stiffness 1)
    ---- the command is sent; nothing below delays it ----
    every n-th tick: los/<robot>, obstacle/<robot> queries for tick k leave, not awaited
    plan/<robot> ◄── Plan every `plan_every` ticks (lip, mujoco: in the gait's frame)
    status/<robot> ◄── Status every `status_every` ticks (role, evading, v, ω, heading error,
                       timing, solver stats)

The command goes first: in lockstep the world waits for it, so whatever the command does
not need (the plan, the status, the bookkeeping, the next questions) comes after it.

A one-tick sensing delay. The queries of sensor tick k are answered (by the world's loop,
while the agent goes on; the replies wait in Zenoh's channels) from the world's snapshot of
tick k, and their answers are first used at tick k+1: the law and the gait see exteroception one control
tick (10 ms) old, as behind any real camera pipeline, whose frame is processed while the
robot moves. At tick k+1 the agent waits for them only if they have not arrived yet, so
the answer used at every tick is exactly the tick-k one, whatever the timing: lockstep
runs stay deterministic (on one host or several). The first tick the agent sees is the
exception: there is no earlier measurement, so it asks and waits before its command
(the robot does not move before it has looked). A question that gets no valid answer
within `query_timeout_s` is counted (`queries.failed`, and the reason in `dropped`); the
law then holds its last measurement (its last command) and the gait its last obstacle
sighting; before any valid line of sight the law runs without one.

What the agent may see. It subscribes to its own `sensors/<robot>` and to the world's
liveliness tokens (to notice the world going away), and it asks its own sensing
queryables; nothing else. Every subscription goes through `Agent.subscribe`, which records
it: `Agent.subscriptions` (also logged and printed in the agent's summary) is what a test
checks against the world state's key. The world's ground truth never reaches an agent.

Driven by a given velocity (`AgentOptions.velocity`, `robot_agent.teleop`): with no world
to ask (a real NAO on its own), the agent uses that (v, ω) in place of laws (1)-(2), asks
no questions (the gait sees no obstacle) and otherwise ticks as above; `set_velocity`
changes the command from another thread (the standard input's reader).

Order matters: the liveliness token `alive/agent/<robot>` is declared after every
subscriber, because the world starts tick 0 when it sees it.

Threads: the loop takes its sensors (the body's `Inbox`) and its replies from Zenoh's
channels itself, so no Python callback runs between the network and the loop; only the
world's liveliness comes on a callback.

When the world goes away the agent exits, or (``exit_when_world_leaves`` false) waits for
the next one: its body sends nothing meanwhile (a simulated robot's body is the world; a
NAO's bridge holds its own safety layer, which takes over when the commands stop). When a
world's token comes back the agent starts over, as at its first tick: its body forgets the
old world's ticks, the controller its state (the new world starts from its scenario).

Nothing from the wire is trusted: bad payloads and bad replies are counted and logged
(`messages.runtime.DropCounter`), never raised. SIGINT/SIGTERM end the loop; the session is closed by whoever
opened it (`run_agent` does, in every case).
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable, Protocol

import numpy as np
import zenoh

from messages.body import Proprioception
from messages.codec import Message
from messages.errors import WireError
from messages.angles import wrap_angle
from messages.keys import Keys, Kind
from messages.runtime import MSGPACK, CountedPublishers, DropCounter, Samples, percentiles, stop_on_signals
from messages.sensing import LineOfSightReply, LineOfSightRequest, ObstacleReply, ObstacleRequest
from messages.telemetry import Plan, Status
from messages.world import FIDELITIES
from messages.template import (LIP_AHEAD, MAX_SPEED, MAX_TURN_RATE, MAX_ZMP_SPEED, BodyVelocityCommand, LipCommand,
                               TemplateSensors)
from robot_agent.bodies import Body, SimulatedBody
from robot_agent.footsteps import ObstacleSighting
from robot_agent.gait import GaitGenerator
from robot_agent.lip import LipState
from robot_agent.params import ControllerParams
from robot_agent.support_polygon import support_region
from robot_agent.teleop import parse_velocity
from robot_agent.timeline import Footstep
from robot_agent.velocity import LineOfSight, VelocityCommand, VelocityLaw

if TYPE_CHECKING:
    from robot_agent.joint_level import JointLevelController

log = logging.getLogger("agent")

READ_TIMEOUT_S = 0.2
QUERY_GRACE_S = 0.1  # beyond the query timeout, for Zenoh to deliver its time-out reply
REPLIES_HELD = 64  # per query
# 10 Hz at the 100 Hz control rate: for plots and monitoring; the agent's summary has the
# ticks' timings, and every status costs each of its subscribers (recorder, launcher) a message.
STATUS_EVERY = 10
FLUSH_GRACE_S = 0.1
TIMING_SAMPLES = 100_000  # the newest, per timing (a float64 ring: 0.8 MB from the start)


@dataclass(frozen=True)
class AgentOptions:
    name: str
    role: str
    session: str
    fidelity: str
    params: ControllerParams = field(default_factory=ControllerParams)
    sensor_rate_hz: float | None = 50.0  # exteroception; None: every tick
    control_period_s: float = 0.01
    query_timeout_s: float = 0.5
    status_every: int = STATUS_EVERY
    plan_every: int = 5
    exit_when_world_leaves: bool = True
    # (v, ω) in place of laws (1)-(2) (`robot_agent.teleop`): the agent then asks the world
    # nothing; `Agent.set_velocity` changes it while it runs.
    velocity: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.role not in ("pursuer", "evader"):
            raise ValueError(f"role must be pursuer or evader, got {self.role!r}")
        if self.fidelity not in FIDELITIES:
            raise ValueError(f"fidelity must be one of {', '.join(FIDELITIES)}, got {self.fidelity!r}")
        if self.sensor_rate_hz is not None and not self.sensor_rate_hz > 0:
            raise ValueError("sensor_rate_hz must be positive")
        if self.status_every < 1 or self.plan_every < 1:
            raise ValueError("status_every and plan_every must be at least 1")
        if self.velocity is not None:
            parse_velocity(f"{self.velocity[0]!r} {self.velocity[1]!r}")

    @property
    def sensor_every(self) -> int:
        if self.sensor_rate_hz is None:
            return 1
        return max(1, round(1.0 / (self.sensor_rate_hz * self.control_period_s)))


def _clip(value: float, bound: float) -> float:
    return max(-bound, min(bound, value))


@dataclass(frozen=True)
class _PlanSource:
    """What `_publish_plan` reads of a tick's sensors: the `mujoco` fidelity's CoM is the
    walking controller's estimate, not a reported one."""

    tick: int
    time: float
    com: np.ndarray
    measured_zmp: np.ndarray | None = None  # from the foot forces, when they carry load


QUESTION_KINDS = {"los": (LineOfSightRequest, LineOfSightReply), "obstacle": (ObstacleRequest, ObstacleReply)}


def checked_reply(payload: bytes, reply_type: type[Message], asked_tick: int, robot: str, key: str,
                  drops: DropCounter) -> Message | None:
    """A reply's bytes decoded, if they are valid, for ``robot``, and about the tick asked
    or earlier (a camera's measurement may precede the question); else None, counted."""
    try:
        decoded = reply_type.decode(payload)
    except WireError as exc:
        drops.drop("reply", key, str(exc))
        return None
    except Exception as exc:  # noqa: BLE001 - whatever the bytes, a counted drop
        drops.drop("reply", key, f"unreadable: {exc!r}"[:200])
        return None
    if decoded.robot != robot:
        drops.drop("reply", key, f"answers {decoded.robot!r}")
    elif decoded.tick > asked_tick:
        drops.drop("reply", key, f"describes tick {decoded.tick}, asked about tick {asked_tick}")
    else:
        return decoded
    return None


class Senses(Protocol):
    """Where an agent's questions go (line of sight, closest obstacle) and their answers
    come from: the world's sensing queryables (`ZenohSenses`), or a world in the same
    process (deploy.inprocess)."""

    def ask(self, tick: int) -> object:
        """Send this tick's questions, every kind of `QUESTION_KINDS`, without waiting; a
        handle for `answers`, whose ``tick`` is the tick asked about."""

    def answers(self, asked: object) -> dict[str, Message | None]:
        """Every kind's answer to the questions ``asked``, waiting for them if they are on
        their way: the last valid reply, or None (the reason counted)."""

    def drain(self, asked: object) -> None:
        """Take in the replies already there, without waiting."""


class _Questions:
    """One sensor tick's queries in flight. Zenoh queues each query's replies in a channel
    of its own, closed when the query is over (answered, refused or timed out); the agent
    reads, checks and decodes them on its own thread when it uses them (`Agent._use`), so
    no Python callback runs for them on Zenoh's threads."""

    def __init__(self, tick: int, issued_at: float) -> None:
        self.tick = tick
        self.issued_at = issued_at
        # kind -> (the reply channel, None once it is closed or if the query could not be
        # sent; key; reply type)
        self.asked: dict[str, tuple[object | None, str, type[Message]]] = {}
        self.answers: dict[str, Message | None] = {}  # the last valid reply so far, per kind


class ZenohSenses:
    """The world's sensing queryables, `los/<robot>` and `obstacle/<robot>`, over Zenoh."""

    def __init__(self, session: zenoh.Session, keys: Keys, robot: str, timeout_s: float, drops: DropCounter) -> None:
        self.robot = robot
        self.timeout_s = timeout_s
        self.drops = drops
        # Declared once: a querier resolves its key and route once, not per question. Not
        # express: sent express, right after the command, the questions made a loaded
        # machine drop some of the statuses behind them (DROP congestion) on their way to
        # the recorder; batched with them, none.
        keyed = {"los": keys.los_query(robot), "obstacle": keys.obstacle_query(robot)}
        self._queriers = {kind: session.declare_querier(keyed[kind], timeout=timeout_s) for kind in QUESTION_KINDS}
        self._keys = {kind: str(querier.key_expr) for kind, querier in self._queriers.items()}

    def ask(self, tick: int) -> _Questions:
        """Send this tick's questions without waiting: their replies wait in Zenoh's
        channels until `answers` reads them."""
        questions = _Questions(tick, time.monotonic())
        for kind, (request_type, reply_type) in QUESTION_KINDS.items():
            key = self._keys[kind]
            try:
                # A FIFO (a ring channel loses what it holds once the query is over); the world
                # sends one reply, and `drain` empties a channel a flood filled.
                replies = self._queriers[kind].get(zenoh.handlers.FifoChannel(REPLIES_HELD),
                                                   payload=request_type(robot=self.robot, tick=tick).encode())
            except zenoh.ZError as exc:
                self.drops.drop("reply", key, f"query failed: {exc}")
                replies = None
            questions.asked[kind] = (replies, key, reply_type)
        return questions

    def _check(self, reply: zenoh.Reply, questions: _Questions, key: str, reply_type: type[Message]) -> Message | None:
        try:
            if reply.ok is None:
                self.drops.drop("reply", key, f"error: {reply.err.payload.to_string()[:200]}")
                return None
            payload = reply.ok.payload.to_bytes()
        except Exception as exc:  # noqa: BLE001 - whatever came, a counted drop
            self.drops.drop("reply", key, f"unreadable: {exc!r}"[:200])
            return None
        return checked_reply(payload, reply_type, questions.tick, self.robot, key, self.drops)

    def _read(self, questions: _Questions, wait: bool) -> None:
        """Check and keep the replies that came (``wait``: until Zenoh closes each query's
        channel: at once when all its replies are in, else when they come or at the query's
        timeout, Zenoh's `query_timeout_s`)."""
        for kind, (replies, key, reply_type) in questions.asked.items():
            while replies is not None:
                try:
                    reply = replies.recv() if wait else replies.try_recv()  # type: ignore[attr-defined]
                except zenoh.ZError:  # closed: the query is over
                    questions.asked[kind] = (None, key, reply_type)
                    break
                if reply is None:  # (not waiting) nothing more yet
                    break
                checked = self._check(reply, questions, key, reply_type)
                if checked is not None:
                    questions.answers[kind] = checked  # several valid replies: the last one, as they came

    def drain(self, asked: object) -> None:
        """A reply channel holds REPLIES_HELD, and a full one holds up Zenoh's receiving
        thread, hence the sensors too: the loop drains when no sensors came for a while."""
        assert isinstance(asked, _Questions)
        self._read(asked, wait=False)

    def answers(self, asked: object) -> dict[str, Message | None]:
        assert isinstance(asked, _Questions)
        self._read(asked, wait=True)
        waited = time.monotonic() - asked.issued_at
        if waited > self.timeout_s + QUERY_GRACE_S:
            log.warning("agent %s: the questions of tick %d were over only after %.2f s", self.robot,
                        asked.tick, waited)
        return {kind: asked.answers.get(kind) for kind in asked.asked}


class Agent:
    """One robot's agent on an open session."""

    def __init__(self, options: AgentOptions, session: zenoh.Session | None, stop: threading.Event,
                 publishers: CountedPublishers | None = None) -> None:
        """``session`` None, with ``publishers`` given (anything with `put(name, payload)`
        and `published`): an agent without Zenoh, whose body and senses an in-process
        runner hands to `declare` (deploy.inprocess)."""
        self.options = options
        self.session = session
        self.stop = stop
        self.keys = Keys(options.session)
        self.name = options.name
        self.drops = DropCounter(log, f"agent {options.name}")
        self.subscriptions: list[str] = []
        self.law = VelocityLaw(options.role, options.params.velocity)  # type: ignore[arg-type]
        self.gait: GaitGenerator | None = None
        self._landed: Footstep | None = None  # lip: the footstep landed last, sent on every command
        self.joint_controller: JointLevelController | None = None
        self.command = VelocityCommand(0.0, 0.0, 0.0, False)
        if options.velocity is not None:
            self.command = VelocityCommand(float(options.velocity[0]), float(options.velocity[1]), 0.0, False)
        self.obstacle: ObstacleSighting | None = None
        self._sighted = False  # a valid line-of-sight answer has come at least once
        self._pending: object | None = None  # the last sensor tick's questions, in flight (a `Senses` handle)
        self.senses: Senses | None = None
        self.sensing_tick = -1  # the tick of the answers in use (the one-tick delay, see above)
        self.ticks = 0
        self.last_tick = -1
        self._cpu_from: float | None = None  # the process's CPU time at the first tick
        self.queries = {"los": 0, "obstacle": 0, "failed": 0}
        self.tick_ms = Samples(TIMING_SAMPLES)
        # The control law's own CPU (this thread's, from the sensors decoded to the command
        # built), beside `cpu_per_tick_ms`, the whole process's: what the rest costs.
        self.controller_cpu_s = 0.0
        self.controller_ticks = 0
        self.mpc_ms = Samples(TIMING_SAMPLES)
        self.qp_fallbacks = 0
        self.world_seen = threading.Event()
        self.world_gone = threading.Event()
        self.world_back = threading.Event()  # a world came after one had gone: start over
        self.episodes = 1  # the worlds this agent has served
        self._fresh = True  # no tick of this world yet: the first one asks and waits
        self.body: Body | None = None
        self.publishers = publishers if publishers is not None else CountedPublishers(session)
        self._status_evading = False  # as the last status said
        self._last_mpc_ms = 0.0
        self._token = None
        self._declared: list[object] = []  # held: a dropped declaration may end early

    # --- wiring --------------------------------------------------------------------------------

    def subscribe(self, key: str, handler: object) -> object:
        """The only way this agent subscribes to anything (``handler``: a callback or a
        Zenoh channel): recorded in `subscriptions`. Only
        keys inside `allowed_subscriptions` (its own sensors, the world's presence) pass:
        anything reaching the ground truth, the events or another robot's keys is refused
        with a ValueError before it is declared."""
        wanted = zenoh.KeyExpr(key)
        if not any(zenoh.KeyExpr(allowed).includes(wanted) for allowed in self.allowed_subscriptions()):
            raise ValueError(f"agent {self.name} may not subscribe to {key!r}: only to "
                             f"{', '.join(self.allowed_subscriptions())}")
        self.subscriptions.append(key)
        subscriber = self.session.declare_subscriber(key, handler)
        self._declared.append(subscriber)
        return subscriber

    def allowed_subscriptions(self) -> tuple[str, ...]:
        return (self.keys.sensors(self.name), f"{self.keys.prefix}/alive/world/*")

    def declare(self, body: Body | None = None, senses: Senses | None = None) -> None:
        """Its body (default: the world's, over Zenoh), its senses (default: the world's
        queryables) and its telemetry; then, on a session, the world's presence and its own
        token. Without a session (an in-process runner) both ``body`` and ``senses`` are given."""
        s, k, name = self.session, self.keys, self.name
        if s is None:
            if body is None or senses is None:
                raise ValueError(f"agent {name}: without a session, give it a body and senses")
            self.body, self.senses = body, senses
            return
        late = self.options.params.walking.actuation_delay if self.options.fidelity == "mujoco" else 0
        self.body = body or SimulatedBody(s, k, name, Kind.SENSORS.type_at(self.options.fidelity), self.subscribe,
                                         self.drops, self.options.control_period_s, answer_behind=late)
        self.senses = senses or ZenohSenses(s, k, name, self.options.query_timeout_s, self.drops)
        telemetry = dict(encoding=MSGPACK, congestion_control=zenoh.CongestionControl.DROP)
        self.publishers.declare("status", k.status(name), **telemetry)
        self.publishers.declare("plan", k.plan(name), **telemetry)
        world_tokens = self.allowed_subscriptions()[1]  # the world's presence: a liveliness subscriber
        self.subscriptions.append(world_tokens)
        self._declared.append(s.liveliness().declare_subscriber(world_tokens, self._on_world_token, history=True))
        self._load_controller()
        # Last: the world starts the episode when it sees this token.
        self._token = s.liveliness().declare_token(k.liveliness("agent", name))
        log.info("agent %s: %s %s, subscriptions %s", name, self.options.role, self.options.fidelity, self.subscriptions)

    def _load_controller(self) -> None:
        """Import now what the first tick would (at mujoco, the robot model's libraries, a
        good part of a second): once the token is up the world may start, and in real time
        every tick that a slow first one overruns is a missed command."""
        if self.options.fidelity == "mujoco":
            import robot_agent.joint_level  # noqa: F401

    def _on_world_token(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            if self.world_gone.is_set() and not self.options.exit_when_world_leaves:
                self.world_gone.clear()
                if self.body is not None:
                    self.body.reset()  # now, before the new world's first sensors come
                self.world_back.set()
            self.world_seen.set()
        elif self.world_seen.is_set():
            self.world_gone.set()
            if not self.options.exit_when_world_leaves:
                log.info("agent %s: the world went away after tick %d; waiting for the next", self.name, self.last_tick)

    def _start_over(self) -> None:
        """A new world: the controller as at the agent's start, its questions forgotten."""
        self.world_back.clear()
        log.info("agent %s: a world is back after tick %d; starting over", self.name, self.last_tick)
        self.episodes += 1
        self.law = VelocityLaw(self.options.role, self.options.params.velocity)  # type: ignore[arg-type]
        self.gait = None
        self._landed = None
        self.joint_controller = None
        self.command = VelocityCommand(0.0, 0.0, 0.0, False)
        self.obstacle = None
        self._sighted = False
        self._pending = None
        self.sensing_tick = -1
        self._fresh = True

    @property
    def driven(self) -> bool:
        """Driven by a given velocity (`AgentOptions.velocity`), not by laws (1)-(2)."""
        return self.options.velocity is not None

    def set_velocity(self, v: float, omega: float) -> None:
        """The given velocity from the next tick on (any thread: one assignment)."""
        if not self.driven:
            raise RuntimeError("set_velocity: this agent follows laws (1)-(2); start it with a velocity")
        self.command = VelocityCommand(float(v), float(omega), 0.0, False)

    # --- the loop ----------------------------------------------------------------------------

    def run(self) -> dict[str, object]:
        if self.body is None:
            self.declare()
        assert self.body is not None
        while not self.stop.is_set():
            if self.options.exit_when_world_leaves and self.world_gone.is_set():
                log.info("agent %s: the world went away after tick %d", self.name, self.last_tick)
                break
            if self.world_back.is_set():
                self._start_over()
            sensed = self.body.read(READ_TIMEOUT_S)
            if sensed is None:
                self.drain_replies()
                continue
            try:
                self.tick(sensed)
            except Exception:  # a controller bug: say where, then run_agent closes the session
                log.exception("agent %s: tick %d failed", self.name, sensed.tick)
                raise
        time.sleep(FLUSH_GRACE_S)
        return self.summary()

    def tick(self, sensed: Message) -> None:
        started = time.perf_counter()
        tick = sensed.tick
        if self.world_back.is_set():  # a new world's sensors: they come after its token
            self._start_over()
        first = self._fresh
        self._fresh = False
        if first:
            self._cpu_from = time.process_time()
        if self._pending is not None:  # the last sensor tick's answers: from this tick on
            self._use(self._pending)
            self._pending = None
        if first and not self.driven:  # nothing measured yet: this one tick waits for its own answers
            self._use(self._ask(tick))
        fidelity = self.options.fidelity
        plan = None
        controller_from = time.thread_time()
        if fidelity == "unicycle":
            # Within the wire's sanity bounds whatever the parameters say (the schema would refuse it).
            command: Message = BodyVelocityCommand(robot=self.name, tick=tick, v=_clip(self.command.v, MAX_SPEED),
                                                   omega=_clip(self.command.omega, MAX_TURN_RATE))
        elif fidelity == "lip":
            command, plan = self._lip_command(sensed)  # type: ignore[arg-type]
        else:
            command, plan = self._joint_command(sensed)  # type: ignore[arg-type]
        controller_cpu = time.thread_time() - controller_from
        self.body.send(command)  # type: ignore[union-attr]
        # tick_ms: what the world waits for, from the sensors to the command sent.
        elapsed_ms = (time.perf_counter() - started) * 1e3
        if not first and not self.driven and tick % self.options.sensor_every == 0:
            self._pending = self._ask(tick)
        self.ticks += 1
        self.last_tick = tick
        self.tick_ms.append(elapsed_ms)
        if not first:  # the first tick's imports and factorisations are not the controller's running cost
            self.controller_cpu_s += controller_cpu
            self.controller_ticks += 1
        if plan is not None:
            self._publish_plan(*plan)
        # Also at once when the evader starts or stops running: the launcher and the recorder
        # learn when it did to the tick, not to the status period.
        if tick % self.options.status_every == 0 or self.command.evading != self._status_evading:
            self._publish_status(sensed, elapsed_ms)

    # --- exteroception -----------------------------------------------------------------------

    def _ask(self, tick: int) -> object:
        """Send this tick's questions (line of sight, closest obstacle) without waiting."""
        for kind in QUESTION_KINDS:
            self.queries[kind] += 1
        return self.senses.ask(tick)  # type: ignore[union-attr]

    def drain_replies(self) -> None:
        """Read the replies already there for the questions in flight, without waiting (the
        loop calls it when no sensors came for a while)."""
        if self._pending is not None:
            self.senses.drain(self._pending)  # type: ignore[union-attr]

    def _use(self, questions: object) -> None:
        """Take in a sensor tick's answers, waiting for them if they are still on their way
        (at most until the query timeout)."""
        answers = self.senses.answers(questions)  # type: ignore[union-attr]
        self.queries["failed"] += sum(answer is None for answer in answers.values())
        self.sensing_tick = questions.tick  # type: ignore[attr-defined]
        los, obstacle = answers["los"], answers["obstacle"]
        if obstacle is not None:  # first: the evader's side heeds it
            assert isinstance(obstacle, ObstacleReply)
            self.obstacle = ObstacleSighting(obstacle.range, obstacle.bearing) if obstacle.found else None
        if los is not None:
            assert isinstance(los, LineOfSightReply)
            self._sighted = True
            self.command = self.law.update(LineOfSight(los.bearing, los.range) if los.visible else None, self.obstacle)
        elif not self._sighted:  # no answer yet to hold on to: the law without a line of sight
            self.command = self.law.update(None)

    # --- the fidelities ------------------------------------------------------------------------

    def _lip_command(self, sensed: TemplateSensors) -> tuple[LipCommand, tuple | None]:
        """The LIP body's command, and the plan to publish after it (or None)."""
        if self.gait is None:  # stand where the body says the feet are
            left, right = sensed.left_foot, sensed.right_foot
            self.gait = GaitGenerator(self.options.params, self.options.role,  # type: ignore[arg-type]
                                      Footstep(float(left[0]), float(left[1]), float(left[2]), "left"),
                                      Footstep(float(right[0]), float(right[1]), float(right[2]), "right"))
        state = LipState(np.array(sensed.com), np.array(sensed.com_velocity), np.array(sensed.zmp))
        out = self.gait.tick(state, self.command, self.obstacle)
        self._note_gait(out)
        self.qp_fallbacks = self.gait.stats.fallbacks
        if out.touchdown is not None:
            self._landed = out.touchdown
        landing = self._landed
        plan = np.clip(np.asarray(out.solution.zmp_velocity[:1 + LIP_AHEAD], dtype=float), -MAX_ZMP_SPEED, MAX_ZMP_SPEED)
        command = LipCommand(
            robot=self.name, tick=sensed.tick, zmp_velocity=plan[0], heading=wrap_angle(self.gait.heading()),
            landing=None if landing is None else np.array([landing.x, landing.y, landing.theta]),
            landing_side=None if landing is None else landing.side, zmp_velocity_ahead=plan[1:] if len(plan) > 1 else None)
        return command, (sensed, out) if sensed.tick % self.options.plan_every == 0 else None

    def _joint_command(self, sensed: Proprioception) -> tuple[Message, tuple | None]:
        """`mujoco`: the walking controller's joint targets, and the plan to publish after
        them (or None)."""
        if self.joint_controller is None:
            # Imported here: it loads the robot model (pinocchio), which only this fidelity needs.
            from robot_agent.joint_level import JointLevelController

            self.joint_controller = JointLevelController(self.options.params, self.options.role, sensed)
        controller = self.joint_controller
        command, out = controller.tick(sensed, self.command, self.obstacle)
        plan = None
        if out is not None:  # a GaitOutput: the same telemetry as the lip fidelity's
            self._note_gait(out)
            gait = controller.gait
            if gait is not None:
                self.gait = gait  # the status's gait state
                self.qp_fallbacks = gait.stats.fallbacks
            last = controller.last
            if sensed.tick % self.options.plan_every == 0 and last is not None:
                # The plan's frame is the controller's gait frame; its CoM estimate, mapped there.
                measured = None if last.zmp is None else np.asarray(last.zmp[:2], dtype=float)
                plan = (_PlanSource(sensed.tick, sensed.time, np.asarray(last.com[:2], dtype=float), measured), out)
        return command, plan

    def _note_gait(self, out) -> None:
        self._last_mpc_ms = out.mpc_ms
        self.mpc_ms.append(out.mpc_ms)

    # --- telemetry -----------------------------------------------------------------------------

    def _publish_plan(self, sensed: TemplateSensors, out) -> None:
        solution = out.solution
        plan = Plan(robot=self.name, tick=sensed.tick, time=sensed.time, frame=f"{self.name}-odom",
                    footsteps=np.asarray(solution.footsteps, dtype=float),
                    support_foot=np.array([out.support.x, out.support.y, out.support.theta]),
                    support_side=out.support.side, com_prediction=np.asarray(solution.com, dtype=float),
                    zmp_prediction=np.asarray(solution.zmp, dtype=float),
                    com_estimate=np.array([*sensed.com, self.options.params.mpc.com_height]),
                    forbidden_half_plane=None if out.obstacle is None
                    else np.concatenate([out.obstacle.normal, out.obstacle.point]),
                    support_region=support_region(out.window, self._footstep_ahead_of_sole()),
                    measured_zmp=getattr(sensed, "measured_zmp", None))
        self.publishers.put("plan", plan.encode())

    def _footstep_ahead_of_sole(self) -> float:
        """Where the gait's footstep point sits on the foot (see `support_polygon`)."""
        if self.joint_controller is None:
            return 0.0
        return self.joint_controller.controller.settings.sole_offset

    def _publish_status(self, sensed: Message, tick_ms: float) -> None:
        c = self.command
        if self.options.fidelity == "unicycle":
            state = "driving" if c.v or c.omega else "idle"
        elif self.gait is not None:
            state = self.gait.timeline.state
        else:
            state = "starting"
        status = Status(robot=self.name, tick=sensed.tick, time=sensed.time, role=self.options.role,
                        evading=c.evading, commanded_speed=c.v, commanded_turn_rate=c.omega,
                        heading_error=wrap_angle(c.heading_error), tick_ms=tick_ms, mpc_solve_ms=self._last_mpc_ms,
                        qp_fallbacks=self.qp_fallbacks, late_ticks=0, missed_ticks=self.body.skipped,  # type: ignore[union-attr]
                        fell=False, state=state)
        self.publishers.put("status", status.encode())
        self._status_evading = c.evading

    def summary(self) -> dict[str, object]:
        published = dict(self.publishers.published)
        if self.body is not None:
            published.update(self.body.published)
        return {
            "published": published,
            "robot": self.name, "role": self.options.role, "fidelity": self.options.fidelity,
            "ticks": self.ticks, "last_tick": self.last_tick, "subscriptions": list(self.subscriptions),
            "queries": dict(self.queries), "sensing_tick": self.sensing_tick, "dropped": self.drops.counts(),
            "skipped_sensors": self.body.skipped if self.body is not None else 0,
            "tick_ms": percentiles(self.tick_ms), "mpc_solve_ms": percentiles(self.mpc_ms),
            "qp_fallbacks": self.qp_fallbacks, "evading": self.law.evading, "episodes": self.episodes,
            "driven_by": "velocity" if self.driven else "laws",
            # All in: every thread of the process (Zenoh's too), from the first tick to now.
            "cpu_per_tick_ms": (round(1e3 * (time.process_time() - self._cpu_from) / self.ticks, 4)
                                if self._cpu_from is not None and self.ticks else None),
            "controller_cpu_ms": (round(1e3 * self.controller_cpu_s / self.controller_ticks, 4)
                                  if self.controller_ticks else None),
        }


def run_agent(options: AgentOptions, open_session: Callable[[threading.Event], zenoh.Session],
              stop: threading.Event | None = None,
              on_agent: Callable[[Agent], None] | None = None) -> dict[str, object]:
    """Open a session (``open_session(stop)``, the caller's config), run until the world
    leaves or a signal, close the session; the agent's summary. ``on_agent`` is handed the
    agent once it is declared (to start an input thread that steers it)."""
    stop = stop or threading.Event()
    with stop_on_signals(stop, log):
        session = open_session(stop)
        try:
            agent = Agent(options, session, stop)
            agent.declare()
            if on_agent is not None:
                on_agent(agent)
            return agent.run()
        finally:
            session.close()


__all__ = ["Agent", "AgentOptions", "run_agent"]
