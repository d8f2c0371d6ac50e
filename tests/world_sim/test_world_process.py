"""The world process for real: a router on a free loopback port (in this process), the world
as a subprocess, and this test acting as the two robots' agents over Zenoh."""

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

from messages import nao
from messages.body import JointCommand, Proprioception
from messages.keys import Keys
from messages.robot import N_JOINTS
from messages.schema import (
    EpisodeEvent, EpisodeInfo, LineOfSightReply, LineOfSightRequest, ObstacleReply, ObstacleRequest, WorldState,
)
from deploy.errors import UsageError
from deploy.commands.world import find_scenario
from world_sim.oracle import Pose, SensingOracle
from world_sim.process import episode_info, judge
from world_sim.scenario import load_scenario
from world_sim.zenoh_session import SessionConfigError, load_config, open_session
from loopback import client, free_port, router  # noqa: F401 - router is a fixture

REPO = Path(__file__).resolve().parents[2]
STAND = np.array(nao.stand_pose())

SCENARIO = """
name = "process-test"
duration_s = {duration}
seed = 2
capture_radius_m = 0.3

[[obstacles]]
kind = "cylinder"
x = 0.5
y = -0.6
radius = 0.3

[[obstacles]]
kind = "box"
x = 0.2
y = 0.9
yaw = 0.3
half_x = 0.4
half_y = 0.1

[[robots]]
name = "red"
role = "pursuer"
x = -0.4
y = 0.1
yaw = 0.5

[[robots]]
name = "blue"
role = "evader"
x = 0.8
y = 0.3
yaw = 2.5

[sensing]
field_of_view_rad = {{ pursuer = 6.283185307179586, evader = 2.0 }}
max_range_m = 1.5
line_of_sight_rate_hz = 50.0
"""




def start_world(scenario: Path, session: str, endpoint: str, *extra: str) -> subprocess.Popen:
    # Its own process group, so that afterwards we can check nothing of it is left.
    return subprocess.Popen(
        [sys.executable, "-m", "deploy.cli", "world", "--scenario", str(scenario), "--session", session,
         "--connect", endpoint, "--wait-agents", "15", *extra],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)


def finish(world: subprocess.Popen, timeout: float) -> tuple[int, str, str]:
    try:
        out, err = world.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(world.pid, signal.SIGKILL)
        out, err = world.communicate()
        pytest.fail(f"the world did not exit in {timeout} s; stderr:\n{err[-3000:]}")
    with pytest.raises(ProcessLookupError):  # no orphan left in its process group
        os.killpg(world.pid, 0)
    return world.returncode, out, err


def kill_if_running(world: subprocess.Popen | None) -> None:
    if world is not None and world.poll() is None:
        os.killpg(world.pid, signal.SIGKILL)
        world.communicate()


def pose_of(state: WorldState, robot: str) -> Pose:
    base = next(r for r in state.robots if r.name == robot).base_pose
    w, x, y, z = base[3:]
    return Pose(float(base[0]), float(base[1]), math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def angle_close(a: float, b: float) -> bool:
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi) < 1e-6


