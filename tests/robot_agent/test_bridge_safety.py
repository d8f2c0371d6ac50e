"""The bridge's safety layer as a pure unit, fed cycles: ramps, the watchdog, falls, resets,
the ramp down, and the clamps, each with its counter."""

from __future__ import annotations

import math

import numpy as np
import pytest

from messages import nao
from messages.robot import JOINT_NAMES, N_JOINTS
from robot_agent.bridge.limits import JointLimits
from robot_agent.bridge.safety import SAFE_POSE, Command, Reading, SafetyLayer, SafetySettings

STAND = np.array(nao.stand_pose())
SAFE = np.array([SAFE_POSE.get(name, 0.0) for name in JOINT_NAMES])
LIMITS = JointLimits.from_model()
WEIGHT = 53.0  # N, what a standing NAO's FSRs carry


def reading(position=STAND, stiffness=1.0, roll=0.0, pitch=0.0, force=WEIGHT, chest=False) -> Reading:
    return Reading(position=np.asarray(position, dtype=float), stiffness=np.full(N_JOINTS, float(stiffness)),
                   roll=roll, pitch=pitch, foot_force=force, chest_button=chest)


def command(tick: int, position=STAND, stiffness=1.0) -> Command:
    return Command(tick=tick, position=np.asarray(position, dtype=float), stiffness=np.full(N_JOINTS, float(stiffness))
                   if np.isscalar(stiffness) else np.asarray(stiffness, dtype=float))


class Run:
    """Feeds a layer cycle by cycle and keeps what it sent."""

    def __init__(self, **settings) -> None:
        self.layer = SafetyLayer(SafetySettings(**settings), LIMITS)
        self.tick = -1
        self.sent = []
        self.states = []

    def cycle(self, read: Reading | None = None, cmd: Command | None = None, answer: bool = False):
        self.tick += 1
        if answer:
            cmd = command(self.tick)
        targets = self.layer.step(self.tick, reading() if read is None else read, cmd)
        self.sent.append(targets)
        self.states.append(self.layer.state)
        return targets

    def answered(self, n: int, **kw) -> None:
        for _ in range(n):
            self.cycle(answer=True, **kw)


def test_the_start_ramps_stiffness_from_what_lola_reports_and_blends_into_the_command():
    run = Run()
    hanging = STAND + 0.05  # where the limp robot hangs
    first = run.cycle(reading(hanging, stiffness=0.0), command(0, STAND))
    # Cycle 0: nothing has moved yet, the joints are limp and get their measured angle.
    assert first.stiffness.tolist() == [0.0] * N_JOINTS
    np.testing.assert_array_equal(first.position, hanging)
    for k in range(1, 84):
        out = run.cycle(reading(hanging, stiffness=run.sent[-1].stiffness[0]), command(k, STAND))
        np.testing.assert_allclose(out.stiffness, min(1.0, k / 83), atol=1e-12)
        np.testing.assert_allclose(out.position, hanging + min(1.0, k / 83) * (STAND - hanging), atol=1e-12)
    assert run.states[82] == "ramping_up" and run.states[83] == "active"
    assert run.layer.counters.speed_clamps == 0 and run.layer.counters.holds == 0


def test_on_time_commands_pass_late_ones_hold_the_measured_posture_and_recover():
    run = Run()
    run.answered(90)
    moved = STAND.copy()
    moved[JOINT_NAMES.index("HeadYaw")] = 0.05
    out = run.cycle(cmd=command(run.tick + 1, moved))  # answering this tick: on time
    np.testing.assert_array_equal(out.position, moved)
    run.cycle(cmd=command(run.tick, moved))  # answering the last tick: still on time
    assert run.layer.state == "active"
    sagged = STAND - 0.01
    late = command(run.tick - 1, moved)  # the newest command stays two ticks old: late
    held = [run.cycle(reading(sagged if i == 0 else sagged + 0.1), late) for i in range(10)]
    assert all(s == "holding" for s in run.states[-10:])
    for out in held:  # the posture measured at the first late cycle, not the later readings
        np.testing.assert_array_equal(out.position, sagged)
        assert out.stiffness.tolist() == [1.0] * N_JOINTS
    assert run.layer.counters.holds == 1 and run.layer.counters.late_cycles == 10
    back = run.cycle(cmd=command(run.tick + 1, moved))
    assert run.layer.state == "active"
    np.testing.assert_array_equal(back.position, moved)


