"""The recorder process: every key of a session into one Rerun recording.

    subscriber callback (zenoh thread) ──► unbounded FIFO ──► logging loop (main thread)
    liveliness callback, episode query ──┘            decode ─► draw ─► rows ─► columns ─► .rrd

The callbacks only copy the payload into the FIFO, so Zenoh never waits on us and no
sample is dropped here (in lockstep the world waits for the agents anyway); the loop takes
what is queued in batches, `BATCH_WAIT_S` apart. Rerun's time is per thread, so one
thread sets the time and logs. Every payload is counted under its
key as it arrives (``received``) and again once logged (``logged``); one that does not decode, is of the wrong type for its key,
names another robot than its key, or comes on the key of a robot not in the episode is
counted as malformed, logged, and skipped. On SIGINT or
SIGTERM the loop stops, the session is closed, what is queued is still logged, the
buffered rows are sent (drawings are rows buffered per entity and sent as columns, see
columns.py; also whenever the queue is idle), the counts are written (``FILE.counts.json``
next to the recording, and as a text log entry), and the recording is flushed and closed
so that it verifies. With a live viewer (``view``, see live.py) the same stream also goes
to the viewer as it is logged; the file does not depend on it.

Timelines: ``sim_time`` (a duration, the message's own simulation time) and ``tick`` (a
sequence). Messages without a time of their own (commands, liveliness) take the last
simulation time seen (a command: its tick's time, when the episode's period is known).

Nothing on the wire moves the timelines far: every tick is checked against its source's
clock (`messages.runtime.TickWindow`). A body's sensors and the world state are clocks of
their own: each must be newer than its last and no further ahead than its source can have
gone since. What answers or reports on a robot's tick (its command, plan, status, body
status: at most one per tick each, so each newer than its key's last) must not be ahead
of that robot's sensors' window, an event or the world's progress (at most one per tick
too) not ahead of the world state's; and no message's time may exceed `MAX_TICK_S` per
tick. What fails is
refused (counted with its reason, like a malformed payload), and only the clocks' own
messages advance the time that messages without one are drawn at: one forged tick or time
cannot push the recording's timelines beyond what Rerun can hold. When a world's token
comes after the last one went away, every clock starts afresh: a new world begins at tick 0.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import rerun as rr
import zenoh

from deploy.paths import counts_path
from deploy.recording import live
from deploy.recording.columns import FLUSH_TICKS, LIVE_FLUSH_TICKS, Sink
from deploy.recording.logs import LogsView
from deploy.recording.plans import PlansView
from deploy.recording.robots import RobotsView, Sensing
from deploy.recording.scene import blueprint, camera_on, log_scene, scene_extent
from deploy.recording.series import SeriesView
from deploy.recording.style import robot_colors
from messages.body import Proprioception
from messages.errors import WireError
from messages.keys import Keys, Kind
from messages.runtime import MAX_SESSION_TICKS, DropCounter, Samples, TickWindow, percentiles, stop_on_signals
from messages.schema import decode
from messages.world import EpisodeInfo, WorldState
from world_sim.zenoh_session import load_config, open_session

log = logging.getLogger("recorder")

APP_ID = "humanoid-pursuit"
REFUSALS_LOGGED_FIRST = 5
REFUSALS_LOGGED_EVERY = 100
EPISODE_QUERY_TIMEOUT_S = 1.0
EPISODE_RETRY_S = 1.0
# After a stop, what is queued is still logged for at most this long (a launcher waits
# 5 s before SIGKILL); the rest is counted as received but not logged.
DRAIN_S = 3.0
# Between batches of the queue, the loop sleeps this long. A blocking get per sample woke
# the loop (and made the Zenoh thread that put it hand over) several times a tick, each
# wake-up on a cold cache among the world's and agents' processes; waking once per batch
# costs the recorder less CPU, and in two-NAO runs 20 ms saved more than 5 ms and as much
# as 50 ms. Nobody waits on the recorder, so drawing a sample 20 ms later costs nothing.
BATCH_WAIT_S = 0.02
TIMING_SAMPLES = 100_000  # handling times kept for the summary's percentiles
PARSED_KEPT = 1024  # keys whose parse is remembered (a flood of made-up keys is parsed each time)
# No control period or body cycle is longer: a message's time beyond (tick + 1) of these is
# absurd (and, with ticks below MAX_SESSION_TICKS, every time fits Rerun's timeline).
MAX_TICK_S = 1.0
DEFAULT_PERIOD_S = 0.01  # for a clock's window before the episode (its control period) is known
# The kinds whose ticks are clocks of their own; what the other kinds' ticks are checked against.
_CLOCKS = (Kind.SENSORS, Kind.WORLD_STATE)
# The kinds a source sends at most once per tick (besides the clocks): per robot, and the
# world's progress (session-wide: filed under robot None).
_ONCE_PER_TICK = (Kind.COMMAND, Kind.PLAN, Kind.STATUS, Kind.BODY, Kind.WORLD_PROGRESS)
_STOP = object()


class SessionLog:
    """Decodes one session's payloads and draws them; knows nothing of Zenoh (the
    benchmark and the process both feed it).

    ``descriptions`` are the scenarios' descriptions by name (not on the wire), shown
    with the episode of that name. Once the episode is known, its first world state sends
    the layout again (active and default), its camera on the robots where they stand."""

    def __init__(self, rec: rr.RecordingStream, keys: Keys, sensing: Sensing = Sensing(),
                 descriptions: Mapping[str, str] | None = None, live: bool = False) -> None:
        self.rec = rec
        self.keys = keys
        self.descriptions = dict(descriptions or {})
        self.framed = False  # the layout's camera is on the robots
        self.sink = Sink(rec, LIVE_FLUSH_TICKS if live else FLUSH_TICKS)  # live: a viewer shows what is sent
        self.robots = RobotsView(self.sink, sensing)
        self.plans = PlansView(self.sink)
        self.series = SeriesView(self.sink)
        self.logs = LogsView(self.sink)
        self.received: dict[str, int] = {}
        self.refused = DropCounter(log, "recorder", by_key=True)
        self.info: EpisodeInfo | None = None
        self._robots: frozenset[str] = frozenset()  # the episode's, once it is known
        self.info_from_query = False
        self.sim_time = 0.0
        self.tick = 0
        self.liveliness = {"joined": 0, "left": 0}
        self.handle_s = Samples(TIMING_SAMPLES)  # the newest: memory stays flat
        self._parsed: dict[str, tuple[Kind, str | None]] = {}  # a session has a few keys, each parsed once
        self._clocks: dict[str | None, TickWindow] = {}  # per robot its sensors' window; None: the world state's
        # Per kind, per robot (None: session-wide), the last tick.
        self._last_tick: dict[Kind, dict[str | None, int]] = {kind: {} for kind in _ONCE_PER_TICK}
        self._world_gone = False  # a world's token went away: the next world's clocks start afresh

    # --- input -------------------------------------------------------------------------

    def sample(self, key: str, payload: bytes | None) -> None:
        """One sample of a data key (None: a DELETE)."""
        started = time.perf_counter()
        self.received[key] = self.received.get(key, 0) + 1
        parsed = self._parsed.get(key)
        if parsed is None:
            try:
                parsed = self.keys.parse(key)
            except ValueError as exc:
                self._refuse(key, str(exc))
                return
            if len(self._parsed) < PARSED_KEPT:
                self._parsed[key] = parsed
        kind, robot = parsed
        if robot is not None and self.info is not None and robot not in self._robots:
            self._refuse(key, f"no robot of this episode is named {robot!r}")
            return
        if payload is None:
            self._refuse(key, "a DELETE, not a message")
            return
        try:
            message = decode(payload)
        except WireError as exc:
            self._refuse(key, str(exc))
            return
        if type(message) not in self._carried(kind):
            at = f" at fidelity {self.info.fidelity}" if self.info is not None else ""
            self._refuse(key, f"a {type(message).__name__} on a {kind} key{at}")
            return
        if robot is not None and getattr(message, "robot", robot) != robot:
            self._refuse(key, f"names robot {message.robot!r}")
            return
        tick = getattr(message, "tick", None)
        if tick is not None:
            refused = self._off_the_clock(kind, robot, tick, getattr(message, "time", None))
            if refused is not None:
                self._refuse(key, refused)
                return
        self._draw(kind, message)
        self.handle_s.append(time.perf_counter() - started)

    def _off_the_clock(self, kind: Kind, robot: str | None, tick: int, t: float | None) -> str | None:
        """Why a message's ``tick`` (and time ``t``) cannot be believed, or None (see the module's
        docstring); a message that is believed advances its key's clock."""
        if t is not None and t > (tick + 1) * MAX_TICK_S:
            return f"time {t!r} s at tick {tick}: more than {MAX_TICK_S:g} s per tick"
        clock = self._clocks.get(robot)
        if kind in _CLOCKS:
            if clock is None:
                period = self.info.control_period if self.info is not None else DEFAULT_PERIOD_S
                clock = self._clocks[robot] = TickWindow(period)
            floor = clock.floor
            refused = clock.check(tick)
            if refused is None and tick < floor:  # the robot's body (None: the world) started again
                for last in self._last_tick.values():
                    last.pop(robot, None)
            return refused
        limit = clock.limit() if clock is not None else MAX_SESSION_TICKS
        if tick > limit:
            return (f"tick {tick} is beyond any session" if clock is None else
                    f"tick {tick} is from the future: its clock is at tick {clock.floor}, at most {limit} now")
        last = self._last_tick.get(kind)
        if last is not None:
            if tick <= last.get(robot, -1):
                return f"tick {tick} after tick {last[robot]}"
            last[robot] = tick
        return None

    def _carried(self, kind: Kind) -> tuple[type, ...]:
        """What the key layout lets ``kind`` carry: at the episode's fidelity once it is
        known, at any fidelity before."""
        if self.info is None or not kind.types:
            return kind.types
        return (kind.type_at(self.info.fidelity),)

    def token(self, key: str, alive: bool) -> None:
        try:
            participant, name = self.keys.parse_token(key)
        except ValueError as exc:
            log.warning("recorder: ignored liveliness token %s: %s", key, exc)
            return
        self.liveliness["joined" if alive else "left"] += 1
        self._at(self.sim_time, self.tick)
        self.logs.presence(participant, name, alive)
        log.info("recorder: %s %s %s", participant, name, "joined" if alive else "left")
        if participant == "world":
            if not alive:
                self._world_gone = True
            elif self._world_gone:  # a new world: its ticks (and its robots') start again
                self._world_gone = False
                self._clocks.clear()
                for last in self._last_tick.values():
                    last.clear()
                self.tick = 0

    def queried_episode(self, payload: bytes) -> None:
        """The episode, fetched by the recorder's query (not counted as received)."""
        if self.info is not None:
            return
        try:
            info = EpisodeInfo.decode(payload)
        except WireError as exc:
            log.warning("recorder: the episode query's reply does not decode: %s", exc)
            return
        self.info_from_query = True
        self._episode(info)

    # --- drawing -----------------------------------------------------------------------

    def _at(self, sim_time: float, tick: int) -> None:
        self.sink.at(sim_time, tick)

    def flush(self) -> None:
        """Send every buffered row to the recording (before reading it, or stopping)."""
        self.sink.flush()

    def _draw(self, kind: Kind, m: Any) -> None:
        if kind is Kind.EPISODE:
            self._episode(m)
            return
        if kind is Kind.POSE:
            return  # a tracker's pose: counted; the world state draws the robots
        if kind is Kind.WORLD_PROGRESS:
            return  # counted: the world states hold all of it, at every tick
        if kind is Kind.COMMAND:
            period = self.info.control_period if self.info is not None else None
            t = m.tick * period if period is not None else self.sim_time
        else:
            t = m.time
        self._at(t, m.tick)
        if kind in _CLOCKS and m.tick >= self.tick:
            self.sim_time, self.tick = max(self.sim_time, t), m.tick
        if kind is Kind.WORLD_STATE:
            if not self.framed:
                self._frame(m)
            self.plans.note_world(m)
            self.robots.log(m)
        elif kind is Kind.PLAN:
            self.plans.log(m)
        elif kind is Kind.STATUS:
            self.robots.set_evading(m.robot, m.evading)
            self.series.log_status(m)
            self.logs.status(m)
        elif kind is Kind.WORLD_EVENTS:
            self.logs.event(m)
        elif kind is Kind.BODY:
            self.logs.body(m)
        elif kind is Kind.SENSORS and isinstance(m, Proprioception):
            self.series.log_sensors(m)  # template bodies have no foot forces to plot
        # Commands are counted (and their ticks advance the timelines); nothing to draw.

    def _episode(self, info: EpisodeInfo) -> None:
        if self.info is not None and self.info == info:
            return
        self.info = info
        self._robots = frozenset(r.name for r in info.robots)
        self.framed = False
        colors = robot_colors((r.name, r.role) for r in info.robots)
        self.robots.set_episode(info, colors)
        self.series.set_colors(colors)
        log_scene(self.rec, info, scene_extent(info, []), self.descriptions.get(info.scenario, ""))
        for p in info.robots:
            for e in info.robots:
                if p.role == "pursuer" and e.role == "evader":
                    self.series.style_pair(p.name, e.name)
        log.info("recorder: episode %s (%s, %s), robots %s", info.scenario, info.fidelity, info.clock,
                 ", ".join(r.name for r in info.robots))

    @property
    def malformed(self) -> dict[str, int]:
        """Refused payloads per key."""
        return self.refused.counts()

    def _frame(self, state: WorldState) -> None:
        if self.info is None:
            return
        self.framed = True
        camera = camera_on([(float(r.base_pose[0]), float(r.base_pose[1])) for r in state.robots],
                           [(float(o.pose[0]), float(o.pose[1])) for o in self.info.obstacles])
        self.rec.send_blueprint(blueprint(camera), make_active=True, make_default=True)

    def _refuse(self, key: str, reason: str) -> None:
        count = self.refused.drop("a payload", key, reason)
        if DropCounter.logs(count):  # the recording's text log shows the same ones as the log
            self._at(self.sim_time, self.tick)
            self.logs.refused(key, reason[:200], count)

    # --- the end -----------------------------------------------------------------------

    def summary(self) -> dict[str, Any]:
        return {
            "session": self.keys.session,
            "received": dict(sorted(self.received.items())),
            "malformed": dict(sorted(self.malformed.items())),
            "messages": sum(self.received.values()),
            "liveliness": dict(self.liveliness),
            "episode": None if self.info is None else self.info.scenario,
            "episode_from_query": self.info_from_query,
            "plans_not_anchored": dict(self.plans.unanchored),
            "handle_us": percentiles(self.handle_s, scale=1e6),
        }


