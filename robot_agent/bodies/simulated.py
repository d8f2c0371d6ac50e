"""The simulated body: the world process plays it over Zenoh.

It subscribes to its own robot's `sensors/<robot>` and nothing else, and publishes on its
own `command/<robot>`. The sensors' type depends on the fidelity (`Proprioception` for
MuJoCo, `TemplateSensors` for the unicycle and LIP templates); anything else on the key,
a payload for another robot, or one that does not decode, is dropped and counted. So is a
measurement whose tick the body's clock cannot believe (`messages.runtime.TickWindow`: not
newer than the last one, or further ahead than the world can have gone since): one forged
message from the future never becomes the floor that would lock the real ones out.

The sensors are taken by the agent's own loop from an `Inbox` (Zenoh's channel, read on
the loop's thread): no Python callback thread stands between the network and the loop.
"""

from __future__ import annotations

import time
from collections import deque
from typing import Callable

import zenoh

from messages.codec import Message
from messages.errors import WireError
from messages.inbox import Inbox
from messages.keys import Keys
from messages.runtime import MSGPACK, CountedPublishers, DropCounter, TickWindow

# subscribe(key, handler): the agent's one way to declare a subscriber (a callback or a
# Zenoh channel), so that what it listens to is recorded and can be checked.
Subscribe = Callable[[str, object], object]


class CheckedSensors:
    """What every simulated body checks of a measurement's bytes before its agent sees it."""

    def __init__(self, keys: Keys, robot: str, sensors_type: type[Message], drops: DropCounter,
                 control_period_s: float) -> None:
        self.robot = robot
        self.sensors_type = sensors_type
        self.drops = drops
        self._key = keys.sensors(robot)
        self._skipped = 0
        self.ticks = TickWindow(control_period_s)  # the sensors' clock

    @property
    def skipped(self) -> int:
        return self._skipped

    def _accept_bytes(self, payload: bytes) -> Message | None:
        """The measurement in ``payload`` if it is a valid one for this robot, newer than
        any before; else None, counted."""
        try:
            sensed = self.sensors_type.decode(payload)
        except WireError as exc:
            self.drops.drop("sensors", self._key, str(exc))
            return None
        if sensed.robot != self.robot:
            self.drops.drop("sensors", self._key, f"names robot {sensed.robot!r}")
            return None
        refused = self.ticks.check(sensed.tick)
        if refused is not None:
            self.drops.drop("sensors", self._key, refused)
            return None
        return sensed

    def reset(self) -> None:
        self.ticks.reset()


class SimulatedBody(CheckedSensors):
    def __init__(self, session: zenoh.Session, keys: Keys, robot: str, sensors_type: type[Message],
                 subscribe: Subscribe, drops: DropCounter, control_period_s: float = 0.01,
                 answer_behind: int = 0) -> None:
        """``answer_behind``: how many ticks older than the newest measurement one may be
        and still be answered rather than skipped: the body's actuation delay. A body that
        applies the answer to tick k when it steps k + 1 still takes it after tick k + 1's
        sensors are out, so an agent one tick behind answers both instead of missing one."""
        super().__init__(keys, robot, sensors_type, drops, control_period_s)
        self.answer_behind = answer_behind
        self._unread: deque[Message] = deque()  # valid measurements taken in, oldest first
        self._out = CountedPublishers(session)
        # A command is small and the world may be waiting for it (lockstep): never drop it.
        self._out.declare("command", keys.command(robot), encoding=MSGPACK,
                          congestion_control=zenoh.CongestionControl.BLOCK, priority=zenoh.Priority.REAL_TIME,
                          express=True)
        self._inbox = Inbox(session, self._key, self._key, subscribe=subscribe)

    @property
    def published(self) -> dict[str, int]:
        return self._out.published

    def _accept(self, sample: zenoh.Sample) -> Message | None:
        """The sample's measurement if it is a valid one for this robot, newer than any
        before; else None, counted."""
        if sample.kind != zenoh.SampleKind.PUT:
            self.drops.drop("sensors", self._key, "a DELETE, not a measurement")
            return None
        return self._accept_bytes(sample.payload.to_bytes())

    def read(self, timeout: float) -> Message | None:
        """The oldest valid measurement not read yet that is at most `answer_behind` ticks
        older than the newest that came, waiting up to ``timeout`` s for one; the older
        ones are skipped (counted). With ``answer_behind`` 0: the newest."""
        unread = self._unread
        self._take_in(self._inbox.take_ready())
        give_up = time.monotonic() + timeout
        while not unread:
            sample = self._inbox.take(max(0.0, give_up - time.monotonic()))
            if sample is None:
                return None
            self._take_in(sample)
        newest = unread[-1].tick
        while unread[0].tick < newest - self.answer_behind:
            unread.popleft()
            self._skipped += 1
        return unread.popleft()

    def _take_in(self, sample: zenoh.Sample | None) -> None:
        """``sample`` and every one already behind it, each checked."""
        while sample is not None:
            sensed = self._accept(sample)
            if sensed is not None:
                self._unread.append(sensed)
            sample = self._inbox.take_ready()

    def reset(self) -> None:
        super().reset()
        self._unread.clear()  # the old world's

    def send(self, command: Message) -> None:
        self._out.put("command", command.encode())
