"""The recorder for real: a `pursuit router` and a `pursuit record` subprocess, and this
test publishing a realistic session (every message type, two robots, at the real rate)
through a Zenoh client; then SIGTERM, `rerun rrd verify`, and the file read back."""

import collections
from dataclasses import replace
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh
from rerun.chunk import RrdReader

from deploy.commands.replay import run as replay_run
from deploy.errors import UsageError
from deploy.recording import synthetic
from deploy.recording.columns import FLUSH_TICKS, LIVE_FLUSH_TICKS
from deploy.recording.geometry import Planar
from deploy.recording.recorder import SessionLog, counts_path
from messages.keys import Keys
from messages.schema import decode
from messages.sensing import LineOfSightRequest
from messages.telemetry import Plan
from messages.template import BodyVelocityCommand, TemplateSensors
from messages.world import EpisodeEvent, EpisodeInfo, RobotState, WorldState
from world_sim.process import PROGRESS_EVERY

import rerun as rr
from loopback import RERUN, client, free_port, verify  # noqa: F401 (verify: also test_view's)
from rrd_rows import temporal_rows, text_logs

REPO = Path(__file__).resolve().parents[2]
MSGPACK = zenoh.Encoding("application/msgpack")


def start(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "deploy.cli", *args], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def stop(process: subprocess.Popen | None, timeout: float = 15.0) -> tuple[int, str, str]:
    if process is None:
        return 0, "", ""
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
    try:
        out, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        out, err = process.communicate()
        pytest.fail(f"{process.args[3]} did not exit on SIGTERM within {timeout} s; stderr:\n{err[-3000:]}")
    return process.returncode, out, err


@pytest.fixture
def router():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    process = start("router", "--listen", endpoint)
    try:
        yield endpoint
    finally:
        stop(process)


def wait_for_recorder(session: zenoh.Session, keys: Keys, timeout: float = 20.0) -> None:
    """Until the recorder's liveliness token is seen: it is declared after its subscribers."""
    give_up = time.monotonic() + timeout
    while time.monotonic() < give_up:
        if list(session.liveliness().get(keys.liveliness("recorder", "recorder"), timeout=0.5)):
            time.sleep(0.3)  # let the subscription's declaration settle at the router
            return
        time.sleep(0.1)
    pytest.fail("the recorder did not come up")


class Publisher:
    def __init__(self, session: zenoh.Session) -> None:
        self.session = session
        self.publishers: dict[str, zenoh.Publisher] = {}
        self.counts: collections.Counter = collections.Counter()

    def put(self, key: str, payload: bytes) -> None:
        if key not in self.publishers:
            self.publishers[key] = self.session.declare_publisher(
                key, encoding=MSGPACK, congestion_control=zenoh.CongestionControl.BLOCK,
                reliability=zenoh.Reliability.RELIABLE)
        self.publishers[key].put(payload)
        self.counts[key] += 1


def static_entities(path: Path) -> set[str]:
    return {c.entity_path for c in RrdReader(str(path)).stream().to_chunks() if c.is_static}


TICKS = 40


