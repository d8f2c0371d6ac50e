"""`pursuit pose-relay`: the line formats, what is refused and why, and the relay for real
(a subprocess on a loopback router, fed on stdin and over UDP, read back off the wire)."""

import json
import math
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from deploy.launcher import free_port
from deploy.pose_relay import LineError, parse_line
from messages.angles import yaw_of_quaternion
from messages.keys import Keys
from messages.tracking import TrackedPose
from loopback import client, router  # noqa: F401 - router is a fixture

REPO = Path(__file__).resolve().parents[2]
ROBOTS = ("red", "blue")


def test_the_full_and_the_planar_forms():
    full = parse_line(" red, 12.5, 0.3, -0.1, 0.31, 0.7071068, 0, 0, 0.7071068 \n", ROBOTS, now=0.0, source="mocap")
    assert full.robot == "red" and full.time == 12.5 and full.source == "mocap"
    assert np.allclose(full.base_pose[:3], [0.3, -0.1, 0.31]) and yaw_of_quaternion(full.base_pose[3:]) == pytest.approx(math.pi / 2)
    planar = parse_line("blue,3,1,2,-1.0", ROBOTS, now=0.0, source="cam", torso_height=0.29)
    assert np.allclose(planar.base_pose[:3], [1, 2, 0.29]) and yaw_of_quaternion(planar.base_pose[3:]) == pytest.approx(-1.0)
    stamped = parse_line("red,,1,2,0", ROBOTS, now=77.25, source="cam")
    assert stamped.time == 77.25
    nearly_unit = parse_line("red,1,0,0,0.3,1.005,0,0,0", ROBOTS, now=0.0, source="x")
    assert np.allclose(nearly_unit.base_pose[3:], [1, 0, 0, 0])
    assert parse_line("   ", ROBOTS, 0.0, "x") is None and parse_line("# robot,t,x,y,yaw", ROBOTS, 0.0, "x") is None


@pytest.mark.parametrize("line, reason", [
    ("red,1,2,3", "4 fields, expected 5"),
    ("green,1,0,0,0", "robot 'green' is not relayed here"),
    ("red,1,zero,0,0", "x: 'zero' is not a number"),
    ("red,1,0,nan,0", "y: 'nan' is not finite"),
    ("red,-1,0,0,0", "t: -1.0 is negative"),
    ("red,1,0,0,0.3,2,0,0,0", "quaternion of norm 2"),
])
def test_what_is_not_a_pose_is_refused_with_the_reason(line, reason):
    with pytest.raises(LineError, match=reason):
        parse_line(line, ROBOTS, now=0.0, source="x")


def relay(endpoint: str, session: str, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "deploy.cli", "pose-relay", "--robot", "red", "--session", session,
         "--connect", endpoint, *extra],
        cwd=REPO, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def received(session: zenoh.Session, keys: Keys) -> tuple[list[TrackedPose], object]:
    poses: list[TrackedPose] = []
    subscriber = session.declare_subscriber(keys.pose("red"), lambda s: poses.append(TrackedPose.decode(s.payload.to_bytes())))
    return poses, subscriber


def wait_for(poses: list, n: int, timeout: float = 20.0) -> None:
    give_up = time.monotonic() + timeout
    while len(poses) < n and time.monotonic() < give_up:
        time.sleep(0.02)


def test_lines_on_stdin_become_poses_on_the_wire(router):
    keys = Keys("relay-stdin")
    session = client(router)
    try:
        poses, _subscriber = received(session, keys)
        process = relay(router, keys.session)
        time.sleep(1.5)  # the relay's session is up before the lines go
        lines = ["# a comment", *(f"red,{10 + i * 0.01:.2f},{0.01 * i},0,0" for i in range(20)),
                 "red,bad", "blue,1,0,0,0", "red,10.5,0,0,0.3,1,0,0,0"]
        out, err = process.communicate("\n".join(lines), timeout=30)
        wait_for(poses, 21)
    finally:
        session.close()
    assert process.returncode == 0, err[-2000:]
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["lines"] == 24 and summary["published"] == 21 and summary["refused"] == 2
    assert summary["dropped"] == {"line": 2}
    assert len(poses) == 21 and [p.time for p in poses[:3]] == [10.0, 10.01, 10.02]
    assert poses[5].base_pose[0] == pytest.approx(0.05) and poses[-1].base_pose[2] == 0.3
    assert "robot 'blue' is not relayed here" in err


