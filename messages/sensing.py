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
    """Does the asker see its opponent? (the payload of a query on ``los/<robot>``)"""

    robot: str = wire(Name(), doc="who asks (the robot of the query's key)")
    tick: int = wire(Int(lo=0), doc="the tick the answer should describe")


@message
class LineOfSightReply(Message):
    """Whether the asker sees its opponent. Only an evader is told the range: a pursuer
    knows where to go but not how far."""

    robot: str = wire(Name(), doc="who asked")
    target: str = wire(Name(), doc="whom it looked for")
    tick: int = wire(Int(lo=0), doc="of the measurement")
    time: float = wire(Float(lo=0.0), unit="s", doc="of the measurement, on the session clock")
    visible: bool = wire(Bool(), doc="whether the target is in the asker's field of view and not hidden by an obstacle")
    bearing: float | None = wire(Optional(Float(lo=-math.pi, hi=math.pi)), unit="rad", frame="torso",
                                 doc="direction to the target from the torso's x axis, counter-clockwise; when visible")
    range: float | None = wire(Optional(Float(lo=0.0, hi=MAX_SENSING_RANGE)), unit="m",
                               doc="torso-to-torso distance to the target; when visible, and only to an evader")

    def _check_invariants(self) -> None:
        """bearing is present exactly when visible; range only when visible."""
        if self.visible and self.bearing is None:
            raise self._reject("bearing", "missing although visible")
        if not self.visible and (self.bearing is not None or self.range is not None):
            raise self._reject("bearing" if self.bearing is not None else "range", "present although not visible")


@message
class ObstacleRequest(Message):
    """Which obstacle is closest in the asker's view? (the payload of a query on ``obstacle/<robot>``)"""

    robot: str = wire(Name(), doc="who asks (the robot of the query's key)")
    tick: int = wire(Int(lo=0), doc="the tick the answer should describe")


@message
class ObstacleReply(Message):
    """The closest obstacle within the asker's field of view and range, if any."""

    robot: str = wire(Name(), doc="who asked")
    tick: int = wire(Int(lo=0), doc="of the measurement")
    time: float = wire(Float(lo=0.0), unit="s", doc="of the measurement, on the session clock")
    found: bool = wire(Bool(), doc="whether an obstacle lies within the field of view and range")
    field_of_view: float = wire(Float(lo=1e-6, hi=2 * math.pi), unit="rad", frame="torso",
                                doc="the sensor's full angle, centred on the torso's x axis")
    max_range: float = wire(Float(lo=1e-6, hi=MAX_SENSING_RANGE), unit="m", doc="the sensor's range")
    range: float | None = wire(Optional(Float(lo=0.0, hi=MAX_SENSING_RANGE)), unit="m",
                               doc="distance to the closest visible point of an obstacle; when found")
    bearing: float | None = wire(Optional(Float(lo=-math.pi, hi=math.pi)), unit="rad", frame="torso",
                                 doc="direction to that point from the torso's x axis, "
                                     "counter-clockwise; when found")

    def _check_invariants(self) -> None:
        """range and bearing are present exactly when found; range is at most max_range."""
        for name in ("range", "bearing"):
            present = getattr(self, name) is not None
            if present != self.found:
                raise self._reject(name, "missing although found" if self.found else "present although not found")
        if self.range is not None and self.range > self.max_range:
            raise self._reject("range", f"{self.range!r} beyond max_range {self.max_range!r}")
