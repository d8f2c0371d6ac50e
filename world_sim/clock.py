"""When the world steps, and with which command: the lockstep and real-time clocks.

The world loop drives a clock the same way in both modes, once per tick:

    clock.open(tick)              # proprioception for ``tick`` has just been published
    clock.offer(command)          # for every command taken from the inbox, for as long as
                                  # not clock.complete() and clock.remaining() > 0
                                  # (lockstep: until every robot answered or the deadline;
                                  # real time: until the tick's wall-clock slot ends)
    outcome = clock.close()       # the command to apply per robot, and who missed
    ... apply outcome.commands, step the physics ...

The waiting is the world's (world_sim.process): it takes the commands from its inbox itself.
The clocks hold no sockets and take their time from an injected clock, so their
bookkeeping is tested by feeding them events.

Lockstep: a command answering the open tick is on time. One answering an older tick is
late: it arrived after its tick was stepped, so it is counted and, being the agent's
newest wish, held for the next tick in case that one gets no answer either. A robot
without an answer when the tick closes has missed it, and the world steps it with the
command it holds (its last one; the scene's initial servo targets before any). A command
for a tick not yet published is refused (early), and so is one for a tick that robot has
answered already (a duplicate: the first answer stands, so a second sender on the key
cannot replace it) or for a tick older than the one it holds (stale).

Real time: the world keeps to the wall clock (tick k is stepped at start + (k+1)·period)
and uses each robot's newest command, whatever tick it answers (a second command for the
tick it holds is refused as a duplicate, one for a later tick than the open one as early);
a robot that sent nothing
new during a tick has missed it. When the world falls more than ``max_lag_ticks`` behind
(a stalled machine), it re-anchors its schedule instead of rushing to catch up.

An actuation delay of d ticks (``delay_ticks``, either clock) plays a body that applies
each command d ticks after the sensors it answers, as a NAO through LoLA does (d = 1):
tick k is stepped with the command answering tick k - d, and a robot whose answer to
k - d has not come by then has missed tick k (it is stepped with its newest older one).
Commands are taken as without a delay; a quicker answer waits its turn. In real time this
is what gives the agents the body's whole cycle and more: the answer to tick k is due when
tick k + d is stepped, (d + 1) periods after its sensors went out. The controller must be
told the same delay (`walking.actuation_delay`): it then plans for it.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Callable, Iterable

from messages.body import JointCommand
from messages.runtime import Samples, percentiles

LATENCY_SAMPLES = 10_000  # per robot, for percentiles; the counts are exact
MAX_DELAY_TICKS = 5  # as a controller can be told (robot_agent.params.walking.MAX_ACTUATION_DELAY)


class Arrival(StrEnum):
    ON_TIME = "on_time"  # answers the open tick (real time: any newer command)
    LATE = "late"  # lockstep: answers a tick already stepped
    DUPLICATE = "duplicate"  # a second answer to a tick already answered: refused, the first stands
    STALE = "stale"  # older than the command already held: ignored
    EARLY = "early"  # answers a tick not published yet: refused
    UNKNOWN = "unknown"  # from a robot not in the episode: refused


@dataclass
class CommandStats:
    """One robot's command bookkeeping since the clock was made."""

    on_time: int = 0
    late: int = 0
    missed: int = 0
    duplicate: int = 0
    stale: int = 0
    early: int = 0
    # Seconds from a tick's opening to its on-time answer: the lockstep round trip.
    latencies: Samples = field(default_factory=lambda: Samples(LATENCY_SAMPLES))

    def summary(self) -> dict[str, object]:
        counts: dict[str, object] = {name: getattr(self, name)
                                     for name in ("on_time", "late", "missed", "duplicate", "stale", "early")}
        counts["round_trip_ms"] = percentiles(self.latencies, scale=1e3)
        return counts


@dataclass(frozen=True)
class TickOutcome:
    tick: int
    commands: dict[str, JointCommand | None]  # what to apply per robot (None: never commanded)
    missed: tuple[str, ...]  # robots whose command for this tick did not arrive in time
    started_missing: tuple[str, ...]  # of those, the ones that answered the previous tick


