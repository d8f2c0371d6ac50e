"""The real-robot path on one machine: `pursuit lola-sim` (a MuJoCo NAO behind a real LoLA
Unix socket) ⇄ `pursuit nao-bridge` ⇄ Zenoh (a real router on loopback) ⇄ an agent (a
small client playing it, tests/lola_test_agent.py, or the real `pursuit agent`).

Everything runs in lockstep, so each behaviour is seen cycle by cycle. What the bridge
says it does (its BodyStatus) is checked against what the simulated robot's servos were
actually given, from lola-sim's trace: a packet the bridge sends at cycle c is in force
during lola-sim's cycle c+1 (LoLA's one cycle of delay), so trace row c+1."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from messages import nao
from messages.angles import yaw_of_quaternion
from messages.keys import Keys
from messages.robot import JOINT_NAMES
from messages.safety import BodyStatus
from messages.tracking import TrackedPose
from robot_agent.bridge.safety import SAFE_POSE
from loopback import client, router  # noqa: F401 - router is a fixture

REPO = Path(__file__).resolve().parents[2]
STAND = np.array(nao.stand_pose())
SAFE = np.array([SAFE_POSE.get(name, 0.0) for name in JOINT_NAMES])
RAMP = 83  # cycles: 1 s of 12 ms
F32 = 1e-6  # what float32 on the wire leaves of a value near 1


def deduped(states: list[str]) -> list[str]:
    return [s for i, s in enumerate(states) if i == 0 or s != states[i - 1]]


class Rig:
    """lola-sim, the bridge and an agent as processes on one router; the bridge's statuses
    and lola-sim's poses as this test receives them."""

    def __init__(self, tmp_path: Path, endpoint: str, session: str) -> None:
        self.tmp, self.endpoint, self.session = tmp_path, endpoint, session
        self.socket = str(tmp_path / "lola.sock")
        self.trace_path = tmp_path / "trace.npz"
        self.processes: dict[str, subprocess.Popen] = {}
        self.statuses: list[BodyStatus] = []
        self.poses: list[TrackedPose] = []
        self.session_ = client(endpoint)
        keys = Keys(session)
        self._held = [
            self.session_.declare_subscriber(keys.body("red"), lambda s: self.statuses.append(
                BodyStatus.decode(s.payload.to_bytes()))),
            self.session_.declare_subscriber(keys.pose("red"), lambda s: self.poses.append(
                TrackedPose.decode(s.payload.to_bytes()))),
        ]

    def start(self, name: str, args: list[str], module: bool = True, stdin: int | None = None) -> subprocess.Popen:
        command = [sys.executable, "-m", "deploy.cli", *args] if module else [sys.executable, *args]
        process = subprocess.Popen(command, cwd=REPO, stdin=stdin, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                   text=True, start_new_session=True)
        self.processes[name] = process
        return process

    def lola_sim(self, *extra: str) -> None:
        self.start("sim", ["lola-sim", "--robot", "red", "--session", self.session, "--socket", self.socket,
                           "--lockstep", "--connect", self.endpoint, "--trace", str(self.trace_path),
                           "--exit-when-client-leaves", *extra])

    def test_agent(self, mode: str = "stand") -> None:
        self.start("agent", ["tests/lola_test_agent.py", "--connect", self.endpoint, "--session", self.session,
                             "--robot", "red", "--mode", mode], module=False)
        self.wait_token("agent", "red")

    def bridge(self, *extra: str) -> None:
        self.start("bridge", ["nao-bridge", "--robot", "red", "--session", self.session, "--socket", self.socket,
                              "--lockstep", "--connect", self.endpoint, *extra])

    def wait_token(self, participant: str, name: str, timeout: float = 30.0) -> None:
        """Until ``participant`` ``name`` has declared its liveliness token."""
        key = Keys(self.session).liveliness(participant, name)
        give_up = time.monotonic() + timeout
        while time.monotonic() < give_up:
            if any(reply.ok is not None for reply in self.session_.liveliness().get(key, timeout=1.0)):
                return
            time.sleep(0.1)
        pytest.fail(f"no {participant} {name} within {timeout} s")

    def signal(self, name: str, sig: int) -> None:
        os.killpg(self.processes[name].pid, sig)

    def wait_status(self, predicate, timeout: float = 60.0) -> BodyStatus:
        give_up = time.monotonic() + timeout
        while time.monotonic() < give_up:
            for status in list(self.statuses):
                if predicate(status):
                    return status
            for name, process in self.processes.items():
                if process.poll() is not None and name in ("sim", "bridge"):
                    _, err = process.communicate()
                    pytest.fail(f"{name} ended early ({process.returncode}):\n{err[-3000:]}")
            time.sleep(0.01)
        pytest.fail(f"no such status within {timeout} s; last: {self.statuses[-1:] }")

    def finish(self, name: str, timeout: float = 60.0) -> tuple[int, dict, str]:
        """Wait for ``name`` to end by itself; its return code, JSON summary and stderr."""
        process = self.processes[name]
        out, err = process.communicate(timeout=timeout)
        self.printed = [json.loads(line) for line in out.strip().splitlines()]
        return process.returncode, self.printed[-1] if self.printed else {}, err

    def close(self) -> None:
        for process in self.processes.values():
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
            process.communicate()
        self.session_.close()

    def states(self) -> list[str]:
        return deduped([s.state for s in self.statuses])

    def first(self, state: str, after: int = -1) -> int:
        return next(s.tick for s in self.statuses if s.state == state and s.tick > after)


