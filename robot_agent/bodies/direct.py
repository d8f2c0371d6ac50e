"""A simulated body in the world's own process (deploy.inprocess): no Zenoh between them.

The runner hands it each tick's measurement as the bytes the world would have published
(`deliver`), which it checks as `SimulatedBody` does (`CheckedSensors`); a command goes
out encoded, to the runner's ``send`` with the key it would have been published on.
"""

from __future__ import annotations

from typing import Callable

from messages.codec import Message
from messages.keys import Keys
from messages.runtime import DropCounter
from robot_agent.bodies.simulated import CheckedSensors


class DirectBody(CheckedSensors):
    def __init__(self, keys: Keys, robot: str, sensors_type: type[Message], drops: DropCounter,
                 send: Callable[[str, bytes], None], control_period_s: float = 0.01) -> None:
        super().__init__(keys, robot, sensors_type, drops, control_period_s)
        self._send = send
        self._command_key = keys.command(robot)
        self._delivered: list[bytes] = []
        self.published: dict[str, int] = {}

    def deliver(self, payload: bytes) -> None:
        """One measurement's bytes, for the next `read`."""
        self._delivered.append(payload)

    def read(self, timeout: float = 0.0) -> Message | None:
        """The newest valid measurement delivered since the last read (the older ones
        skipped, counted); None if none. It never waits: the runner delivers first."""
        newest = None
        for payload in self._delivered:
            sensed = self._accept_bytes(payload)
            if sensed is not None:
                if newest is not None:
                    self._skipped += 1
                newest = sensed
        self._delivered.clear()
        return newest

    def send(self, command: Message) -> None:
        self.published[self._command_key] = self.published.get(self._command_key, 0) + 1
        self._send(self._command_key, command.encode())
