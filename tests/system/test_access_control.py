"""Authentication and access control with real processes on loopback: `pursuit run`'s
secure star against hostile processes (tests/system/rogue.py), and what Zenoh does with a
session whose credentials are missing or wrong.

The attacked run is the same lockstep run as a reference run without the rogues; it must
come out bit-identical, with every legitimate message delivered, while the rogues got
nothing they are not entitled to."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh

from deploy.access.credentials import make_credentials
from loopback import free_port
from messages.keys import Keys
from rogue import connected_only
from test_run import finish_pursuit_run, start_pursuit_run
from track_compare import assert_same_tracks, load_tracks
from world_sim.zenoh_session import SessionConfigError, load_config, open_session

REPO = Path(__file__).resolve().parents[2]
ROGUE = Path(__file__).with_name("rogue.py")
OPEN_CLIENT = REPO / "deploy" / "zenoh" / "local-client.json5"
TICKS = 300
# Lockstep with a deadline no agent misses on two loaded cores: the runs then depend only on
# what the processes receive, so any forged message that got through would show.
RUN = ("--scenario", "open", "--fidelity", "lip", "--duration", str(TICKS / 100), "--seed", "3", "--deadline-ms", "5000")


def start_run(out: Path, session: str) -> subprocess.Popen:
    return start_pursuit_run(out, "--session", session, *RUN)


def wait_for_file(path: Path, process: subprocess.Popen, timeout: float = 60.0) -> None:
    give_up = time.monotonic() + timeout
    while not path.exists():
        assert process.poll() is None, f"the run ended before {path} appeared"
        assert time.monotonic() < give_up, f"no {path} after {timeout} s"
        time.sleep(0.02)
    time.sleep(0.05)  # written whole: the launcher writes every file before starting the router


def config_text(path: Path) -> dict:
    """A generated config's JSON (after its comment lines)."""
    return json.loads("".join(line for line in path.read_text().splitlines(True) if not line.startswith("//")))


def write_config(path: Path, config: dict) -> Path:
    descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(descriptor, "w") as file:
        json.dump(config, file)
    return path


def spawn_rogue(out: Path, name: str, config: Path, connect: str, session: str, modes: str) -> tuple[subprocess.Popen, Path]:
    report = out / f"rogue-{name}.json"
    with open(out / f"rogue-{name}.log", "w") as log:
        process = subprocess.Popen([sys.executable, str(ROGUE), "--config", str(config), "--connect", connect,
                                    "--session", session, "--target", "red", "--own", "blue", "--fidelity", "lip",
                                    "--modes", modes, "--out", str(report)], cwd=REPO, stdout=log, stderr=log,
                                   stdin=subprocess.DEVNULL, start_new_session=True)
    return process, report


def stop_rogues(rogues: dict[str, tuple[subprocess.Popen, Path]]) -> dict[str, dict]:
    reports = {}
    for name, (process, report) in rogues.items():
        if process.poll() is None:
            process.send_signal(signal.SIGTERM)
        try:
            process.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
        reports[name] = json.loads(report.read_text())
    return reports


def legitimate_traffic_complete(out: Path, summary: dict) -> None:
    """Every tick's command on time, every sensing question answered, nothing dropped or
    malformed anywhere, the recording lossless and holding nothing but what the world and
    the agents published, the episode's events the run's own."""
    assert summary["end"] == "duration" and summary["failure"] is None, summary
    assert summary["bad_payloads"] == 0
    world = summary["world"]
    assert world["dropped"] == {}, world
    asked = {"los": 0, "obstacle": 0}
    for name, robot in summary["robots"].items():
        assert robot["late_commands"] == robot["missed_commands"] == 0, (name, robot)
        agent = robot["agent"]
        assert agent["ticks"] == TICKS and agent["dropped"] == {} and agent["queries"]["failed"] == 0, (name, agent)
        for kind in asked:
            asked[kind] += agent["queries"][kind]
    assert asked["los"] > 0 and {kind: world["queries"][kind] for kind in asked} == asked
    recording = summary["recording"]
    assert recording["lossless"] and recording["malformed"] == {}, recording
    counts = json.loads((out / "session.counts.json").read_text())
    assert counts["received"] == recording["published"], "the recorder received other samples than were published"
    assert [e["kind"] for e in summary["events"]] == ["start", "end"], summary["events"]