class _Clock:
    """What both clocks share: the held commands and the statistics."""

    mode = ""

    def __init__(self, robots: Iterable[str], clock: Callable[[], float], delay_ticks: int = 0) -> None:
        whole = isinstance(delay_ticks, int) and not isinstance(delay_ticks, bool)
        if not (whole and 0 <= delay_ticks <= MAX_DELAY_TICKS):
            raise ValueError(f"delay_ticks must be a whole number of ticks in [0, {MAX_DELAY_TICKS}], got {delay_ticks!r}")
        self.robots = tuple(robots)
        self._clock = clock
        self.delay_ticks = delay_ticks
        # With a delay: every robot's commands taken and not applied yet, in tick order, and
        # the one applied last; the ticks' opening times, for each command's round trip.
        self._queued: dict[str, deque[JointCommand]] = {robot: deque() for robot in self.robots}
        self._applied: dict[str, JointCommand | None] = dict.fromkeys(self.robots)
        self._opened: dict[int, float] = {}
        self._lock = threading.Lock()  # `offer` may come from another thread than `open`, `close`
        self._held: dict[str, JointCommand | None] = dict.fromkeys(self.robots)
        self._stats = {robot: CommandStats() for robot in self.robots}
        self._fresh: set[str] = set()  # robots with a command counted for the open tick
        self._missing_before: set[str] = set()
        self._tick = -1
        self._open = False
        self._opened_at = 0.0
        self._deadline = 0.0

    @property
    def tick(self) -> int:
        return self._tick

    def stats(self) -> dict[str, dict[str, object]]:
        with self._lock:
            return {robot: stats.summary() for robot, stats in self._stats.items()}

    def counts(self, robot: str) -> CommandStats:
        return self._stats[robot]

    def answered(self) -> frozenset[str]:
        """The robots whose command for the open tick has come."""
        with self._lock:
            return frozenset(self._fresh)

    def held(self, robot: str) -> JointCommand | None:
        with self._lock:
            return self._held[robot]

    def open(self, tick: int, now: float | None = None) -> None:
        now = self._clock() if now is None else now
        with self._lock:
            if tick <= self._tick:
                raise ValueError(f"tick {tick} opened after tick {self._tick}")
            self._tick = tick
            self._open = True
            self._opened_at = now
            if self.delay_ticks:
                self._opened[tick] = now
                for gone in [t for t in self._opened if t < tick - self.delay_ticks]:
                    del self._opened[gone]  # no answer to it can be on time any more
            self._deadline = self._deadline_for(tick, now)

    def _deadline_for(self, tick: int, now: float) -> float:
        raise NotImplementedError

    def complete(self) -> bool:
        """Whether waiting any longer cannot change this tick's outcome."""
        return False

    def remaining(self, now: float | None = None) -> float:
        now = self._clock() if now is None else now
        return max(0.0, self._deadline - now)

    def close(self) -> TickOutcome:
        with self._lock:
            self._open = False
            if self.delay_ticks:
                return self._close_delayed()
            missed = tuple(robot for robot in self.robots if robot not in self._fresh)
            for robot in missed:
                self._stats[robot].missed += 1
            started = tuple(robot for robot in missed if robot not in self._missing_before)
            self._missing_before = set(missed)
            # Reset here, not at open: in real time a command arriving while the world
            # steps already counts for the coming tick.
            self._fresh = set()
            return TickOutcome(self._tick, dict(self._held), missed, started)

    def _close_delayed(self) -> TickOutcome:
        due = self._tick - self.delay_ticks  # the tick whose answer this step applies
        missed = []
        for robot in self.robots:
            queued = self._queued[robot]
            while queued and queued[0].tick <= due:
                self._applied[robot] = queued.popleft()
            applied = self._applied[robot]
            if due >= 0 and (applied is None or applied.tick < due):
                missed.append(robot)
                self._stats[robot].missed += 1
        started = tuple(robot for robot in missed if robot not in self._missing_before)
        self._missing_before = set(missed)
        self._fresh = set()
        return TickOutcome(self._tick, dict(self._applied), tuple(missed), started)

    def offer(self, command: JointCommand, now: float | None = None) -> Arrival:
        now = self._clock() if now is None else now
        with self._lock:
            robot = command.robot
            if robot not in self._held:
                return Arrival.UNKNOWN
            arrival = self._classify(command)
            stats = self._stats[robot]
            if arrival is Arrival.ON_TIME:
                stats.on_time += 1
                if self.delay_ticks:
                    opened = self._opened.get(command.tick)
                    if opened is not None:
                        stats.latencies.append(now - opened)
                elif command.tick == self._tick:
                    stats.latencies.append(now - self._opened_at)
                self._fresh.add(robot)
                self._take(robot, command)
            elif arrival is Arrival.DUPLICATE:
                stats.duplicate += 1
            elif arrival is Arrival.LATE:
                stats.late += 1
                held = self._held[robot]
                if held is None or command.tick > held.tick:
                    self._take(robot, command)
            elif arrival is Arrival.STALE:
                stats.stale += 1
            else:
                stats.early += 1
            return arrival

    def _take(self, robot: str, command: JointCommand) -> None:
        """``command`` is the robot's newest (held); with a delay, queued for its turn."""
        self._held[robot] = command
        if self.delay_ticks:
            self._queued[robot].append(command)  # offers come in tick order: newer than the held one

    def _classify(self, command: JointCommand) -> Arrival:
        raise NotImplementedError


