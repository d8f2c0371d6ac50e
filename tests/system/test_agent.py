"""A real agent against this test playing the world over Zenoh: it answers each tick with
the unicycle law, survives malformed payloads and replies, and leaves when the world does;
it puts each tick's command before anything else of that tick, and its sensing answers
are used from the tick after they were asked for, without ever holding up a command."""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from messages.keys import Keys
from messages.schema import (
    BodyVelocityCommand, JointCommand, LineOfSightReply, LineOfSightRequest, LipCommand, ObstacleReply,
    ObstacleRequest, Plan, Status, TemplateSensors,
)
from messages.robot import N_JOINTS
from robot_agent.process import Agent, AgentOptions
from loopback import client, router  # noqa: F401 - router is a fixture
from track_compare import assert_same_tracks, load_tracks, without_timings

REPO = Path(__file__).resolve().parents[2]
MSGPACK = zenoh.Encoding("application/msgpack")




def sensors(robot: str, tick: int) -> TemplateSensors:
    return TemplateSensors(robot=robot, tick=tick, time=tick * 0.01, fidelity="unicycle", pose=np.zeros(3),
                           v=0.0, omega=0.0)


def test_agent_answers_only_its_own_ticks_and_survives_garbage(router):
    keys = Keys("agenttest")
    session = client(router)
    agent = None
    try:
        commands: queue.Queue = queue.Queue()
        statuses: list[Status] = []
        los_calls = []

        def on_los(query: zenoh.Query) -> None:
            los_calls.append(1)
            if len(los_calls) == 1:
                query.reply(keys.los_query("red"), b"\xc1 garbage", encoding=MSGPACK)  # a broken world
                return
            if len(los_calls) == 2:
                query.reply_err("the world cannot answer")
                return
            query.reply(keys.los_query("red"), LineOfSightReply(robot="red", target="blue", tick=0, time=0.0,
                                                                visible=True, bearing=0.3).encode(), encoding=MSGPACK)

        def on_obstacle(query: zenoh.Query) -> None:
            query.reply(keys.obstacle_query("red"), ObstacleReply(robot="blue", tick=0, time=0.0, found=False,
                                                                  field_of_view=6.0, max_range=2.0).encode(),
                        encoding=MSGPACK)  # names another robot: refused

        held = [
            session.declare_queryable(keys.los_query("red"), on_los),
            session.declare_queryable(keys.obstacle_query("red"), on_obstacle),
            session.declare_subscriber(keys.command("red"), lambda s: commands.put(s.payload.to_bytes())),
            session.declare_subscriber(keys.status("red"), lambda s: statuses.append(Status.decode(s.payload.to_bytes()))),
        ]
        agent_up = threading.Event()
        held.append(session.liveliness().declare_subscriber(
            keys.liveliness("agent", "red"), lambda s: agent_up.set() if s.kind == zenoh.SampleKind.PUT else None,
            history=True))
        world_token = session.liveliness().declare_token(keys.liveliness("world", "world"))
        agent = subprocess.Popen(
            [sys.executable, "-m", "deploy.cli", "agent", "--name", "red", "--role", "pursuer", "--session",
             "agenttest", "--connect", router, "--fidelity", "unicycle", "--sensor-rate", "0",
             "--status-every", "1"],
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
        assert agent_up.wait(20.0), "the agent never declared its token"

        sensor_key = keys.sensors("red")
        # Garbage first: not msgpack, a valid message of the wrong type, one for another robot.
        session.put(sensor_key, b"\xc1")
        session.put(sensor_key, JointCommand(robot="red", tick=0, joint_position=np.zeros(N_JOINTS),
                                             joint_velocity=np.zeros(N_JOINTS), stiffness=np.ones(N_JOINTS)).encode())
        session.put(sensor_key, sensors("blue", 0).encode())
        session.put(keys.sensors("blue"), sensors("blue", 0).encode())  # not its key: never heard
        answers = []
        for tick in range(5):
            session.put(sensor_key, sensors("red", tick).encode())
            answers.append(BodyVelocityCommand.decode(commands.get(timeout=10.0)))
        world_token.undeclare()  # the world leaves: so does the agent
        out, err = agent.communicate(timeout=15.0)
    finally:
        session.close()
        if agent is not None and agent.poll() is None:
            os.killpg(agent.pid, signal.SIGKILL)
            agent.communicate()

    assert agent.returncode == 0, err[-3000:]
    with pytest.raises(ProcessLookupError):
        os.killpg(agent.pid, 0)
    assert [a.tick for a in answers] == list(range(5)) and all(a.robot == "red" for a in answers)
    # Answers are used one tick after they were asked for (tick 0, the first, waits for its
    # own). Tick 0's line of sight was garbage and tick 1's an error: no usable line of
    # sight before tick 3, straight ahead at v̄. From tick 3 the bearing 0.3 rad of tick 2
    # steers it: ω = k·0.3 with the default k = 0.2.
    assert [a.omega for a in answers[:3]] == [0.0] * 3 and all(a.v == pytest.approx(0.1) for a in answers)
    assert [a.omega for a in answers[3:]] == pytest.approx([0.06] * 2)
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["ticks"] == 5 and summary["dropped"]["sensors"] == 3
    assert summary["dropped"]["reply"] >= 2 + 4  # the bad LOS replies, and the obstacle replies used
    assert summary["subscriptions"] == [keys.sensors("red"), f"{keys.prefix}/alive/world/*"]
    assert statuses and statuses[-1].role == "pursuer" and statuses[-1].commanded_turn_rate == pytest.approx(0.06)
    assert "dropped sensors" in err and "not msgpack" in err


# --- the agent in this process, this test playing the world ----------------------------------


class InProcessAgent:
    """An `Agent` on its own client session (timestamped: every sample it puts carries the
    time it was put, so the order of its puts can be read off any subscriber, whatever
    order the router delivers keys of different priorities in)."""

    def __init__(self, endpoint: str, options: AgentOptions) -> None:
        config = zenoh.Config.from_file(str(REPO / "deploy" / "zenoh" / "local-client.json5"))
        config.insert_json5("connect/endpoints", json.dumps([endpoint]))
        config.insert_json5("timestamping/enabled", "true")
        self.session = zenoh.open(config)
        self.stop = threading.Event()
        self.agent = Agent(options, self.session, self.stop)
        self.summary: dict = {}
        self.agent.declare()
        self.thread = threading.Thread(target=lambda: self.summary.update(self.agent.run()), daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.stop.set()
        self.thread.join(10.0)
        self.session.close()


class Timeline:
    """Every sample on the given keys, with its put timestamp and its arrival time."""

    def __init__(self, session: zenoh.Session, keys: dict[str, tuple[str, type]]) -> None:
        self.lock = threading.Lock()
        self.samples: list[tuple[str, int, object, float, object]] = []  # kind, tick, put stamp, arrival, message
        self.arrived = threading.Condition(self.lock)
        self.held = [session.declare_subscriber(key, self._handler(kind, decoder)) for kind, (key, decoder) in keys.items()]

    def _handler(self, kind: str, decoder: type):
        def on_sample(sample: zenoh.Sample) -> None:
            message = decoder.decode(sample.payload.to_bytes())
            with self.lock:
                self.samples.append((kind, message.tick, sample.timestamp, time.monotonic(), message))
                self.arrived.notify_all()
        return on_sample

    def wait_for(self, kind: str, tick: int, timeout: float = 10.0) -> tuple[float, object]:
        """When the ``kind`` sample of ``tick`` arrived, and its message (waiting for it)."""
        with self.lock:
            assert self.arrived.wait_for(lambda: self._find(kind, tick) is not None, timeout), (kind, tick)
            found = self._find(kind, tick)
            return found[3], found[4]

    def _find(self, kind: str, tick: int):
        return next((s for s in self.samples if s[0] == kind and s[1] == tick), None)


def answer_queries(session: zenoh.Session, keys: Keys, robot: str, bearing_of_tick, hold=None,
                   range_of_tick=None) -> list:
    """Queryables for ``robot``'s line of sight (visible at ``bearing_of_tick(tick)``, and
    for an evader at ``range_of_tick(tick)``) and closest obstacle (none).
    ``hold(tick, query)`` may take a line-of-sight query to answer itself (True) instead."""

    def on_los(query: zenoh.Query) -> None:
        request = LineOfSightRequest.decode(query.payload.to_bytes())
        if hold is not None and hold(request.tick, query):
            return
        query.reply(keys.los_query(robot), LineOfSightReply(
            robot=robot, target="red" if robot == "blue" else "blue", tick=request.tick, time=request.tick * 0.01,
            visible=True, bearing=bearing_of_tick(request.tick),
            range=None if range_of_tick is None else range_of_tick(request.tick)).encode(), encoding=MSGPACK)

    def on_obstacle(query: zenoh.Query) -> None:
        request = ObstacleRequest.decode(query.payload.to_bytes())
        query.reply(keys.obstacle_query(robot), ObstacleReply(
            robot=robot, tick=request.tick, time=request.tick * 0.01, found=False, field_of_view=6.0,
            max_range=2.0).encode(), encoding=MSGPACK)

    return [session.declare_queryable(keys.los_query(robot), on_los),
            session.declare_queryable(keys.obstacle_query(robot), on_obstacle)]


def lip_sensors(robot: str, tick: int) -> TemplateSensors:
    """A LIP body standing still, feet 10 cm apart."""
    return TemplateSensors(robot=robot, tick=tick, time=tick * 0.01, fidelity="lip", pose=np.zeros(3), v=0.0,
                           omega=0.0, com=np.zeros(2), com_velocity=np.zeros(2), zmp=np.zeros(2),
                           left_foot=np.array([0.0, 0.05, 0.0]), right_foot=np.array([0.0, -0.05, 0.0]))


def test_the_command_of_a_tick_is_put_before_its_plan_and_status(router):
    keys = Keys("ordertest")
    session = client(router)
    agent = None
    try:
        held = answer_queries(session, keys, "red", lambda tick: 0.2)
        timeline = Timeline(session, {"command": (keys.command("red"), LipCommand), "plan": (keys.plan("red"), Plan),
                                      "status": (keys.status("red"), Status)})
        agent = InProcessAgent(router, AgentOptions(name="red", role="pursuer", session="ordertest", fidelity="lip",
                                                    sensor_rate_hz=None, plan_every=1, status_every=1,
                                                    exit_when_world_leaves=False))
        time.sleep(0.5)  # the agent's subscriber reaches the router
        ticks = range(8)
        for tick in ticks:
            session.put(keys.sensors("red"), lip_sensors("red", tick).encode())
            timeline.wait_for("command", tick)
        for tick in ticks:
            timeline.wait_for("plan", tick)
            timeline.wait_for("status", tick)
    finally:
        if agent is not None:
            agent.close()
        session.close()
    assert len(held) == 2
    with timeline.lock:
        samples = [(kind, tick, stamp) for kind, tick, stamp, _, _ in timeline.samples]
    stamps = {(kind, tick): stamp for kind, tick, stamp in samples}
    assert len(stamps) == len(samples) == 3 * len(ticks)  # one of each per tick
    for tick in ticks:
        command = stamps[("command", tick)]
        assert command is not None and str(command.get_id()) == str(agent.session.info.zid()), "not the agent's own stamp"
        # The agent session's own clock (an HLC, strictly increasing): the order of its puts.
        assert command.get_time_as_ntp64() < stamps[("plan", tick)].get_time_as_ntp64(), tick
        assert command.get_time_as_ntp64() < stamps[("status", tick)].get_time_as_ntp64(), tick
    assert agent.summary["ticks"] == len(ticks) and agent.summary["dropped"] == {}


def test_a_status_goes_every_status_period_and_at_once_when_the_evader_starts_running(router):
    keys = Keys("statustest")
    session = client(router)
    agent = None
    try:
        # The pursuer is far until the line of sight of tick 13, then inside the safety radius.
        held = answer_queries(session, keys, "blue", lambda tick: 0.0, range_of_tick=lambda tick: 3.0 if tick < 13 else 0.5)
        timeline = Timeline(session, {"command": (keys.command("blue"), BodyVelocityCommand),
                                      "status": (keys.status("blue"), Status)})
        agent = InProcessAgent(router, AgentOptions(name="blue", role="evader", session="statustest", fidelity="unicycle",
                                                    sensor_rate_hz=None, status_every=10, exit_when_world_leaves=False))
        time.sleep(0.5)  # the agent's subscriber reaches the router
        for tick in range(25):
            session.put(keys.sensors("blue"), sensors("blue", tick).encode())
            timeline.wait_for("command", tick)
        timeline.wait_for("status", 20)
        time.sleep(0.2)  # nothing else is on its way
    finally:
        if agent is not None:
            agent.close()
        session.close()
    assert len(held) == 2
    with timeline.lock:
        statuses = [(tick, message.evading) for kind, tick, _, _, message in timeline.samples if kind == "status"]
    # Every 10th tick, and tick 14, where the answer to tick 13 made it run (answers are used a tick later).
    assert statuses == [(0, False), (10, False), (14, True), (20, True)]
    assert agent.summary["ticks"] == 25 and agent.summary["evading"]


def test_sensing_answers_are_used_from_the_next_tick_and_never_hold_up_a_command(router):
    """50 Hz sensing at 100 Hz: questions at ticks 0 (the first: it waits for its answers),
    2, 4, 6. The line of sight of tick 2 is answered late, the one of tick 4 never."""
    keys = Keys("pipetest")
    session = client(router)
    agent = None
    late_reply_s = 0.4
    replied_at: dict[int, float] = {}
    unanswered = []

    def hold(tick: int, query: zenoh.Query) -> bool:
        if tick == 2:
            def reply_late() -> None:
                replied_at[2] = time.monotonic()
                query.reply(keys.los_query("red"), LineOfSightReply(
                    robot="red", target="blue", tick=2, time=0.02, visible=True, bearing=0.2).encode(),
                    encoding=MSGPACK)
            threading.Timer(late_reply_s, reply_late).start()
            return True
        if tick == 4:
            unanswered.append(query)  # held, never answered: the agent's query times out
            return True
        return False

    try:
        held = answer_queries(session, keys, "red", lambda tick: 0.1 * tick, hold)
        timeline = Timeline(session, {"command": (keys.command("red"), BodyVelocityCommand)})
        agent = InProcessAgent(router, AgentOptions(name="red", role="pursuer", session="pipetest",
                                                    fidelity="unicycle", query_timeout_s=1.0,
                                                    exit_when_world_leaves=False))
        assert agent.agent.options.sensor_every == 2
        time.sleep(0.5)
        received = {}
        for tick in range(8):
            session.put(keys.sensors("red"), sensors("red", tick).encode())
            received[tick] = timeline.wait_for("command", tick)
    finally:
        if agent is not None:
            agent.close()
        session.close()
    assert len(held) == 2 and len(unanswered) == 1
    # Tick 2's command left before its late answer was given; tick 3 waited for it.
    assert received[2][0] < replied_at[2] <= received[3][0]
    # ω = k·bearing (k = 0.2) of the tick before: tick 0's own at ticks 0-2 (0), tick 2's
    # (0.2 rad) at 3-4; tick 4's never came, so the law held tick 2's at 5-6; tick 6's
    # (0.6 rad) at 7.
    omegas = [received[tick][1].omega for tick in range(8)]
    assert omegas == pytest.approx([0.0, 0.0, 0.0, 0.04, 0.04, 0.04, 0.04, 0.12])
    assert agent.summary["queries"] == {"los": 4, "obstacle": 4, "failed": 1}
    assert agent.summary["dropped"] == {"reply": 1}  # the time-out, said by Zenoh
    assert agent.summary["sensing_tick"] == 6


def test_two_identical_lockstep_runs_give_identical_trajectories(tmp_path):
    """With the sensing answers of tick k used at tick k+1 whatever their timing, and the
    world answering from tick k's snapshot however far it has stepped meanwhile, lockstep
    is exactly repeatable (tracks, and summaries but for their timings): the lip gait core steers by both the line of sight and the
    closest obstacle (the cylinder scenario), so a single answer taken from another tick
    would show."""
    tracks, summaries = [], []
    for run in ("a", "b"):
        out = tmp_path / run
        process = subprocess.run(
            [sys.executable, "-m", "deploy.cli", "run", "--out", str(out), "--quiet", "--scenario", "cylinder",
             "--fidelity", "lip", "--duration", "3", "--seed", "5", "--deadline-ms", "5000"],
            cwd=REPO, capture_output=True, text=True, timeout=180)
        assert process.returncode == 0, process.stderr[-3000:]
        summary = json.loads((out / "summary.json").read_text())
        for name, robot in summary["robots"].items():
            # Every command on time: the precondition of a repeatable lockstep run.
            assert robot["late_commands"] == robot["missed_commands"] == 0, (run, name)
            assert robot["agent"]["queries"]["failed"] == 0 and robot["agent"]["dropped"] == {}, (run, name)
        tracks.append(load_tracks(out))
        summaries.append(without_timings(summary))
    a, b = tracks
    assert_same_tracks(a, b, ("red", "blue"), 301)
    assert summaries[0] == summaries[1]  # every count, distance, event and recording figure
    moved = max(np.abs(a[f"{robot}/torso_xy"][-1] - a[f"{robot}/torso_xy"][0]).sum() for robot in ("red", "blue"))
    assert moved > 0.05  # not two standing starts