def test_every_published_message_is_recorded_and_the_file_verifies(tmp_path, router):
    keys = Keys("rectest")
    out = tmp_path / "run.rrd"
    session = client(router)
    recorder = None
    try:
        tokens = [session.liveliness().declare_token(keys.liveliness("agent", r)) for r in ("red", "blue")]  # noqa: F841 - held: a dropped token is undeclared
        recorder = start("record", "--out", str(out), "--session", "rectest", "--connect", router)
        wait_for_recorder(session, keys)
        world_token = session.liveliness().declare_token(keys.liveliness("world", "world"))
        pub = Publisher(session)
        messages = list(synthetic.messages("rectest", TICKS))[:-1]  # no end event: stopped mid-run
        for i, (key, payload) in enumerate(messages):
            pub.put(key, payload)
            if i == 50:  # garbage among the real traffic
                pub.put(keys.plan("red"), b"\xc1 not msgpack")
                pub.put(keys.status("blue"), messages[3][1])  # a world state on a status key
                pub.put(f"{keys.prefix}/bogus/red", b"x")  # outside the key layout
        plan_payload = next(p for k, p in messages if k == keys.plan("red"))
        pub.put(keys.plan("blue"), plan_payload)  # names red on blue's key
        time.sleep(1.0)  # in flight → in the recorder's queue
        world_token.undeclare()
        time.sleep(0.3)
        code, out_text, err = stop(recorder)
        recorder = None
    finally:
        session.close()
        if recorder is not None:
            stop(recorder)
    assert code == 0, err[-3000:]
    summary = json.loads(out_text.strip().splitlines()[-1])
    counts = json.loads(counts_path(out).read_text())
    assert counts == summary

    # Lossless: every key's count is what was published.
    assert counts["received"] == dict(pub.counts) == counts["logged"] and counts["unlogged"] == 0
    assert counts["malformed"] == {keys.plan("red"): 1, keys.status("blue"): 1, f"{keys.prefix}/bogus/red": 1,
                                   keys.plan("blue"): 1}
    assert counts["episode"] == "synthetic" and not counts["episode_from_query"]
    assert counts["liveliness"]["joined"] >= 4 and counts["liveliness"]["left"] >= 1  # 2 agents, world, recorder

    verify(out)
    assert RrdReader(str(out)).blueprints()  # the layout the viewer opens on
    rows = temporal_rows(out)
    n_state = pub.counts[keys.world_state()]
    for robot in ("red", "blue"):
        good_plans = pub.counts[keys.plan(robot)] - 1
        good_status = pub.counts[keys.status(robot)] - (1 if robot == "blue" else 0)
        for entity in ("links/boxes", "links/capsules", "links/cylinders", "links/spheres", "com"):
            assert rows[f"/world/robots/{robot}/{entity}"] == n_state, entity
        for entity in ("footsteps", "support_foot", "zmp_planned", "com_predicted", "com_estimate", "zmp_measured",
                       "forbidden_half_plane", "support_region"):
            assert rows[f"/world/robots/{robot}/plan/{entity}"] == good_plans, entity
        assert rows[f"/world/robots/{robot}/plan"] == 1  # one anchor of the odometry frame
        for entity in (f"speed/{robot}", f"turn_rate/{robot}", f"timing/{robot}", f"late/{robot}",
                       f"heading/{robot}/error"):
            assert rows[f"/plots/{entity}"] == good_status, entity
        assert rows[f"/plots/feet/{robot}"] == pub.counts[keys.sensors(robot)]
        assert rows[f"/plots/heading/{robot}/next_step_turn"] == good_plans
        overlays = math.ceil(n_state / 5)  # redrawn every 5th tick
        for entity in ("field_of_view", "closest_obstacle", "com_trail"):
            assert rows[f"/world/robots/{robot}/{entity}"] in (overlays, overlays - 1), entity
        assert rows[f"/world/robots/{robot}/footsteps_placed"] >= 1
    assert rows["/world/robots/blue/safety_area"] == math.ceil(n_state / 5)
    assert "/world/robots/red/safety_area" not in rows  # a pursuer has none
    assert rows["/plots/distance/red-blue"] == n_state
    assert rows["/world/sight/red-blue"] == math.ceil(n_state / 5)
    assert rows["/log/events"] == pub.counts[keys.world_events()]
    assert {"/world/floor", "/world/obstacles/0", "/world/obstacles/1", "/episode"} <= static_entities(out)

    liveliness = text_logs(out, "/log/liveliness")
    assert "agent red joined" in liveliness and "world world left" in liveliness
    assert any("QP fallback" in line for line in text_logs(out, "/log/agents"))
    assert any("evasion started" in line for line in text_logs(out, "/log/agents"))
    refused = text_logs(out, "/log/recorder")
    assert sum("refused" in line for line in refused) == 4 and "counts:" in refused[-1]


STATES_BEFORE_STOP = 40