class LockstepClock(_Clock):
    """Steps as soon as every robot answered the open tick, or at its deadline."""

    mode = "lockstep"

    def __init__(self, robots: Iterable[str], deadline_s: float, clock: Callable[[], float] = time.monotonic,
                 delay_ticks: int = 0) -> None:
        if not deadline_s > 0:
            raise ValueError(f"deadline_s must be positive, got {deadline_s!r}")
        super().__init__(robots, clock, delay_ticks)
        self.deadline_s = deadline_s

    def _deadline_for(self, tick: int, now: float) -> float:
        return now + self.deadline_s

    def complete(self) -> bool:
        return self._open and len(self._fresh) == len(self.robots)

    def _classify(self, command: JointCommand) -> Arrival:
        if command.tick > self._tick:
            return Arrival.EARLY
        if command.tick < self._tick or not self._open:
            held = self._held[command.robot]
            if held is not None and command.tick < held.tick:
                return Arrival.STALE
            if held is not None and command.tick == held.tick:
                return Arrival.DUPLICATE  # the tick it answered (on time or late) already
            return Arrival.LATE
        return Arrival.DUPLICATE if command.robot in self._fresh else Arrival.ON_TIME


class RealtimeClock(_Clock):
    """Keeps tick k's step at start + (k+1)·period of wall time; newest command wins."""

    mode = "realtime"

    def __init__(self, robots: Iterable[str], period_s: float, max_lag_ticks: int = 5,
                 clock: Callable[[], float] = time.monotonic, delay_ticks: int = 0) -> None:
        if not period_s > 0:
            raise ValueError(f"period_s must be positive, got {period_s!r}")
        super().__init__(robots, clock, delay_ticks)
        self.period_s = period_s
        self.max_lag_ticks = max_lag_ticks
        self._anchor: float | None = None  # wall time of tick 0's opening
        self._anchor_tick = 0
        self.reanchors = 0  # how often the world fell too far behind and gave up catching up

    def _deadline_for(self, tick: int, now: float) -> float:
        if self._anchor is None:
            self._anchor, self._anchor_tick = now, tick
        deadline = self._anchor + (tick - self._anchor_tick + 1) * self.period_s
        if now - deadline > self.max_lag_ticks * self.period_s:
            self.reanchors += 1
            self._anchor, self._anchor_tick = now, tick
            deadline = now + self.period_s
        return deadline

    def _classify(self, command: JointCommand) -> Arrival:
        if command.tick > self._tick:
            return Arrival.EARLY
        held = self._held[command.robot]
        if held is not None and command.tick < held.tick:
            return Arrival.STALE
        if held is not None and command.tick == held.tick:
            return Arrival.DUPLICATE
        return Arrival.ON_TIME