@pytest.fixture
def rig(tmp_path, router):  # noqa: F811 - the fixture
    made = Rig(tmp_path, router, "bridge-" + tmp_path.name[-12:].replace("_", "-"))
    try:
        yield made
    finally:
        made.close()


def test_a_killed_agent_is_held_then_safely_stopped_a_reset_ramps_up_and_sigterm_ramps_down(rig):
    rig.lola_sim("--ideal-sensors")
    rig.test_agent("stand")
    rig.bridge()
    rig.wait_status(lambda s: s.state == "active" and s.tick > 150)
    rig.signal("agent", signal.SIGKILL)
    stopped = rig.wait_status(lambda s: s.state == "safe_stop").tick
    rig.wait_status(lambda s: s.state == "safe_stop" and s.tick > stopped + 2 * RAMP + 5)
    rig.signal("bridge", signal.SIGUSR1)
    rig.wait_status(lambda s: s.resets == 1 and s.state == "holding")
    reset_done = rig.statuses[-1].tick
    rig.wait_status(lambda s: s.tick > reset_done + 20)
    rig.signal("bridge", signal.SIGTERM)
    code, summary, err = rig.finish("bridge")
    assert code == 0, err[-3000:]
    _, sim, _ = rig.finish("sim")
    trace = np.load(rig.trace_path)

    assert rig.states() == ["ramping_up", "active", "holding", "safe_stop", "ramping_up", "holding",
                            "ramping_down", "off"]
    assert summary["final_state"] == "off" and sim["fell"] is None
    counts = summary["interventions"]
    assert (counts["holds"], counts["safe_stops"], counts["resets"], counts["falls"]) == (1, 1, 1, 0)
    target, stiffness, measured = trace["target"], trace["stiffness"], trace["joint_position"]

    # Held: from the first late cycle, the posture measured then, for 41 cycles; the safe
    # stop 42 cycles (0.504 s) after the last command on time.
    hold, stop = rig.first("holding", rig.first("active")), rig.first("safe_stop")
    assert stop - hold == 41
    np.testing.assert_allclose(target[hold], STAND, atol=F32)  # the agent's last command
    for row in range(hold + 1, stop + 1):
        np.testing.assert_allclose(target[row], measured[hold], atol=F32)
    assert np.abs(measured[hold] - STAND).max() > 1e-3  # held as measured (sagging), not as commanded
    # Safe stop: to the safe pose over a second at full stiffness, then down to 0.3.
    np.testing.assert_allclose(target[stop + 1 + RAMP], SAFE, atol=F32)
    assert stiffness[stop + 1:stop + 2 + RAMP].min() == pytest.approx(1.0, abs=F32)
    np.testing.assert_allclose(stiffness[stop + 2 + 2 * RAMP], 0.3, atol=F32)
    # Reset (SIGUSR1): stiffness from the 0.3 in force, linearly, back to full.
    reset = rig.first("ramping_up", stop)
    ramp = stiffness[reset + 1:reset + 2 + RAMP, 0]
    np.testing.assert_allclose(ramp, 0.3 + 0.7 * np.arange(RAMP + 1) / RAMP, atol=F32)
    # SIGTERM: to the safe pose, then stiffness linearly to zero; the bridge leaves after.
    down = rig.first("ramping_down")
    assert stiffness[down + 1:down + 2 + RAMP].min() == pytest.approx(1.0, abs=F32)
    fall = stiffness[down + 1 + RAMP:, 0]
    np.testing.assert_allclose(np.diff(fall), -1.0 / RAMP, atol=F32)
    assert fall[-1] <= 1.0 / RAMP + F32 and len(fall) >= RAMP