def test_the_watchdog_stops_safely_half_a_second_after_the_last_command_on_time_and_latches():
    run = Run()
    run.answered(100)
    last_on_time = run.tick
    for _ in range(60):
        run.cycle()
    first_stop = run.states.index("safe_stop")
    assert first_stop - last_on_time == 42  # 42 × 12 ms ≥ 0.5 s
    assert run.states[last_on_time + 2:first_stop] == ["holding"] * 40
    assert run.layer.counters.safe_stops == 1
    # Latched: commands on time change nothing now. The move to the safe pose takes a
    # second at the held stiffness, then the stiffness falls to the safe one over a second.
    run.answered(83 + 84)
    stop = run.sent[first_stop:]
    np.testing.assert_allclose(stop[83].position, SAFE, atol=1e-12)
    assert all(s.stiffness.max() == 1.0 for s in stop[:84])
    np.testing.assert_allclose(stop[-1].stiffness, 0.3)
    assert set(run.states[first_stop:]) == {"safe_stop"}
    steps = np.abs(np.diff([s.position for s in stop[:84]], axis=0))
    assert (steps <= LIMITS.speed * 0.012 + 1e-12).all()


def test_before_any_command_the_posture_is_held_without_a_watchdog():
    run = Run()
    for _ in range(600):
        run.cycle()
    assert run.states[-1] == "holding" and run.layer.counters.safe_stops == 0
    assert run.layer.command_age == -1


def test_a_tilt_beyond_the_threshold_is_a_fall_latched_until_the_chest_button_is_held():
    run = Run()
    run.answered(100)
    upright_enough = reading(roll=0.0, pitch=math.radians(24.0))
    run.cycle(upright_enough, answer=True)
    assert run.layer.state == "active"
    fallen = reading(roll=0.2, pitch=math.radians(24.0))  # with 0.2 rad of roll: 26.4°, beyond 25°
    out = run.cycle(fallen, answer=True)
    assert run.layer.state == "fallen" and run.layer.counters.falls == 1
    np.testing.assert_allclose(out.stiffness, 0.3)
    for _ in range(100):  # lying there, the agent still commanding: latched, counted once
        out = run.cycle(fallen, answer=True)
    np.testing.assert_allclose(out.position, SAFE, atol=1e-12)
    assert run.layer.counters.falls == 1 and set(run.states[-100:]) == {"fallen"}
    for _ in range(5):  # a short press (60 ms) resets nothing
        run.cycle(reading(chest=True), answer=True)
    run.cycle(reading(), answer=True)
    assert run.layer.state == "fallen"
    for _ in range(8):  # held 0.1 s (8 cycles): reset, and the robot, upright again, ramps up
        run.cycle(reading(chest=True), answer=True)
    assert run.layer.state == "ramping_up" and run.layer.counters.resets == 1
    for _ in range(40):  # still held: once is enough
        run.cycle(reading(chest=True), answer=True)
    assert run.layer.counters.resets == 1


def test_feet_unloaded_after_standing_is_a_fall_but_a_robot_never_stood_is_not():
    run = Run()
    run.answered(100)  # standing: the feet carry the robot
    for _ in range(16):
        run.cycle(reading(force=2.0), answer=True)
    assert run.layer.state == "active"  # 16 cycles < 0.2 s
    run.cycle(reading(force=2.0), answer=True)
    assert run.layer.state == "fallen" and "foot force lost" in run.layer.reason
    hanger = Run()
    for _ in range(300):  # on a hanger from the start: the feet never carried it
        hanger.cycle(reading(force=0.5), answer=True)
    assert hanger.layer.state == "active" and hanger.layer.counters.falls == 0
    unchecked = Run(foot_check=False)
    unchecked.answered(100)
    for _ in range(100):
        unchecked.cycle(reading(force=0.0), answer=True)
    assert unchecked.layer.counters.falls == 0


