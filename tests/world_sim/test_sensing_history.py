"""The sensing service answers a request from the snapshot of the tick it names, even after
the world has stepped on, and refuses ticks it does not hold (world_sim.sensing)."""

import math
import re

import pytest

from messages.sensing import LineOfSightReply, LineOfSightRequest, ObstacleReply, ObstacleRequest
from world_sim.oracle import Pose, SensingOracle
from world_sim.scenario import scenario_from_mapping
from world_sim.sensing import SensingError, SensingService, TickNotHeld

SCENARIO = {
    "name": "history", "duration_s": 1.0, "capture_radius_m": 0.2, "seed": 3,
    "obstacles": [{"kind": "cylinder", "x": 1.0, "y": -0.6, "radius": 0.3}],
    "robots": [{"name": "red", "role": "pursuer", "x": 0.0, "y": 0.0, "yaw": 0.0},
               {"name": "blue", "role": "evader", "x": 2.0, "y": 1.0, "yaw": math.pi}],
    "sensing": {"max_range_m": 1.5, "line_of_sight_rate_hz": 50.0},
}


def poses_at(tick: int) -> dict[str, Pose]:
    """red drives along x and turns; blue stands: every tick's answers differ."""
    return {"red": Pose(0.02 * tick, 0.0, 0.01 * tick), "blue": Pose(2.0, 1.0, math.pi)}


def stepped(service: SensingService, ticks: range) -> SensingService:
    for tick in ticks:
        service.update(tick, tick * 0.01, poses_at(tick))
    return service


def test_a_request_is_answered_from_the_snapshot_of_its_tick_after_the_world_stepped_on():
    scenario = scenario_from_mapping(SCENARIO)
    oracle = SensingOracle(scenario.obstacles)
    fov = scenario.field_of_view("red")
    service = stepped(SensingService(scenario), range(4))
    asked_early = (service.line_of_sight(LineOfSightRequest(robot="red", tick=3)),
                   service.closest_obstacle(ObstacleRequest(robot="red", tick=3)))
    stepped(service, range(4, 20))  # the world moves on before the next question about tick 3
    sight = service.line_of_sight(LineOfSightRequest(robot="red", tick=3))
    obstacle = service.closest_obstacle(ObstacleRequest(robot="red", tick=3))
    assert (sight, obstacle) == asked_early  # the same answer whenever it is asked
    # The obstacle as at tick 3; the line of sight as the 50 Hz camera saw it at tick 2.
    assert obstacle.tick == 3 and obstacle.time == pytest.approx(0.03)
    expected = oracle.closest_obstacle(poses_at(3)["red"], fov, 1.5)
    assert obstacle.found and obstacle.range == pytest.approx(expected.range)
    assert obstacle.bearing == pytest.approx(expected.bearing)
    assert sight.tick == 2 and sight.time == pytest.approx(0.02)
    camera = oracle.line_of_sight(poses_at(2)["red"], poses_at(2)["blue"], fov, False)
    assert sight.visible and sight.bearing == pytest.approx(camera.bearing)
    # And the newest tick is answered from its own snapshot, not from an older one.
    newest = service.closest_obstacle(ObstacleRequest(robot="red", tick=19))
    assert newest.tick == 19 and newest.range == pytest.approx(oracle.closest_obstacle(poses_at(19)["red"], fov, 1.5).range)
    assert service.line_of_sight(LineOfSightRequest(robot="red", tick=19)).tick == 18


