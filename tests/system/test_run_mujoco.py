"""`pursuit run` at the `mujoco` fidelity: two simulated NAOs in the MuJoCo world, each
walked by its own agent process through its joint-level controller (`robot_agent.joint_level`:
Proprioception → WalkingController → JointCommand), over real Zenoh on loopback."""

from __future__ import annotations

import json

from messages.keys import Keys
from robot_agent.process import STATUS_EVERY
from test_run import own_keys_only, pursuit_run


def test_mujoco_lockstep_run_walks_both_naos_without_falling(tmp_path):
    summary = pursuit_run(tmp_path, "--scenario", "cylinder", "--fidelity", "mujoco", "--duration", "6",
                          timeout=150.0)
    assert summary["end"] == "duration" and summary["fidelity"] == "mujoco" and summary["failure"] is None
    assert all(code == 0 for code in summary["exit_codes"].values()), summary["exit_codes"]
    keys = Keys(summary["session"])
    for name, robot in summary["robots"].items():
        assert not robot["fell"], name
        agent = robot["agent"]
        assert agent["ticks"] >= 550 and agent["dropped"] == {}
        assert robot["mpc_solve_ms"]["p50"] > 0  # the gait ran in the agent
        assert agent["published"][keys.plan(name)] > 0 and agent["published"][keys.status(name)] >= -(-agent["ticks"] // STATUS_EVERY)
    assert summary["robots"]["red"]["path_length_m"] > 0.3  # the pursuer walked
    own_keys_only(summary)
    recording = summary.get("recording")
    if recording is not None:  # the recorder ran: every key it was sent, it received
        assert recording["lossless"] and recording["recorded"] == recording["published"]
        counts = json.loads(next(tmp_path.glob("*.counts.json")).read_text())
        assert counts["malformed"] == {}
    red = summary["robots"]["red"]
    print(f"\nmujoco: {summary['real_time_factor']}x real time, red path {red['path_length_m']} m, "
          f"agent tick {red['tick_ms']}, mpc {red['mpc_solve_ms']}, round trip {red['round_trip_ms']}")