def test_on_a_hanger_stiffness_ramps_from_limp_and_wild_targets_are_clamped(rig):
    rig.lola_sim("--ideal-sensors", "--hang", "0.45", "--start-stiffness", "0")
    rig.test_agent("abuse")
    rig.bridge()
    rig.wait_status(lambda s: s.state == "active" and s.tick > 300)
    rig.signal("bridge", signal.SIGTERM)
    code, summary, err = rig.finish("bridge")
    assert code == 0, err[-3000:]
    _, sim, _ = rig.finish("sim")
    trace = np.load(rig.trace_path)
    target, stiffness, measured = trace["target"], trace["stiffness"], trace["joint_position"]
    index = {name: JOINT_NAMES.index(name) for name in
             ("LKneePitch", "HeadYaw", "HeadPitch", "LShoulderRoll", "RElbowRoll", "LElbowYaw")}

    # Row 0: lola-sim's own start, limp. From row 1 the bridge's packets: 0 → 1 over a second.
    assert stiffness[0].max() == 0.0
    np.testing.assert_allclose(stiffness[1:RAMP + 2, index["LKneePitch"]], np.arange(RAMP + 1) / RAMP, atol=F32)
    np.testing.assert_allclose(target[1], measured[0], atol=F32)  # at first, nothing moves
    # Ranges (nao-facts): the targets beyond them arrive at the limits.
    end = slice(RAMP + 10, down := rig.first("ramping_down"))
    np.testing.assert_allclose(target[end, index["HeadPitch"]], 0.5149, atol=F32)
    np.testing.assert_allclose(target[end, index["LShoulderRoll"]], -0.3142, atol=F32)
    np.testing.assert_allclose(target[end, index["RElbowRoll"]], 1.5446, atol=F32)
    # Speed: the head yaw's 2 rad jumps are spread at its no-load 8.27 rad/s, and still made.
    head = target[RAMP + 2:down, index["HeadYaw"]]
    assert np.abs(np.diff(head)).max() <= 8.27 * 0.012 + F32
    assert head.max() == pytest.approx(1.0, abs=F32) and head.min() == pytest.approx(-1.0, abs=F32)
    # The joint commanded limp stays limp at its measured angle, not the 1.5 rad asked for.
    elbow = index["LElbowYaw"]
    assert stiffness[1:, elbow].max() == 0.0
    np.testing.assert_allclose(target[2:, elbow], measured[1:-1, elbow], atol=F32)
    counts = summary["interventions"]
    assert counts["limit_clamps"] > 200 and counts["speed_clamps"] > 0 and counts["limp_targets"] > 200
    assert counts["falls"] == 0 and sim["hanging"]
    assert stiffness[-1].max() <= 1.0 / RAMP + F32  # ramped down before it left