def test_ticks_outside_the_history_are_refused_with_the_ticks_held():
    scenario = scenario_from_mapping(SCENARIO)
    service = SensingService(scenario, history_ticks=5)
    assert service.held_ticks() is None
    with pytest.raises(SensingError, match="not begun"):
        service.closest_obstacle(ObstacleRequest(robot="red", tick=0))
    stepped(service, range(10))
    assert service.held_ticks() == (5, 9)
    with pytest.raises(TickNotHeld, match=r"tick 4 is no longer held: the world holds ticks 5\.\.9"):
        service.closest_obstacle(ObstacleRequest(robot="red", tick=4))
    with pytest.raises(TickNotHeld, match=r"tick 10 is not reached yet: the world holds ticks 5\.\.9"):
        service.line_of_sight(LineOfSightRequest(robot="red", tick=10))
    assert issubclass(TickNotHeld, SensingError)  # the world process answers both with an error reply
    assert service.closest_obstacle(ObstacleRequest(robot="red", tick=5)).tick == 5


def test_a_camera_measurement_outlives_the_tick_it_was_taken_at_in_the_history():
    scenario = scenario_from_mapping(dict(SCENARIO, sensing=dict(SCENARIO["sensing"], line_of_sight_rate_hz=25.0)))
    service = stepped(SensingService(scenario, history_ticks=1), range(7))  # camera at ticks 0 and 4
    assert service.held_ticks() == (6, 6)
    assert service.line_of_sight(LineOfSightRequest(robot="red", tick=6)).tick == 4


def test_ticks_must_increase_and_the_history_must_hold_a_tick():
    scenario = scenario_from_mapping(SCENARIO)
    service = stepped(SensingService(scenario), range(3))
    with pytest.raises(ValueError, match="tick 2 after tick 2"):
        service.update(2, 0.02, poses_at(2))
    with pytest.raises(ValueError, match="history_ticks"):
        SensingService(scenario, history_ticks=0)


def test_answers_computed_ahead_are_the_answers_asked_for_and_are_computed_once():
    """`prepare` (the world loop, before the questions come) and `answer` (the query
    handler) give the same replies as asking cold, noise included, and the same bytes as
    encoding them; a prepared reply is looked up, not measured again."""
    noisy = dict(SCENARIO, sensing=dict(SCENARIO["sensing"], bearing_noise_std_rad=0.05, range_noise_std_m=0.02))
    scenario = scenario_from_mapping(noisy)
    cold = stepped(SensingService(scenario), range(12))
    ahead = SensingService(scenario)
    measured, looked = [], []
    original = ahead._measure_line_of_sight
    ahead._measure_line_of_sight = lambda *args: measured.append(args[0]) or original(*args)
    closest = ahead.oracle.closest_obstacle
    ahead.oracle.closest_obstacle = lambda *args: looked.append(args[0]) or closest(*args)
    for tick in range(12):
        ahead.update(tick, tick * 0.01, poses_at(tick))
        if tick % 2 == 0:
            before = len(looked)
            ahead.prepare(tick, line_of_sight=("red", "blue", "nobody"), obstacle=("red", "blue", "nobody"))
            assert len(looked) == before + 2  # red's and blue's obstacle replies, computed here
    ahead.prepare(99, line_of_sight=("red",))  # a tick not held: nothing to do
    for tick in range(2, 12):
        for robot in ("red", "blue"):
            for request in (LineOfSightRequest(robot=robot, tick=tick), ObstacleRequest(robot=robot, tick=tick)):
                reply, payload = ahead.answer(request)
                expected = (cold.line_of_sight(request) if isinstance(request, LineOfSightRequest)
                            else cold.closest_obstacle(request))
                assert reply == expected and payload == expected.encode()
                assert ahead.answer(request)[1] is payload  # held, not encoded again
    # Once per camera measurement and asker, whether prepared or asked for; the obstacle
    # once per tick and asker (ticks 0 and 2..11: tick 1 was neither prepared nor asked).
    assert sorted(measured) == sorted(["red", "blue"] * 6)
    assert len(looked) == 2 * len([0, *range(2, 12)])
    with pytest.raises(SensingError, match="no robot"):
        ahead.answer(ObstacleRequest(robot="nobody", tick=5))


