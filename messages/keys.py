"""The Zenoh key-expression layout, spelled in this one place.

    pursuit/@v<schema>/<session>/<kind>[/<robot>]             data and queries
    pursuit/@v<schema>/<session>/alive/<participant>/<name>   liveliness tokens

``Kind`` is the table of every kind: its key, what travels on it (by fidelity where that
varies), who publishes and who reads it, or who asks and who answers. Adding a kind is one
entry there; the recorder's filing and the wire document (messages/WIRE.md) follow it.

The session chunk lets several runs share one network. The version chunk starts with
``@``, which Zenoh matches only verbatim: not even ``**`` crosses it, so processes built
with different schema versions never see each other's traffic. The robot comes last so
that per-robot access rules and per-kind wildcards (``.../sensors/*``) are both one
expression.
"""

from __future__ import annotations

import dataclasses
from enum import StrEnum
from typing import NamedTuple

from messages.body import JointCommand, Proprioception
from messages.codec import Message
from messages.names import name_problem
from messages.safety import BodyStatus
from messages.sensing import LineOfSightReply, LineOfSightRequest, ObstacleReply, ObstacleRequest
from messages.telemetry import Plan, Status
from messages.template import TEMPLATE_FIDELITIES, BodyVelocityCommand, LipCommand, TemplateSensors
from messages.tracking import TrackedPose
from messages.version import SCHEMA_VERSION
from messages.world import FIDELITIES, EpisodeEvent, EpisodeInfo, WorldProgress, WorldState

ROOT = "pursuit"
VERSION_CHUNK = f"@v{SCHEMA_VERSION}"
LIVELINESS_CHUNK = "alive"
# The Zenoh encoding every payload is put with.
PAYLOAD_ENCODING = "application/msgpack"

# Who announces its presence with a liveliness token `alive/<participant>/<name>`, and who
# watches for it.
PARTICIPANTS: dict[str, str] = {
    "world": "the world process, one per session (name: its own, `world` by default); agents leave when it goes",
    "agent": "a robot's agent (name: the robot); the world waits for every robot's agent before tick 0, "
             "and reports `robot_lost` when one goes",
    "body": "a robot's body run as a process of its own, such as a real NAO's bridge (name: the robot); "
            "a simulated robot's body is the world itself",
    "tracker": "a pose source for a robot the world does not simulate: a tracker's relay, or lola-sim's "
               "ground truth (name: the robot)",
    "recorder": "a recorder (name: its own); a world started to wait for one does not begin before it is up",
    "launcher": "the launcher of a local run (name: `launcher`)",
}


@dataclasses.dataclass(frozen=True)
class Carried:
    """A message type a kind carries, at the fidelities where it does (all by default)."""

    message: type[Message]
    fidelities: tuple[str, ...] = FIDELITIES


@dataclasses.dataclass(frozen=True)
class Query:
    """A kind that is asked rather than published: a Zenoh query on the key, whose payload
    is ``request`` (None: no payload), answered with one ``reply`` or with an error reply
    whose payload is the reason as UTF-8 text."""

    request: type[Message] | None
    reply: type[Message]
    askers: tuple[str, ...]
    answerers: tuple[str, ...]


@dataclasses.dataclass(frozen=True)
class Route:
    """What a kind of key is for: ``doc`` says it in one line; samples of ``carries`` go
    from ``publishers`` to ``readers``, and ``query``, if any, is how it is asked."""

    doc: str
    per_robot: bool
    carries: tuple[Carried, ...] = ()
    publishers: tuple[str, ...] = ()
    readers: tuple[str, ...] = ()
    query: Query | None = None

    def __post_init__(self) -> None:
        named = self.publishers + self.readers + (self.query.askers + self.query.answerers if self.query else ())
        unknown = sorted(set(named) - set(PARTICIPANTS))
        if unknown:
            raise TypeError(f"unknown participants {unknown}: one of {', '.join(PARTICIPANTS)}")
        if bool(self.carries) != bool(self.publishers):
            raise TypeError("a kind that carries samples needs publishers, and only it")
        fidelities = [f for carried in self.carries for f in carried.fidelities]
        if len(fidelities) != len(set(fidelities)) or not set(fidelities) <= set(FIDELITIES):
            raise TypeError(f"each fidelity (of {', '.join(FIDELITIES)}) carries at most one type: {fidelities}")