def test_a_pushed_robot_falls_into_the_safe_pose_latched_until_the_chest_button(rig):
    rig.start("recorder", ["record", "--out", str(rig.tmp / "bridge.rrd"), "--session", rig.session,
                           "--connect", rig.endpoint])
    rig.wait_token("recorder", "recorder")  # so that it hears everything
    rig.lola_sim("--push", "1.5,40,0,0.2", "--press-chest", "3.5")
    rig.test_agent("stand")
    rig.bridge()
    rig.wait_status(lambda s: s.time > 4.5)
    rig.signal("bridge", signal.SIGTERM)
    code, summary, err = rig.finish("bridge")
    assert code == 0, err[-3000:]
    _, sim, _ = rig.finish("sim")
    time.sleep(0.5)  # the last statuses and poses reach the recorder
    rig.signal("recorder", signal.SIGTERM)
    rig.finish("recorder")
    trace = np.load(rig.trace_path)
    target, stiffness, tilt = trace["target"], trace["stiffness"], trace["tilt"]

    fell = rig.first("fallen")
    assert np.degrees(tilt[fell]) > 25.0 and np.degrees(tilt[:fell]).max() < 26.0
    down = rig.first("ramping_down")
    assert rig.states() == ["ramping_up", "active", "fallen", "ramping_down", "off"]
    # Latched: the agent kept sending the stand pose; the servos got the safe pose at 0.3.
    np.testing.assert_allclose(stiffness[fell + 1:down + 1], 0.3, atol=F32)
    np.testing.assert_allclose(target[fell + 40:down + 1], np.broadcast_to(SAFE, target[fell + 40:down + 1].shape),
                               atol=F32)
    # The chest button, held 0.1 s, reset the fall; the robot lies on the floor, so the same
    # cycle sees the fall again: nothing stiffens.
    pressed = int(np.argmax(trace["chest"]))
    assert 3.5 <= trace["time"][pressed] < 3.5 + 0.012
    counts = summary["interventions"]
    assert counts["resets"] == 1 and counts["falls"] == 2 and sim["fell"] is not None
    reset = next(s.tick for s in rig.statuses if s.resets == 1)
    assert pressed + 7 <= reset < pressed + 7 + 10  # statuses go out every 10 cycles
    # The tracker's pose: the truth at every cycle, upright at first, lying at the end.
    assert sim["poses"] == sim["cycles"] and len(rig.poses) >= sim["poses"] - 5  # the last may be in flight
    assert rig.poses[0].base_pose[2] > 0.28 and rig.poses[-1].base_pose[2] < 0.15
    counted = json.loads((rig.tmp / "bridge.counts.json").read_text())
    keys = Keys(rig.session)
    assert counted["logged"][keys.body("red")] >= len(rig.statuses) - 2
    assert counted["logged"][keys.pose("red")] >= sim["poses"] - 5
    assert not counted["malformed"]


def test_the_real_agent_stands_through_the_bridge(rig):
    rig.start("agent", ["agent", "--name", "red", "--role", "pursuer", "--session", rig.session, "--fidelity",
                        "mujoco", "--body", "lola", "--connect", rig.endpoint])
    rig.wait_token("agent", "red", timeout=60.0)  # so that the bridge waits for it from the first cycle
    rig.lola_sim("--duration", "4")
    rig.bridge("--deadline-ms", "5000")  # a loaded machine slows the chain; it must not make commands late
    code, summary, err = rig.finish("bridge", timeout=120)
    _, sim, _ = rig.finish("sim")
    rig.signal("agent", signal.SIGTERM)
    _, agent, agent_err = rig.finish("agent")
    # LoLA ends the run (its duration): the bridge leaves because the socket closed.
    assert summary["error"] == "LoLA closed the socket" and code == 1
    assert "active" in summary["states"] and summary["interventions"]["bad_commands"] == 0
    assert summary["interventions"]["holds"] == 0 and summary["interventions"]["safe_stops"] == 0
    assert agent["ticks"] > 150 and agent["dropped"] == {}, agent_err[-3000:]
    assert sim["fell"] is None and sim["max_tilt_deg"] < 10.0


