"""Where the views draw: rows buffered per entity, sent to Rerun as columns.

One `rr.log` call costs a good deal of Python (archetype, Arrow arrays, the binding) plus a
row in Rerun's batcher, and at two robots' full rate the recorder made dozens of them per
10 ms tick: most of its CPU. Here a view's `row` only appends that row's values to a buffer
(one per entity path and set of components), and `flush` sends each buffer with one
`send_columns`: the same entity paths and components, one row per former log call, at the
`sim_time`, `tick` and `log_time` rr.log would have stamped (sim_time rounded to the
nanosecond as `set_time` rounds it; log_time the wall clock when the row was made, since
`send_columns` injects no log_time of its own). `defer` goes one step further for what
is costly to draw: it buffers a message's raw values and computes the rows of every
buffered tick at once when they are sent (one numpy pass instead of one per tick).

Sent once rows of `FLUSH_TICKS` ticks (`LIVE_FLUSH_TICKS` while a viewer watches live, or
`MAX_BUFFERED` rows) are buffered, when the recorder's queue is idle, and at the stop before
the counts are written, so a SIGINT or SIGTERM loses nothing (a SIGKILL loses at most the
buffered rows, besides the footer). Each send makes one chunk per entity, and Rerun's file
sink keeps a few kilobytes of every chunk in memory until it writes the file's footer (its
chunk index) at the close: the longer the flush period, the fewer chunks, the slower the
recorder's memory grows and the less each tick costs.

What is rare or not a time series goes straight to the stream: `log` (text logs, a plan's
anchor) stamps the current time on the stream first, after sending that path's buffered
`row`s, so one entity's rows reach Rerun in the order they were made; `static` logs once
for all time. Rows of one path with different component sets (a strip, then a Clear) are
buffered apart; they differ in time, which orders them (two at the very same time would
tie-break by send order).
"""

from __future__ import annotations

import logging
import time
from typing import Any, Callable, Iterable

import numpy as np
import pyarrow as pa
import rerun as rr
from rerun.components import LineStrip3DBatch

log = logging.getLogger("recorder")

# 10 s of simulation (1 s for a live viewer, which shows what is sent): each send has a
# fixed cost per entity (about fifty for two robots), and makes a chunk of each, which this
# spreads thin; a SIGKILL loses at most this much.
FLUSH_TICKS = 1000
LIVE_FLUSH_TICKS = 100
MAX_BUFFERED = 100_000  # rows, whatever the ticks say (a stuck or wild tick); two NAOs make about 55 a tick

_STRIPS_TYPE = LineStrip3DBatch._ARROW_DATATYPE  # list<fixed_size_list<float32, 3>>
_TEXT_FIELDS = frozenset({"labels", "text"})

# What an expansion yields per entity: path, archetype, {field: (joined batch, each row's
# length)}, and which buffered rows it covers (None: all of them).
Fields = dict[str, tuple[Any, np.ndarray]]
Entity = tuple[str, type, Fields, "np.ndarray | None"]
Expand = Callable[[list[Any]], Iterable[Entity]]


class _Rows:
    """One buffer: the values of its rows, column by column, and their times."""

    __slots__ = ("path", "archetype", "names", "expand", "values", "sim_ns", "ticks", "wall_ns")

    def __init__(self, path: str, archetype: type | None, names: tuple[str, ...], expand: Expand | None) -> None:
        self.path, self.archetype, self.names, self.expand = path, archetype, names, expand
        self.values: list[list[Any]] = [[] for _ in names]
        self.sim_ns: list[int] = []
        self.ticks: list[int] = []
        self.wall_ns: list[int] = []

    def entities(self) -> Iterable[Entity]:
        if self.expand is not None:
            return self.expand(self.values[0])
        return [(self.path, self.archetype, {name: _column(name, values) for name, values in
                                             zip(self.names, self.values)}, None)]