def test_rogues_with_no_credentials_a_wrong_password_or_blue_s_change_nothing(tmp_path):
    session = f"acl{os.getpid() % 100000}"
    reference = finish_pursuit_run(start_run(tmp_path / "reference", f"{session}ref"), tmp_path / "reference")
    legitimate_traffic_complete(tmp_path / "reference", reference)

    out = tmp_path / "attacked"
    credentials = out / "credentials"
    run = start_run(out, session)
    rogues: dict[str, tuple[subprocess.Popen, Path]] = {}
    try:
        wait_for_file(credentials / "launcher.json5", run)
        connect = config_text(credentials / "agent-blue.json5")["connect"]["endpoints"][0]
        wrong = config_text(credentials / "agent-red.json5")
        wrong["transport"]["auth"]["usrpwd"]["password"] += "x"
        rogues["anonymous"] = spawn_rogue(tmp_path, "anonymous", OPEN_CLIENT, connect, session, "client,peer,router")
        rogues["wrong-password"] = spawn_rogue(tmp_path, "wrong-password", write_config(tmp_path / "wrong.json5", wrong),
                                               connect, session, "client,peer")
        rogues["blue"] = spawn_rogue(tmp_path, "blue", credentials / "agent-blue.json5", connect, session, "client")
        attacked = finish_pursuit_run(run, out)
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
            run.wait()
        reports = stop_rogues(rogues)
    assert not credentials.exists(), "the run's credentials outlived it"

    legitimate_traffic_complete(out, attacked)
    assert_same_tracks(load_tracks(tmp_path / "reference"), load_tracks(out), ("red", "blue"), TICKS)

    # Zenoh refuses the session itself: no mode gets in without the right password.
    for name in ("anonymous", "wrong-password"):
        report = reports[name]
        assert report["opened_as"] is None and report["attempts"] >= 3, (name, report)
        assert "cannot open a zenoh session" in report["last_error"], report
    # Blue's credentials open a session that gets what blue may read, and nothing of red's.
    blue = reports["blue"]
    keys = Keys(session)
    assert blue["opened_as"] == "client", blue
    first, last = blue["own_ticks"]
    assert first < 10 and last >= TICKS - 1, blue  # it was there all along
    # Only blue's sensors reached it, on every subscription they match (its own, sensors/*, **).
    assert {key for got in blue["received"].values() for key in got} == {keys.sensors("blue")}, blue["received"]
    assert blue["received"]["own sensors"][keys.sensors("blue")] > 0.9 * TICKS, blue
    assert blue["tokens_seen"] == [keys.liveliness("world", "world")], blue
    assert blue["queries_served"] == {} and blue["replies"] == {}, blue
    forged = blue["forged"]  # and it kept trying, at the run's own ticks
    assert forged["command/red"] > TICKS and forged["world/events"] > TICKS and forged["world/progress"] > TICKS, forged
    # The run's progress reached its launcher only: every one the world published, none forged.
    assert attacked["progress_messages"] == attacked["recording"]["published"][keys.world_progress()], attacked


@pytest.fixture
def secure_router(tmp_path):
    """A `pursuit router` process with fresh credentials for robots red and blue."""
    port = free_port()
    made = make_credentials(tmp_path / "credentials", "probe", ["red", "blue"], port=port)
    router = subprocess.Popen([sys.executable, "-m", "deploy.cli", "router", "--config", str(made.router)], cwd=REPO,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        open_session(load_config(made.client("launcher")), retry_s=20.0).close()  # it is up
        yield made
    finally:
        router.terminate()
        try:
            router.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(router.pid, signal.SIGKILL)
            router.wait()


def test_a_wrong_password_or_no_credentials_cannot_even_open_a_session(secure_router, tmp_path):
    made = secure_router
    endpoint = made.connect[0]
    red = config_text(made.client("agent-red"))
    wrong = json.loads(json.dumps(red))
    wrong["transport"]["auth"]["usrpwd"]["password"] = "not-" + red["transport"]["auth"]["usrpwd"]["password"]
    stranger = json.loads(json.dumps(red))
    stranger["transport"]["auth"]["usrpwd"]["user"] = "mallory"
    attempts = {"no credentials": OPEN_CLIENT, "wrong password": write_config(tmp_path / "wrong.json5", wrong),
                "unknown user": write_config(tmp_path / "stranger.json5", stranger)}
    for what, path in attempts.items():
        for mode in ("client", "peer"):
            with pytest.raises(SessionConfigError, match="cannot open a zenoh session"):
                open_session(connected_only(load_config(path, mode=mode, connect=[endpoint])))
    # The right one opens, over the same router.
    open_session(load_config(made.client("agent-red"))).close()
