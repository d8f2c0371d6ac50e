"""Faults injected for real: a process of `pursuit run` SIGKILLed mid-run (its pid from
the launcher's own DIR/pids.json) is named in the summary with its exit status; a dead
world ends the run with `end` still set and no claim of a lossless recording; a dead
recorder is replaced by one writing the next file, a dead agent is started again and
rejoins, and the run goes on. And a session's own processes: agents that stay through a
world's death start over with the next world."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from deploy.paths import CLIENT_CONFIG, REPO, ROUTER_CONFIG
from loopback import free_port, verify
from rrd_rows import temporal_rows, text_logs
from messages.keys import Keys
from messages.world import WorldState
from test_run import start_pursuit_run
from world_sim.zenoh_session import load_config, open_session

RUN = ("--scenario", "open", "--fidelity", "unicycle", "--seed", "3")


def wait_for_start(out: Path, process: subprocess.Popen, timeout: float = 60.0) -> dict[str, int]:
    """The children's pids once the world has started its episode."""
    give_up = time.monotonic() + timeout
    world_log = out / "logs" / "world.log"
    while not (world_log.exists() and "start at tick 0" in world_log.read_text()):
        assert process.poll() is None, "the run ended before its episode started"
        assert time.monotonic() < give_up, f"no episode after {timeout} s"
        time.sleep(0.05)
    return json.loads((out / "pids.json").read_text())


def finish(process: subprocess.Popen, out: Path, timeout: float = 120.0) -> tuple[int, dict]:
    """The run's exit code and summary, with no process of it left."""
    try:
        process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.communicate()
        pytest.fail(f"pursuit run did not finish in {timeout} s")
    summary = json.loads((out / "summary.json").read_text())
    for name, pid in summary["pids"].items():
        with pytest.raises(ProcessLookupError):
            os.killpg(pid, 0)
    return process.returncode, summary


def kill_mid_run(out: Path, name: str, duration_s: str) -> tuple[int, dict, int]:
    """A `pursuit run` of `RUN` for ``duration_s`` whose child ``name`` is SIGKILLed 1 s into
    its episode: the run's exit code and summary, and the pid killed."""
    run = start_pursuit_run(out, *RUN, "--duration", duration_s)
    killed = wait_for_start(out, run)[name]
    time.sleep(1.0)
    os.kill(killed, signal.SIGKILL)
    return (*finish(run, out), killed)


def test_a_world_killed_mid_run_is_named_and_nothing_is_claimed(tmp_path):
    code, summary, _ = kill_mid_run(tmp_path, "world", "60")
    assert code == 1
    assert summary["failure"] == "world killed by SIGKILL before the end of the episode", summary["failure"]
    assert summary["end"] == "failure" and summary["exit_codes"]["world"] == -signal.SIGKILL
    recording = summary["recording"]
    assert recording["lossless"] is False and recording["missing"] == ["world"], recording
    assert all(code == 0 for name, code in summary["exit_codes"].items() if name != "world"), summary["exit_codes"]
    verify(tmp_path / "session.rrd")  # the recorder, told to stop, closed its file


def test_a_recorder_killed_mid_run_is_replaced_and_the_run_goes_on(tmp_path):
    code, summary, killed = kill_mid_run(tmp_path, "recorder", "40")  # time for a second recorder to start
    assert code == 1  # a fault was reported
    assert summary["end"] == "duration", summary
    assert summary["failure"] == "recorder killed by SIGKILL; recording goes on in session.1.rrd", summary["failure"]
    for robot in summary["robots"].values():
        assert robot["agent"]["ticks"] >= 3990 and not robot["fell"]
    recording = summary["recording"]
    assert recording["files"] == ["session.rrd", "session.1.rrd"] and recording["lossless"] is False, recording
    assert recording["missing"] == ["session.rrd's counts"], recording
    verify(tmp_path / "session.1.rrd")
    counts = json.loads((tmp_path / "session.1.counts.json").read_text())
    keys = Keys(summary["session"])
    # The second recorder took the rest of the run, the episode included (asked of the world).
    assert counts["episode"] == "open" and counts["malformed"] == {}, counts
    assert 0 < counts["logged"][keys.world_state()] < 4001
    assert counts["logged"][keys.world_state()] == recording["recorded"][keys.world_state()]
    assert json.loads((tmp_path / "pids.json").read_text())["recorder"] != killed


def test_an_agent_killed_mid_run_is_started_again_and_rejoins_within_two_seconds(tmp_path):
    code, summary, _ = kill_mid_run(tmp_path, "agent-red", "30")
    assert code == 1  # a fault was reported
    assert summary["failure"] == "agent-red killed by SIGKILL; started again as agent-red.1", summary["failure"]
    assert summary["end"] == "duration" and summary["exit_codes"]["agent-red"] == -signal.SIGKILL
    assert summary["exit_codes"]["agent-red.1"] == 0
    lost = [e for e in summary["events"] if e["kind"] == "robot_lost"]
    assert [e["robot"] for e in lost] == ["red"], summary["events"]
    red = summary["robots"]["red"]
    # Every tick red's agent did not answer is a missed command: from its death to the
    # first command of the new one. That is its rejoining time in lockstep progress.
    missed_s = red["missed_commands"] * 0.01
    assert 0 < missed_s <= 2.0, red
    assert red["agent"]["ticks"] + red["missed_commands"] + lost[0]["time"] / 0.01 >= 2990, red
    assert not red["fell"] and not summary["robots"]["blue"]["fell"]
    print(f"\nagent-red rejoined after {red['missed_commands']} ticks ({missed_s:.2f} s of lockstep progress)")