class Sink:
    def __init__(self, rec: rr.RecordingStream, flush_ticks: int = FLUSH_TICKS,
                 max_buffered: int = MAX_BUFFERED) -> None:
        self.rec = rec
        self.flush_ticks = max(0, flush_ticks)
        self.max_buffered = max(1, max_buffered)
        self.buffers: dict[tuple, _Rows] = {}
        self.buffered = 0
        self.first_tick: int | None = None  # of what is buffered
        self.sent_rows = 0
        self.sim_time = 0.0
        self._sim_ns = 0
        self.tick = 0
        self._wall_ns = time.time_ns()

    def at(self, sim_time: float, tick: int) -> None:
        """The time of the rows that follow (nothing is sent but what is due)."""
        if self.first_tick is not None and abs(tick - self.first_tick) >= self.flush_ticks:
            self.flush()
        self.sim_time, self.tick = sim_time, tick
        self._sim_ns = round(1e9 * sim_time)  # as rr.set_time(duration=...) rounds
        self._wall_ns = time.time_ns()

    def row(self, path: str, archetype: type, **fields: Any) -> None:
        """One row of ``archetype``'s components at ``path``, at the current time. Each
        field's value is that row's batch: a sequence of instances (``strips``: of point
        arrays; ``colors``: packed 0xRRGGBBAA ints)."""
        key = (path, tuple(fields))
        rows = self.buffers.get(key)
        if rows is None:
            rows = self.buffers[key] = _Rows(path, archetype, key[1], None)
        for column, value in zip(rows.values, fields.values()):
            column.append(value)
        self._stamp(rows)

    def defer(self, key: str, value: Any, expand: Expand) -> None:
        """Buffer ``value`` at the current time; when sent, ``expand`` turns the buffered
        values (in order) into the rows of one or more entities."""
        rows = self.buffers.get(key)
        if rows is None or rows.expand != expand:
            if rows is not None:  # another expansion under the same key: the old one first
                self._send(key, self.buffers.pop(key))
            rows = self.buffers[key] = _Rows(key, None, ("value",), expand)
        rows.values[0].append(value)
        self._stamp(rows)

    def _stamp(self, rows: _Rows) -> None:
        rows.sim_ns.append(self._sim_ns)
        rows.ticks.append(self.tick)
        rows.wall_ns.append(self._wall_ns)
        if self.first_tick is None:
            self.first_tick = self.tick
        self.buffered += 1
        if self.buffered >= self.max_buffered:
            self.flush()

    def log(self, path: str, entity: Any) -> None:
        """A direct log at the current time, after the rows ``path`` has buffered."""
        for key in [k for k, rows in self.buffers.items() if rows.path == path]:
            self._send(key, self.buffers.pop(key))
        self.rec.set_time("sim_time", duration=self.sim_time)
        self.rec.set_time("tick", sequence=self.tick)
        self.rec.log(path, entity)

    def static(self, path: str, entity: Any) -> None:
        self.rec.log(path, entity, static=True)

    def flush(self) -> None:
        """Send every buffered row."""
        buffers, self.buffers = self.buffers, {}
        for key, rows in buffers.items():
            self._send(key, rows)
        self.buffered = 0
        self.first_tick = None

    def _send(self, key: Any, rows: _Rows) -> None:
        n = len(rows.ticks)
        self.buffered -= n
        try:
            entities = list(rows.entities())  # all computed before any is sent: a retry sends none twice
        except Exception:  # noqa: BLE001 - one bad message must not cost its neighbours their rows
            if n == 1:
                log.exception("recorder: could not draw a buffered row of %s", key)
                return
            log.warning("recorder: could not draw %d buffered rows of %s together; one by one", n, key)
            for i in range(n):
                single = _Rows(rows.path, rows.archetype, rows.names, rows.expand)
                single.values = [[column[i]] for column in rows.values]
                single.sim_ns, single.ticks, single.wall_ns = [rows.sim_ns[i]], [rows.ticks[i]], [rows.wall_ns[i]]
                self.buffered += 1
                self._send(key, single)
            return
        times = _Times(rows)
        for path, archetype, fields, index in entities:
            try:
                self._send_columns(path, archetype, fields, times if index is None else times.take(index))
            except Exception:  # noqa: BLE001 - the other entities still go
                log.exception("recorder: could not send the buffered rows of %s", path)
                continue
            self.sent_rows += n if index is None else len(index)

    def _send_columns(self, path: str, archetype: type, fields: Fields, times: _Times) -> None:
        if not times.n:
            return
        columns = []
        for name, (data, lengths) in fields.items():
            kind = _KINDS.get((archetype, name))
            if kind is None:  # the first time: as Rerun's archetype builds it, then straight to its batch type
                kind = _KINDS[(archetype, name)] = _kind(archetype, name, data)
            descriptor, batch = kind
            columns.append(rr.ComponentColumn(descriptor, batch(data), lengths=lengths))
        self.rec.send_columns(path, indexes=times.columns(), columns=columns)


