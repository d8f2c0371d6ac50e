"""What every process of a session does the same way at run time: the payloads' encoding,
publishing with a count per key, counting what it refused from the wire, checking a
stream's ticks against its clock, stopping on SIGINT/SIGTERM, and keeping and summarising timings. Shared by `world_sim`, `robot_agent` and
`deploy`, which must not import each other's, so it lives with the wire schema.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
import time
from typing import Callable, Iterable, Iterator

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


class Samples:
    """The newest ``capacity`` timing samples of a long run, in a float64 ring allocated
    (and written) whole at the start: a process's memory does not grow as they come, where
    a list or deque of Python floats takes 32 bytes a sample until it is full."""

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be at least 1, got {capacity}")
        self._ring = np.full(capacity, np.nan)
        self._count = 0  # appended in all

    def append(self, value: float) -> None:
        self._ring[self._count % len(self._ring)] = value
        self._count += 1

    def __len__(self) -> int:
        return min(self._count, len(self._ring))

    def values(self) -> np.ndarray:
        """The samples kept, oldest first (a copy)."""
        capacity = len(self._ring)
        if self._count <= capacity:
            return self._ring[:self._count].copy()
        start = self._count % capacity
        return np.concatenate((self._ring[start:], self._ring[:start]))

    def __iter__(self) -> Iterator[float]:
        return iter(self.values().tolist())


def percentiles(samples: Iterable[float], scale: float = 1.0) -> dict[str, float] | None:
    """``{"p50", "p99", "max"}`` of the samples times ``scale`` (s → ms: 1e3), rounded to
    4 decimals, the percentiles interpolated linearly between order statistics; None when
    there are no samples (a summary then says so instead of showing a made-up number)."""
    values = samples.values() if isinstance(samples, Samples) else np.fromiter(samples, dtype=float)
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


# No session lasts this many ticks (497 days at 10 ms): a first tick beyond it is absurd.
MAX_SESSION_TICKS = 2**32
# How far past its newest tick a stream may jump at once, in ticks, and how much more per
# second of wall time since then, in control periods (twice the real-time rate: a real-time
# world catching up after a stall runs ahead of the wall clock for a while).
TICKS_AHEAD = 100
CATCH_UP_RATE = 2.0
# A run of this many refused ticks, each newer than the one before and within its window,
# with none accepted for RESYNC_QUIET_S, is the stream itself having moved (its source
# restarted, or the floor came from a forgery): the window follows it. A run with no new
# member for RUN_FORGOTTEN_S is forgotten.
RESYNC_RUN = 10
RESYNC_QUIET_S = 1.0
RUN_FORGOTTEN_S = 2.0


class TickWindow:
    """The ticks of one stream (one source's key: a body's sensors, the world state) that
    can be believed, and the newest one accepted: the floor.

    A tick is accepted if it is newer than the floor and no
    further ahead than `TICKS_AHEAD` plus `CATCH_UP_RATE` ticks per control period of wall
    time since the floor was accepted; the first one if it is below `MAX_SESSION_TICKS`.
    Anything else is refused, with the reason, and never becomes the floor: one message
    from the future cannot lock out the real ones that follow, nor one from the past drag
    the stream back. A source that really moved (a world restarted from its scenario, from
    tick 0; a first tick that was forged and the real stream below it) shows as a run of
    `RESYNC_RUN` refused ticks that follow one another while nothing was accepted for
    `RESYNC_QUIET_S`, and the window moves to it (counted in `resyncs`); forgeries mixed
    into a live stream never do, since its real ticks keep being accepted. Integer comparisons and one
    multiplication per tick: cheap enough for every message.
    """

    def __init__(self, period_s: float, clock: Callable[[], float] = time.monotonic) -> None:
        if not period_s > 0:
            raise ValueError(f"period_s must be positive, got {period_s!r}")
        self.rate = CATCH_UP_RATE / period_s  # ticks per second of wall time
        self._clock = clock
        self.floor = -1  # the newest tick accepted; -1 before any
        self._floor_at = 0.0
        self._run_tick = -1  # the last tick of the run of refused ones, and its length
        self._run_at = 0.0
        self._run = 0
        self.resyncs = 0

    def limit(self, now: float | None = None) -> int:
        """The newest tick believable now (`MAX_SESSION_TICKS` before any was accepted)."""
        if self.floor < 0:
            return MAX_SESSION_TICKS
        now = self._clock() if now is None else now
        return self.floor + TICKS_AHEAD + int((now - self._floor_at) * self.rate)

    def check(self, tick: int) -> str | None:
        """None if ``tick`` is accepted (it is then the floor); else why not."""
        now = self._clock()
        floor = self.floor
        if floor < 0:
            reason = None if 0 <= tick < MAX_SESSION_TICKS else f"tick {tick} is beyond any session"
        elif tick > floor + TICKS_AHEAD and tick > self.limit(now):
            reason = f"tick {tick} is from the future: newest {floor}, at most {self.limit(now)} now"
        elif tick <= floor:
            reason = f"tick {tick} after tick {floor}"
        else:
            reason = None
        if reason is None:
            self._run = 0
            self.floor, self._floor_at = tick, now
            return None
        if self._follows_run(tick, now):
            self._run += 1
            self._run_tick, self._run_at = tick, now
            if self._run >= RESYNC_RUN and now - self._floor_at >= RESYNC_QUIET_S and 0 <= tick < MAX_SESSION_TICKS:
                self.resyncs += 1
                self._run = 0
                self.floor, self._floor_at = tick, now
                return None
        elif self._run == 0 or now - self._run_at > RUN_FORGOTTEN_S:
            self._run, self._run_tick, self._run_at = 1, tick, now  # a new run starts here
        return reason

    def _follows_run(self, tick: int, now: float) -> bool:
        last = self._run_tick
        return (self._run > 0 and tick > last
                and tick <= last + TICKS_AHEAD + int((now - self._run_at) * self.rate))

    def reset(self) -> None:
        """Forget the stream (its source is known to have restarted)."""
        self.floor, self._run, self._run_tick = -1, 0, -1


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


__all__ = ["CountedPublishers", "DropCounter", "MAX_SESSION_TICKS", "MSGPACK", "TickWindow", "percentiles", "ready",
           "stop_on_signals"]