def _spawn(out: Path, name: str, *args: str) -> subprocess.Popen:
    with open(out / f"{name}.out", "w") as stdout, open(out / f"{name}.log", "w") as stderr:
        return subprocess.Popen([sys.executable, "-m", "deploy.cli", *args], cwd=REPO, stdout=stdout, stderr=stderr,
                                stdin=subprocess.DEVNULL, start_new_session=True)


def _wait_for(condition, what: str, timeout: float = 60.0) -> None:
    give_up = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < give_up, f"no {what} after {timeout} s"
        time.sleep(0.05)


def test_agents_that_stay_start_over_when_a_killed_world_is_replaced(tmp_path):
    """The world SIGKILLed mid-episode: the agents (``--stay``) send nothing while no world
    is there, and when a new world starts (from its scenario: the world keeps no state to
    resume from) they start over with it and answer its every tick on time. A recorder
    that stays through it all says so: the world left, a world joined, a second episode
    started at tick 0, and every message of both worlds is in the one file."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    session = f"again{os.getpid() % 100000}"
    client = ["--config", str(CLIENT_CONFIG), "--connect", endpoint, "--session", session]
    world_args = ["world", *client, "--scenario", "open", "--fidelity", "unicycle", "--lockstep",
                  "--deadline-ms", "5000", "--wait-agents", "60", "--wait-recorder"]
    processes: dict[str, subprocess.Popen] = {}
    states: list[int] = []
    observer = None
    try:
        processes["router"] = _spawn(tmp_path, "router", "router", "--config", str(ROUTER_CONFIG), "--listen", endpoint)
        observer = open_session(load_config(CLIENT_CONFIG, connect=[endpoint]), retry_s=20.0)
        keys = Keys(session)
        observer.declare_subscriber(keys.world_state(), lambda s: states.append(WorldState.decode(s.payload.to_bytes()).tick))
        for robot, role in (("red", "pursuer"), ("blue", "evader")):
            processes[robot] = _spawn(tmp_path, f"agent-{robot}", "agent", *client, "--name", robot, "--role", role,
                                      "--fidelity", "unicycle", "--stay")
        processes["recorder"] = _spawn(tmp_path, "recorder", "record", *client, "--out", str(tmp_path / "session.rrd"),
                                       "--scenario", "open")
        _wait_for(lambda: "recording session" in (tmp_path / "recorder.log").read_text(), "the recorder")
        processes["world"] = _spawn(tmp_path, "world", *world_args, "--duration", "60")
        _wait_for(lambda: len(states) > 300, "300 ticks of the first world")
        processes["world"].kill()
        processes["world"].wait()
        for robot in ("red", "blue"):
            _wait_for(lambda: "the world went away" in (tmp_path / f"agent-{robot}.log").read_text(),
                      f"{robot}'s agent noticing the world's death")
            assert processes[robot].poll() is None, f"{robot}'s agent did not stay"
        ticks_before = len(states)
        second = _spawn(tmp_path, "world-2", *world_args, "--duration", "5")
        assert second.wait(120) == 0, (tmp_path / "world-2.log").read_text()[-3000:]
        for name in ("red", "blue", "recorder"):
            processes[name].send_signal(signal.SIGTERM)
            assert processes[name].wait(30) == 0, (tmp_path / f"{name if name == 'recorder' else 'agent-' + name}.log"
                                                   ).read_text()[-3000:]
    finally:
        if observer is not None:
            observer.close()
        for process in processes.values():
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
    world = json.loads((tmp_path / "world-2.out").read_text().strip().splitlines()[-1])
    assert world["end"] == "duration", world
    for robot in ("red", "blue"):
        commands = world["commands"][robot]
        assert commands["on_time"] == 500 and commands["missed"] == commands["late"] == 0, (robot, commands)
        agent = json.loads((tmp_path / f"agent-{robot}.out").read_text().strip().splitlines()[-1])
        assert agent["episodes"] == 2 and agent["dropped"] == {}, agent
        assert agent["ticks"] >= ticks_before - 5 + 500, agent
    assert states[ticks_before:ticks_before + 3] == [0, 1, 2]  # the second world started from its scenario

    # What the recording says: the world leaving and a world joining, in that order (and
    # the second leaving at its end), each episode's start; nothing of the second world refused as older than the
    # first one's ticks, and the file verifies.
    recording = tmp_path / "session.rrd"
    verify(recording)
    presence = [line for line in text_logs(recording, "/log/liveliness") if line.startswith("world ")]
    assert presence == ["world world joined", "world world left", "world world joined", "world world left"], presence
    starts = [line for line in text_logs(recording, "/log/events") if line.startswith("start ")]
    assert len(starts) == 2 and all(line.startswith("start at tick 0: open") for line in starts), starts
    counts = json.loads((tmp_path / "recorder.out").read_text().strip().splitlines()[-1])
    assert counts["malformed"] == {}, counts
    assert temporal_rows(recording)["/plots/distance/red-blue"] == len(states)


def test_a_router_killed_mid_run_is_named_and_the_run_ends(tmp_path):
    code, summary, _ = kill_mid_run(tmp_path, "router", "60")
    assert code == 1
    assert summary["failure"].startswith("router killed by SIGKILL"), summary["failure"]
    assert summary["end"] is not None and summary["exit_codes"]["router"] == -signal.SIGKILL
    assert summary["recording"]["lossless"] is False
