"""The launcher's clock of the session: the world's progress, every `progress_every` ticks,
and the statuses and events it believes against it. Real encoded messages, handed to the
launcher's handlers as its subscribers hand them over (key and payload); the clock's wall
time is the test's."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from deploy.launcher import Launcher, RunOptions
from messages.runtime import TICKS_AHEAD, TickWindow
from messages.telemetry import Status
from messages.world import EpisodeEvent, WorldProgress
from world_sim.process import MAX_PROGRESS_EVERY
from world_sim.scenario import load_scenario

REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / "deploy" / "scenarios" / "open.toml"  # red pursues blue


def options(tmp_path: Path, every: int) -> RunOptions:
    return RunOptions(scenario=load_scenario(SCENARIO), scenario_path=SCENARIO, fidelity="unicycle", out=tmp_path,
                      progress=None, session="clock-1", progress_every=every)


class Frozen:
    """A wall clock that moves only when told."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def launcher(tmp_path: Path, every: int = 10) -> tuple[Launcher, Frozen]:
    made = Launcher(options(tmp_path, every))
    wall = Frozen()
    made.clock = TickWindow(made.options.scenario.control_period_s, clock=wall)
    return made, wall


def progress(made: Launcher, tick: int, distance: float | None = 1.0) -> None:
    made.on_progress(made.keys.world_progress(), WorldProgress(tick=tick, time=tick * 0.01, distance=distance).encode())


def status(made: Launcher, robot: str, tick: int) -> None:
    made.on_status(made.keys.status(robot), Status(
        robot=robot, tick=tick, time=tick * 0.01, role=made.roles[robot], evading=False, commanded_speed=0.1,
        commanded_turn_rate=0.0, heading_error=0.0, tick_ms=1.0, mpc_solve_ms=0.0, qp_fallbacks=0, late_ticks=0,
        missed_ticks=0, fell=False, state="walking").encode())


def event(made: Launcher, tick: int) -> None:
    made.on_event(made.keys.world_events(), EpisodeEvent(kind="deadline_miss", tick=tick, time=tick * 0.01,
                                                          detail="late", robot="red").encode())


@pytest.mark.parametrize("every", [1, 10, 50])
def test_what_the_world_has_reached_since_its_last_progress_is_believed_and_nothing_beyond(tmp_path, every):
    """The world puts the progress of tick k·N before anything of the ticks after it: a
    status or an event up to N ticks past the newest progress (and the transport's slack,
    TICKS_AHEAD) is true, one tick more is not."""
    made, _ = launcher(tmp_path, every)
    for tick in range(0, 3 * every + 1, every):
        progress(made, tick)
    newest = 3 * every
    assert made.clock.floor == newest and made.progress_received == 4
    status(made, "red", newest + every - 1)  # the world is at most here before its next progress
    status(made, "red", newest + every + TICKS_AHEAD)  # the limit itself
    status(made, "blue", newest + every + TICKS_AHEAD + 1)
    event(made, newest + every + TICKS_AHEAD)
    event(made, newest + every + TICKS_AHEAD + 1)
    assert made.refused == {"status from the future": 1, "event from the future": 1}, made.refused
    assert made.metrics.status_summary("red")["status_messages"] == 2
    assert made.metrics.status_summary("blue")["status_messages"] == 0
    assert [e.tick for e in made.events] == [newest + every + TICKS_AHEAD]


def test_the_limit_is_the_launcher_s_own_setting_and_the_clock_moves_only_with_the_progress(tmp_path):
    """Only progress moves the clock, a tick at a time within its window: nothing a status
    or an event says widens what is believed, and a progress off the clock (from the past,
    or too far ahead) is refused and changes nothing."""
    made, wall = launcher(tmp_path, 10)
    progress(made, 0)
    status(made, "red", 10 + TICKS_AHEAD)
    status(made, "red", 10 + TICKS_AHEAD + 1)  # refused: it does not move the clock either
    assert made.refused == {"status from the future": 1} and made.clock.floor == 0
    progress(made, 20, distance=0.5)
    progress(made, 10, distance=0.1)  # from the past
    progress(made, 20 + TICKS_AHEAD + 1, distance=0.1)  # too far ahead
    assert made.refused == {"status from the future": 1, "progress off the clock": 2}, made.refused
    assert (made.clock.floor, made.progress_received) == (20, 2)
    assert made.metrics.latest_time == pytest.approx(0.2) and made.metrics.latest_distance == 0.5
    # Wall time since the newest progress lets the world have gone on (at twice real time).
    wall.now += 0.5
    status(made, "blue", 20 + 10 + TICKS_AHEAD + 100)
    assert made.refused["status from the future"] == 1
    assert made.bad_payloads == 0
    made.on_progress(made.keys.world_progress(), b"\x00not a progress")
    assert made.bad_payloads == 1


def test_the_progress_line_and_the_closest_distance_without_a_track_come_from_the_progress(tmp_path):
    """A world that died wrote no track: the summary's closest distance is the closest any
    progress reported (None where no pair was known)."""
    made, _ = launcher(tmp_path, 10)
    for tick, distance in ((0, 1.2), (10, None), (20, 0.8), (30, 0.9)):
        progress(made, tick, distance)
    assert made.metrics.latest_distance == 0.9 and made.metrics.latest_time == pytest.approx(0.3)
    assert made.metrics.min_distance() == 0.8
    assert made.metrics.pair_distances() == [{"pursuer": "red", "evader": "blue", "min_distance_m": None}]


@pytest.mark.parametrize("every", [0, MAX_PROGRESS_EVERY + 1])
def test_a_progress_period_the_clock_could_not_follow_is_refused(tmp_path, every):
    with pytest.raises(ValueError, match=f"progress_every must be 1 to {MAX_PROGRESS_EVERY} ticks"):
        options(tmp_path, every)



def test_the_simulated_bodies_are_one_tick_late_in_real_time_at_mujoco_unless_told_otherwise(tmp_path):
    """As a NAO's LoLA: the world and the agents get the same delay (the launcher passes
    `body_delay` to both); lockstep and the template fidelities apply commands at once."""
    def delay(**changes) -> int:
        return dataclasses.replace(options(tmp_path, 10), **changes).body_delay

    assert delay(clock="realtime", fidelity="mujoco") == 1
    assert delay(clock="lockstep", fidelity="mujoco") == 0 and delay(clock="realtime", fidelity="lip") == 0
    assert delay(clock="lockstep", fidelity="mujoco", actuation_delay=2) == 2
    assert delay(clock="realtime", fidelity="mujoco", actuation_delay=0) == 0
    with pytest.raises(ValueError, match="actuation_delay must be 0 to 5 ticks"):
        delay(actuation_delay=6)
