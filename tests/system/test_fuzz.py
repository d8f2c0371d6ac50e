"""10,000 payloads that must all be refused, sent to every subscriber and queryable of a
lockstep run while it goes on (tests/system/fuzzer.py, on the open star: a client that
needs no credentials reaches every process): no process crashes or stalls, every refusal
is counted where it happened (the world's commands and questions, each agent's sensors,
the recorder's every key, the launcher's telemetry), the run keeps advancing with no
missed tick, and the recording is complete and verifies."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from loopback import verify
from messages.keys import Keys
from test_access_control import wait_for_file
from test_run import finish_pursuit_run, start_pursuit_run

REPO = Path(__file__).resolve().parents[2]
FUZZER = Path(__file__).with_name("fuzzer.py")
COUNT = 10_000
TICKS = 6000  # long enough for the fuzzer to finish while the run goes on, on a loaded machine too


def endpoint_of(out: Path, process: subprocess.Popen, timeout: float = 60.0) -> str:
    """The run's router endpoint, from the router's command line as the launcher logged it."""
    wait_for_file(out / "pids.json", process, timeout)
    pid = json.loads((out / "pids.json").read_text())["router"]
    argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    return argv[argv.index(b"--listen") + 1].decode()


def test_ten_thousand_refusable_payloads_are_all_refused_and_the_run_goes_on(tmp_path):
    session = f"fuzz{os.getpid() % 100000}"
    out = tmp_path / "run"
    run = start_pursuit_run(out, "--session", session, "--topology", "open-star", "--scenario", "open",
                            "--fidelity", "unicycle", "--duration", str(TICKS / 100), "--seed", "3",
                            "--deadline-ms", "5000")
    report = tmp_path / "fuzzer.json"
    fuzzer = None
    try:
        connect = endpoint_of(out, run)
        with open(tmp_path / "fuzzer.log", "w") as log:
            fuzzer = subprocess.Popen([sys.executable, str(FUZZER), "--connect", connect, "--session", session,
                                       "--robots", "red,blue", "--count", str(COUNT), "--out", str(report)],
                                      cwd=REPO, stdout=log, stderr=log, stdin=subprocess.DEVNULL,
                                      start_new_session=True)
        summary = finish_pursuit_run(run, out, timeout=240.0)
        fuzzer.wait(30)
    finally:
        for process in (run, fuzzer):
            if process is not None and process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
    fuzzed = json.loads(report.read_text())
    sent, asked = fuzzed["sent"], fuzzed["asked"]
    assert sum(sent.values()) + sum(asked.values()) == COUNT, fuzzed
    assert fuzzed["finished_tick"] < TICKS - 10, fuzzed  # all of it while the run went on
    assert fuzzed["answers"] == {} and fuzzed["errors"] == asked, fuzzed  # every question refused, none answered

    # The run went on at full rate: every tick answered on time, nothing fell.
    assert summary["end"] == "duration" and summary["failure"] is None, summary
    for name, robot in summary["robots"].items():
        assert robot["missed_commands"] == robot["late_commands"] == 0 and not robot["fell"], (name, robot)
        assert robot["agent"]["ticks"] == TICKS, robot["agent"]
        # Each agent refused exactly the fuzz on its own sensors.
        assert robot["agent"]["dropped"] == {"sensors": sent.get(f"sensors/{name}", 0)}, (name, robot["agent"])

    # The world refused every fuzzed command (its robots' keys and green's) and question.
    world = summary["world"]
    commands = sum(n for key, n in sent.items() if key.startswith("command/"))
    questions = sum(asked.values())
    assert world["dropped"].get("command") == commands, world
    assert world["queries"]["refused"] == questions, world
    assert sum(world["dropped"].values()) == commands + questions, world

    # The launcher refused every fuzzed event, status and progress (it reads no world state),
    # and took every real progress.
    telemetry = sum(n for key, n in sent.items() if key in ("world/events", "world/progress") or key.startswith("status/"))
    assert summary["bad_payloads"] + sum(summary["refused"].values()) == telemetry, (summary["bad_payloads"],
                                                                                    summary["refused"], telemetry)
    assert summary["progress_messages"] == summary["recording"]["published"][Keys(session).world_progress()]

    # The recorder refused every fuzzed payload, on every key, and logged all the rest.
    keys = Keys(session)
    recording = summary["recording"]
    refused = {key[len(keys.prefix) + 1:]: n for key, n in recording["malformed"].items()}
    assert refused == sent, (refused, sent)
    assert recording["lossless"] and recording["recorded"] == recording["published"], recording
    verify(out / "session.rrd")
    print(f"\nfuzz: {COUNT} payloads, ticks {fuzzed['started_tick']}..{fuzzed['finished_tick']}, "
          f"real-time factor {summary['real_time_factor']}")
