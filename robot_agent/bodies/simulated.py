"""The simulated body: the world process plays it over Zenoh.

It subscribes to its own robot's `sensors/<robot>` and nothing else, and publishes on its
own `command/<robot>`. The sensors' type depends on the fidelity (`Proprioception` for
MuJoCo, `TemplateSensors` for the unicycle and LIP templates); anything else on the key,
a payload for another robot, or one that does not decode, is dropped and counted.
"""

from __future__ import annotations

import threading
from typing import Callable

import zenoh

from messages.codec import Message
from messages.errors import WireError
from messages.keys import Keys
from robot_agent.bodies.base import WireDrops

MSGPACK = zenoh.Encoding("application/msgpack")

# subscribe(key, callback): the agent's one way to declare a subscriber, so that what it
# listens to is recorded and can be checked.
Subscribe = Callable[[str, Callable[[zenoh.Sample], None]], object]


class SimulatedBody:
    def __init__(self, session: zenoh.Session, keys: Keys, robot: str, sensors_type: type[Message],
                 subscribe: Subscribe, drops: WireDrops) -> None:
        self.robot = robot
        self.sensors_type = sensors_type
        self.drops = drops
        self._key = keys.sensors(robot)
        self._condition = threading.Condition()
        self._latest: Message | None = None
        self._skipped = 0
        self._newest_tick = -1
        self._command_key = keys.command(robot)
        self.published: dict[str, int] = {}
        # A command is small and the world may be waiting for it (lockstep): never drop it.
        self._publisher = session.declare_publisher(
            keys.command(robot), encoding=MSGPACK, congestion_control=zenoh.CongestionControl.BLOCK,
            priority=zenoh.Priority.REAL_TIME, express=True)
        subscribe(self._key, self._on_sensors)

    @property
    def skipped(self) -> int:
        return self._skipped

    def _on_sensors(self, sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT:
            self.drops.drop("sensors", self._key, "a DELETE, not a measurement")
            return
        try:
            sensed = self.sensors_type.decode(sample.payload.to_bytes())
        except WireError as exc:
            self.drops.drop("sensors", self._key, str(exc))
            return
        if sensed.robot != self.robot:
            self.drops.drop("sensors", self._key, f"names robot {sensed.robot!r}")
            return
        with self._condition:
            if sensed.tick <= self._newest_tick:
                self.drops.drop("sensors", self._key, f"tick {sensed.tick} after tick {self._newest_tick}")
                return
            if self._latest is not None:
                self._skipped += 1
            self._newest_tick = sensed.tick
            self._latest = sensed
            self._condition.notify_all()

    def read(self, timeout: float) -> Message | None:
        with self._condition:
            if self._latest is None:
                self._condition.wait(timeout)
            sensed, self._latest = self._latest, None
            return sensed

    def send(self, command: Message) -> None:
        self._publisher.put(command.encode())
        self.published[self._command_key] = self.published.get(self._command_key, 0) + 1