def test_the_real_agent_driven_by_a_velocity_walks_a_minute_through_the_bridge_and_survives_pushes(rig):
    """The unchanged agent, told its body is a NAO through LoLA (12 ms, one cycle late) and
    driven by a velocity (no world to ask), walks 60 s of lola-sim's time with its sensor
    noise: pushed 10 N to each side and 15 N forward and back, and turned by a line on its
    standard input. Lockstep, so that what the test sees does not depend on the machine."""
    rig.start("agent", ["agent", "--name", "red", "--role", "pursuer", "--session", rig.session, "--fidelity",
                        "mujoco", "--body", "lola", "--velocity", "0.1,0", "--connect", rig.endpoint],
              stdin=subprocess.PIPE)
    rig.wait_token("agent", "red", timeout=60.0)
    # 0.1 s pushes, each 7 s after the last. Not every onset is survived: a 15 N forward
    # push at 29.0 s, after the two side pushes at 15 and 22 s, tipped the robot over
    # (lola-sim, with and without sensor noise), while at 10.0 s it is survived.
    pushes = {"forward": (10.0, 15.0, 0.0), "left": (17.0, 0.0, 10.0), "right": (24.0, 0.0, -10.0),
              "back": (31.0, -15.0, 0.0)}
    rig.lola_sim("--duration", "60", *(f"--push={t},{fx},{fy},0.1" for t, fx, fy in pushes.values()))
    rig.bridge("--deadline-ms", "5000")  # a loaded machine slows the chain; it must not make commands late
    rig.wait_status(lambda s: s.time > 45.0, timeout=300)
    agent = rig.processes["agent"]
    agent.stdin.write("0.05 0.3\n")  # a person at the keyboard: slower, and turning left
    agent.stdin.flush()
    turned_at = rig.statuses[-1].time
    code, summary, err = rig.finish("bridge", timeout=300)
    _, sim, _ = rig.finish("sim")
    rig.signal("agent", signal.SIGTERM)
    _, agent_summary, agent_err = rig.finish("agent")
    assert summary["error"] == "LoLA closed the socket", err[-3000:]
    counts = summary["interventions"]
    assert (counts["holds"], counts["safe_stops"], counts["falls"], counts["bad_commands"]) == (0, 0, 0, 0)
    assert agent_summary["driven_by"] == "velocity" and agent_summary["queries"]["los"] == 0
    assert agent_summary["dropped"] == {}, agent_err[-3000:]
    assert "velocity from standard input: v 0.050 m/s" in agent_err
    assert sim["fell"] is None and sim["sim_time_s"] >= 60.0 - 0.012
    trace = np.load(rig.trace_path)
    time_s, margin, pose = trace["time"], trace["cop_margin"], trace["base_pose"]

    def cop_inside(start: float, end: float) -> float:
        judged = margin[(time_s >= start) & (time_s < end) & ~np.isnan(margin)]
        assert len(judged) > 100
        return float(np.mean(judged >= 0.002))

    # Undisturbed walking before the first push and after the last: the CoP inside the sole
    # on one foot.
    assert cop_inside(2.0, pushes["forward"][0]) >= 0.99
    assert cop_inside(pushes["back"][0] + 4.0, turned_at) >= 0.99
    # Every push survived, and the walk went on: 4 s after each the CoP is inside again.
    for start, _, _ in pushes.values():
        assert cop_inside(start + 4.0, start + 7.0) >= 0.95
    assert sim["cop_inside_fraction"] >= 0.9
    # It walked forward (0.1 m/s asked, about 0.09 made) and then turned as asked.
    at = {t: int(np.searchsorted(time_s, t)) for t in (1.0, turned_at)}
    assert pose[at[turned_at], 0] - pose[at[1.0], 0] > 0.07 * (turned_at - 1.0)
    heading = np.unwrap([yaw_of_quaternion(q) for q in pose[at[turned_at]:, 3:]])
    assert heading[-1] - heading[0] > 0.4 * 0.3 * (60.0 - turned_at)