class Recorder:
    """What the world sends, as the recorder and the agents would see it."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self.lock = threading.Lock()
        self.states: dict[int, WorldState] = {}
        self.events: list[EpisodeEvent] = []
        self.infos: list[EpisodeInfo] = []
        self.ended = threading.Event()
        self.first_state = threading.Event()
        session.declare_subscriber(keys.world_state(), self._on_state)
        session.declare_subscriber(keys.world_events(), self._on_event)
        session.declare_subscriber(keys.episode(), lambda s: self.infos.append(EpisodeInfo.decode(s.payload.to_bytes())))

    def _on_state(self, sample) -> None:
        state = WorldState.decode(sample.payload.to_bytes())
        with self.lock:
            self.states[state.tick] = state
        self.first_state.set()

    def _on_event(self, sample) -> None:
        event = EpisodeEvent.decode(sample.payload.to_bytes())
        with self.lock:
            self.events.append(event)
        if event.kind == "end":
            self.ended.set()

    def kinds(self) -> list[str]:
        with self.lock:
            return [e.kind for e in self.events]


class StandingAgent:
    """Answers every proprioception with the stand pose. The ticks in `late_ticks` are
    answered only once the next tick's proprioception has come, so after the world closed
    them: late by cause, not by a delay that a slow machine might make on time. From
    `silent_from` on it answers nothing."""

    def __init__(self, session, keys: Keys, robot: str, late_ticks=range(0), silent_from=None):
        self.robot, self.late_ticks, self.silent_from = robot, late_ticks, silent_from
        self.ticks: list[int] = []
        self._held: list[bytes] = []
        self.publisher = session.declare_publisher(keys.command(robot), encoding=zenoh.Encoding("application/msgpack"),
                                                   express=True)
        session.declare_subscriber(keys.sensors(robot), self._on_sensors)

    def _on_sensors(self, sample) -> None:
        sensed = Proprioception.decode(sample.payload.to_bytes())
        self.ticks.append(sensed.tick)
        for payload in self._held:  # the world has moved on: the held answers are late now
            self.publisher.put(payload)
        self._held = []
        if self.silent_from is not None and sensed.tick >= self.silent_from:
            return
        payload = JointCommand(robot=self.robot, tick=sensed.tick, joint_position=STAND,
                               joint_velocity=np.zeros(N_JOINTS), stiffness=np.ones(N_JOINTS)).encode()
        if sensed.tick in self.late_ticks:
            self._held.append(payload)
        else:
            self.publisher.put(payload)


def ask(session, key: str, payload: bytes | None):
    """(ok payloads, error texts) of one query."""
    oks, errors = [], []
    for reply in session.get(key, payload=payload, timeout=2.0):
        if reply.ok is not None:
            oks.append(reply.ok.payload.to_bytes())
        else:
            errors.append(reply.err.payload.to_string())
    return oks, errors


# Long enough that an agent answering at once is never late on a loaded machine; every tick
# blue leaves unanswered costs one deadline, so it misses few.
DEADLINE_MS = 1000
N_TICKS = 100
LATE = range(30, 33)  # blue answers these only after the world has closed them
SILENT_FROM = 96  # and then not at all


def test_lockstep_episode_with_two_agents(tmp_path, router):
    path = tmp_path / "process.toml"
    path.write_text(SCENARIO.format(duration=N_TICKS * 0.01))
    scenario = load_scenario(path)
    oracle = SensingOracle(scenario.obstacles)
    keys = Keys("proctest")
    session = client(router)
    world = None
    try:
        recorder = Recorder(session, keys)
        red = StandingAgent(session, keys, "red")
        blue = StandingAgent(session, keys, "blue", late_ticks=LATE, silent_from=SILENT_FROM)
        tokens = [session.liveliness().declare_token(keys.liveliness("agent", r)) for r in ("red", "blue")]
        world = start_world(path, "proctest", router, "--deadline-ms", str(DEADLINE_MS))
        assert recorder.first_state.wait(20.0), "no world state within 20 s"

        blue_token = tokens[1]
        los, obstacles, refused = [], [], []
        garbage_sent = False
        while not recorder.ended.is_set() and world.poll() is None:
            with recorder.lock:  # a tick the world has reached, so one it holds
                now = max(recorder.states)
            for robot in ("red", "blue"):
                oks, errors = ask(session, keys.los_query(robot), LineOfSightRequest(robot=robot, tick=now).encode())
                los += [LineOfSightReply.decode(p) for p in oks]
                refused += errors
                oks, errors = ask(session, keys.obstacle_query(robot), ObstacleRequest(robot=robot, tick=now).encode())
                obstacles += [ObstacleReply.decode(p) for p in oks]
                refused += errors
            if not garbage_sent:
                garbage_sent = True
                malformed = [
                    ask(session, keys.los_query("red"), b"\x00not msgpack"),
                    ask(session, keys.los_query("red"), ObstacleRequest(robot="red", tick=0).encode()),
                    ask(session, keys.obstacle_query("red"), ObstacleRequest(robot="blue", tick=0).encode()),
                    ask(session, keys.obstacle_query("blue"), None),
                    ask(session, keys.los_query("red"), LineOfSightRequest(robot="red", tick=10 ** 6).encode()),
                    ask(session, keys.los_query("green"), LineOfSightRequest(robot="green", tick=0).encode()),
                ]
                session.put(keys.command("red"), b"\xc1")  # a malformed command
                session.put(keys.command("green"), b"\xc1")  # a command for nobody of this episode
                tick_after_garbage = max(red.ticks, default=0)
            if blue_token is not None and blue.ticks and blue.ticks[-1] >= SILENT_FROM:
                blue_token.undeclare()  # blue's agent goes away for good
                blue_token = None
            time.sleep(0.01)
        assert recorder.ended.wait(20.0), f"no end event; events {recorder.kinds()}"
        code, out, err = finish(world, 15.0)
        assert len(tokens) == 2  # held until the session closes
    finally:
        session.close()
        kill_if_running(world)

    assert code == 0, err[-3000:]
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["end"] == "duration" and summary["last_tick"] == N_TICKS

    # Every tick reached both agents, in order, and the ground truth too.
    assert red.ticks == list(range(N_TICKS)) and blue.ticks == list(range(N_TICKS))
    assert sorted(recorder.states) == list(range(N_TICKS + 1))
    assert max(red.ticks) > tick_after_garbage  # the world went on after the garbage

    # The answering agent never missed; the other was late, then missing.
    commands = summary["commands"]
    assert commands["red"]["late"] == 0 and commands["red"]["missed"] == 0 and commands["red"]["on_time"] == N_TICKS
    blue_stats = commands["blue"]
    assert blue_stats["late"] == len(LATE) and blue_stats["stale"] == 0
    assert blue_stats["missed"] >= len(LATE) + (N_TICKS - SILENT_FROM)
    misses = [e.tick for e in recorder.events if e.kind == "deadline_miss" and e.robot == "blue"]
    assert {LATE[0], SILENT_FROM} <= set(misses)
    assert not [e for e in recorder.events if e.kind == "deadline_miss" and e.robot == "red"]
    lost = [e for e in recorder.events if e.kind == "robot_lost"]
    assert [e.robot for e in lost] == ["blue"] and lost[0].tick >= SILENT_FROM
    kinds = recorder.kinds()
    assert kinds[0] == "start" and kinds[-1] == "end"
    assert recorder.infos and recorder.infos[0].scenario == "process-test" and recorder.infos[0].clock == "lockstep"

    # Malformed requests were refused with the schema's reason, and counted.
    ((no_ok, not_msgpack), (no_ok2, wrong_type), (no_ok3, wrong_robot), (no_ok4, empty), (no_ok5, future),
     (no_ok6, nobody)) = malformed
    assert not (no_ok or no_ok2 or no_ok3 or no_ok4 or no_ok5 or no_ok6)
    assert "LineOfSightRequest" in not_msgpack[0] and "not msgpack" in not_msgpack[0]
    assert "got a 'ObstacleRequest'" in wrong_type[0]
    assert "asked on the key of 'red'" in wrong_robot[0]
    assert "no payload" in empty[0]
    assert "tick 1000000 is not reached yet: the world holds ticks" in future[0]
    assert "no robot of this episode is asked about" in nobody[0]
    # Two garbage commands, and every command the clock refused (stale, duplicate, early), each with its reason.
    refused_by_clock = sum(commands[r][k] for r in commands for k in ("stale", "duplicate", "early"))
    assert summary["dropped"]["command"] == 2 + refused_by_clock and not refused
    assert summary["queries"]["refused"] == 6 and summary["queries"]["not_held"] == 1

    # Every reply is what the oracle says in the asker's frame at the reply's tick: the
    # tick asked about (obstacles), or the camera's last measurement at or before it.
    assert len(los) >= 10 and len(obstacles) >= 10
    checked = 0
    for reply in los:
        state = recorder.states[reply.tick]
        assert reply.tick % 2 == 0  # a 50 Hz camera measures every second tick
        asker, other = ("red", "blue") if reply.robot == "red" else ("blue", "red")
        expected = oracle.line_of_sight(pose_of(state, asker), pose_of(state, other), scenario.field_of_view(asker),
                                        with_range=asker == "blue")
        assert reply.target == other and reply.visible == expected.visible
        if expected.visible:
            assert angle_close(reply.bearing, expected.bearing)
            assert (reply.range is None) == (asker == "red")
            if reply.range is not None:
                assert reply.range == pytest.approx(expected.range, abs=1e-6)
        checked += 1
    for reply in obstacles:
        state = recorder.states[reply.tick]
        expected = oracle.closest_obstacle(pose_of(state, reply.robot), scenario.field_of_view(reply.robot), 1.5)
        assert reply.found == expected.found
        if expected.found:
            assert reply.range == pytest.approx(expected.range, abs=1e-6) and angle_close(reply.bearing, expected.bearing)
        checked += 1
    # And the frames are the robots' own: red (yaw 0.5) sees blue ahead-left of its axis,
    # blue (yaw 2.5, 2 rad view) faces red.
    # (The robots stand where the scenario put them, give or take their sway.)
    red_view = next(r for r in los if r.robot == "red")
    assert red_view.visible and red_view.bearing == pytest.approx(math.atan2(0.2, 1.2) - 0.5, abs=0.02)
    blue_view = next(r for r in los if r.robot == "blue")
    assert blue_view.visible and blue_view.bearing == pytest.approx(math.atan2(-0.2, -1.2) - 2.5 + 2 * math.pi, abs=0.02)
    assert blue_view.range == pytest.approx(math.hypot(1.2, 0.2), abs=0.02)

    print(f"\nworld tick cost {summary['tick_cost_ms']}, red round trip {commands['red'].get('round_trip_ms')}")


def test_realtime_world_keeps_to_the_wall_clock_and_ends_cleanly_on_sigterm(tmp_path, router):
    """Real time never runs ahead of the wall clock: the simulated time when SIGTERM ends
    the episode is at most the wall time since the world was started (its schedule, and
    the bodies' one-tick actuation delay it runs with here, are tested tick by tick with
    an injected clock in test_clock). A loaded machine can only
    make the world fall behind, so the bound cannot flake; the episode ends early, cleanly,
    with every tick's proprioception sent in order."""
    path = tmp_path / "long.toml"
    path.write_text(SCENARIO.format(duration=30.0))
    keys = Keys("rttest")
    session = client(router)
    world = None
    try:
        recorder = Recorder(session, keys)
        agents = [StandingAgent(session, keys, r) for r in ("red", "blue")]
        tokens = [session.liveliness().declare_token(keys.liveliness("agent", r)) for r in ("red", "blue")]
        started = time.monotonic()
        world = start_world(path, "rttest", router, "--realtime", "--actuation-delay", "1")
        assert recorder.first_state.wait(20.0)
        time.sleep(1.0)
        world.send_signal(signal.SIGTERM)
        code, out, err = finish(world, 10.0)
        elapsed = time.monotonic() - started
        assert recorder.ended.wait(5.0)
        assert len(tokens) == 2  # held until the session closes
    finally:
        session.close()
        kill_if_running(world)

    assert code == 0, err[-3000:]
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["end"] == "interrupted" and summary["clock"] == "realtime" and summary["actuation_delay"] == 1
    assert 0.0 < summary["sim_time_s"] <= elapsed
    assert summary["sim_time_s"] == pytest.approx(summary["last_tick"] * 0.01, abs=0.011)
    assert summary["commands"]["red"]["on_time"] > 0  # the standing agents' commands were used
    assert agents[0].ticks == list(range(len(agents[0].ticks))) and agents[0].ticks