def test_sigterm_mid_stream_leaves_a_verifying_file_and_a_late_recorder_asks_for_the_episode(tmp_path, router):
    keys = Keys("midtest")
    out = tmp_path / "mid.rrd"
    session = client(router)
    recorder = None
    done = threading.Event()
    try:
        messages = list(synthetic.messages("midtest", 600))
        info_payload = messages[0][1]
        # The episode was published before the recorder started: it must ask the queryable.
        session.declare_queryable(keys.episode(), lambda q: q.reply(keys.episode(), info_payload, encoding=MSGPACK))
        recorder = start("record", "--out", str(out), "--session", "midtest", "--connect", router)
        wait_for_recorder(session, keys)
        pub = Publisher(session)
        under_way = threading.Event()  # set once STATES_BEFORE_STOP world states went out

        def stream() -> None:  # the full rate of two robots, paced at 100 Hz
            tick_start = time.monotonic()
            for key, payload in messages[1:]:
                if done.is_set():
                    return
                pub.put(key, payload)
                if pub.counts.get(keys.world_state(), 0) >= STATES_BEFORE_STOP:
                    under_way.set()
                if key == keys.status("blue"):
                    tick_start += synthetic.PERIOD
                    time.sleep(max(0.0, tick_start - time.monotonic()))

        streamer = threading.Thread(target=stream)
        streamer.start()
        assert under_way.wait(60.0), "the stream did not get going"
        time.sleep(0.2)  # a few ticks more in flight when the signal comes
        code, out_text, err = stop(recorder)  # mid-stream
        recorder = None
        done.set()
        streamer.join()
    finally:
        done.set()
        session.close()
        if recorder is not None:
            stop(recorder)
    assert code == 0, err[-3000:]
    verify(out)
    counts = json.loads(counts_path(out).read_text())
    assert counts["episode_from_query"] and counts["episode"] == "synthetic"
    assert not counts["malformed"]
    assert counts["received"] == counts["logged"] and counts["unlogged"] == 0
    received = counts["logged"]
    state_key = keys.world_state()
    # What had reached it before the signal (the states it got are some of those sent).
    assert 0 < received[state_key] <= pub.counts[state_key]
    assert all(received[key] <= pub.counts[key] for key in received)
    rows = temporal_rows(out)
    # What the recorder counted is what it logged.
    assert rows["/world/robots/red/links/boxes"] == received[state_key]
    assert rows["/plots/distance/red-blue"] == received[state_key]
    assert rows["/world/robots/blue/plan/footsteps"] == received[keys.plan("blue")]
    assert rows["/plots/speed/red"] == received[keys.status("red")]
    assert {"/world/floor", "/world/obstacles/0"} <= static_entities(out)


WORLD_SCENARIO = """
name = "record-test"
duration_s = 0.6
seed = 3
capture_radius_m = 0.3

[[obstacles]]
kind = "cylinder"
x = 0.4
y = -0.6
radius = 0.25

[[robots]]
name = "red"
role = "pursuer"
x = -0.5
y = 0.0

[[robots]]
name = "blue"
role = "evader"
x = 0.8
y = 0.2
yaw = 3.0
"""