def test_the_real_agent_killed_mid_walk_leaves_the_robot_held_then_safely_stopped(rig):
    """The walking agent (driven by a velocity) dies mid-step: the bridge holds the posture
    measured at its first late cycle, then after the watchdog's 0.5 s takes the robot to the
    safe pose, latched; what the robot does meanwhile is lola-sim's truth."""
    rig.start("agent", ["agent", "--name", "red", "--role", "pursuer", "--session", rig.session, "--fidelity",
                        "mujoco", "--body", "lola", "--velocity", "0.1,0", "--connect", rig.endpoint])
    rig.wait_token("agent", "red", timeout=60.0)
    rig.lola_sim("--duration", "12")
    rig.bridge("--deadline-ms", "5000")
    rig.wait_status(lambda s: s.state == "active" and s.time > 5.0, timeout=300)
    rig.signal("agent", signal.SIGKILL)
    code, summary, err = rig.finish("bridge", timeout=300)
    _, sim, _ = rig.finish("sim")
    trace = np.load(rig.trace_path)
    assert summary["error"] == "LoLA closed the socket", err[-3000:]
    assert rig.states()[:4] == ["ramping_up", "active", "holding", "safe_stop"]
    counts = summary["interventions"]
    assert (counts["holds"], counts["safe_stops"]) == (1, 1)
    hold, stop = rig.first("holding", rig.first("active")), rig.first("safe_stop")
    assert stop - hold == 41  # 0.5 s after the last command on time
    target, measured, stiffness = trace["target"], trace["joint_position"], trace["stiffness"]
    encoder_step = 2 * np.pi / 4096  # lola-sim's encoders: the bridge holds what they read
    for row in range(hold + 1, stop + 1):  # held as measured at the first late cycle
        np.testing.assert_allclose(target[row], target[hold + 1], atol=F32)
        np.testing.assert_allclose(target[row], measured[hold], atol=encoder_step)
    np.testing.assert_allclose(target[stop + 1 + RAMP], SAFE, atol=F32)  # then the safe pose
    assert stiffness[-1].max() == pytest.approx(0.3, abs=F32)  # at the safe stiffness, latched
    # Held mid-walk, a foot may be in the air: the truth says whether the robot stood.
    assert sim["fell"] is None, f"held mid-step, the robot fell: {sim['fell']}"


def test_check_mode_never_stiffens_and_a_wrong_accelerometer_sign_is_noticed(rig):
    # This robot's accelerometer reads z as the specific force, not negated as the bridge's
    # default assumes.
    rig.lola_sim("--ideal-sensors", "--accelerometer-signs=-1,1,1", "--start-stiffness", "0", "--hang", "0.45")
    rig.bridge("--check")
    rig.wait_status(lambda s: s.tick > 100)
    rig.signal("bridge", signal.SIGTERM)
    code, summary, err = rig.finish("bridge")
    assert code == 0, err[-3000:]
    lines = rig.printed[:-1]  # what it printed before its summary
    rig.finish("sim")
    trace = np.load(rig.trace_path)
    assert trace["stiffness"].max() == 0.0  # not one joint ever stiffened
    assert {s.state for s in rig.statuses} == {"off"}
    assert len(lines) >= 2 and all(line["chest_button"] is False for line in lines)
    # Hanging upright: the angles say z is up; the misread accelerometer says down.
    assert lines[-1]["expected_from_angles"][2] == pytest.approx(9.81, abs=0.05)
    assert lines[-1]["accelerometer"][2] == pytest.approx(-9.81, abs=0.05)
    assert lines[-1]["battery"]["charge"] == pytest.approx(0.9, abs=0.01)
    assert "check the accelerometer signs" in err
