"""An external robot's pose track: what it trusts from its pose source, and when the robot
is lost; the scenario's `external` field; the sensing service with a lost robot."""

import math

import numpy as np
import pytest

from messages.sensing import LineOfSightRequest, ObstacleRequest
from messages.tracking import TrackedPose
from world_sim.external import PoseTrack, TrackLimits
from world_sim.scenario import ScenarioError, scenario_from_mapping
from world_sim.sensing import SensingError, SensingService
from world_sim.oracle import Pose


def tracked(t: float, x: float, y: float = 0.0, yaw: float = 0.0, z: float = 0.3, robot: str = "red") -> TrackedPose:
    return TrackedPose(robot=robot, time=t, base_pose=np.array([x, y, z, math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]),
                       source="test")


def walk(track: PoseTrack, start_source: float, start_world: float, n: int, dt: float = 0.012, speed: float = 0.2):
    for i in range(n):
        assert track.offer(tracked(start_source + i * dt, speed * i * dt), start_world + i * dt) is None


def test_a_steady_stream_is_tracked_on_the_worlds_clock_whatever_the_sources_clock():
    track = PoseTrack("red")
    assert track.lost_reason(0.0) == "red is lost: no pose yet"
    walk(track, start_source=1000.0, start_world=2.0, n=50)  # the source's clock reads 1000 s at the world's 2 s
    assert track.accepted == 50 and track.lost_reason(2.0 + 49 * 0.012) is None
    assert track.last_world_time == pytest.approx(2.0 + 49 * 0.012)
    assert track.pose().x == pytest.approx(0.2 * 49 * 0.012)


def test_a_stream_that_stops_is_lost_after_the_bound_and_found_when_it_resumes():
    track = PoseTrack("red", TrackLimits(stale_s=0.25))
    walk(track, 0.0, 0.0, 10)
    last = 9 * 0.012
    assert track.update(last + 0.25) is None
    reason = track.update(last + 0.26)
    assert reason is not None and "no pose for 0.260 s (bound 0.25 s)" in reason and track.losses == 1
    # It resumes 2 s later, 0.4 m further on: after a loss there is nothing to jump from;
    # found once three poses in a row agree.
    for i in range(3):
        assert track.offer(tracked(last + 2.0 + i * 0.012, 0.6), last + 2.0 + i * 0.012) is None
        assert (track.update(last + 2.0 + i * 0.012) is None) == (i == 2)
    assert track.losses == 1 and track.pose().x == 0.6


def test_a_jump_is_refused_and_the_robot_lost_if_the_source_stays_there():
    track = PoseTrack("red", TrackLimits(stale_s=0.25, max_speed_m_s=1.5, position_slack_m=0.05))
    walk(track, 0.0, 0.0, 10)
    t = 10 * 0.012
    reason = track.offer(tracked(t, 2.0), t)  # 1.98 m in 12 ms
    assert reason is not None and reason.startswith("a jump:") and track.refused["jump"] == 1
    assert track.pose().x == pytest.approx(0.2 * 9 * 0.012)  # the last good pose is kept
    for i in range(1, 20):  # the source stays at the new place: every pose refused, until lost
        assert track.offer(tracked(t + i * 0.012, 2.0), t + i * 0.012) is not None
    lost = track.update(t + 20 * 0.012)
    assert lost is not None and "last refused: a jump" in lost and track.losses == 1
    # Lost, a source that flickers between places stays lost...
    for i in range(20, 30):
        track.offer(tracked(t + i * 0.012, 2.0 if i % 2 else -2.0), t + i * 0.012)
        assert track.update(t + i * 0.012) is not None
    # ...and one that stays at its new place is followed there once three poses agree.
    for i in range(30, 33):
        assert track.offer(tracked(t + i * 0.012, 2.0), t + i * 0.012) is None
    assert track.update(t + 32 * 0.012) is None and track.pose().x == 2.0
    # Turning too fast is a jump as well.
    t2 = t + 33 * 0.012
    assert track.offer(tracked(t2, 2.0, yaw=1.0), t2).startswith("a jump: turned")


