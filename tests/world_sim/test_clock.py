"""The lockstep and real-time clocks, fed events without any network."""

import numpy as np
import pytest

from messages import nao
from messages.body import JointCommand
from messages.robot import N_JOINTS
from world_sim.clock import Arrival, LockstepClock, RealtimeClock

STAND = np.array(nao.stand_pose())


def command(robot: str, tick: int, offset: float = 0.0) -> JointCommand:
    return JointCommand(robot=robot, tick=tick, joint_position=STAND + offset,
                        joint_velocity=np.zeros(N_JOINTS), stiffness=np.ones(N_JOINTS))


class FakeTime:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_lockstep_completes_when_everyone_answered_and_measures_the_round_trip():
    now = FakeTime()
    clock = LockstepClock(["red", "blue"], deadline_s=0.05, clock=now)
    clock.open(0)
    assert not clock.complete() and clock.remaining() == pytest.approx(0.05)
    now.now += 0.002
    assert clock.offer(command("red", 0)) is Arrival.ON_TIME
    assert not clock.complete() and clock.answered() == {"red"}
    now.now += 0.001
    assert clock.offer(command("blue", 0)) is Arrival.ON_TIME
    assert clock.complete()
    outcome = clock.close()
    assert outcome.tick == 0 and outcome.missed == () and outcome.started_missing == ()
    assert clock.answered() == frozenset()  # nobody has answered tick 1, not opened yet
    assert outcome.commands["red"].tick == 0 and outcome.commands["blue"].tick == 0
    stats = clock.stats()
    assert stats["red"]["on_time"] == 1 and stats["red"]["round_trip_ms"]["p50"] == pytest.approx(2.0)
    assert stats["blue"]["round_trip_ms"]["max"] == pytest.approx(3.0)


def test_lockstep_holds_the_last_command_for_a_robot_that_misses():
    now = FakeTime()
    clock = LockstepClock(["red", "blue"], deadline_s=0.01, clock=now)
    clock.open(0)
    first = command("blue", 0, 0.1)
    clock.offer(command("red", 0))
    clock.offer(first)
    clock.close()
    for tick in (1, 2):
        clock.open(tick)
        clock.offer(command("red", tick))
        now.now += 0.02
        assert clock.remaining() == 0.0
        outcome = clock.close()
        assert outcome.missed == ("blue",) and outcome.commands["blue"] is first
        assert outcome.started_missing == (("blue",) if tick == 1 else ())  # a streak is reported once
    assert clock.counts("blue").missed == 2 and clock.counts("red").missed == 0


def test_lockstep_late_early_duplicate_and_stale_commands():
    now = FakeTime()
    clock = LockstepClock(["red"], deadline_s=0.01, clock=now)
    clock.open(0)
    assert clock.offer(command("red", 1)) is Arrival.EARLY  # tick 1 is not published yet
    clock.close()  # red missed tick 0
    assert clock.offer(command("red", 0)) is Arrival.LATE  # tick 0 was stepped already
    assert clock.held("red").tick == 0  # but it is the newest wish: held for tick 1
    clock.open(1)
    outcome = clock.close()
    assert outcome.missed == ("red",) and outcome.commands["red"].tick == 0
    clock.open(2)
    assert clock.offer(command("red", 2)) is Arrival.ON_TIME
    assert clock.offer(command("red", 2, 0.2)) is Arrival.DUPLICATE
    assert clock.held("red").joint_position[0] == pytest.approx(STAND[0])  # refused: the first answer stands
    assert clock.offer(command("red", 1)) is Arrival.STALE  # older than what is held
    assert clock.offer(command("green", 2)) is Arrival.UNKNOWN
    clock.close()
    assert clock.offer(command("red", 2, 0.3)) is Arrival.DUPLICATE  # late, but tick 2 was answered
    assert clock.held("red").joint_position[0] == pytest.approx(STAND[0])
    counts = clock.counts("red")
    assert (counts.on_time, counts.late, counts.missed, counts.duplicate, counts.stale, counts.early) == (1, 1, 2, 2, 1, 1)
    with pytest.raises(ValueError, match="after tick 2"):
        clock.open(2)


