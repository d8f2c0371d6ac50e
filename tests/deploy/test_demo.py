"""`pursuit demo`, shortened: the main job runs the MuJoCo cylinder session end to end and
leaves its summary, recording and figures."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_a_short_demo_leaves_summary_recording_and_figures(tmp_path):
    out = tmp_path / "demo"
    process = subprocess.run([sys.executable, "-m", "deploy.cli", "demo", "--duration", "2", "--out", str(out)],
                             cwd=REPO, capture_output=True, text=True, timeout=300)
    assert process.returncode == 0, process.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["scenario"], summary["fidelity"], summary["clock"]) == ("cylinder", "mujoco", "lockstep")
    assert summary["sim_time_s"] >= 2.0 - 1e-9 and not summary["captured"]
    assert not any(robot["fell"] for robot in summary["robots"].values())
    assert summary["recording"]["lossless"]
    for name in ("session.rrd", "topdown.png", "timeplots.png"):
        assert (out / name).stat().st_size > 10_000, name
    assert str(out / "topdown.png") in process.stdout
