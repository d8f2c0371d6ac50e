"""The world with an external robot, for real: a router on loopback (in this process), the
world as a subprocess (unicycle fidelity, lockstep), and this test playing the simulated
evader's agent and the external pursuer's pose source, which stops, resumes, jumps and
comes from the future. Each fault leaves the pursuer lost, its questions refused with the
reason, and the episode going on."""

import json
import math
import time

import numpy as np
import zenoh

from messages.keys import Keys
from messages.schema import EpisodeEvent, LineOfSightReply, LineOfSightRequest, ObstacleRequest, WorldState
from messages.template import BodyVelocityCommand, TemplateSensors
from messages.tracking import TrackedPose
from loopback import client, router  # noqa: F401 - router is a fixture
from test_world_process import ask, finish, kill_if_running, start_world

PERIOD = 0.01
N_TICKS = 200
SOURCE_CLOCK = 500.0  # the tracker's clock at the world's tick 0
SCENARIO = f"""
name = "external-test"
duration_s = {N_TICKS * PERIOD}
capture_radius_m = 0.3

[[robots]]
name = "red"
role = "pursuer"
x = -1.0
y = 0.0
external = true

[[robots]]
name = "blue"
role = "evader"
x = 0.5
y = 0.0
yaw = 3.141592653589793
"""


def phase(tick: int) -> str:
    """What red's pose source does at each world tick."""
    if 30 <= tick < 70:
        return "silent"
    if 100 <= tick < 140:
        return "jumped"  # 2 m aside: a tracker's mix-up
    if tick >= 160:
        return "future"  # its clock 5 s ahead (lockstep refuses beyond 3 s)
    return "steady"


def red_pose(tick: int) -> TrackedPose:
    kind = phase(tick)
    x = -1.0 + 0.1 * tick * PERIOD
    y = (2.0 if tick % 2 else -2.0) if kind == "jumped" else 0.0  # flickering between two wrong places
    t = SOURCE_CLOCK + tick * PERIOD + (5.0 if kind == "future" else 0.0)
    return TrackedPose(robot="red", time=t, base_pose=np.array([x, y, 0.3, 1.0, 0.0, 0.0, 0.0]), source="test")


def test_an_external_robots_pose_faults_leave_it_lost_with_the_reason_and_the_episode_goes_on(tmp_path, router):
    path = tmp_path / "external.toml"
    path.write_text(SCENARIO)
    keys = Keys("exttest")
    session = client(router)
    world = None
    try:
        states: dict[int, WorldState] = {}
        events: list[EpisodeEvent] = []
        session.declare_subscriber(keys.world_state(), lambda s: states.__setitem__(
            (state := WorldState.decode(s.payload.to_bytes())).tick, state))
        session.declare_subscriber(keys.world_events(), lambda s: events.append(EpisodeEvent.decode(s.payload.to_bytes())))
        sensors = session.declare_subscriber(keys.sensors("blue"), zenoh.handlers.FifoChannel(1024))
        command = session.declare_publisher(keys.command("blue"))
        pose = session.declare_publisher(keys.pose("red"))
        tokens = [session.liveliness().declare_token(keys.liveliness("agent", r)) for r in ("red", "blue")]  # noqa: F841
        world = start_world(path, keys.session, router, "--fidelity", "unicycle", "--deadline-ms", "60")
        # Before tick 0 the world waits for a first pose of red, as for the agents.
        while True:
            pose.put(red_pose(0).encode())
            sample = sensors.try_recv()
            if sample is not None:
                break
            if world.poll() is not None:
                raise AssertionError(world.communicate()[1][-3000:])
            time.sleep(0.05)
        answers: dict[int, tuple[list, list]] = {}
        blue_sees: dict[int, LineOfSightReply] = {}
        tick = TemplateSensors.decode(sample.payload.to_bytes()).tick
        while tick < N_TICKS - 1:
            if phase(tick + 1) != "silent":  # the next tick's pose, there before the world looks for it
                pose.put(red_pose(tick + 1).encode())
            if tick in (20, 60, 90, 130, 150, 190):
                answers[tick] = ask(session, keys.los_query("red"), LineOfSightRequest(robot="red", tick=1000 + tick).encode())
                oks, _ = ask(session, keys.los_query("blue"), LineOfSightRequest(robot="blue", tick=tick).encode())
                blue_sees[tick] = LineOfSightReply.decode(oks[0])
                _, refused = ask(session, keys.obstacle_query("red"), ObstacleRequest(robot="red", tick=1000 + tick).encode())
                answers[tick] = (*answers[tick], refused)
            command.put(BodyVelocityCommand(robot="blue", tick=tick, v=0.0, omega=0.0).encode())
            tick = next_tick(sensors, world)
        code, out, err = finish(world, timeout=60)
        world = None
    finally:
        kill_if_running(world)
        session.close()
    summary = world_summary(code, out, err)
    assert summary["end"] == "duration", summary

    # Tracked: red's question is answered, naming its own tick; blue sees red.
    for t in (20, 90, 150):
        oks, errors, _ = answers[t]
        reply = LineOfSightReply.decode(oks[0])
        assert not errors and reply.tick == 1000 + t and reply.visible and reply.target == "blue"
        assert blue_sees[t].visible and blue_sees[t].target == "red"
    # Lost: refused with the reason; blue does not see it.
    reasons = {60: "no pose for", 130: "last refused: a jump", 190: "last refused: from the future"}
    for t, why in reasons.items():
        oks, errors, refused = answers[t]
        assert not oks and len(errors) == 1 and errors[0].startswith("red is lost:") and why in errors[0], errors
        assert len(refused) == 1 and refused[0].startswith("red is lost:") and why in refused[0]
        assert not blue_sees[t].visible
    lost = [e for e in events if e.kind == "pose_lost"]
    found = [e for e in events if e.kind == "pose_found"]
    assert [e.robot for e in lost] == ["red"] * 3 and len(found) == 2, [(e.kind, e.tick, e.detail) for e in events]
    # The stream stopped at tick 30: lost once 0.25 s had passed without a pose.
    assert 30 + 23 <= lost[0].tick <= 30 + 27 and 71 <= found[0].tick <= 74
    assert "a jump" in lost[1].detail and "from the future" in lost[2].detail
    external = summary["external"]["red"]
    assert external["losses"] == 3 and external["refused"]["jump"] >= 20 and external["refused"]["future"] >= 20
    assert external["lost_at_end"].startswith("red is lost")
    assert summary["dropped"]["pose"] == sum(external["refused"].values())
    # The world state draws red where its source put it while tracked, its last pose while lost.
    red_at = lambda t: next(r for r in states[t].robots if r.name == "red").base_pose  # noqa: E731
    assert np.allclose(red_at(20)[:2], [-1.0 + 0.1 * 20 * PERIOD, 0.0])
    assert np.allclose(red_at(120)[:2], red_at(99)[:2])  # the jumped poses were refused
    assert {r.name for r in states[150].robots} == {"red", "blue"}
    assert not any(e.kind == "capture" for e in events)
    assert math.isclose(summary["sim_time_s"], N_TICKS * PERIOD, abs_tol=1e-6)



