"""The bridge runs on the robot, where MuJoCo, pinocchio, OSQP, SciPy and Rerun are not
installed: `pursuit nao-bridge` and the bridge's modules must not import them. Checked in
fresh interpreters, since this test process has imported everything already."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
HEAVY = ("mujoco", "pinocchio", "osqp", "scipy", "rerun", "pyarrow", "matplotlib")

PROBE = f"""
import json, sys
from deploy.cli import build_parser
build_parser(only="nao-bridge").parse_args(["nao-bridge", "--robot", "red", "--session", "s"])
import robot_agent.bridge.process, robot_agent.bridge.safety, robot_agent.bridge.convert, messages.lola
print(json.dumps(sorted(m for m in {HEAVY!r} if m in sys.modules)))
"""


def test_the_bridge_imports_nothing_a_robot_lacks():
    done = subprocess.run([sys.executable, "-c", PROBE], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr[-3000:]
    assert json.loads(done.stdout.strip().splitlines()[-1]) == []


def test_pursuit_nao_bridge_help_runs():
    done = subprocess.run([sys.executable, "-X", "importtime", "-m", "deploy.cli", "nao-bridge", "--help"], cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "--lockstep" in done.stdout and "--check" in done.stdout
    imported = {line.split("|")[-1].strip().split(".")[0] for line in done.stderr.splitlines() if "|" in line}
    assert not imported & set(HEAVY), sorted(imported & set(HEAVY))


def test_the_real_time_answer_wait_must_leave_room_in_the_lola_cycle():
    import pytest

    from robot_agent.bridge.process import BridgeOptions

    assert BridgeOptions(robot="red", session="s").answer_wait_s == 0.008
    BridgeOptions(robot="red", session="s", answer_wait_s=0.0)  # never wait: two cycles of delay
    for bad in (-0.001, 0.012, 0.02):
        with pytest.raises(ValueError, match="answer_wait_s"):
            BridgeOptions(robot="red", session="s", answer_wait_s=bad)