class Kind(StrEnum):
    """Every kind of key, by its chunk(s) after the session, with its route."""

    route: Route

    def __new__(cls, chunk: str, route: Route) -> Kind:
        member = str.__new__(cls, chunk)
        member._value_ = chunk
        member.route = route
        return member

    SENSORS = "sensors", Route(
        "a body's measurements at one tick, for the robot's agent", per_robot=True,
        carries=(Carried(Proprioception, ("mujoco",)), Carried(TemplateSensors, TEMPLATE_FIDELITIES)),
        publishers=("body",), readers=("agent", "recorder"))
    COMMAND = "command", Route(
        "the agent's answer to one tick's sensors, for the body", per_robot=True,
        carries=(Carried(JointCommand, ("mujoco",)), Carried(BodyVelocityCommand, ("unicycle",)),
                 Carried(LipCommand, ("lip",))),
        publishers=("agent",), readers=("body", "recorder"))
    PLAN = "plan", Route(
        "the agent's plan at one tick", per_robot=True,
        carries=(Carried(Plan),), publishers=("agent",), readers=("recorder", "tracker"))
    STATUS = "status", Route(
        "the agent's health and behaviour", per_robot=True,
        carries=(Carried(Status),), publishers=("agent",), readers=("recorder", "launcher"))
    BODY = "body", Route(
        "a real body's safety state (a NAO's bridge): what it overrides and why, motors and battery",
        per_robot=True, carries=(Carried(BodyStatus),), publishers=("body",), readers=("recorder",))
    POSE = "pose", Route(
        "a robot's pose measured from outside, for a robot the world does not simulate; no agent may read it",
        per_robot=True, carries=(Carried(TrackedPose),), publishers=("tracker",), readers=("world", "recorder"))
    LOS = "los", Route(
        "the line-of-sight sensor: does the robot see its opponent, in its own frame", per_robot=True,
        query=Query(LineOfSightRequest, LineOfSightReply, askers=("agent",), answerers=("world",)))
    OBSTACLE = "obstacle", Route(
        "the obstacle sensor: the closest obstacle in the robot's view, in its own frame", per_robot=True,
        query=Query(ObstacleRequest, ObstacleReply, askers=("agent",), answerers=("world",)))
    WORLD_STATE = "world/state", Route(
        "the ground truth of one tick; no agent may read it", per_robot=False,
        carries=(Carried(WorldState),), publishers=("world",), readers=("recorder",))
    WORLD_PROGRESS = "world/progress", Route(
        "how far the episode has come, every few ticks and at its last: a run's progress line",
        per_robot=False, carries=(Carried(WorldProgress),), publishers=("world",), readers=("launcher", "recorder"))
    WORLD_EVENTS = "world/events", Route(
        "what happens in the episode (start, capture, fall, ...)", per_robot=False,
        carries=(Carried(EpisodeEvent),), publishers=("world",), readers=("recorder", "launcher"))
    EPISODE = "episode", Route(
        "everything static about the episode: published at its start, and answered to late joiners",
        per_robot=False, carries=(Carried(EpisodeInfo),), publishers=("world",), readers=("recorder",),
        query=Query(None, EpisodeInfo, askers=("recorder",), answerers=("world",)))

    @property
    def per_robot(self) -> bool:
        return self.route.per_robot

    @property
    def types(self) -> tuple[type[Message], ...]:
        """Every message type a sample on this kind's keys may be, at any fidelity."""
        return tuple(carried.message for carried in self.route.carries)

    def type_at(self, fidelity: str) -> type[Message]:
        """The message type a sample on this kind's keys is at ``fidelity``."""
        for carried in self.route.carries:
            if fidelity in carried.fidelities:
                return carried.message
        raise ValueError(f"{self} carries nothing at fidelity {fidelity!r}")

    @property
    def pattern(self) -> str:
        """The key with its variable chunks spelled ``<session>`` and ``<robot>``."""
        return f"{ROOT}/{VERSION_CHUNK}/<session>/{self}" + ("/<robot>" if self.per_robot else "")


LIVELINESS_PATTERN = f"{ROOT}/{VERSION_CHUNK}/<session>/{LIVELINESS_CHUNK}/<participant>/<name>"
PER_ROBOT_KINDS: frozenset[Kind] = frozenset(kind for kind in Kind if kind.per_robot)
SESSION_KINDS: frozenset[Kind] = frozenset(Kind) - PER_ROBOT_KINDS


class ParsedKey(NamedTuple):
    kind: Kind
    robot: str | None  # None for the session-wide kinds


class ParsedToken(NamedTuple):
    participant: str
    name: str


def check_name(what: str, name: object) -> str:
    """``name`` if it can be a key chunk; otherwise a ValueError naming it."""
    problem = name_problem(name)
    if problem is not None:
        raise ValueError(f"bad {what} name {name!r}: {problem}")
    return name  # type: ignore[return-value]


def _participant(participant: str) -> str:
    if participant not in PARTICIPANTS:
        raise ValueError(f"bad participant {participant!r}: not one of {', '.join(PARTICIPANTS)}")
    return participant


