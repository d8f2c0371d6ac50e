"""`pursuit sweep`: a job list any batch system can run, runs that resume, one table."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from deploy.cli import build_parser
from deploy.paths import REPO
from deploy.sweep import STALL_WINDOW_S, finished, groups, read_jobs, stalled_s


def sweep(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "deploy.cli", "sweep", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=600)


def test_stalled_time_counts_only_a_standing_torso_after_it_should_walk():
    t = np.arange(0.0, 10.0, 0.1)
    x = np.where(t < 4.0, 0.0, 0.1 * (t - 4.0))  # stands 4 s, then walks at 0.1 m/s
    xy = np.column_stack([x, np.zeros_like(x)])
    assert abs(stalled_s(t, xy, since=0.0) - (4.0 - STALL_WINDOW_S + 0.2)) < 0.25
    assert stalled_s(t, xy, since=5.0) == 0.0  # walking by then
    assert stalled_s(t, np.column_stack([0.1 * t, 0 * t]), since=0.0) == 0.0


def test_a_sweep_plans_runs_resumes_and_tabulates(tmp_path):
    out = tmp_path / "sweep"
    planned = sweep("--out", str(out), "--scenario", "open", "--seeds", "1,2", "--fidelity", "unicycle",
                    "--random", "sparse:1:7", "--duration", "3", "--plan-only")
    assert planned.returncode == 0, planned.stderr
    jobs = read_jobs(out / "jobs.txt")
    assert len(jobs) == 3 and not (out / "runs").exists()
    for words in jobs:  # every line is a command `pursuit run` accepts as it stands
        assert words[:2] == ["pursuit", "run"] and "--in-process" in words  # the default runner
        build_parser(only="run").parse_args(words[1:])
    assert (out / "scenarios" / "sparse-7-extended.toml").is_file()

    first = sweep("--out", str(out), "--scenario", "open", "--seeds", "1,2", "--fidelity", "unicycle",
                  "--random", "sparse:1:7", "--duration", "3", "--jobs", "2")
    assert first.returncode == 0, first.stderr
    assert "ran 3 job(s), 0 without a clean end" in first.stderr
    with open(out / "runs.csv") as f:
        rows = list(csv.DictReader(f))
    assert sorted(r["run"] for r in rows) == ["open-s1-extended-unicycle", "open-s2-extended-unicycle", "sparse-7-extended-unicycle"]
    assert {r["group"] for r in rows} == {"open (extended)", "sparse (extended)"}
    assert all(r["end"] == "duration" and r["captured"] == "False" for r in rows)
    assert not (out / "runs" / "open-s1-extended-unicycle" / "session.rrd").exists()  # no recorder unless asked
    assert json.loads((out / "runs" / "open-s1-extended-unicycle" / "summary.json").read_text())["topology"] == "in-process"
    with open(out / "table.csv") as f:
        table = {r["group"]: r for r in csv.DictReader(f)}
    assert table["open (extended)"]["runs"] == "2" and table["open (extended)"]["escaped_rate"] == "1.0"
    assert float(table["open (extended)"]["min_distance_m"]) > 0.35
    assert (out / "sweep.png").stat().st_size > 10_000

    (out / "runs" / "open-s2-extended-unicycle" / "summary.json").unlink()  # as if that job had been cut off
    again = sweep("--out", str(out), "--scenario", "open", "--seeds", "1,2", "--fidelity", "unicycle",
                  "--random", "sparse:1:7", "--duration", "3")
    assert again.returncode == 0, again.stderr
    assert "ran 1 job(s)" in again.stderr and "open-s2-extended-unicycle" in again.stderr
    assert json.loads((out / "runs" / "open-s2-extended-unicycle" / "summary.json").read_text())["end"] == "duration"

    table_only = sweep("--out", str(out), "--table-only")
    assert table_only.returncode == 0 and "| open (extended) | unicycle | 2 |" in table_only.stdout


def test_the_process_runner_is_one_option_away_and_alone_records(tmp_path):
    planned = sweep("--out", str(tmp_path / "p"), "--scenario", "open", "--fidelity", "lip", "--runner", "processes",
                    "--record", "--plan-only")
    assert planned.returncode == 0, planned.stderr
    [words] = read_jobs(tmp_path / "p" / "jobs.txt")
    assert "--in-process" not in words and "--no-record" not in words and "--deadline-ms" in words
    build_parser(only="run").parse_args(words[1:])
    refused = sweep("--out", str(tmp_path / "q"), "--scenario", "open", "--record", "--plan-only")
    assert refused.returncode != 0 and "--runner processes" in refused.stderr
    assert not (tmp_path / "q" / "jobs.txt").exists()


def test_a_sweep_with_nothing_to_run_or_a_bad_preset_says_so(tmp_path):
    empty = sweep("--out", str(tmp_path / "s"))
    assert empty.returncode != 0 and "nothing to run" in empty.stderr
    bad = sweep("--out", str(tmp_path / "s"), "--random", "tight:3")
    assert bad.returncode != 0 and "PRESET" in bad.stderr


def test_a_run_ended_by_a_fall_is_no_escape():
    def run(end, captured, distance):
        return {"group": "g", "fidelity": "lip", "end": end, "failure": None, "captured": captured,
                "capture_time_s": 20.0 if captured else None, "min_distance_m": distance, "falls": int(end == "fall"),
                "contacts": 0, "min_clearance_m": 0.2, "evader_stalled_s": 0.0, "pursuer_stalled_s": 0.0}

    [line] = groups([run("duration", False, 0.7), run("capture", True, 0.35), run("fall", False, 0.6),
                     run("duration", False, 0.45)])
    assert line["runs"] == 4 and line["captures"] == 1 and line["falls"] == 1
    assert line["escaped_rate"] == 0.5  # the two that ran their whole length uncaught
    assert line["margin_rate"] == 0.5  # 0.7 and 0.6 kept 0.5 m
    assert line["min_distance_m"] == 0.35


@pytest.mark.parametrize(("summary", "done"), [
    ({"end": "duration", "failure": None}, True),
    ({"end": "capture", "failure": None}, True),
    ({"end": "failure", "failure": "the world exited 1"}, True),  # a failure is a result too
    ({"end": "interrupted", "failure": None}, False),  # cut off by a signal: run it again
    ({"end": None, "failure": None}, False),
])
def test_a_resumed_sweep_runs_again_what_was_cut_off(tmp_path, summary, done):
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    assert (finished(tmp_path) is not None) == done
