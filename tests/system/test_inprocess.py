"""The in-process runner (`pursuit run --in-process`, deploy/inprocess.py) against the
distributed lockstep run (`pursuit run --lockstep --no-record`: router, world and agents as
processes over real Zenoh on loopback): the same scenario and seed give the same tracks,
bit for bit, and the same outcome. This also shows that the wire changes nothing: both
sides exchange the same encoded bytes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from deploy.metrics import TRACK_STATUS_ARRAYS, TRACK_WORLD_ARRAYS

REPO = Path(__file__).resolve().parents[2]
EXACT_LOCKSTEP = ("--deadline-ms", "5000")  # no loaded machine misses it: every tick uses that tick's command
OUTCOME = ("scenario", "fidelity", "seed", "clock", "end", "sim_time_s", "captured", "capture_time_s",
           "min_distance_m", "pairs", "limit_cycle")
ROBOT_OUTCOME = ("role", "fell", "obstacle_contacts", "min_obstacle_clearance_m", "path_length_m", "evading_since_s",
                 "late_commands", "missed_commands", "qp_fallbacks")
AGENT_OUTCOME = ("ticks", "queries", "dropped", "skipped_sensors")


def run(out: Path, *args: str, timeout: float = 300.0) -> dict:
    done = subprocess.run([sys.executable, "-m", "deploy.cli", "run", "--out", str(out), "--quiet", "--no-record",
                           *EXACT_LOCKSTEP, *args], cwd=REPO, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["failure"] is None and summary["end"] is not None
    return summary


def tracks(out: Path) -> dict[str, np.ndarray]:
    with np.load(out / "tracks.npz") as data:
        return {key: data[key] for key in data.files}


def assert_same_runs(processes: Path, inprocess: Path, a: dict, b: dict) -> None:
    assert a["topology"] == "star" and b["topology"] == "in-process"
    assert {k: a[k] for k in OUTCOME} == {k: b[k] for k in OUTCOME}
    assert a["world"]["queries"] == b["world"]["queries"] and a["world"]["dropped"] == b["world"]["dropped"] == {}
    for robot in a["robots"]:
        ra, rb = a["robots"][robot], b["robots"][robot]
        assert {k: ra[k] for k in ROBOT_OUTCOME} == {k: rb[k] for k in ROBOT_OUTCOME}, robot
        assert {k: ra["agent"][k] for k in AGENT_OUTCOME} == {k: rb["agent"][k] for k in AGENT_OUTCOME}, robot
        assert ra["late_commands"] == ra["missed_commands"] == 0
    ta, tb = tracks(processes), tracks(inprocess)
    assert sorted(ta) == sorted(tb)
    ticks = round(a["sim_time_s"] / 0.01) + 1
    for robot in a["robots"]:
        # The world states: lossless in lockstep (Zenoh waits rather than drop them).
        assert len(ta[f"{robot}/time"]) == ticks
        for name in ("role", *TRACK_WORLD_ARRAYS):
            key = f"{robot}/{name}"
            assert ta[key].dtype == tb[key].dtype and np.array_equal(ta[key], tb[key]), key
        # The statuses are telemetry over Zenoh (dropped when congested): the processes'
        # track is equal to the in-process one wherever it has a sample, and whole when
        # it got every status the agent published.
        published = next(n for key, n in a["robots"][robot]["agent"]["published"].items()
                         if key.endswith(f"/status/{robot}"))
        assert len(tb[f"{robot}/status_time"]) == published
        common, in_a, in_b = np.intersect1d(ta[f"{robot}/status_time"], tb[f"{robot}/status_time"],
                                            return_indices=True)
        assert len(common) == len(ta[f"{robot}/status_time"]) >= 0.9 * published
        for name in TRACK_STATUS_ARRAYS:
            key = f"{robot}/{name}"
            assert np.array_equal(ta[key][in_a], tb[key][in_b]), key
            if len(common) == published:
                assert np.array_equal(ta[key], tb[key]), key


@pytest.mark.parametrize("fidelity, seconds", [("lip", "4"), ("mujoco", "2")])
def test_the_in_process_run_is_the_distributed_lockstep_run_bit_for_bit(tmp_path, fidelity, seconds):
    """on-path: a cylinder on the robots' way, which the evader comes within 0.3 m of."""
    args = ("--scenario", "on-path", "--fidelity", fidelity, "--duration", seconds, "--seed", "4")
    a = run(tmp_path / "processes", "--lockstep", *args)
    b = run(tmp_path / "inprocess", "--in-process", *args)
    assert_same_runs(tmp_path / "processes", tmp_path / "inprocess", a, b)
    assert b["robots"]["blue"]["min_obstacle_clearance_m"] < 0.5  # the obstacle mattered
    assert (tmp_path / "inprocess" / "scenario.toml").is_file() and not (tmp_path / "inprocess" / "session.rrd").exists()


@pytest.mark.parametrize("bad", [("--realtime",), ("--view", "9876")])
def test_the_in_process_run_is_lockstep_and_unrecorded_only(tmp_path, bad):
    done = subprocess.run([sys.executable, "-m", "deploy.cli", "run", "--out", str(tmp_path / "x"), "--in-process",
                           "--scenario", "on-path", "--fidelity", "lip", *bad], cwd=REPO, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert "--in-process: lockstep only" in done.stderr
    assert not (tmp_path / "x").exists()


def test_an_external_robot_is_refused_in_process(tmp_path):
    done = subprocess.run([sys.executable, "-m", "deploy.cli", "run", "--out", str(tmp_path / "x"), "--in-process",
                           "--scenario", "mixed", "--fidelity", "mujoco"], cwd=REPO, capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 2, done.stderr
    assert "is external" in done.stderr and not (tmp_path / "x").exists()