def three_robots(blue: tuple[float, float], red: tuple[float, float], green: tuple[float, float], **sensing) -> dict:
    return dict(SCENARIO, obstacles=[], sensing=dict(max_range_m=10.0, **sensing), robots=[
        {"name": "red", "role": "pursuer", "x": red[0], "y": red[1], "yaw": 0.0},
        {"name": "green", "role": "pursuer", "x": green[0], "y": green[1], "yaw": 0.0},
        {"name": "blue", "role": "evader", "x": blue[0], "y": blue[1], "yaw": 0.0}])


@pytest.mark.parametrize("red, green, nearest", [
    ((1.0, 0.3), (2.0, 0.1), "red"),  # red nearer, though green is nearer across
    ((0.5, 1.0), (1.0, 0.2), "green"),  # green nearer, though red is nearer along
])
def test_the_evader_looks_for_the_nearest_pursuer_it_sees(red, green, nearest):
    """Two pursuers, both in view (a full circle, no obstacles), offsets from blue at
    (5, -3): the line of sight is to the nearer, by Euclidean distance in the plane."""
    bx, by = 5.0, -3.0
    place = lambda offset: (bx + offset[0], by + offset[1])  # noqa: E731
    mapping = three_robots((bx, by), place(red), place(green))
    service = SensingService(scenario_from_mapping(mapping))
    service.update(0, 0.0, {r["name"]: Pose(r["x"], r["y"], r["yaw"]) for r in mapping["robots"]})
    reply = service.line_of_sight(LineOfSightRequest(robot="blue", tick=0))
    offset = red if nearest == "red" else green
    assert reply.visible and reply.target == nearest
    assert reply.range == pytest.approx(math.hypot(*offset), abs=1e-12)
    assert reply.bearing == pytest.approx(math.atan2(offset[1], offset[0]), abs=1e-12)


NOISE_TICKS = 400


@pytest.mark.parametrize("bearing_std, range_std", [(0.05, 0.0), (0.0, 0.1), (0.05, 0.1)])
def test_each_noise_is_applied_with_its_own_std_and_only_where_configured(bearing_std, range_std):
    """The evader 2 m straight behind the pursuer: the exact bearing is 0 and the exact
    range 2 m, so every reply's error is its noise. Over 400 ticks each error has the
    configured spread (within 20 %, from 400 draws) and is exactly 0 where its std is 0."""
    mapping = dict(SCENARIO, obstacles=[], sensing=dict(max_range_m=10.0, bearing_noise_std_rad=bearing_std,
                                                        range_noise_std_m=range_std), robots=[
        {"name": "red", "role": "pursuer", "x": -2.0, "y": 0.0, "yaw": 0.0},
        {"name": "blue", "role": "evader", "x": 0.0, "y": 0.0, "yaw": math.pi}])
    service = SensingService(scenario_from_mapping(mapping), history_ticks=NOISE_TICKS)
    poses = {"red": Pose(-2.0, 0.0, 0.0), "blue": Pose(0.0, 0.0, math.pi)}
    bearings, ranges = [], []
    for tick in range(NOISE_TICKS):
        service.update(tick, tick * 0.01, poses)
        reply = service.line_of_sight(LineOfSightRequest(robot="blue", tick=tick))
        assert reply.visible and reply.tick == tick  # no camera rate: measured every tick
        bearings.append(reply.bearing)
        ranges.append(reply.range - 2.0)
    for errors, std in ((bearings, bearing_std), (ranges, range_std)):
        spread = math.sqrt(sum(e * e for e in errors) / len(errors))
        if std == 0.0:
            assert spread == pytest.approx(0.0, abs=1e-12)
        else:
            assert 0.8 * std < spread < 1.2 * std, (std, spread)


def test_a_camera_as_fast_as_the_control_loop_measures_every_tick():
    scenario = scenario_from_mapping(dict(SCENARIO, sensing=dict(SCENARIO["sensing"], line_of_sight_rate_hz=100.0)))
    service = stepped(SensingService(scenario), range(5))
    assert service.hold_ticks == 1
    assert [service.line_of_sight(LineOfSightRequest(robot="red", tick=t)).tick for t in range(5)] == list(range(5))


