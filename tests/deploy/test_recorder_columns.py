"""The recorder's batched rows (deploy.recording.columns): read back from real .rrd files,
every message's drawing is there, once, at its own sim_time and tick, with the values the
message says; a stop sends what is still buffered; one bad value costs only its own row."""

import collections
import dataclasses
import math
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from deploy.recording import synthetic
from deploy.recording.columns import FLUSH_TICKS, Sink
from deploy.recording.geometry import AllShapes, alternating, nao_link_shapes, sole_boxes
from deploy.recording.recorder import Recorder, RecorderOptions, SessionLog, counts_path
from messages.body import Proprioception
from messages.keys import Keys
from messages.robot import FSR_NAMES
from messages.telemetry import Plan, Status
from messages.world import EpisodeInfo, WorldState

from loopback import free_port

TICKS = FLUSH_TICKS + 37  # a flush on the way, and rows still buffered at the end


def entity_rows(path: Path) -> dict[str, list[dict]]:
    """Per temporal entity, its rows: sim_time (ns), tick, whether it has log_time, its
    row id, and each component present in that row (None: absent), sorted by tick."""
    rows: dict[str, list[dict]] = collections.defaultdict(list)
    for chunk in RrdReader(str(path)).stream().to_chunks():
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        data = [n for n in names if (batch.schema.field(n).metadata or {}).get(b"rerun:kind") == b"data"]
        sim = batch.column("sim_time").cast(pa.int64()).to_pylist()
        tick = batch.column("tick").to_pylist()
        columns = {n: batch.column(n).to_pylist() for n in data}
        row_ids = batch.column("rerun.controls.RowId").to_pylist()  # in the order the rows were made
        for i in range(batch.num_rows):
            rows[chunk.entity_path].append({"sim_ns": sim[i], "tick": tick[i], "log_time": "log_time" in names,
                                            "row_id": row_ids[i],
                                            **{n.split(":", 1)[1]: columns[n][i] for n in data}})
    for values in rows.values():
        values.sort(key=lambda r: r["tick"])
    return rows


def ns(t: float) -> int:
    return round(1e9 * t)  # as rr.set_time(duration=t) stamps it


def varied_session(session: str, ticks: int) -> list[tuple[str, bytes]]:
    """The synthetic session with what a real one varies: foot forces, plans without a
    measured ZMP, an obstacle constraint or any footsteps, a few world states without links."""
    keys, rng, out = Keys(session), np.random.default_rng(7), []
    for key, payload in synthetic.messages(session, ticks):
        if key == keys.plan("red"):
            plan = Plan.decode(payload)
            changes = {"measured_zmp": None} if plan.tick % 3 == 0 else {}
            if plan.tick % 7 == 0:
                changes["forbidden_half_plane"] = None
            if plan.tick % 17 == 0:
                changes["footsteps"] = np.zeros((0, 3))
            payload = dataclasses.replace(plan, **changes).encode() if changes else payload
        elif key == keys.sensors("red"):
            sensed = Proprioception.decode(payload)
            payload = dataclasses.replace(sensed, foot_force=rng.uniform(0, 30, len(sensed.foot_force))).encode()
        elif key == keys.world_state():
            state = WorldState.decode(payload)
            if 30 <= state.tick < 33:
                payload = dataclasses.replace(state, robots=tuple(dataclasses.replace(r, link_poses=None)
                                                                  for r in state.robots)).encode()
        out.append((key, payload))
    return out


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """One varied session through SessionLog into a real file, and its messages decoded."""
    path = tmp_path_factory.mktemp("columns") / "session.rrd"
    keys = Keys("cols")
    messages = varied_session("cols", TICKS)
    rec = rr.RecordingStream("recorder-test")
    rec.save(path)
    book = SessionLog(rec, keys)
    for key, payload in messages:
        book.sample(key, payload)
    book.flush()
    rec.flush()
    rec.disconnect()
    assert not book.malformed and book.sink.buffered == 0
    types = {keys.world_state(): WorldState, keys.plan("red"): Plan, keys.status("red"): Status,
             keys.sensors("red"): Proprioception}
    decoded = collections.defaultdict(list)
    for key, payload in messages:
        if key in types:
            decoded[key].append(types[key].decode(payload))
    return entity_rows(path), decoded, keys, EpisodeInfo.decode(messages[0][1])


