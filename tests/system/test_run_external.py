"""Sessions with robots the world does not simulate, for real: `pursuit run` of a scenario
whose robots are marked external starts, per such robot, `pursuit lola-sim` (a MuJoCo NAO
behind a LoLA socket, its ground truth the pose source) and `pursuit nao-bridge` on that
socket, with the unchanged agent; all in lockstep. One robot external and one simulated in
the world, then both external (the world simulating none): pursuit-evasion runs, neither
falls, the evader is triggered and evades, and the recording shows both robots, their
plans and the line of sight between them."""

from __future__ import annotations

from pathlib import Path

from messages.keys import Keys
from rrd_rows import temporal_rows
from test_run import pursuit_run


def check_session(out: Path, summary: dict, external: tuple[str, ...], ticks: int) -> dict[str, int]:
    assert summary["end"] == "duration" and summary["failure"] is None, summary["events"]
    assert all(code == 0 for code in summary["exit_codes"].values()), summary["exit_codes"]
    assert set(summary["external"]) == set(external)
    for name, robot in summary["robots"].items():
        assert not robot["fell"], name
        assert robot["path_length_m"] > 0.2, (name, robot["path_length_m"])  # both walked
    evader = summary["robots"]["blue"]
    assert evader["evading_since_s"] is not None  # the pursuer came into its safety area: it ran
    assert not summary["captured"]
    for name in external:
        entry = summary["external"][name]
        pose, sim, bridge = entry["pose"], entry["lola_sim"], entry["bridge"]
        # The sim's tracker stream: every pose trusted, never lost, none refused.
        assert pose["losses"] == 0 and sum(pose["refused"].values()) == 0 and pose["accepted"] > 0.9 * ticks * 0.01 / 0.012
        assert sim["fell"] is None and sim["max_tilt_deg"] < 15.0
        assert bridge["interventions"]["falls"] == 0 and bridge["error"] is None
        assert bridge["states"]["active"] > 0.8 * ticks * 0.01 / 0.012  # walking, not held, through the episode
        # Its agent's questions were answered (a handful refused before the episode began).
        queries = summary["robots"][name]["agent"]["queries"]
        assert queries["los"] > 0.9 * ticks / 2 * 0.01 / 0.012 and queries["failed"] <= 25, queries
    rows = temporal_rows(out / "session.rrd")
    keys = Keys(summary["session"])
    for name in ("red", "blue"):
        drawn = f"/world/robots/{name}/base" if name in external else f"/world/robots/{name}/links/boxes"
        assert rows[drawn] > ticks // 2, (drawn, sorted(rows)[:40])
        assert rows[f"/world/robots/{name}/plan/footsteps"] > 10 and rows[f"/world/robots/{name}/com"] > ticks // 2
        assert summary["recording"]["published"].get(keys.plan(name), 0) > 10 or name in external
    assert rows["/world/sight/red-blue"] > ticks // 10
    # Every message of the bridges (their sensors from the first cycle, their ramp down after
    # the end) and of the agents is in the file: the bodies start once the recorder is up,
    # and the recorder stops after them.
    recording = summary["recording"]
    assert {keys.sensors(name) for name in external} <= set(recording["published"]), recording
    short = {key: (n, recording["recorded"].get(key)) for key, n in recording["published"].items()
             if recording["recorded"].get(key) != n}
    assert recording["lossless"] and not recording["missing"], (short, recording["missing"])
    return rows


def test_a_mixed_session_one_robot_on_lola_sim_and_the_bridge_one_simulated(tmp_path):
    seconds = 10
    summary = pursuit_run(tmp_path, "--scenario", "mixed", "--fidelity", "mujoco", "--duration", str(seconds),
                          timeout=400.0)
    check_session(tmp_path, summary, ("red",), round(seconds / 0.01))
    print(f"\nmixed: {summary['wall_time_s']} s wall for {summary['sim_time_s']} s, min distance "
          f"{summary['min_distance_m']} m, evader ran from {summary['robots']['blue']['evading_since_s']} s, "
          f"paths red {summary['robots']['red']['path_length_m']} m blue {summary['robots']['blue']['path_length_m']} m")


def test_both_robots_external_the_world_simulating_none(tmp_path):
    seconds = 8
    summary = pursuit_run(tmp_path, "--scenario", "external", "--fidelity", "mujoco", "--duration", str(seconds),
                          timeout=500.0)
    check_session(tmp_path, summary, ("red", "blue"), round(seconds / 0.01))
    print(f"\nexternal: {summary['wall_time_s']} s wall for {summary['sim_time_s']} s, min distance "
          f"{summary['min_distance_m']} m, evader ran from {summary['robots']['blue']['evading_since_s']} s")


def test_without_a_tracker_the_robots_odometry_is_its_pose_and_its_drift_is_reported(tmp_path):
    seconds = 8
    summary = pursuit_run(tmp_path, "--scenario", "mixed", "--fidelity", "mujoco", "--duration", str(seconds),
                          "--pose-source", "odometry", timeout=400.0)
    assert summary["end"] == "duration" and summary["failure"] is None
    # The recording is the other tests' concern (on a loaded machine the recorder's last
    # write may outlast the launcher's grace); every process of the pose's path ended well.
    codes = {name: code for name, code in summary["exit_codes"].items() if name != "recorder"}
    assert set(codes) >= {"pose-red", "bridge-red", "lola-sim-red", "world"} and not any(codes.values()), codes
    red = summary["external"]["red"]
    assert red["pose_source"] == "odometry" and red["lola_sim"]["poses"] == 0  # lola-sim's truth only in its trace
    pose, drift = red["pose"], red["odometry_drift"]
    assert pose["accepted"] > 50 and pose["losses"] == 0 and sum(pose["refused"].values()) == 0
    # Odometry drifts, but by centimetres over a metre: the world still tracks the right robot.
    assert drift["walked_m"] > 0.3 and 0.0 < drift["end_m"] < 0.2 and drift["max_m"] >= drift["end_m"]
    assert not summary["robots"]["red"]["fell"] and summary["robots"]["blue"]["evading_since_s"] is not None
    print(f"\nodometry drift: {drift}")