def test_a_camera_measures_again_on_its_ticks_or_once_its_period_has_passed_when_ticks_are_skipped():
    """A 50 Hz camera (every 2nd tick) fed ticks 1, 3, 4, 7: the first tick is measured,
    3 because 2 ticks passed, 4 because it is a camera tick, 7 because 3 ticks passed;
    8 is a camera tick again, 9 holds 8's measurement."""
    scenario = scenario_from_mapping(SCENARIO)  # line_of_sight_rate_hz = 50
    service = SensingService(scenario)
    measured = {}
    for tick in (1, 3, 4, 7, 8, 9):
        service.update(tick, tick * 0.01, poses_at(tick))
        measured[tick] = service.line_of_sight(LineOfSightRequest(robot="red", tick=tick)).tick
    assert measured == {1: 1, 3: 3, 4: 4, 7: 7, 8: 8, 9: 8}


def test_the_services_errors_say_what_is_wrong():
    scenario = scenario_from_mapping(SCENARIO)
    service = SensingService(scenario)
    with pytest.raises(SensingError, match=r"^the episode has not begun: no measurement yet$"):
        service.line_of_sight(LineOfSightRequest(robot="red", tick=0))
    with pytest.raises(ValueError, match=r"^poses lack robots \['blue'\]$"):
        service.update(0, 0.0, {"red": Pose(0.0, 0.0, 0.0)})
    alone = dict(SCENARIO, robots=[{"name": "red", "role": "pursuer", "x": 0.0, "y": 0.0, "yaw": 0.0},
                                   {"name": "green", "role": "pursuer", "x": 1.0, "y": 1.0, "yaw": 0.0}])
    lonely = SensingService(scenario_from_mapping(alone))
    lonely.update(0, 0.0, {"red": Pose(0.0, 0.0, 0.0), "green": Pose(1.0, 1.0, 0.0)})
    with pytest.raises(SensingError, match=r"^red has no opponent in this scenario$"):
        lonely.line_of_sight(LineOfSightRequest(robot="red", tick=0))


def toward(asker: Pose, x: float, y: float) -> float:
    """The bearing of the point (x, y) in the asker's frame, in [-π, π]."""
    return math.remainder(math.atan2(y - asker.y, x - asker.x) - asker.yaw, 2 * math.pi)