def placed(link_pose: np.ndarray, position: np.ndarray, quaternion: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A geom at ``position``, turned by ``quaternion`` (w, x, y, z) in a link at
    ``link_pose`` (x, y, z, w, x, y, z): its world centre and its orientation (x, y, z, w)."""
    w, v = link_pose[3], link_pose[4:]
    rotated = position + 2.0 * np.cross(v, np.cross(v, position) + w * position)  # q p q*
    w2, v2 = quaternion[0], quaternion[1:]
    product = np.concatenate([[w * w2 - v @ v2], w * v2 + w2 * v + np.cross(v, v2)])  # link ⊗ geom
    return link_pose[:3] + rotated, np.concatenate([product[1:], product[:1]])


def test_every_world_state_is_drawn_once_at_its_own_time_with_its_values(recorded):
    rows, decoded, keys, info = recorded
    states = decoded[keys.world_state()]
    assert len(states) == TICKS
    distance = rows["/plots/distance/red-blue"]
    assert [(r["sim_ns"], r["tick"]) for r in distance] == [(ns(s.time), s.tick) for s in states]
    for row, s in zip(distance, states):
        red, blue = (r.base_pose for r in s.robots)
        assert row["scalars"] == [math.hypot(red[0] - blue[0], red[1] - blue[1])]
        assert row["log_time"]  # as rr.log stamps it
    com = rows["/world/robots/red/com"]
    assert [r["tick"] for r in com] == list(range(TICKS))
    for row, s in zip(com, states):
        np.testing.assert_array_equal(row["positions"], [s.robots[0].com.astype(np.float32)])
    # The links' boxes, placed here one geom at a time from the link poses the message
    # carries and each box's pose in its link (the model's), against the batch placement.
    shapes = AllShapes.of(nao_link_shapes(tuple(info.link_names)))
    boxes = rows["/world/robots/red/links/boxes"]
    linked = [s for s in states if s.robots[0].link_poses is not None]
    assert [r["tick"] for r in boxes] == [s.tick for s in linked] and len(linked) == TICKS - 3
    box = next(shape for shape, _ in shapes.groups if shape.kind == "box")
    for row, s in zip(boxes, linked):
        centers, xyzw = zip(*(placed(s.robots[0].link_poses[link], position, quaternion)
                              for link, position, quaternion in zip(box.link_rows, box.positions, box.quaternions)))
        np.testing.assert_allclose(row["centers"], np.array(centers, dtype=np.float32), rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(row["quaternions"], np.array(xyzw, dtype=np.float32), rtol=1e-6, atol=1e-6)
    assert [r["tick"] for r in rows["/world/robots/red/base"]] == [30, 31, 32]  # the torso box without links


def test_every_plan_and_status_is_drawn_at_its_tick(recorded):
    rows, decoded, keys, _ = recorded
    plans = decoded[keys.plan("red")]
    footsteps = rows["/world/robots/red/plan/footsteps"]
    assert [(r["sim_ns"], r["tick"]) for r in footsteps] == [(ns(p.time), p.tick) for p in plans]
    for row, p in zip(footsteps, plans):
        swing = "right" if p.support_side == "left" else "left"
        centers, quats = sole_boxes(p.footsteps, alternating(swing, len(p.footsteps)), z=0.002)
        np.testing.assert_array_equal(np.reshape(row["centers"], (-1, 3)), centers.astype(np.float32))
        np.testing.assert_array_equal(np.reshape(row["quaternions"], (-1, 4)), quats.astype(np.float32))
    measured = [p.tick for p in plans if p.measured_zmp is not None]
    assert [r["tick"] for r in rows["/world/robots/red/plan/zmp_measured"]] == measured
    # An obstacle constraint drawn, or the entity cleared (rr.Clear(recursive=False)).
    half_plane = rows["/world/robots/red/plan/forbidden_half_plane"]
    assert [r["tick"] for r in half_plane] == [p.tick for p in plans]
    for row, p in zip(half_plane, plans):
        if p.forbidden_half_plane is None:
            assert row["is_recursive"] == [False] and row.get("strips") is None
        else:
            assert len(row["strips"]) == 1 and len(row["strips"][0]) == 2 and row.get("is_recursive") is None
    turns = rows["/plots/heading/red/next_step_turn"]
    assert [r["tick"] for r in turns] == [p.tick for p in plans if len(p.footsteps)]
    statuses = decoded[keys.status("red")]
    speeds, turn_rates = rows["/plots/speed/red"], rows["/plots/turn_rate/red"]
    assert [(r["sim_ns"], r["tick"]) for r in speeds] == [(ns(s.time), s.tick) for s in statuses]
    assert [(r["sim_ns"], r["tick"]) for r in turn_rates] == [(ns(s.time), s.tick) for s in statuses]
    for speed, turn_rate, s in zip(speeds, turn_rates, statuses):
        assert speed["scalars"] == [s.commanded_speed] and turn_rate["scalars"] == [s.commanded_turn_rate]
    late = rows["/plots/late/red"]
    assert [r["scalars"] for r in late] == [[float(s.late_ticks), float(s.missed_ticks), float(s.qp_fallbacks)]
                                            for s in statuses]
    feet = rows["/plots/feet/red"]
    left = np.array([n.startswith("left") for n in FSR_NAMES])
    sensed = decoded[keys.sensors("red")]
    assert [r["tick"] for r in feet] == [p.tick for p in sensed]
    for row, p in zip(feet, sensed):
        assert row["scalars"] == [float(p.foot_force[left].sum()), float(p.foot_force[~left].sum())]


def _sink(tmp_path: Path, **kwargs) -> tuple[Sink, rr.RecordingStream, Path]:
    path = tmp_path / "sink.rrd"
    rec = rr.RecordingStream("recorder-test")
    rec.save(path)
    return Sink(rec, **kwargs), rec, path


def _close(rec: rr.RecordingStream) -> None:
    rec.flush()
    rec.disconnect()


def test_rows_wait_for_their_ticks_then_go_and_a_direct_log_comes_after_its_paths_rows(tmp_path):
    sink, rec, path = _sink(tmp_path, flush_ticks=10)
    buffered = []
    for tick in range(25):
        sink.at(2.0 + tick * 0.01, tick)  # 2.01 s is 2009999999.9999998 ns: stamped rounded, as set_time does
        sink.row("plots/x", rr.Scalars, scalars=(float(tick),))
        rec.set_time("sim_time", duration=2.0 + tick * 0.01)  # the same row as rr.log made it before
        rec.set_time("tick", sequence=tick)
        rec.log("reference/x", rr.Scalars([float(tick)]))
        if tick == 3:  # sends the rows of ticks 0-3 first
            sink.log("plots/x", rr.TextLog("after the rows of ticks 0-3"))
        buffered.append(sink.buffered)
    # Then the rows of ticks 4-9 go when tick 10 comes, those of 10-19 when tick 20 comes.
    assert buffered == [1, 2, 3, 0, 1, 2, 3, 4, 5, 6] + list(range(1, 11)) + list(range(1, 6))
    assert sink.sent_rows == 20
    sink.flush()
    assert sink.sent_rows == 25 and sink.buffered == 0
    _close(rec)
    rows = entity_rows(path)["/plots/x"]
    scalars = [r for r in rows if r.get("scalars") is not None]
    assert [(r["sim_ns"], r["tick"], r["scalars"]) for r in scalars] == [(ns(2.0 + t * 0.01), t, [float(t)])
                                                                        for t in range(25)]
    assert [(r["sim_ns"], r["tick"], r["scalars"], r["log_time"]) for r in scalars] == \
        [(r["sim_ns"], r["tick"], r["scalars"], r["log_time"]) for r in entity_rows(path)["/reference/x"]]
    (text,) = [r for r in rows if r.get("text") is not None]
    assert (text["tick"], text["text"]) == (3, ["after the rows of ticks 0-3"])
    assert max(r["row_id"] for r in scalars[:4]) < text["row_id"] < min(r["row_id"] for r in scalars[4:])


def test_one_bad_value_costs_only_its_own_row(tmp_path):
    sink, rec, path = _sink(tmp_path)

    def expand(values):
        if any(v < 0 for v in values):
            raise ValueError("a bad value")
        yield "plots/y", rr.Scalars, {"scalars": (np.array(values, dtype=float), np.ones(len(values), dtype=int))}, None

    for tick, value in enumerate([1.0, 2.0, -1.0, 4.0]):
        sink.at(tick * 0.01, tick)
        sink.defer("y", value, expand)
    sink.flush()
    _close(rec)
    assert [(r["tick"], r["scalars"]) for r in entity_rows(path)["/plots/y"]] == [(0, [1.0]), (1, [2.0]), (3, [4.0])]


def test_a_stopped_recorder_sends_every_buffered_row_before_the_counts(tmp_path):
    """The queue holds fewer ticks than a flush takes and the stop comes before the loop
    ever idles: only the stop's flush can put them in the file."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    router = subprocess.Popen([sys.executable, "-m", "deploy.cli", "router", "--listen", endpoint],
                              cwd=Path(__file__).resolve().parents[2], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    try:
        _wait_listening(port)  # the stop below also ends the recorder's retries to connect
        out = tmp_path / "stopped.rrd"
        stop = threading.Event()
        recorder = Recorder(RecorderOptions(out=out, session="stopped", connect=(endpoint,)), stop)
        messages = list(synthetic.messages("stopped", 30))
        for key, payload in messages:
            recorder.inbox.put(("sample", key, payload))
        stop.set()  # before run: straight to the drain
        summary = recorder.run()
    finally:
        router.terminate()
        router.wait(timeout=15)
    keys = Keys("stopped")
    assert summary["logged"][keys.world_state()] == 30 and summary["unlogged"] == 0
    assert counts_path(out).exists()
    rows = entity_rows(out)
    assert [r["tick"] for r in rows["/plots/distance/red-blue"]] == list(range(30))
    assert [r["tick"] for r in rows["/world/robots/blue/plan/footsteps"]] == list(range(30))
    assert [r["tick"] for r in rows["/plots/feet/red"]] == list(range(30))


def _wait_listening(port: int, timeout: float = 20.0) -> None:
    give_up = time.monotonic() + timeout
    while time.monotonic() < give_up:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            return
        except OSError:
            time.sleep(0.1)
    pytest.fail("the router did not come up")


def test_the_com_trail_keeps_the_latest_samples_in_order():
    from deploy.recording.robots import Trail

    trail, kept = Trail(kept=5), []
    for i in range(13):  # wraps around twice
        point = np.array([i, 2.0 * i, 3.0 * i])
        trail.append(point)
        kept = (kept + [point])[-5:]
        strip = trail.strip()
        np.testing.assert_array_equal(strip, np.array(kept))
        assert len(trail) == len(kept)
    strip[:] = -1  # a copy: the buffered row never changes with later samples
    np.testing.assert_array_equal(trail.strip(), np.array(kept))


def test_the_recorded_com_trail_is_the_latest_com_samples(recorded):
    rows, decoded, keys, _ = recorded
    coms = [s.robots[0].com for s in decoded[keys.world_state()]]
    trail = rows["/world/robots/red/com_trail"]
    assert [r["tick"] for r in trail] == [t for t in range(1, TICKS) if t % 5 == 0]  # every 5th, once 2 samples exist
    for row in trail:
        (strip,) = row["strips"]
        np.testing.assert_array_equal(strip, np.array(coms[max(0, row["tick"] - 399):row["tick"] + 1], dtype=np.float32))