def test_datagrams_on_udp_become_poses_and_sigterm_ends_the_relay(router):
    keys = Keys("relay-udp")
    session = client(router)
    port = free_port()
    process = relay(router, keys.session, "--udp", f"127.0.0.1:{port}", "--source", "overhead-camera")
    try:
        poses, _subscriber = received(session, keys)
        sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        give_up = time.monotonic() + 20
        i = 0
        while len(poses) < 5 and time.monotonic() < give_up:  # until the relay listens and its session is up
            sender.sendto(f"red,{i * 0.02:.2f},1,{i * 0.001:.3f},0.5\nred,{i * 0.02 + 0.01:.2f},1,0,0.5".encode(),
                          ("127.0.0.1", port))
            i += 1
            time.sleep(0.05)
        sender.close()
        process.terminate()
        out, err = process.communicate(timeout=20)
    finally:
        if process.poll() is None:
            process.kill()
        session.close()
    assert process.returncode == 0, err[-2000:]
    assert len(poses) >= 5 and all(p.source == "overhead-camera" for p in poses)
    assert yaw_of_quaternion(poses[0].base_pose[3:]) == pytest.approx(0.5)
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["published"] >= len(poses) and summary["refused"] == 0


def plan(frame: str, t: float, com: tuple[float, float], yaw: float):
    from messages.telemetry import Plan

    return Plan(robot="red", tick=round(t / 0.012), time=t, frame=frame, footsteps=np.zeros((0, 3)),
                support_foot=np.array([com[0], com[1] + 0.05, yaw]), support_side="left",
                com_prediction=np.zeros((0, 2)), zmp_prediction=np.zeros((0, 2)),
                com_estimate=np.array([com[0], com[1], 0.26]), measured_zmp=None,
                forbidden_half_plane=None, support_region=None)


def test_odometry_is_anchored_at_the_start_pose_and_moves_with_the_plan():
    from deploy.pose_relay import OdometryPoses
    from world_sim.oracle import Pose

    source = OdometryPoses("red", Pose(-1.2, 0.5, math.pi / 2), "odometry")
    first = source.pose(plan("red-odom", 0.0, (0.3, 0.1), 0.2))  # the odometry frame is anywhere
    assert np.allclose(first.base_pose[:3], [-1.2, 0.5, 0.26])
    assert yaw_of_quaternion(first.base_pose[3:]) == pytest.approx(math.pi / 2)
    # 0.1 m forward in the odometry's own heading (0.2 rad) is 0.1 m along the world's +y.
    later = source.pose(plan("red-odom", 1.0, (0.3 + 0.1 * math.cos(0.2), 0.1 + 0.1 * math.sin(0.2)), 0.2))
    assert np.allclose(later.base_pose[:2], [-1.2, 0.6]) and later.time == 1.0
    # A new frame (the agent restarted) is anchored at the start again.
    again = source.pose(plan("red-odom-2", 2.0, (0.0, 0.0), 0.0))
    assert np.allclose(again.base_pose[:2], [-1.2, 0.5])


def test_odometry_drift_against_the_truth(tmp_path):
    from deploy.pose_relay import odometry_drift

    t = np.arange(0, 2.0, 0.012)
    truth = np.zeros((len(t), 7))
    truth[:, 0], truth[:, 3] = 0.1 * t, 1.0  # walking 0.1 m/s along x
    odometry = truth[::5].copy()
    odometry[:, 1] = 0.02 * t[::5]  # drifting sideways, 2 cm/s
    np.savez(tmp_path / "truth.npz", time=t, base_pose=truth)
    np.savez(tmp_path / "odo.npz", time=t[::5], pose=odometry)
    drift = odometry_drift(tmp_path / "odo.npz", tmp_path / "truth.npz")
    assert drift["end_m"] == pytest.approx(0.02 * t[::5][-1], abs=1e-4) and drift["max_m"] == drift["end_m"]
    assert drift["walked_m"] == pytest.approx(0.1 * t[::5][-1], abs=1e-3) and drift["end_per_m_walked"] == pytest.approx(0.2, abs=1e-3)
    assert odometry_drift(tmp_path / "missing.npz", tmp_path / "truth.npz") is None