def test_the_newest_snapshot_answers_a_question_that_names_the_askers_own_tick():
    """`answer_newest` (an external robot's question, whose tick is its body's): the reply
    of the world's newest snapshot, the line of sight as the 50 Hz camera last saw it,
    naming the asked tick; its bytes are that reply's. `newest_time` is that snapshot's."""
    service = SensingService(scenario_from_mapping(SCENARIO))
    assert service.newest_time() is None
    for request in (LineOfSightRequest(robot="red", tick=7), ObstacleRequest(robot="red", tick=7)):
        with pytest.raises(SensingError, match=r"^the episode has not begun: no measurement yet$"):
            service.answer_newest(request)
    stepped(service, range(6))  # newest tick 5; the camera measured at tick 4
    assert service.newest_time() == 5 * 0.01
    camera, now, blue = poses_at(4)["red"], poses_at(5)["red"], poses_at(4)["blue"]

    sight, payload = service.answer_newest(LineOfSightRequest(robot="red", tick=1234))
    assert isinstance(sight, LineOfSightReply) and LineOfSightReply.decode(payload) == sight
    assert (sight.robot, sight.target, sight.tick, sight.time) == ("red", "blue", 1234, 4 * 0.01)
    assert sight.visible and sight.range is None  # a pursuer is told no range
    assert sight.bearing == pytest.approx(toward(camera, blue.x, blue.y), abs=1e-12)

    seen, payload = service.answer_newest(LineOfSightRequest(robot="blue", tick=3))
    assert LineOfSightReply.decode(payload) == seen
    assert (seen.robot, seen.target, seen.tick, seen.visible) == ("blue", "red", 3, True)
    assert seen.range == pytest.approx(math.hypot(camera.x - blue.x, camera.y - blue.y), abs=1e-12)
    assert seen.bearing == pytest.approx(toward(blue, camera.x, camera.y), abs=1e-12)

    # The obstacle as at the newest tick: the cylinder at (1, -0.6), radius 0.3, in full view.
    obstacle, payload = service.answer_newest(ObstacleRequest(robot="red", tick=77))
    assert isinstance(obstacle, ObstacleReply) and ObstacleReply.decode(payload) == obstacle
    assert (obstacle.robot, obstacle.tick, obstacle.time, obstacle.found) == ("red", 77, 5 * 0.01, True)
    assert obstacle.range == pytest.approx(math.hypot(1.0 - now.x, -0.6 - now.y) - 0.3, abs=1e-12)
    assert obstacle.bearing == pytest.approx(toward(now, 1.0, -0.6), abs=1e-12)

    stepped(service, range(6, 9))  # the world steps on: the newest is tick 8 now
    later = poses_at(8)["red"]
    assert service.newest_time() == 8 * 0.01
    obstacle, _ = service.answer_newest(ObstacleRequest(robot="red", tick=78))
    assert (obstacle.tick, obstacle.time) == (78, 8 * 0.01)
    assert obstacle.range == pytest.approx(math.hypot(1.0 - later.x, -0.6 - later.y) - 0.3, abs=1e-12)
    with pytest.raises(SensingError, match=r"^no robot 'nobody' in this episode$"):
        service.answer_newest(ObstacleRequest(robot="nobody", tick=78))


def test_a_lost_robot_is_refused_with_the_reason_and_not_seen_by_the_others():
    """red and green pursue blue; red (the nearer) is lost at tick 1, both at tick 2. A lost
    robot's questions are refused with the world's reason (prepared replies skip it);
    blue looks past a lost pursuer to the one it still sees, and with every pursuer lost
    it is told it sees nobody, naming the scenario's first pursuer."""
    mapping = three_robots((0.0, 0.0), (1.0, 0.0), (0.0, 3.0))
    service = SensingService(scenario_from_mapping(mapping))
    poses = {r["name"]: Pose(r["x"], r["y"], r["yaw"]) for r in mapping["robots"]}
    red_lost = "red is lost: no pose for 0.3 s"
    service.update(0, 0.0, poses)
    assert service.line_of_sight(LineOfSightRequest(robot="blue", tick=0)).target == "red"
    service.update(1, 0.01, {"green": poses["green"], "blue": poses["blue"]}, {"red": red_lost})
    service.prepare(1, line_of_sight=("red", "green", "blue"), obstacle=("red", "green", "blue"))
    with pytest.raises(SensingError, match=f"^{re.escape(red_lost)}$"):
        service.line_of_sight(LineOfSightRequest(robot="red", tick=1))
    with pytest.raises(SensingError, match=f"^{re.escape(red_lost)}$"):
        service.closest_obstacle(ObstacleRequest(robot="red", tick=1))
    seen = service.line_of_sight(LineOfSightRequest(robot="blue", tick=1))
    assert (seen.target, seen.visible) == ("green", True)
    assert seen.range == pytest.approx(3.0, abs=1e-12) and seen.bearing == pytest.approx(math.pi / 2, abs=1e-12)
    assert service.line_of_sight(LineOfSightRequest(robot="green", tick=1)).visible

    service.update(2, 0.02, {"blue": poses["blue"]}, {"red": red_lost, "green": "green is lost: it stopped"})
    alone = service.line_of_sight(LineOfSightRequest(robot="blue", tick=2))
    assert alone == LineOfSightReply(robot="blue", target="red", tick=2, time=0.02,
                                     visible=False, bearing=None, range=None)
    with pytest.raises(SensingError, match="^green is lost: it stopped$"):
        service.answer(ObstacleRequest(robot="green", tick=2))
