"""The Zenoh key-expression layout, spelled in this one place.

    pursuit/@v<schema>/<session>/sensors/<robot>     Proprioception   body → agent
    pursuit/@v<schema>/<session>/command/<robot>     JointCommand     agent → body
    pursuit/@v<schema>/<session>/plan/<robot>        Plan             agent → recorder
    pursuit/@v<schema>/<session>/status/<robot>      Status           agent → recorder, launcher
    pursuit/@v<schema>/<session>/los/<robot>         LineOfSight*     query: agent → world
    pursuit/@v<schema>/<session>/obstacle/<robot>    Obstacle*        query: agent → world
    pursuit/@v<schema>/<session>/body/<robot>        a body's safety  NAO bridge → recorder
    pursuit/@v<schema>/<session>/pose/<robot>        tracked pose     pose source → world, recorder
    pursuit/@v<schema>/<session>/world/state         WorldState       world → recorder
    pursuit/@v<schema>/<session>/world/events        EpisodeEvent     world → recorder
    pursuit/@v<schema>/<session>/episode             EpisodeInfo      world → all
    pursuit/@v<schema>/<session>/alive/<participant>/<name>   liveliness tokens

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

from messages.names import name_problem
from messages.version import SCHEMA_VERSION

ROOT = "pursuit"
VERSION_CHUNK = f"@v{SCHEMA_VERSION}"
LIVELINESS_CHUNK = "alive"


class Kind(StrEnum):
    SENSORS = "sensors"
    COMMAND = "command"
    PLAN = "plan"
    STATUS = "status"
    LOS = "los"
    OBSTACLE = "obstacle"
    BODY = "body"  # a real body's (NAO bridge's) own status
    POSE = "pose"  # a robot's pose from a tracker, for a robot the world does not simulate
    WORLD_STATE = "world/state"
    WORLD_EVENTS = "world/events"
    EPISODE = "episode"


PER_ROBOT_KINDS: frozenset[Kind] = frozenset(
    (Kind.SENSORS, Kind.COMMAND, Kind.PLAN, Kind.STATUS, Kind.LOS, Kind.OBSTACLE, Kind.BODY, Kind.POSE))
SESSION_KINDS: frozenset[Kind] = frozenset(Kind) - PER_ROBOT_KINDS

# Who announces presence with a liveliness token.
PARTICIPANTS: tuple[str, ...] = ("world", "agent", "body", "recorder", "launcher")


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
        if participant not in PARTICIPANTS:
            raise ValueError(f"bad participant {participant!r}: not one of {', '.join(PARTICIPANTS)}")
        return f"{self.prefix}/{LIVELINESS_CHUNK}/{participant}/{check_name('participant', name)}"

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