def test_realtime_keeps_to_the_wall_clock_and_uses_the_newest_command():
    now = FakeTime()
    clock = RealtimeClock(["red"], period_s=0.01, clock=now)
    clock.open(0)
    assert clock.remaining() == pytest.approx(0.01)
    assert not clock.complete()  # real time never steps early
    now.now += 0.004
    assert clock.remaining() == pytest.approx(0.006)
    assert clock.close().missed == ("red",)
    now.now += 0.007  # stepping overran the slot a little
    clock.open(1)
    assert clock.remaining() == pytest.approx(0.009)  # the schedule stays anchored at tick 0
    assert clock.offer(command("red", 0)) is Arrival.ON_TIME  # any newer command is used
    assert clock.offer(command("red", 1)) is Arrival.ON_TIME
    assert clock.offer(command("red", 0)) is Arrival.STALE
    assert clock.offer(command("red", 2)) is Arrival.EARLY
    outcome = clock.close()
    assert outcome.missed == () and outcome.commands["red"].tick == 1
    assert clock.offer(command("red", 1)) is Arrival.DUPLICATE
    now.now += 1.0  # the machine stalled for a second: re-anchor rather than rush 100 ticks
    clock.open(2)
    assert clock.reanchors == 1 and clock.remaining() == pytest.approx(0.01)
    clock.close()
    now.now += 0.01
    clock.open(3)
    assert clock.remaining() == pytest.approx(0.01)


def test_with_a_one_tick_delay_real_time_applies_each_answer_a_tick_later_and_gives_it_two_periods():
    """LoLA's delay: tick k is stepped with the answer to tick k - 1, which may come as late
    as the end of tick k's slot, two periods after its sensors went out."""
    now = FakeTime()
    clock = RealtimeClock(["red"], period_s=0.01, clock=now, delay_ticks=1)
    clock.open(0)
    assert clock.offer(command("red", 0)) is Arrival.ON_TIME
    outcome = clock.close()
    assert outcome.commands["red"] is None and outcome.missed == ()  # tick 0: nothing answers tick -1
    now.now += 0.01
    clock.open(1)
    now.now += 0.009  # the answer to tick 1 is slow: it comes after tick 1 is stepped
    outcome = clock.close()
    assert outcome.commands["red"].tick == 0 and outcome.missed == ()  # tick 1 steps with tick 0's answer
    now.now += 0.001
    clock.open(2)
    now.now += 0.008
    assert clock.offer(command("red", 1)) is Arrival.ON_TIME  # 18 ms after its sensors: still in time
    outcome = clock.close()
    assert outcome.commands["red"].tick == 1 and outcome.missed == ()
    assert clock.stats()["red"]["round_trip_ms"]["max"] == pytest.approx(18.0)
    now.now += 0.002
    clock.open(3)
    assert clock.offer(command("red", 3)) is Arrival.ON_TIME  # quick: it waits its turn
    outcome = clock.close()
    assert outcome.commands["red"].tick == 1 and outcome.missed == ("red",)  # tick 2's answer never came
    assert outcome.started_missing == ("red",)
    now.now += 0.01
    clock.open(4)
    outcome = clock.close()
    assert outcome.commands["red"].tick == 3 and outcome.missed == ()
    assert clock.counts("red").missed == 1 and clock.counts("red").on_time == 3


def test_with_a_delay_lockstep_still_waits_for_the_open_tick_and_steps_with_the_answer_delay_ticks_old():
    now = FakeTime()
    clock = LockstepClock(["red", "blue"], deadline_s=0.05, clock=now, delay_ticks=2)
    applied = []
    for tick in range(5):
        clock.open(tick)
        clock.offer(command("red", tick))
        assert not clock.complete()  # blue has not answered the open tick
        if tick != 3:
            clock.offer(command("blue", tick))
            assert clock.complete()
        outcome = clock.close()
        applied.append({robot: None if c is None else c.tick for robot, c in outcome.commands.items()})
        assert outcome.missed == ()  # blue's tick 3 is not due before tick 5
    assert applied == [{"red": None, "blue": None}, {"red": None, "blue": None}, {"red": 0, "blue": 0},
                       {"red": 1, "blue": 1}, {"red": 2, "blue": 2}]
    clock.open(5)
    clock.offer(command("red", 5))
    assert clock.close().missed == ("blue",) and clock.counts("blue").missed == 1  # its tick 3 never came
    for bad in (-1, 6, 1.0, True):
        with pytest.raises(ValueError, match="delay_ticks must be a whole number"):
            RealtimeClock(["red"], period_s=0.01, delay_ticks=bad)


def test_the_world_s_largest_delay_is_the_largest_a_controller_can_be_told():
    from robot_agent.params.walking import MAX_ACTUATION_DELAY
    from world_sim.clock import MAX_DELAY_TICKS

    assert MAX_DELAY_TICKS == MAX_ACTUATION_DELAY