def test_a_real_world_episode_is_recorded_without_loss(tmp_path, router):
    """The world process itself, with this test answering its commands as two standing
    agents: every world state it published is in the file."""
    from messages import nao
    from messages.body import JointCommand, Proprioception
    from messages.robot import N_JOINTS

    stand = np.array(nao.stand_pose())
    scenario = tmp_path / "record-test.toml"
    scenario.write_text(WORLD_SCENARIO)
    keys = Keys("worldrec")
    out = tmp_path / "world.rrd"
    session = client(router)
    recorder = world = None
    ended = threading.Event()
    try:
        publishers = {r: session.declare_publisher(keys.command(r), encoding=MSGPACK) for r in ("red", "blue")}

        def answer(robot):
            def on_sensors(sample):
                tick = Proprioception.decode(sample.payload.to_bytes()).tick
                publishers[robot].put(JointCommand(robot=robot, tick=tick, joint_position=stand,
                                                   joint_velocity=np.zeros(N_JOINTS),
                                                   stiffness=np.ones(N_JOINTS)).encode())
            return on_sensors

        for robot in ("red", "blue"):
            session.declare_subscriber(keys.sensors(robot), answer(robot))
        session.declare_subscriber(keys.world_events(), lambda s: EpisodeEvent.decode(s.payload.to_bytes()).kind == "end"
                                   and ended.set())
        recorder = start("record", "--out", str(out), "--session", "worldrec", "--connect", router,
                         "--scenario", str(scenario))
        wait_for_recorder(session, keys)
        tokens = [session.liveliness().declare_token(keys.liveliness("agent", r)) for r in ("red", "blue")]
        world = start("world", "--scenario", str(scenario), "--session", "worldrec", "--connect", router,
                      "--wait-agents", "15")
        world_code, world_out, world_err = stop(world, timeout=40.0) if ended.wait(40.0) else (None, "", "")
        world = None
        assert world_code == 0, world_err[-3000:]
        time.sleep(0.5)
        code, _, err = stop(recorder)
        recorder = None
        assert len(tokens) == 2
    finally:
        session.close()
        stop(world)
        stop(recorder)
    assert code == 0, err[-3000:]
    verify(out)
    summary = json.loads(world_out.strip().splitlines()[-1])
    counts = json.loads(counts_path(out).read_text())
    states = summary["last_tick"] + 1  # ticks 0..last, every one published
    assert counts["received"][keys.world_state()] == states and not counts["malformed"]
    assert counts["received"][keys.sensors("red")] == summary["last_tick"]
    assert counts["received"][keys.episode()] == 1 and counts["received"][keys.world_events()] >= 2
    # The progress every PROGRESS_EVERY ticks and at the last, counted and not drawn.
    last = summary["last_tick"]
    assert counts["received"][keys.world_progress()] == len({*range(0, last + 1, PROGRESS_EVERY), last})
    assert counts["logged"][keys.world_progress()] == counts["received"][keys.world_progress()]
    rows = temporal_rows(out)
    for robot in ("red", "blue"):
        for shape in ("boxes", "capsules", "cylinders", "spheres"):
            assert rows[f"/world/robots/{robot}/links/{shape}"] == states
    assert rows["/plots/distance/red-blue"] == states
    assert rows["/log/events"] == counts["received"][keys.world_events()]
    events = text_logs(out, "/log/events")
    assert events[0].startswith("start") and events[-1].startswith("end")


# --- without a network --------------------------------------------------------------------


def _book(tmp_path: Path) -> tuple[SessionLog, rr.RecordingStream]:
    rec = rr.RecordingStream("recorder-test")
    rec.save(tmp_path / "unit.rrd")
    return SessionLog(rec, Keys("unit")), rec


def _fed_book(tmp_path: Path, ticks: int) -> tuple[SessionLog, rr.RecordingStream, list[tuple[str, bytes]]]:
    """A book that has taken the whole synthetic session of ``ticks`` ticks, and that session."""
    book, rec = _book(tmp_path)
    messages = list(synthetic.messages("unit", ticks))
    for key, payload in messages:
        book.sample(key, payload)
    return book, rec, messages


def _close(book: SessionLog, rec: rr.RecordingStream) -> None:
    book.flush()  # the drawings are buffered rows until then
    rec.flush()
    rec.disconnect()