def world_summary(code: int, out: str, err: str) -> dict:
    """The summary a world that ended well printed last."""
    assert code == 0, err[-3000:]
    return json.loads(out.strip().splitlines()[-1])


def next_tick(sensors, world, timeout: float = 10.0) -> int:
    give_up = time.monotonic() + timeout
    while time.monotonic() < give_up:
        sample = sensors.try_recv()
        if sample is not None:
            return TemplateSensors.decode(sample.payload.to_bytes()).tick
        if world.poll() is not None:
            raise AssertionError("the world exited: " + world.communicate()[1][-3000:])
        time.sleep(0.0005)
    kill_if_running(world)
    raise AssertionError("no sensors for 10 s: " + world.communicate()[1][-3000:])


def test_in_lockstep_the_world_waits_for_a_slow_external_robot_instead_of_losing_it(tmp_path, router):
    """An external robot's body keeps pace with its agent, not with the world: its first pose
    after the start comes only after its agent's first tick, and a loaded machine's slow tick
    delays a later one. A world that simulates no robot has nothing else to keep pace with;
    it waits (before tick 0 as long as for the agents, then up to `--pose-deadline-ms`)
    rather than run on with the robots lost."""
    path = tmp_path / "external.toml"
    path.write_text(SCENARIO.replace(f"duration_s = {N_TICKS * PERIOD}", "duration_s = 0.4")
                    .replace("yaw = 3.141592653589793", "yaw = 3.141592653589793\nexternal = true"))
    keys = Keys("extslow")
    session = client(router)
    world = None
    # Before the world's tick 0 pose, longer than the pose deadline; before tick 20's, longer
    # than a pose may be missing before the robot is lost (0.25 s of world time: 25 ticks of
    # a 60 ms deadline).
    pause_before = {0: 1.5, 20: 2.0}
    try:
        events: list[EpisodeEvent] = []
        states: dict[int, WorldState] = {}
        session.declare_subscriber(keys.world_events(), lambda s: events.append(EpisodeEvent.decode(s.payload.to_bytes())))
        session.declare_subscriber(keys.world_state(), lambda s: states.__setitem__(
            (state := WorldState.decode(s.payload.to_bytes())).tick, state))
        poses = {r: session.declare_publisher(keys.pose(r)) for r in ("red", "blue")}
        tokens = [session.liveliness().declare_token(keys.liveliness("agent", r)) for r in ("red", "blue")]  # noqa: F841

        def put_poses(tick: int) -> None:
            for robot, publisher in poses.items():
                publisher.put(TrackedPose(robot=robot, time=SOURCE_CLOCK + tick * PERIOD, source="test", base_pose=np.array(
                    [-1.0 if robot == "red" else 0.5, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0])).encode())

        world = start_world(path, keys.session, router, "--fidelity", "unicycle", "--deadline-ms", "60",
                            "--pose-deadline-ms", "1000")
        give_up = time.monotonic() + 30.0
        while not all(p.matching_status.matching for p in poses.values()) and time.monotonic() < give_up:
            time.sleep(0.01)
        put_poses(-100)  # seen before the start (a second earlier: not this run's first pose)
        for tick in range(41):
            give_up = time.monotonic() + 10.0
            while not (tick == 0 and any(e.kind == "start" for e in events) or tick - 1 in states):
                if world.poll() is not None or time.monotonic() > give_up:
                    kill_if_running(world)
                    raise AssertionError(f"no world state of tick {tick - 1}: " + world.communicate()[1][-3000:])
                time.sleep(0.002)
            time.sleep(pause_before.get(tick, 0.0))
            put_poses(tick)
        code, out, err = finish(world, timeout=60)
        world = None
    finally:
        kill_if_running(world)
        session.close()
    summary = world_summary(code, out, err)
    assert summary["end"] == "duration" and math.isclose(summary["sim_time_s"], 0.4, abs_tol=1e-6)
    assert not [e for e in events if e.kind == "pose_lost"], [(e.kind, e.tick, e.detail) for e in events]
    for robot in ("red", "blue"):
        track = summary["external"][robot]
        assert track["losses"] == 0 and track["lost_ticks"] == 0 and track["accepted"] == 41, track
    assert all({r.name for r in states[t].robots} == {"red", "blue"} for t in range(41))