# (archetype, field) → the component's descriptor and batch type: what `Archetype.columns`
# finds out on every call (with attrs and shape checks), found once.
_KINDS: dict[tuple[type, str], tuple[Any, type]] = {}


def _kind(archetype: type, name: str, data: Any) -> tuple[Any, type]:
    (column,) = archetype.columns(**{name: data})
    descriptor = column.component_descriptor()
    return descriptor, getattr(rr.components, descriptor.component_type.rsplit(".", 1)[1] + "Batch")


class _Time:
    """One timeline's values as Arrow (what `rr.TimeColumn` builds, from numbers as they are)."""

    __slots__ = ("name", "values")

    def __init__(self, name: str, values: pa.Array) -> None:
        self.name, self.values = name, values

    def timeline_name(self) -> str:
        return self.name

    def as_arrow_array(self) -> pa.Array:
        return self.values


class _Times:
    """The three timelines of one buffer's rows, for all its entities (or some rows)."""

    def __init__(self, rows: _Rows | None, arrays: tuple[np.ndarray, ...] | None = None) -> None:
        self.arrays = arrays if arrays is not None else tuple(
            np.array(values, dtype=np.int64) for values in (rows.wall_ns, rows.sim_ns, rows.ticks))
        self.n = len(self.arrays[2])
        self._columns: list[_Time] | None = None

    def take(self, index: np.ndarray) -> _Times:
        return _Times(None, tuple(a[index] for a in self.arrays))

    def columns(self) -> list[_Time]:
        if self._columns is None:  # nanoseconds viewed as numpy's time types: Arrow's, without a conversion
            wall, sim, tick = self.arrays
            self._columns = [_Time("log_time", pa.array(wall.view("datetime64[ns]"))),
                             _Time("sim_time", pa.array(sim.view("timedelta64[ns]"))), _Time("tick", pa.array(tick))]
        return self._columns


def _column(name: str, values: list[Any]) -> tuple[Any, np.ndarray]:
    """Every row's batch of one component, joined, and each row's length."""
    if name == "strips":
        strips = [np.asarray(s, dtype=float).reshape(-1, 3) for row in values for s in row]
        points = np.concatenate(strips) if strips else np.zeros((0, 3))
        return strips_array(points, [len(s) for s in strips]), np.array([len(row) for row in values])
    lengths = np.array([len(v) for v in values])
    if name in _TEXT_FIELDS:
        return [s for row in values for s in row], lengths
    joined = np.concatenate([np.asarray(v) for v in values])
    # Packed colours must be uint32 or Rerun may read three of them as one RGB.
    return (joined.astype(np.uint32) if name == "colors" else joined), lengths


def strips_array(points: np.ndarray, lengths: Any) -> pa.Array:
    """Line strips as Rerun's Arrow type from their points joined (M, 3) and each strip's
    length, built in one go (Rerun's own conversion walks the strips in Python)."""
    offsets = np.zeros(len(lengths) + 1, dtype=np.int32)
    np.cumsum(lengths, out=offsets[1:])
    inner = pa.FixedSizeListArray.from_arrays(np.ascontiguousarray(points, dtype=np.float32).reshape(-1),
                                              type=_STRIPS_TYPE.value_type)
    return pa.ListArray.from_arrays(pa.array(offsets), inner, type=_STRIPS_TYPE)
