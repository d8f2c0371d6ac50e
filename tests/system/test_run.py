"""Whole sessions with real processes over real Zenoh on loopback: `pursuit run` with the
unicycle and lip fidelities, and what an agent may see."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from messages.keys import Keys
from robot_agent.process import STATUS_EVERY
from world_sim.process import PROGRESS_EVERY
from track_compare import assert_same_tracks, load_tracks

REPO = Path(__file__).resolve().parents[2]
# A lockstep deadline no loaded machine misses, so that every tick uses that tick's command.
EXACT_LOCKSTEP = ("--deadline-ms", "5000")

SUMMARY_FIELDS = ("scenario", "fidelity", "seed", "sim_time_s", "wall_time_s", "real_time_factor", "captured",
                  "capture_time_s", "min_distance_m", "limit_cycle", "robots")
ROBOT_FIELDS = ("role", "fell", "obstacle_contacts", "min_obstacle_clearance_m", "path_length_m", "tick_ms",
                "mpc_solve_ms", "qp_fallbacks", "late_commands")


def pursuit_run(out: Path, *args: str, timeout: float = 120.0) -> dict:
    return finish_pursuit_run(start_pursuit_run(out, *args), out, timeout)


def start_pursuit_run(out: Path, *args: str, quiet: bool = True) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "deploy.cli", "run", "--out", str(out), *(["--quiet"] if quiet else []),
                             *args], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def finish_pursuit_run(process: subprocess.Popen, out: Path, timeout: float = 120.0, stderr: list[str] | None = None) -> dict:
    """Its summary once it has ended well, with no process of it left (its standard error's
    lines into ``stderr``, if given)."""
    try:
        _, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        _, err = process.communicate()
        pytest.fail(f"pursuit run did not finish in {timeout} s:\n{err[-3000:]}")
    assert process.returncode == 0, err[-3000:]
    if stderr is not None:
        stderr.extend(err.splitlines())
    summary = json.loads((out / "summary.json").read_text())
    for name, pid in summary.get("pids", {}).items():  # no orphan: every child's process group is gone (none in-process)
        with pytest.raises(ProcessLookupError):
            os.killpg(pid, 0)
    return summary


PROGRESS_LINE = re.compile(r"^sim +(\d+\.\d\d) s / (\S+) s +(\d+\.\d\d)x real time +distance (-|\d+\.\d\d m)$")


def progress_lines(stderr: list[str]) -> list[tuple[float, str, str]]:
    """The launcher's progress lines (written to a file: a line now and then, and the final
    one): (sim time, its duration, the distance shown)."""
    lines = [PROGRESS_LINE.match(line) for line in stderr if line.startswith("sim ")]
    assert lines and all(lines), stderr[-20:]
    return [(float(m[1]), m[2], m[4]) for m in lines]


def own_keys_only(summary: dict) -> None:
    """Each agent subscribed to its own sensors and the world's liveliness, nothing else:
    not the ground truth, not another robot's keys."""
    keys = Keys(summary["session"])
    forbidden = [keys.world_state(), keys.world_events(), keys.everything()]
    for robot, entry in summary["robots"].items():
        subscriptions = entry["agent"]["subscriptions"]
        assert subscriptions == [keys.sensors(robot), f"{keys.prefix}/alive/world/*"]
        for key in subscriptions:
            for other in forbidden[:2] + [keys.sensors(r) for r in summary["robots"] if r != robot]:
                assert not zenoh.KeyExpr(key).intersects(zenoh.KeyExpr(other)), (robot, key, other)