@dataclass(frozen=True)
class RecorderOptions:
    out: Path
    session: str
    config: Path | None = None
    connect: tuple[str, ...] = ()
    name: str = "recorder"
    sensing: Sensing = field(default_factory=Sensing)
    descriptions: Mapping[str, str] = field(default_factory=dict)  # the scenarios', by name
    connect_retry_s: float = 10.0
    view: str | None = None  # a live viewer's URL (`live.resolve_view`)


class Recorder:
    """The process: one session, one recording, until ``stop`` is set."""

    def __init__(self, options: RecorderOptions, stop: threading.Event) -> None:
        self.options = options
        self.stop = stop
        self.keys = Keys(options.session)
        self.inbox: queue.SimpleQueue = queue.SimpleQueue()
        self._arrived: dict[str, int] = {}
        self._arrived_lock = threading.Lock()
        self.token = None

    def run(self) -> dict[str, Any]:
        """Record until ``stop``; then close the recording whatever ended the loop (a stop,
        or an exception, which is raised again once the file is closed and verifies)."""
        o = self.options
        o.out.parent.mkdir(parents=True, exist_ok=True)
        config = load_config(o.config, connect=o.connect)
        session = open_session(config, o.connect_retry_s, self.stop)  # before the file: no empty one on failure
        book = None
        try:
            rec = rr.RecordingStream(APP_ID, recording_id=f"{o.session}-{int(time.time())}")
            live.open_sinks(rec, o.out, o.view, blueprint())
            rec.send_recording_name(f"pursuit session {o.session}")
            book = SessionLog(rec, self.keys, o.sensing, o.descriptions, live=o.view is not None)
            self._declare(session)
            threading.Thread(target=self._fetch_episode, args=(session, book), daemon=True,
                             name="episode-query").start()
            log.info("recorder: recording session %s into %s", o.session, o.out)
            while not self.stop.is_set():
                try:
                    item = self.inbox.get(timeout=0.1)
                except queue.Empty:
                    book.flush()  # idle: nothing waits in the buffer for long
                    continue
                self._handle(book, item)
                self._handle_queued(book)
                # Let the next samples gather: woken once per batch, not once per sample.
                self.stop.wait(BATCH_WAIT_S)
        except BaseException:
            log.exception("recorder: stopped by an error; closing %s", o.out)
            raise
        finally:
            session.close()  # no callback runs after this
            if book is not None:
                summary = self._close(book, rec)
        return summary

    def _close(self, book: SessionLog, rec: rr.RecordingStream) -> dict[str, Any]:
        """Log what came before the session closed (for at most `DRAIN_S`), write the counts,
        close the recording; the counts."""
        o = self.options
        self.inbox.put(_STOP)
        give_up = time.monotonic() + DRAIN_S
        unlogged = 0
        while (item := self.inbox.get()) is not _STOP:  # what came before the close
            if time.monotonic() < give_up:
                self._handle(book, item)
            else:
                unlogged += 1
        try:
            book.flush()  # every row drawn, before the counts say so
        except Exception:  # noqa: BLE001 - the file must still be closed
            log.exception("recorder: could not send the last rows")
        with self._arrived_lock:
            arrived = dict(sorted(self._arrived.items()))
        summary = book.summary()
        summary["logged"] = summary.pop("received")
        summary = {"session": summary.pop("session"), "received": arrived, **summary, "unlogged": unlogged}
        if unlogged:
            log.warning("recorder: %d queued message(s) not logged: no time left after the stop", unlogged)
        counts_path(o.out).write_text(json.dumps(summary, indent=2) + "\n")
        try:
            book.logs.note("counts: " + json.dumps(summary))  # a direct log: nothing left buffered
        finally:
            live.close(rec, o.view)
        return summary

    def _declare(self, session: zenoh.Session) -> None:
        inbox, arrived, lock = self.inbox, self._arrived, self._arrived_lock

        def on_sample(sample: zenoh.Sample) -> None:
            put = sample.kind == zenoh.SampleKind.PUT
            key = str(sample.key_expr)
            with lock:
                arrived[key] = arrived.get(key, 0) + 1
            inbox.put(("sample", key, sample.payload.to_bytes() if put else None))

        def on_token(sample: zenoh.Sample) -> None:
            inbox.put(("token", str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT))

        session.declare_subscriber(self.keys.everything(), on_sample)
        session.liveliness().declare_subscriber(self.keys.every_token(), on_token, history=True)
        # Held: a dropped token is undeclared.
        self.token = session.liveliness().declare_token(self.keys.liveliness("recorder", self.options.name))

    def _fetch_episode(self, session: zenoh.Session, book: SessionLog) -> None:
        """For a recorder that starts after the episode did: ask the world's queryable
        until the episode is known (published or answered)."""
        while not self.stop.is_set() and book.info is None:
            try:
                for reply in session.get(self.keys.episode(), timeout=EPISODE_QUERY_TIMEOUT_S):
                    if reply.ok is not None:
                        self.inbox.put(("episode", reply.ok.payload.to_bytes()))
                        return
            except zenoh.ZError:  # the session is closing
                return
            self.stop.wait(EPISODE_RETRY_S)

    def _handle_queued(self, book: SessionLog) -> None:
        """Everything queued now, without waiting."""
        get = self.inbox.get_nowait
        while True:
            try:
                item = get()
            except queue.Empty:
                return
            self._handle(book, item)

    @staticmethod
    def _handle(book: SessionLog, item: tuple) -> None:
        what = item[0]
        try:
            if what == "sample":
                book.sample(item[1], item[2])
            elif what == "token":
                book.token(item[1], item[2])
            else:
                book.queried_episode(item[1])
        except Exception:  # noqa: BLE001 - one bad drawing must not end a recording
            log.exception("recorder: could not log %s on %s", what, item[1] if len(item) > 1 else "")


def run_recorder(options: RecorderOptions, stop: threading.Event | None = None) -> dict[str, Any]:
    """Record until ``stop`` is set or SIGINT/SIGTERM, then close the recording so that it
    verifies; the counts."""
    stop = stop or threading.Event()
    with stop_on_signals(stop, log):
        return Recorder(options, stop).run()