# --- the pieces around the loop, without a network ----------------------------------------


def test_judge_ends_on_capture_fall_and_duration(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO.format(duration=1.0))
    scenario = load_scenario(path)
    apart = {"red": Pose(0.0, 0.0, 0.0), "blue": Pose(1.0, 0.0, 0.0)}
    standing = {"red": None, "blue": None}
    assert judge(scenario, 10, apart, standing) is None
    assert judge(scenario, 100, apart, standing) == ("end", "duration", None)
    close = {"red": Pose(0.0, 0.0, 0.0), "blue": Pose(0.2, 0.15, 3.0)}  # 0.25 m < 0.3 m
    assert judge(scenario, 10, close, standing) == ("capture", "red caught blue at 0.25 m", "blue")
    fallen = {"red": None, "blue": "torso at 0.10 m"}
    assert judge(scenario, 10, apart, fallen) == ("fall", "blue fell: torso at 0.10 m", "blue")


def test_episode_info_describes_the_scenario(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO.format(duration=1.0))
    info = episode_info(load_scenario(path), "lockstep", ("torso", "Head"), "mujoco")
    assert EpisodeInfo.decode(info.encode()) == info
    assert [(r.name, r.role) for r in info.robots] == [("red", "pursuer"), ("blue", "evader")]
    cylinder, box = info.obstacles
    np.testing.assert_allclose(cylinder.half_extents, [0.3, 0.3, 0.25])
    np.testing.assert_allclose(box.pose, [0.2, 0.9, 0.3])
    np.testing.assert_allclose(box.half_extents, [0.4, 0.1, 0.25])