def recorded_losslessly(out: Path, summary: dict, ticks: int) -> None:
    """Lockstep: the recorder, waited for before tick 0, received every tick's sensors and
    world state and every command and status the agents published, and understood them."""
    counts = json.loads(next(out.glob("*.counts.json")).read_text())
    assert counts["malformed"] == {}
    received, keys = counts["received"], Keys(summary["session"])
    for robot, entry in summary["robots"].items():
        assert received[keys.sensors(robot)] == ticks
        # An agent that falls behind answers only the newest tick; what it sent all arrived.
        assert received[keys.command(robot)] == entry["agent"]["ticks"]
        # A status every STATUS_EVERY ticks, and one more whenever the evader starts or stops running.
        assert received[keys.status(robot)] == entry["agent"]["published"][keys.status(robot)] >= -(-ticks // STATUS_EVERY)
    assert received[keys.world_state()] == ticks + 1
    # The world's progress, every PROGRESS_EVERY ticks and at the last, to the recorder and
    # the launcher, every one of them.
    progress = len({*range(0, ticks + 1, PROGRESS_EVERY), ticks})
    assert received[keys.world_progress()] == summary["progress_messages"] == progress
    # The summary holds both sides: every key published by the world and the agents.
    recording = summary["recording"]
    assert recording["lossless"] and recording["recorded"] == recording["published"]
    assert recording["published"][keys.sensors("red")] == ticks


def test_unicycle_lockstep_run_of_the_open_scenario(tmp_path):
    stderr: list[str] = []
    summary = finish_pursuit_run(start_pursuit_run(tmp_path, "--scenario", "open", "--fidelity", "unicycle",
                                                   "--duration", "20", "--seed", "3", *EXACT_LOCKSTEP, quiet=False),
                                 tmp_path, stderr=stderr)
    for name in SUMMARY_FIELDS:
        assert name in summary
    assert (summary["scenario"], summary["fidelity"], summary["seed"], summary["end"]) == ("open", "unicycle", 3,
                                                                                         "duration")
    assert summary["sim_time_s"] == pytest.approx(20.0) and summary["real_time_factor"] > 0.0  # its speed: bench system
    red, blue = summary["robots"]["red"], summary["robots"]["blue"]
    for robot in (red, blue):
        for name in ROBOT_FIELDS:
            assert name in robot
        assert not robot["fell"] and robot["obstacle_contacts"] == 0 and robot["agent"]["dropped"] == {}
        assert robot["agent"]["ticks"] == 2000 and robot["late_commands"] == robot["missed_commands"] == 0
    # The pursuer drove at v̄ = 0.1 m/s all along and came closer than the start (1.2 m);
    # the evader ran once it came within its safety radius (1 m: after about 2 s).
    assert red["path_length_m"] == pytest.approx(2.0, abs=0.05)
    assert summary["min_distance_m"] < 1.0
    assert blue["evading_since_s"] == pytest.approx(2.0, abs=0.3)
    assert blue["path_length_m"] == pytest.approx(0.1 * (20 - blue["evading_since_s"]), abs=0.05)
    assert not summary["captured"] and summary["capture_time_s"] is None
    assert all(code == 0 for code in summary["exit_codes"].values()), summary["exit_codes"]
    own_keys_only(summary)
    recorded_losslessly(tmp_path, summary, 2000)
    # The progress line, from the world's progress alone: time moving on, and at the end the
    # last tick's time and the distance the world's track has there.
    shown = progress_lines(stderr)
    assert [t for t, _, _ in shown] == sorted(t for t, _, _ in shown) and shown[-1][:2] == (20.0, "20")
    tracks = load_tracks(tmp_path)
    last = float(np.hypot(*(tracks["red/torso_xy"][-1] - tracks["blue/torso_xy"][-1])))
    assert shown[-1][2] == f"{last:.2f} m", (shown[-1], last)
    assert summary["bad_payloads"] == 0 and summary["refused"] == {}
    print(f"\nunicycle: {summary['real_time_factor']}x real time, round trip {red['round_trip_ms']}, "
          f"agent tick {red['tick_ms']}")


def test_lip_lockstep_run_walks_without_falling(tmp_path):
    summary = pursuit_run(tmp_path, "--scenario", "cylinder", "--fidelity", "lip", "--duration", "4")
    assert summary["end"] == "duration" and summary["fidelity"] == "lip"
    for robot in summary["robots"].values():
        assert not robot["fell"] and robot["mpc_solve_ms"]["p50"] > 0
        assert robot["min_obstacle_clearance_m"] > 0
    assert summary["robots"]["red"]["path_length_m"] > 0.2  # walking, not standing
    # The control's own CPU beside the processes': the controller's is part of its agent's,
    # the physics' part of what the world's tick costs.
    for robot in summary["robots"].values():
        agent = robot["agent"]
        assert 0 < agent["controller_cpu_ms"] < agent["cpu_per_tick_ms"], agent
    world = summary["world"]
    assert 0 < world["physics_cpu_ms"] < world["tick_cost_ms"]["max"], world
    own_keys_only(summary)
    print(f"\nlip: {summary['real_time_factor']}x real time, red tick {summary['robots']['red']['tick_ms']}, "
          f"mpc {summary['robots']['red']['mpc_solve_ms']}")


def test_ctrl_c_stops_every_process_and_still_writes_the_summary(tmp_path):
    process = subprocess.Popen([sys.executable, "-m", "deploy.cli", "run", "--out", str(tmp_path), "--scenario", "open",
                                "--fidelity", "unicycle", "--duration", "600"],
                               cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True)
    try:
        # Wait for the progress line to show simulated time moving.
        for line in process.stderr:
            if line.startswith("sim") and not line.startswith("sim    0.00"):
                break
        process.send_signal(signal.SIGINT)  # what Ctrl-C sends to the launcher only
        out, err = process.communicate(timeout=40.0)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.communicate()
        pytest.fail("pursuit run did not stop after SIGINT")
    assert process.returncode == 0, err[-3000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["end"] == "interrupted" and 0 < summary["sim_time_s"] < 600
    assert all(code == 0 for code in summary["exit_codes"].values()), summary["exit_codes"]
    for pid in summary["pids"].values():
        with pytest.raises(ProcessLookupError):
            os.killpg(pid, 0)


def bad_controller_scenario(tmp_path: Path) -> Path:
    bad = tmp_path / "bad.toml"
    text = (REPO / "deploy" / "scenarios" / "open.toml").read_text()
    assert "velocity = { v_bar = 0.1, k = 0.2, evasion_side = \"paper\" }" in text  # the line this test breaks
    bad.write_text(text.replace("velocity = { v_bar = 0.1, k = 0.2, evasion_side = \"paper\" }", "velocity = { v_bar = 0.1, k = -1.0, evasion_side = \"paper\" }"))  # agents refuse it
    return bad


# Ending at once means not after the world's 60 s wait for its agents: a run that waited
# for it would outlast this timeout (a guard, not a speed), and fail the test.
@pytest.mark.timeout(55)
def test_a_failing_agent_ends_the_run_at_once(tmp_path, caplog):
    """The launcher itself (`pursuit run` refuses a bad scenario before it starts anything,
    see below), its agents handed an option they refuse while the world waits for them: an
    agent exits with an error and the run ends at once, every child stopped."""
    from deploy.launcher import Launcher, RunOptions
    from world_sim.scenario import load_scenario

    path = REPO / "deploy" / "scenarios" / "open.toml"
    options = RunOptions(scenario=load_scenario(path).with_duration(30.0), scenario_path=path, fidelity="unicycle",
                         out=tmp_path / "out", progress=None, sensor_rate_hz=-1.0)
    with caplog.at_level("ERROR", logger="launcher"):
        summary = Launcher(options).run()
    assert summary["failure"] is not None  # `pursuit run` exits with 1
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["failure"] == summary["failure"]
    assert summary["failure"].startswith("agent-") and "sensor_rate_hz must be positive" in caplog.text
    assert summary["sim_time_s"] == 0  # the episode never began
    for pid in summary["pids"].values():
        assert group_gone(pid), f"process group {pid} still has members after the run"


def group_gone(pid: int, patience_s: float = 15.0) -> bool:
    """Whether the process group ``pid`` is empty; a loaded machine may take a moment to
    reap what was just killed, so it is given time (this is no measure of speed)."""
    give_up = time.monotonic() + patience_s
    while True:
        try:
            os.killpg(pid, 0)
        except ProcessLookupError:
            return True
        if time.monotonic() > give_up:
            return False
        time.sleep(0.1)


@pytest.mark.parametrize("job", ["run", "world"])
def test_a_bad_controller_table_is_refused_before_any_process_starts(tmp_path, job):
    bad = bad_controller_scenario(tmp_path)
    out = tmp_path / "out"
    args = {"run": ["--out", str(out), "--fidelity", "unicycle"], "world": ["--session", "s1", "--fidelity", "unicycle"]}
    process = subprocess.run([sys.executable, "-m", "deploy.cli", job, "--scenario", str(bad), *args[job]],
                             cwd=REPO, capture_output=True, text=True, timeout=60)
    assert process.returncode == 2, process.stderr
    assert process.stderr.strip() == f"pursuit {job}: error: {bad} [controller]: velocity.k: must be > 0"
    assert not out.exists()  # no logs, no summary: nothing was started


def test_the_peer_topology_runs_the_same_session(tmp_path):
    """`--topology peer`: the processes find each other through the router and then talk
    directly. Same lockstep session, so the same trajectories as the star, tick for tick,
    and still recorded without loss."""
    tracks = {}
    for topology in ("star", "peer"):
        out = tmp_path / topology
        summary = pursuit_run(out, "--scenario", "open", "--fidelity", "unicycle", "--duration", "3",
                              *EXACT_LOCKSTEP, "--topology", topology)
        assert summary["topology"] == topology and summary["end"] == "duration" and summary["failure"] is None
        assert summary["recording"]["lossless"], summary["recording"]
        for name, robot in summary["robots"].items():
            assert robot["late_commands"] == robot["missed_commands"] == 0, (topology, name)
        tracks[topology] = load_tracks(out)
    assert_same_tracks(tracks["star"], tracks["peer"], ("red", "blue"), 301)


def test_a_robot_starting_against_an_obstacle_is_refused_before_any_process_starts(tmp_path):
    """The cylinder moved to 0.30 m from blue's torso (radius 0.25 m): blue would start with
    its arm in it and fall."""
    bad = tmp_path / "touching.toml"
    text = (REPO / "deploy" / "scenarios" / "cylinder.toml").read_text()
    assert "x = -0.05\ny = 0.72\n" in text  # the cylinder's centre, which this test moves
    bad.write_text(text.replace("x = -0.05\ny = 0.72\n", "x = 0.0\ny = 0.30\n"))
    out = tmp_path / "out"
    process = subprocess.run([sys.executable, "-m", "deploy.cli", "run", "--scenario", str(bad), "--out", str(out),
                              "--fidelity", "mujoco"], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert process.returncode == 2
    assert process.stderr.startswith(f"pursuit run: error: {bad}: robots[1]: its body (radius 0.155 m about the "
                                     "torso) starts 0.050 m from obstacles[0]"), process.stderr
    assert not out.exists()
