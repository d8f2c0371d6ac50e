"""The world's sensing oracle, asked by an agent over a Zenoh query (agent ⇄ world).

Answers are in the asker's own frame (bearing from its torso's x axis, counter-clockwise
positive), never in world coordinates. A real NAO asks the same queryables.
"""

from __future__ import annotations

import math

from messages.codec import Message, message
from messages.fields import Bool, Float, Int, Name, Optional, wire

MAX_SENSING_RANGE = 1000.0  # m


@message
class LineOfSightRequest(Message):
    robot: str = wire(Name())  # who asks
    tick: int = wire(Int(lo=0))  # the tick the answer should describe


@message
class LineOfSightReply(Message):
    """Whether the asker sees its opponent. Only an evader is told the range: a pursuer
    knows where to go but not how far."""

    robot: str = wire(Name())  # who asked
    target: str = wire(Name())  # whom it looked for
    tick: int = wire(Int(lo=0))  # of the measurement
    time: float = wire(Float(lo=0.0))  # s, of the measurement
    visible: bool = wire(Bool())
    bearing: float | None = wire(Optional(Float(lo=-math.pi, hi=math.pi)))  # rad, when visible
    range: float | None = wire(Optional(Float(lo=0.0, hi=MAX_SENSING_RANGE)))  # m, when visible to an evader

    def _check_invariants(self) -> None:
        if self.visible and self.bearing is None:
            raise self._reject("bearing", "missing although visible")
        if not self.visible and (self.bearing is not None or self.range is not None):
            raise self._reject("bearing" if self.bearing is not None else "range", "present although not visible")


@message
class ObstacleRequest(Message):
    robot: str = wire(Name())
    tick: int = wire(Int(lo=0))


@message
class ObstacleReply(Message):
    """The closest obstacle within the asker's field of view and range, if any."""

    robot: str = wire(Name())
    tick: int = wire(Int(lo=0))
    time: float = wire(Float(lo=0.0))  # s
    found: bool = wire(Bool())
    field_of_view: float = wire(Float(lo=1e-6, hi=2 * math.pi))  # rad, full angle, centred on the torso's x axis
    max_range: float = wire(Float(lo=1e-6, hi=MAX_SENSING_RANGE))  # m
    range: float | None = wire(Optional(Float(lo=0.0, hi=MAX_SENSING_RANGE)))  # m, to the obstacle's surface, when found
    bearing: float | None = wire(Optional(Float(lo=-math.pi, hi=math.pi)))  # rad, when found

    def _check_invariants(self) -> None:
        for name in ("range", "bearing"):
            present = getattr(self, name) is not None
            if present != self.found:
                raise self._reject(name, "missing although found" if self.found else "present although not found")
        if self.range is not None and self.range > self.max_range:
            raise self._reject("range", f"{self.range!r} beyond max_range {self.max_range!r}")
