"""Well-formed messages with ticks off the clock, sent by a process holding a run's real
credentials (the world's and red's agent's: what is left to an attacker once access
control holds, tests/system/forger.py): every one is refused and counted, none becomes
anyone's floor, and the run comes out bit-identical to one without the forger, with the
recording complete and verifying."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

from loopback import verify
from messages.keys import Keys
from test_access_control import RUN, TICKS, config_text, start_run, stop_rogues, wait_for_file
from test_run import finish_pursuit_run
from track_compare import assert_same_tracks, load_tracks

REPO = Path(__file__).resolve().parents[2]
FORGER = Path(__file__).with_name("forger.py")


def test_ticks_from_the_future_and_the_past_and_answered_ones_change_nothing(tmp_path):
    session = f"tick{os.getpid() % 100000}"
    reference = finish_pursuit_run(start_run(tmp_path / "reference", f"{session}ref"), tmp_path / "reference")
    out = tmp_path / "forged"
    credentials = out / "credentials"
    run = start_run(out, session)
    report = tmp_path / "forger.json"
    forger = None
    try:
        wait_for_file(credentials / "launcher.json5", run)
        connect = config_text(credentials / "world.json5")["connect"]["endpoints"][0]
        with open(tmp_path / "forger.log", "w") as log:
            forger = subprocess.Popen([sys.executable, str(FORGER), "--world-config", str(credentials / "world.json5"),
                                       "--agent-config", str(credentials / "agent-red.json5"), "--connect", connect,
                                       "--session", session, "--target", "red", "--fidelity", "lip",
                                       "--out", str(report)], cwd=REPO, stdout=log, stderr=log,
                                      stdin=subprocess.DEVNULL, start_new_session=True)
        forged = finish_pursuit_run(run, out)
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
            run.wait()
        reports = stop_rogues({"forger": (forger, report)} if forger is not None else {})
    sent = reports["forger"]["sent"]
    assert sent["sensors 2^62"] == sent["command 2^63-1"] == sent["event 2^40"] == 1, sent
    assert sent["command answered"] > 10 and sent["sensors future"] > 10, sent

    # The robots walked as if no forger had been there: every forgery was refused.
    assert_same_tracks(load_tracks(tmp_path / "reference"), load_tracks(out), ("red", "blue"), TICKS)
    assert forged["end"] == "duration" and forged["failure"] is None, forged
    assert [e["kind"] for e in forged["events"]] == ["start", "end"], forged["events"]
    assert forged["refused"] == {"event from the future": 1}, forged["refused"]
    red = forged["robots"]["red"]
    assert not red["fell"] and red["missed_commands"] == red["late_commands"] == 0, red
    assert red["agent"]["ticks"] == TICKS, red["agent"]
    forged_sensors = sent["sensors 2^62"] + sent["sensors past"] + sent["sensors future"]
    assert red["agent"]["dropped"] == {"sensors": forged_sensors}, red["agent"]
    forged_commands = sent["command 2^63-1"] + sent["command answered"] + sent["command early"]
    # (The last few forged commands may come after the world has ended.)
    dropped = forged["world"]["dropped"]
    assert set(dropped) == {"command"} and forged_commands - 4 <= dropped["command"] <= forged_commands, dropped
    assert forged["robots"]["blue"]["agent"]["dropped"] == {}

    # The recorder refused the same, recorded everything real, and its file verifies.
    keys = Keys(session)
    recording = forged["recording"]
    assert recording["lossless"], recording
    malformed = recording["malformed"]
    assert set(malformed) == {keys.sensors("red"), keys.command("red"), keys.world_events()}, malformed
    assert malformed[keys.sensors("red")] == forged_sensors and malformed[keys.world_events()] == 1, malformed
    assert forged_commands - 4 <= malformed[keys.command("red")] <= forged_commands, malformed
    verify(out / "session.rrd")