@pytest.mark.parametrize("live", [False, True])
def test_rows_go_to_the_file_in_one_chunk_per_entity_and_flush_period(tmp_path, live):
    """Rerun's file sink keeps every chunk's metadata in memory until the close: a robot's
    drawings go in one chunk per flush period, 10 s of simulation for a file (1 s while a
    live viewer watches), not one per tick or per message."""
    ticks = 2 * FLUSH_TICKS + 150
    rec = rr.RecordingStream("recorder-test")
    rec.save(tmp_path / "unit.rrd")
    book = SessionLog(rec, Keys("unit"), live=live)
    flush_ticks = LIVE_FLUSH_TICKS if live else FLUSH_TICKS
    for key, payload in synthetic.messages("unit", ticks):
        book.sample(key, payload)
    _close(book, rec)
    chunks: collections.Counter = collections.Counter()
    for chunk in RrdReader(str(tmp_path / "unit.rrd")).stream().to_chunks():
        if not chunk.is_static:
            chunks[chunk.entity_path] += 1
    links = "/world/robots/red/links/boxes"
    assert chunks[links] == math.ceil(ticks / flush_ticks)
    assert temporal_rows(tmp_path / "unit.rrd")[links] == ticks  # one row per world state all the same
    drawn = [path for path in chunks if path.startswith("/world/robots/")]
    assert len(drawn) > 10 and max(chunks[path] for path in drawn) <= math.ceil(ticks / flush_ticks)


def test_a_plan_is_anchored_where_the_world_has_its_support_sole(tmp_path):
    book, rec = _book(tmp_path)
    keys = Keys("unit")
    messages = list(synthetic.messages("unit", 3))
    info = EpisodeInfo.decode(messages[0][1])
    state = WorldState.decode(next(p for k, p in messages if k == keys.world_state()))
    plan = Plan.decode(next(p for k, p in messages if k == keys.plan("red")))
    book.sample(keys.episode(), info.encode())
    book.sample(keys.world_state(), state.encode())
    book.sample(keys.plan("red"), plan.encode())
    red: RobotState = next(r for r in state.robots if r.name == "red")
    world_support = red.left_sole if plan.support_side == "left" else red.right_sole
    mapped = book.plans.anchors["red"].transform.compose(Planar.of(plan.support_foot))
    np.testing.assert_allclose([mapped.x, mapped.y, math.remainder(mapped.theta - world_support[2], 2 * math.pi)],
                               [world_support[0], world_support[1], 0.0], atol=1e-12)
    # A plan that names another robot than its key is refused.
    book.sample(keys.plan("green"), plan.encode())
    assert book.malformed == {keys.plan("green"): 1}
    _close(book, rec)


def test_malformed_payloads_are_counted_never_fatal(tmp_path):
    book, rec = _book(tmp_path)
    keys = Keys("unit")
    for key, payload in [(keys.plan("red"), b""), (keys.status("red"), None), (keys.world_state(), b"\x93\x01\x02"),
                         ("pursuit/@v2/other/plan/red", b"x"), (keys.episode(), b"\xff" * 300_000)]:
        book.sample(key, payload)
    assert sum(book.malformed.values()) == 5 and sum(book.received.values()) == 5
    _close(book, rec)


def test_what_a_key_may_carry_is_the_key_layouts_at_the_episodes_fidelity(tmp_path):
    book, rec = _book(tmp_path)
    keys = Keys("unit")
    messages = list(synthetic.messages("unit", 2))  # a mujoco episode: joint-level bodies
    sensed = next(p for k, p in messages if k == keys.sensors("red"))
    template = TemplateSensors(robot="red", tick=1, time=0.01, fidelity="unicycle", pose=np.zeros(3), v=0.0,
                               omega=0.0).encode()
    blue = TemplateSensors(robot="blue", tick=1, time=0.01, fidelity="unicycle", pose=np.zeros(3), v=0.0, omega=0.0)
    book.sample(keys.sensors("blue"), blue.encode())  # before the episode, any fidelity's type is taken
    assert book.malformed == {}
    book.sample(keys.episode(), messages[0][1])
    book.sample(keys.sensors("red"), sensed)
    book.sample(keys.sensors("red"), template)  # a unicycle's sensors in a mujoco episode
    assert book.malformed == {keys.sensors("red"): 1}
    book.sample(keys.command("red"), BodyVelocityCommand(robot="red", tick=1, v=0.1, omega=0.0).encode())
    book.sample(keys.los_query("red"), LineOfSightRequest(robot="red", tick=1).encode())  # asked, never published
    assert book.malformed == {keys.sensors("red"): 1, keys.command("red"): 1, keys.los_query("red"): 1}
    _close(book, rec)


