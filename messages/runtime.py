"""What every process of a session does the same way at run time: the payloads' encoding,
publishing with a count per key, counting what it refused from the wire, stopping on
SIGINT/SIGTERM, and summarising timings. Shared by `world_sim`, `robot_agent` and
`deploy`, which must not import each other's, so it lives with the wire schema.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
from typing import Iterable, Iterator

import numpy as np
import zenoh

from messages.keys import PAYLOAD_ENCODING

# Every payload is one msgpack map (messages.codec); Zenoh carries the encoding's name along.
MSGPACK = zenoh.Encoding(PAYLOAD_ENCODING)

# A refused payload is logged the first few times per kind, then every hundredth time.
DROPS_LOGGED_FIRST = 5
DROPS_LOGGED_EVERY = 100


def ready(channel) -> Iterator:
    """What a Zenoh channel (a subscriber's or queryable's FIFO) holds now, one at a time,
    without waiting; nothing more once the session is closing."""
    while True:
        try:
            item = channel.try_recv()
        except zenoh.ZError:  # the session is closing
            return
        if item is None:
            return
        yield item


def percentiles(samples: Iterable[float], scale: float = 1.0) -> dict[str, float] | None:
    """``{"p50", "p99", "max"}`` of the samples times ``scale`` (s → ms: 1e3), rounded to
    4 decimals, the percentiles interpolated linearly between order statistics; None when
    there are no samples (a summary then says so instead of showing a made-up number)."""
    values = np.fromiter(samples, dtype=float)
    if values.size == 0:
        return None
    p50, p99 = np.percentile(values, (50, 99))
    return {"p50": round(float(p50) * scale, 4), "p99": round(float(p99) * scale, 4),
            "max": round(float(values.max()) * scale, 4)}


class DropCounter:
    """What a process refused from the wire, counted per kind of payload (or per key, with
    ``by_key``): the loop that refused it goes on, and the log shows the first few of each
    and then every hundredth, so a flood of garbage neither crashes a loop nor floods the
    log. Safe to feed from several threads."""

    def __init__(self, log: logging.Logger, who: str, by_key: bool = False) -> None:
        self.log = log
        self.who = who
        self.by_key = by_key
        self._lock = threading.Lock()
        self._counts: dict[str, int] = {}

    def drop(self, what: str, key: str, reason: str) -> int:
        """Count one refused ``what`` (e.g. "command") that came on ``key``, and why; the
        count of its kind (or key) so far."""
        counted = key if self.by_key else what
        with self._lock:
            count = self._counts[counted] = self._counts.get(counted, 0) + 1
        if self.logs(count):
            self.log.warning("%s: dropped %s on %s: %s (%d so far)", self.who, what, key, reason, count)
        return count

    @staticmethod
    def logs(count: int) -> bool:
        """Whether the ``count``-th drop of a kind is one the log shows."""
        return count <= DROPS_LOGGED_FIRST or count % DROPS_LOGGED_EVERY == 0

    def counts(self) -> dict[str, int]:
        with self._lock:
            return dict(self._counts)

    def total(self) -> int:
        with self._lock:
            return sum(self._counts.values())


class CountedPublishers:
    """A process's publishers, declared once each under a name of its own choosing, and how
    many messages each key has had put (`published`), so that a recording of the session
    can be checked for losses key by key."""

    def __init__(self, session: zenoh.Session) -> None:
        self._session = session
        self._publishers: dict[str, tuple[zenoh.Publisher, str]] = {}
        self.published: dict[str, int] = {}  # key -> messages put (only keys put at least once)

    def declare(self, name: str, key: str, **options: object) -> None:
        """Declare the publisher ``name`` on ``key`` with Zenoh's publisher ``options``."""
        publisher = self._session.declare_publisher(key, **options)
        self._publishers[name] = (publisher, str(publisher.key_expr))

    def put(self, name: str, payload: bytes) -> None:
        publisher, key = self._publishers[name]
        publisher.put(payload)
        self.published[key] = self.published.get(key, 0) + 1


@contextlib.contextmanager
def stop_on_signals(stop: threading.Event, log: logging.Logger | None = None) -> Iterator[None]:
    """While the block runs, SIGINT and SIGTERM set ``stop`` (said in ``log``) instead of
    interrupting; the previous handlers come back after it. Only the main thread may
    install handlers, so elsewhere (a process run in a test's thread) this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, _frame: object) -> None:
        if log is not None:
            log.info("%s: %s, stopping", log.name, signal.Signals(signum).name)
        stop.set()

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


__all__ = ["CountedPublishers", "DropCounter", "MSGPACK", "percentiles", "ready", "stop_on_signals"]
