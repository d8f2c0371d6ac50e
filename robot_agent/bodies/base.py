"""The body port: what an agent reads its robot's proprioception from and sends its
commands to."""

from __future__ import annotations

from typing import Protocol

from messages.codec import Message


class Body(Protocol):
    def read(self, timeout: float) -> Message | None:
        """The newest sensors message not read yet (or, for a body that applies commands
        late, the oldest one whose answer it can still apply), waiting up to ``timeout`` s;
        None if none came. Older unread ones are skipped (counted as ``skipped``)."""

    def send(self, command: Message) -> None:
        """Send one command (the fidelity's type) to the body."""

    def reset(self) -> None:
        """Forget the sensors' clock: a new world plays the body, its ticks start again."""

    @property
    def skipped(self) -> int: ...

    @property
    def published(self) -> dict[str, int]:
        """Commands sent, per key (for checking a recording)."""