def test_a_reset_request_resets_a_latched_state_only():
    run = Run()
    run.answered(100)
    run.layer.request_reset()
    run.cycle(answer=True)
    assert run.layer.state == "active" and run.layer.counters.resets == 0
    for _ in range(45):
        run.cycle()
    assert run.layer.state == "safe_stop"
    crouched = reading(SAFE, stiffness=0.3)
    run.layer.request_reset()
    out = run.cycle(crouched)
    assert run.layer.state == "ramping_up" and run.layer.counters.resets == 1
    np.testing.assert_array_equal(out.position, SAFE)  # from where the robot is
    np.testing.assert_allclose(out.stiffness, 0.3)
    for _ in range(100):  # the agent silent since: held, no new safe stop before a command
        run.cycle(crouched)
    assert run.layer.state == "holding" and run.layer.counters.safe_stops == 1


def test_a_stop_moves_to_the_safe_pose_then_ramps_stiffness_to_zero_and_finishes():
    run = Run()
    run.answered(100)
    run.layer.request_stop()
    outs = [run.cycle(answer=True) for _ in range(200)]
    assert run.states[0 + 100] == "ramping_down"
    np.testing.assert_allclose(outs[83].position, SAFE, atol=1e-12)
    assert all(o.stiffness.max() == 1.0 for o in outs[:84])
    ramp = [o.stiffness[0] for o in outs[84:84 + 83]]
    np.testing.assert_allclose(ramp, 1.0 - np.arange(1, 84) / 83, atol=1e-12)
    assert run.layer.finished and run.layer.state == "off"
    assert outs[-1].stiffness.tolist() == [0.0] * N_JOINTS


def test_targets_are_clamped_to_ranges_and_speeds_and_limp_joints_get_their_measured_angle():
    run = Run()
    run.answered(100)
    wild = STAND.copy()
    head, knee, elbow = (JOINT_NAMES.index(n) for n in ("HeadYaw", "LKneePitch", "LElbowYaw"))
    wild[knee] = 3.0  # beyond the knee's range
    wild[head] = 1.0  # a jump of 1 rad in one cycle
    stiffness = np.ones(N_JOINTS)
    stiffness[elbow] = 0.0
    wild[elbow] = 1.5
    measured = STAND.copy()
    measured[elbow] = -0.3
    outs = [run.cycle(reading(measured), command(run.tick + 1, wild, stiffness)) for _ in range(20)]
    assert outs[-1].position[knee] == LIMITS.upper[knee]
    np.testing.assert_allclose(outs[0].position[head], LIMITS.speed[head] * 0.012)
    np.testing.assert_allclose(outs[-1].position[head], 1.0)  # reached after 10 full steps of 0.099 rad
    assert np.abs(np.diff([o.position[head] for o in outs])).max() <= LIMITS.speed[head] * 0.012 + 1e-12
    assert all(o.position[elbow] == -0.3 for o in outs)
    c = run.layer.counters
    # nao-facts: HeadYaw 8.27 rad/s, knee 6.40 rad/s and 2.112528 rad at most. The knee
    # takes longest: floor(1.0125 / 0.0768) = 13 cycles at full speed.
    assert c.speed_clamps == max(math.floor(1.0 / (8.27 * 0.012)), math.floor((2.112528 - 1.1) / (6.40 * 0.012)))
    assert c.limit_clamps == 20 and c.limp_targets == 20


def test_a_cycle_without_a_valid_reading_keeps_the_targets_and_the_watchdog_runs():
    run = Run()
    run.answered(100)
    before = run.sent[-1]
    run.tick += 1
    out = run.layer.step(run.tick, None, command(run.tick))
    np.testing.assert_array_equal(out.position, before.position)
    for _ in range(50):
        run.tick += 1
        run.layer.step(run.tick, None, None)
    assert run.layer.state == "safe_stop"
    with pytest.raises(ValueError, match="ticks only grow"):
        run.layer.step(run.tick, None, None)
