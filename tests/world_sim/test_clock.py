"""The lockstep and real-time clocks, fed events without any network."""

import threading

import numpy as np
import pytest

from messages import nao
from messages.body import JointCommand
from messages.robot import JOINT_NAMES, N_JOINTS
from world_sim.clock import Arrival, LockstepClock, RealtimeClock

STAND = np.array([nao.STAND_POSE.get(name, 0.0) for name in JOINT_NAMES])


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
    clock.wait()  # returns at once
    outcome = clock.close()
    assert outcome.tick == 0 and outcome.missed == () and outcome.started_missing == ()
    assert clock.answered() == frozenset()  # nobody has answered tick 1, not opened yet
    assert outcome.commands["red"].tick == 0 and outcome.commands["blue"].tick == 0
    stats = clock.stats()
    assert stats["red"]["on_time"] == 1 and stats["red"]["round_trip_ms"]["median"] == pytest.approx(2.0)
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
    assert clock.held("red").joint_position[0] == pytest.approx(STAND[0] + 0.2)  # newest kept
    assert clock.offer(command("red", 1)) is Arrival.STALE  # older than what is held
    assert clock.offer(command("green", 2)) is Arrival.UNKNOWN
    clock.close()
    counts = clock.counts("red")
    assert (counts.on_time, counts.late, counts.missed, counts.duplicate, counts.stale, counts.early) == (1, 1, 2, 1, 1, 1)
    with pytest.raises(ValueError, match="after tick 2"):
        clock.open(2)


class SteppingTime(FakeTime):
    """Time that moves on by ``step`` each time it is read: a wait that keeps looking at
    the clock sees its deadline pass after a known number of looks, whatever the machine."""

    def __init__(self, step: float) -> None:
        super().__init__()
        self.step, self.reads = step, 0

    def __call__(self) -> float:
        self.reads += 1
        self.now += self.step
        return self.now


NEVER_S = 600.0  # a deadline or poll no test waits for: past the test's own timeout


@pytest.mark.timeout(60)
def test_lockstep_wait_wakes_on_the_last_answer():
    """The last answer wakes the wait at once (it does not poll: the poll is longer than
    the test may take, as is the deadline)."""
    clock = LockstepClock(["red", "blue"], deadline_s=NEVER_S)
    clock.open(0)
    clock.offer(command("red", 0))
    threading.Timer(0.02, clock.offer, args=(command("blue", 0),)).start()
    clock.wait(poll=NEVER_S)
    assert clock.complete() and clock.close().missed == ()


@pytest.mark.timeout(60)
def test_lockstep_wait_gives_up_at_the_deadline():
    """Nobody answers: the wait returns once its clock passes the deadline, and the
    robot has missed the tick."""
    now = SteppingTime(0.01)
    clock = LockstepClock(["red"], deadline_s=0.05, clock=now)
    clock.open(0)
    opened_reads = now.reads
    clock.wait(poll=1e-4)
    assert clock.remaining() == 0.0
    assert 5 <= now.reads - opened_reads <= 7  # 0.05 s of 0.01 s looks, give or take the last
    assert clock.close().missed == ("red",)


@pytest.mark.timeout(60)
def test_lockstep_wait_ends_when_asked_to_stop():
    stop = threading.Event()
    stop.set()
    clock = LockstepClock(["red"], deadline_s=NEVER_S)
    clock.open(0)
    clock.wait(stop, poll=NEVER_S)
    assert not clock.complete() and clock.remaining() > 0.0
    threading.Timer(0.05, stop.set).start()
    stop.clear()
    clock.wait(stop, poll=0.01)  # set while waiting: seen at the next poll
    assert stop.is_set() and clock.close().missed == ("red",)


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
