"""A real agent process against this test playing the world over Zenoh: it answers each
tick with the unicycle law, survives malformed payloads and replies, and leaves when the
world does."""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
import zenoh

from messages.keys import Keys
from messages.schema import (
    BodyVelocityCommand, JointCommand, LineOfSightReply, ObstacleReply, Status, TemplateSensors,
)
from messages.robot import N_JOINTS
from loopback import client, router  # noqa: F401 - router is a fixture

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
             "agenttest", "--connect", router, "--fidelity", "unicycle", "--sensor-rate", "0"],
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
    # Ticks 0 and 1 had no usable line of sight (garbage, an error): straight ahead at v̄.
    # From tick 2 the bearing 0.3 rad steers it: ω = k·0.3 with the default k = 0.2.
    assert [a.omega for a in answers[:2]] == [0.0, 0.0] and all(a.v == pytest.approx(0.1) for a in answers)
    assert [a.omega for a in answers[2:]] == pytest.approx([0.06] * 3)
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["ticks"] == 5 and summary["dropped"]["sensors"] == 3
    assert summary["dropped"]["reply"] >= 2 + 5  # the bad LOS replies, and every obstacle reply
    assert summary["subscriptions"] == [keys.sensors("red"), f"{keys.prefix}/alive/world/*"]
    assert statuses and statuses[-1].role == "pursuer" and statuses[-1].commanded_turn_rate == pytest.approx(0.06)
    assert "dropped sensors" in err and "not msgpack" in err