@dataclasses.dataclass(frozen=True)
class Keys:
    session: str

    def __post_init__(self) -> None:
        check_name("session", self.session)

    @property
    def prefix(self) -> str:
        return f"{ROOT}/{VERSION_CHUNK}/{self.session}"

    def sensors(self, robot: str) -> str:
        return self._robot_key(Kind.SENSORS, robot)

    def command(self, robot: str) -> str:
        return self._robot_key(Kind.COMMAND, robot)

    def plan(self, robot: str) -> str:
        return self._robot_key(Kind.PLAN, robot)

    def status(self, robot: str) -> str:
        return self._robot_key(Kind.STATUS, robot)

    def body(self, robot: str) -> str:
        return self._robot_key(Kind.BODY, robot)

    def pose(self, robot: str) -> str:
        return self._robot_key(Kind.POSE, robot)

    def los_query(self, robot: str) -> str:
        return self._robot_key(Kind.LOS, robot)

    def obstacle_query(self, robot: str) -> str:
        return self._robot_key(Kind.OBSTACLE, robot)

    def body(self, robot: str) -> str:
        return self._robot_key(Kind.BODY, robot)

    def pose(self, robot: str) -> str:
        return self._robot_key(Kind.POSE, robot)

    def world_state(self) -> str:
        return f"{self.prefix}/{Kind.WORLD_STATE}"

    def world_progress(self) -> str:
        return f"{self.prefix}/{Kind.WORLD_PROGRESS}"

    def world_events(self) -> str:
        return f"{self.prefix}/{Kind.WORLD_EVENTS}"

    def episode(self) -> str:
        return f"{self.prefix}/{Kind.EPISODE}"

    def key(self, kind: Kind, robot: str | None = None) -> str:
        """The key of ``kind``, for code that holds the kind as data (the recorder)."""
        kind = Kind(kind)
        if kind in PER_ROBOT_KINDS:
            if robot is None:
                raise ValueError(f"{kind} keys need a robot")
            return self._robot_key(kind, robot)
        if robot is not None:
            raise ValueError(f"{kind} is session-wide: no robot")
        return f"{self.prefix}/{kind}"

    def liveliness(self, participant: str, name: str) -> str:
        return f"{self.prefix}/{LIVELINESS_CHUNK}/{_participant(participant)}/{check_name('participant', name)}"

    def everything(self) -> str:
        """All data of this session: the recorder's subscription. Queries and liveliness
        tokens share the prefix but reach only queryables and liveliness subscribers."""
        return f"{self.prefix}/**"

    def every(self, kind: Kind) -> str:
        """All robots' keys of one kind (a session-wide kind has one key)."""
        kind = Kind(kind)
        return f"{self.prefix}/{kind}/*" if kind in PER_ROBOT_KINDS else f"{self.prefix}/{kind}"

    def every_token(self) -> str:
        return f"{self.prefix}/{LIVELINESS_CHUNK}/*/*"

    def tokens_of(self, participant: str) -> str:
        """Every token of one kind of participant (every recorder of the session, say)."""
        return f"{self.prefix}/{LIVELINESS_CHUNK}/{_participant(participant)}/*"

    def parse(self, key: str) -> ParsedKey:
        """What a data key of this session carries; ValueError for any key outside the
        layout, so a recorder never files a stray sample under a wrong name."""
        rest = self._strip_prefix(key)
        for kind in SESSION_KINDS:
            if rest == kind:
                return ParsedKey(kind, None)
        chunks = rest.split("/")
        if len(chunks) == 2 and chunks[0] in PER_ROBOT_KINDS:
            return ParsedKey(Kind(chunks[0]), check_name("robot", chunks[1]))
        raise ValueError(f"key {key!r} is not in the layout of session {self.session!r}")

    def parse_token(self, key: str) -> ParsedToken:
        """Who a liveliness token of this session announces."""
        chunks = self._strip_prefix(key).split("/")
        if len(chunks) != 3 or chunks[0] != LIVELINESS_CHUNK or chunks[1] not in PARTICIPANTS:
            raise ValueError(f"key {key!r} is not a liveliness token of session {self.session!r}")
        return ParsedToken(chunks[1], check_name("participant", chunks[2]))

    def _robot_key(self, kind: Kind, robot: str) -> str:
        return f"{self.prefix}/{kind}/{check_name('robot', robot)}"

    def _strip_prefix(self, key: str) -> str:
        if not isinstance(key, str):
            raise ValueError(f"key must be a string, not {type(key).__name__}")
        head = self.prefix + "/"
        if not key.startswith(head):
            raise ValueError(f"key {key!r} is not under {self.prefix!r}")
        return key[len(head):]