def test_zenoh_config_overrides_and_errors():
    config = load_config(REPO / "deploy" / "zenoh" / "local-client.json5", connect=["tcp/127.0.0.1:7999"])
    assert json.loads(config.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7999"]
    assert json.loads(config.get_json("mode")) == "client"
    router_config = load_config(REPO / "deploy" / "zenoh" / "router.json5", mode="router", listen=["tcp/127.0.0.1:7998"])
    assert json.loads(router_config.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7998"]
    for path in ("multi-host-client.json5", "multi-host-router.json5"):
        load_config(REPO / "deploy" / "zenoh" / path)
    with pytest.raises(SessionConfigError, match="No such file"):
        load_config(REPO / "absent.json5")
    with pytest.raises(SessionConfigError, match="Endpoints must be of the form"):
        load_config(None, connect=["nowhere"])
    with pytest.raises(SessionConfigError, match="not one of"):
        load_config(None, mode="hub")
    with pytest.raises(SessionConfigError, match="after 1 attempt"):  # nothing listens there
        open_session(load_config(REPO / "deploy" / "zenoh" / "local-client.json5",
                                 connect=[f"tcp/127.0.0.1:{free_port()}"]))


def test_every_session_gets_deep_transmission_queues_unless_its_file_sets_them(tmp_path):
    """Two batches per priority (Zenoh's default) lost sensors on their way to a lagging
    recorder in real time: every shipped config, and a session's credentials, get
    TX_QUEUE_BATCHES; a size the file sets itself is kept."""
    from deploy.access.credentials import make_credentials
    from world_sim.zenoh_session import TX_QUEUE_BATCHES, TX_QUEUE_KEY

    made = make_credentials(tmp_path / "creds", "s1", robots=("red", "blue"))
    paths = [*sorted((REPO / "deploy" / "zenoh").glob("*.json5")), made.router, *made.clients.values()]
    for path in paths:
        sizes = json.loads(load_config(path).get_json(TX_QUEUE_KEY))
        assert set(sizes.values()) == {TX_QUEUE_BATCHES}, path
    assert set(json.loads(load_config(None).get_json(TX_QUEUE_KEY)).values()) == {TX_QUEUE_BATCHES}
    own = tmp_path / "own.json5"
    own.write_text('{mode: "client", transport: {link: {tx: {queue: {size: {real_time: 4}}}}}}')
    sizes = json.loads(load_config(own).get_json(TX_QUEUE_KEY))
    assert sizes.pop("real_time") == 4 and set(sizes.values()) == {TX_QUEUE_BATCHES}
    config = load_config(None, mode="peer")
    config.insert_json5("scouting/multicast/enabled", "false")
    open_session(config).close()  # Zenoh takes the deepened queues


def test_scenarios_are_found_by_name_or_path(tmp_path):
    assert find_scenario("cylinder") == REPO / "deploy" / "scenarios" / "cylinder.toml"
    mine = tmp_path / "mine.toml"
    mine.write_text("")
    assert find_scenario(str(mine)) == mine
    with pytest.raises(UsageError, match=r"no scenario 'maze'.*cylinder, .*mixed, .*open"):
        find_scenario("maze")


def test_pursuit_router_forwards_between_clients_and_stops_on_sigterm():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router_process = subprocess.Popen([sys.executable, "-m", "deploy.cli", "router", "--listen", endpoint],
                                      cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                      start_new_session=True)
    sessions = []
    try:
        config = load_config(REPO / "deploy" / "zenoh" / "local-client.json5", connect=[endpoint])
        sessions = [open_session(config, retry_s=15.0) for _ in range(2)]  # waits for the router to be up
        received = threading.Event()
        sessions[1].declare_subscriber("pursuit/routertest", lambda sample: received.set())
        for _ in range(50):
            sessions[0].put("pursuit/routertest", b"x")
            if received.wait(0.1):
                break
        assert received.is_set()
    finally:
        for session in sessions:
            session.close()
    router_process.send_signal(signal.SIGTERM)
    code, _, err = finish(router_process, 10.0)
    assert code == 0 and "router: up" in err


def test_a_question_that_comes_late_is_answered_at_once_not_at_the_next_look(tmp_path, router):
    """Both agents ask about tick k only some time after their commands of tick k
    (preempted, say) and, as real agents do, wait for the answers before their commands of
    tick k+1: meanwhile nothing else reaches the world. The world, which answers questions
    on its own loop, must notice the expected questions while it waits for commands
    (`QUESTION_POLL_S`), not only at its next look (50 ms later). Here: every such question
    is answered and the episode goes on to its end with no command missed, under a
    deadline no loaded machine reaches. How fast they are answered is a speed, measured by
    `pursuit bench system` (its tick latency holds the wait for answers still on their
    way); the waits are printed."""
    path = tmp_path / "late.toml"
    path.write_text(SCENARIO.format(duration=0.6))
    keys = Keys("latetest")
    robots = ("red", "blue")
    session = client(router)
    world = None
    waits: list[float] = []
    try:
        recorder = Recorder(session, keys)
        sensors = {r: session.declare_subscriber(keys.sensors(r), zenoh.handlers.FifoChannel(256)) for r in robots}
        commands = {r: session.declare_publisher(keys.command(r), encoding=zenoh.Encoding("application/msgpack"),
                                                 express=True) for r in robots}
        tokens = [session.liveliness().declare_token(keys.liveliness("agent", r)) for r in robots]
        world = start_world(path, "latetest", router, "--deadline-ms", "5000")
        # (The world state of a tick goes out once its commands are in: the sensors come first.)
        started = False
        while not recorder.ended.is_set() and world.poll() is None:
            ticks = {}
            # Not a speed: the world's start-up, then the episode is over when nothing comes.
            give_up = time.monotonic() + (10.0 if started else 30.0)
            while len(ticks) < len(robots) and time.monotonic() < give_up and not recorder.ended.is_set():
                for robot in robots:
                    sample = None if robot in ticks else sensors[robot].try_recv()
                    if sample is not None:
                        ticks[robot] = Proprioception.decode(sample.payload.to_bytes()).tick
                time.sleep(0.0002)
            if len(ticks) < len(robots):
                break  # the episode is over
            tick = ticks["red"]
            assert ticks["blue"] == tick
            started = True
            for robot in robots:
                commands[robot].put(JointCommand(robot=robot, tick=tick, joint_position=STAND,
                                                 joint_velocity=np.zeros(N_JOINTS), stiffness=np.ones(N_JOINTS)).encode())
            if tick % 2 == 0 and tick < 50:
                time.sleep(0.005)  # the questions come well after the commands
                asked_at = time.monotonic()
                asked = [session.get(keys.los_query(r), handler=zenoh.handlers.FifoChannel(4), timeout=10.0,
                                     payload=LineOfSightRequest(robot=r, tick=tick).encode()) for r in robots]
                replies = [list(handler) for handler in asked]  # waited for, before the next commands
                waits.append(time.monotonic() - asked_at)
                assert [[reply.ok is not None for reply in r] for r in replies] == [[True], [True]], tick
        code, out, err = finish(world, 15.0)
        assert len(tokens) == 2
    finally:
        session.close()
        kill_if_running(world)
    assert code == 0, err[-3000:]
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["end"] == "duration" and len(waits) >= 20
    for robot in robots:
        assert summary["commands"][robot]["missed"] == 0 and summary["commands"][robot]["late"] == 0, summary["commands"]
    later = sorted(waits[2:])
    print(f"\nlate questions answered after {1e3 * later[len(later) // 2]:.1f} ms (median), "
          f"{1e3 * later[-1]:.1f} ms (max)")