def test_replay_without_a_display_says_what_to_run(tmp_path, monkeypatch):
    recording = tmp_path / "x.rrd"
    recording.write_bytes(b"")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)

    class Args:
        file = recording

    with pytest.raises(UsageError, match=r"no display.*rerun x\.rrd"):
        replay_run(Args())
    with pytest.raises(UsageError, match="no recording"):
        Args.file = tmp_path / "absent.rrd"
        replay_run(Args())
    assert counts_path(Path("a/run.rrd")) == Path("a/run.counts.json")


def test_record_without_a_router_fails_clearly_and_writes_no_file(tmp_path):
    out = tmp_path / "none.rrd"
    # As the `pursuit` entry point runs it (under `python -m deploy.cli` the module is
    # __main__, whose UsageError is not the commands' one).
    entry = "import sys; from deploy.cli import main; sys.exit(main())"
    result = subprocess.run([sys.executable, "-c", entry, "record", "--out", str(out), "--session", "x",
                             "--connect", f"tcp/127.0.0.1:{free_port()}", "--connect-retry", "0.5"], cwd=REPO,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "cannot open a zenoh session" in result.stderr
    assert not out.exists()


def test_without_link_poses_the_torso_is_drawn_and_early_plans_wait_for_the_world(tmp_path):
    book, rec = _book(tmp_path)
    keys = Keys("unit")
    messages = list(synthetic.messages("unit", 2))
    book.sample(keys.episode(), messages[0][1])
    plan = next(p for k, p in messages if k == keys.plan("red"))
    book.sample(keys.plan("red"), plan)  # before any world state: counted, not drawn
    state = WorldState.decode(next(p for k, p in messages if k == keys.world_state()))
    bare = WorldState(tick=state.tick, time=state.time, robots=tuple(
        RobotState(name=r.name, base_pose=r.base_pose, com=r.com, left_sole=r.left_sole, right_sole=r.right_sole,
                   link_poses=None) for r in state.robots))
    book.sample(keys.world_state(), bare.encode())
    book.sample(keys.plan("red"), [p for k, p in messages if k == keys.plan("red")][1])  # the next tick's
    _close(book, rec)
    assert book.summary()["plans_not_anchored"] == {"red": 1} and not book.malformed
    rows = temporal_rows(tmp_path / "unit.rrd")
    assert rows["/world/robots/red/base"] == 1 and "/world/robots/red/links/boxes" not in rows
    assert rows["/world/robots/red/plan/footsteps"] == 1


def test_ticks_and_times_off_the_clock_are_refused_and_the_timelines_stay_sane(tmp_path):
    """The two single messages that once broke a recorder: a command at tick 2^63 - 1
    (its timeline at ~9e16 s, every later text log an OverflowError) and sensors at tick
    2^62; and a status with an absurd time. Each is refused with its reason, nothing after
    them is, and the file verifies."""
    book, rec = _book(tmp_path)
    keys = Keys("unit")
    messages = list(synthetic.messages("unit", 30))
    half = len(messages) // 2
    for key, payload in messages[:half]:
        book.sample(key, payload)
    assert book.malformed == {}
    red_tick = book._clocks["red"].floor
    assert red_tick > 5
    later = dict(messages[half:])  # a payload of each key
    forged = {
        keys.command("red"): replace(decode(later[keys.command("red")]), tick=2**63 - 1),
        keys.sensors("red"): replace(decode(later[keys.sensors("red")]), tick=2**62),
        keys.world_events(): EpisodeEvent(kind="end", tick=2**40, time=1.0, detail="forged"),
        keys.status("red"): replace(decode(later[keys.status("red")]), time=1e300),
    }
    for key, message in forged.items():
        book.sample(key, message.encode())
    reasons = book.refused.counts()
    assert set(reasons) == {keys.command("red"), keys.sensors("red"), keys.world_events(), keys.status("red")}
    assert book.tick <= red_tick + 1 and book.sim_time < 1.0  # the timelines where the clocks are
    for key, payload in messages[half:]:  # the real stream goes on, all of it taken
        book.sample(key, payload)
    assert sum(book.malformed.values()) == 4
    assert book._clocks["red"].floor == 29
    book.logs.note("a text log after the forgeries")  # raised OverflowError before
    _close(book, rec)
    verify(tmp_path / "unit.rrd")


def test_the_world_s_progress_is_taken_once_per_tick_and_never_ahead_of_the_world_state(tmp_path):
    book, rec, messages = _fed_book(tmp_path, 30)
    keys = Keys("unit")
    progress = [decode(payload) for key, payload in messages if key == keys.world_progress()]
    assert [p.tick for p in progress] == [0, 10, 20, 29] and progress[0].distance > 0
    assert book.malformed == {} and book.received[keys.world_progress()] == 4
    book.sample(keys.world_progress(), progress[-1].encode())  # tick 29 again
    book.sample(keys.world_progress(), replace(progress[-1], tick=2**40).encode())  # far ahead of the world state
    assert book.malformed == {keys.world_progress(): 2}
    assert book.tick == 29  # the world state's clock, untouched
    _close(book, rec)
    verify(tmp_path / "unit.rrd")


def test_sigint_and_an_error_in_the_loop_both_leave_a_verifying_file(tmp_path, router):
    """Ctrl-C (SIGINT) on a recorder process mid-stream, and an exception out of its loop
    (raised here into an in-process recorder's batch handling): either way the file is
    closed with its footer, the counts are written, and the exception is raised after."""
    from deploy.recording.recorder import Recorder, RecorderOptions

    keys = Keys("inttest")
    messages = list(synthetic.messages("inttest", 100))
    session = client(router)
    process = None
    try:
        process = start("record", "--out", str(tmp_path / "int.rrd"), "--session", "inttest", "--connect", router)
        wait_for_recorder(session, keys)
        pub = Publisher(session)
        for key, payload in messages[:200]:
            pub.put(key, payload)
        process.send_signal(signal.SIGINT)
        code, _, err = stop(process)
        process = None
        assert code == 0, err[-3000:]
        verify(tmp_path / "int.rrd")
        assert json.loads(counts_path(tmp_path / "int.rrd").read_text())["messages"] > 0

        class Failing(Recorder):  # a bug in drawing, once the first samples are in
            def _handle_queued(self, book: SessionLog) -> None:
                super()._handle_queued(book)
                if book.received:
                    raise RuntimeError("a drawing bug")

        out = tmp_path / "error.rrd"
        stop_event = threading.Event()
        recorder = Failing(RecorderOptions(out=out, session="inttest", connect=(router,)), stop_event)
        failed: list[BaseException] = []

        def run() -> None:
            try:
                recorder.run()
            except BaseException as exc:  # noqa: BLE001 - what the test looks at
                failed.append(exc)

        thread = threading.Thread(target=run)
        thread.start()
        give_up = time.monotonic() + 20.0
        while recorder.token is None and time.monotonic() < give_up:
            time.sleep(0.05)
        time.sleep(0.3)
        for key, payload in messages[:50]:
            pub.put(key, payload)
        thread.join(30.0)
        assert not thread.is_alive()
        stop_event.set()
    finally:
        session.close()
        stop(process)
    assert len(failed) == 1 and str(failed[0]) == "a drawing bug"
    verify(out)
    assert json.loads(counts_path(out).read_text())["messages"] > 0


def test_a_new_world_after_the_last_one_went_away_starts_every_clock_afresh(tmp_path):
    book, rec, messages = _fed_book(tmp_path, 20)
    keys = Keys("unit")
    world = keys.liveliness("world", "world")
    book.token(world, False)
    book.sample(*messages[3])  # the old world's clocks still hold while none is there
    assert sum(book.malformed.values()) == 1
    book.token(world, True)
    for key, payload in messages[1:]:  # the new world from tick 0: nothing refused
        book.sample(key, payload)
    assert sum(book.malformed.values()) == 1 and book._clocks["red"].floor == 19
    _close(book, rec)
    verify(tmp_path / "unit.rrd")
