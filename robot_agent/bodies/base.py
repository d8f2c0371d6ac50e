"""The body port and the bookkeeping of refused payloads."""

from __future__ import annotations

import logging
import threading
from typing import Protocol

from messages.codec import Message

log = logging.getLogger("agent")

LOGGED_FIRST = 5
LOGGED_EVERY = 100


class Body(Protocol):
    def read(self, timeout: float) -> Message | None:
        """The newest sensors message not read yet, waiting up to ``timeout`` s; None if
        none came. Older unread ones are skipped (counted as ``skipped``)."""

    def send(self, command: Message) -> None:
        """Send one command (the fidelity's type) to the body."""

    @property
    def skipped(self) -> int: ...

    published: dict[str, int]  # commands sent, per key (for checking a recording)


class WireDrops:
    """Counts payloads an agent refused, per kind, logging the first few and then every
    hundredth: a flood of garbage neither crashes the loop nor floods the log."""

    def __init__(self, who: str) -> None:
        self.who = who
        self._lock = threading.Lock()
        self._counts: dict[str, int] = {}

    def drop(self, what: str, key: str, reason: str) -> None:
        with self._lock:
            count = self._counts[what] = self._counts.get(what, 0) + 1
        if count <= LOGGED_FIRST or count % LOGGED_EVERY == 0:
            log.warning("agent %s: dropped %s on %s: %s (%d so far)", self.who, what, key, reason, count)

    def counts(self) -> dict[str, int]:
        with self._lock:
            return dict(self._counts)

    def total(self) -> int:
        with self._lock:
            return sum(self._counts.values())