def test_a_pose_from_the_future_or_from_the_past_is_refused():
    track = PoseTrack("red", TrackLimits(future_s=0.1))
    walk(track, 0.0, 0.0, 5)
    now = 4 * 0.012
    reason = track.offer(tracked(now + 0.5, 0.0), now)
    assert reason == "from the future: 0.500 s ahead of the world (bound 0.1 s)"
    assert track.offer(tracked(now - 0.024, 0.0), now + 0.012).startswith("its time")
    assert track.offer(tracked(now, 0.0), now + 0.012).startswith("its time")  # the same time again
    assert track.refused == {"backwards": 2, "future": 1, "jump": 0, "other_robot": 0}
    assert track.offer(tracked(now + 0.012, 0.0, robot="blue"), now + 0.012).startswith("a pose of 'blue'")


def test_a_restarted_source_is_taken_again_once_the_robot_is_lost():
    track = PoseTrack("red", TrackLimits(stale_s=0.25))
    walk(track, 50.0, 0.0, 5)
    assert track.offer(tracked(0.0, 0.05), 0.06) is not None  # the clock went back: refused while tracked
    assert track.update(1.0) is not None  # lost by now: the next poses are a restarted source's
    for i in range(3):
        assert track.offer(tracked(0.5 + i * 0.012, 0.05), 1.0 + i * 0.012) is None
    assert track.update(1.024) is None and track.last.time == 0.524


def test_a_fall_is_read_from_the_tracked_torso():
    track = PoseTrack("red")
    track.offer(tracked(0.0, 0.0, z=0.3), 0.0)
    assert track.fall_reason() is None
    track.offer(tracked(0.5, 0.0, z=0.1), 0.5)
    assert "below" in track.fall_reason()
    tilted = TrackedPose(robot="red", time=1.0, base_pose=np.array([0, 0, 0.3, math.cos(0.5), math.sin(0.5), 0, 0]),
                         source="test")  # 57 degrees about x
    track.offer(tilted, 1.0)
    assert "tilted 57 degrees" in track.fall_reason()


def test_limits_are_checked():
    with pytest.raises(ValueError, match="stale_s"):
        TrackLimits(stale_s=0.0)
    with pytest.raises(ValueError, match="position_slack_m"):
        TrackLimits(position_slack_m=-1.0)


SCENARIO = {
    "name": "mixed", "duration_s": 1.0, "capture_radius_m": 0.3,
    "robots": [{"name": "red", "role": "pursuer", "x": -1.0, "y": 0.0, "external": True},
               {"name": "blue", "role": "evader", "x": 0.5, "y": 0.0}],
}


def test_the_scenario_marks_robots_external():
    scenario = scenario_from_mapping(SCENARIO)
    assert scenario.external_robots == ("red",)
    assert [r.name for r in scenario.simulated().robots] == ["blue"]
    bad = {**SCENARIO, "robots": [{**SCENARIO["robots"][0], "external": "yes"}, SCENARIO["robots"][1]]}
    with pytest.raises(ScenarioError, match=r"robots\[0\].external: expected true or false, got str"):
        scenario_from_mapping(bad)


def test_a_lost_robots_questions_are_refused_with_the_reason_and_the_others_do_not_see_it():
    service = SensingService(scenario_from_mapping(SCENARIO))
    service.update(0, 0.0, {"red": Pose(-1.0, 0.0, 0.0), "blue": Pose(0.5, 0.0, math.pi)})
    seen = service.line_of_sight(LineOfSightRequest(robot="blue", tick=0))
    assert seen.visible and seen.target == "red"
    reply, _ = service.answer_newest(LineOfSightRequest(robot="red", tick=123))
    assert reply.tick == 123 and reply.visible  # an external robot's tick, answered from the newest snapshot
    service.update(1, 0.01, {"blue": Pose(0.5, 0.0, math.pi)}, {"red": "red is lost: no pose for 0.3 s"})
    with pytest.raises(SensingError, match="red is lost: no pose for 0.3 s"):
        service.line_of_sight(LineOfSightRequest(robot="red", tick=1))
    with pytest.raises(SensingError, match="red is lost"):
        service.answer_newest(ObstacleRequest(robot="red", tick=124))
    unseen = service.line_of_sight(LineOfSightRequest(robot="blue", tick=1))
    assert not unseen.visible and unseen.target == "red"
    with pytest.raises(ValueError, match="lack robots"):
        service.update(2, 0.02, {"blue": Pose(0.5, 0.0, math.pi)})
