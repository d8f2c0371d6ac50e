"""The wire schema against real msgpack: round trips, every class of malformed input, and
hostile bytes."""

from __future__ import annotations

import math
import random
from typing import Any, Callable

import msgpack
import numpy as np
import pytest

from messages.robot import FSR_NAMES, N_JOINTS
from messages.safety import INTERVENTIONS
from messages.schema import (
    MAX_PAYLOAD_BYTES,
    SCHEMA_VERSION,
    EpisodeEvent,
    EpisodeInfo,
    JointCommand,
    LineOfSightReply,
    LineOfSightRequest,
    Message,
    Obstacle,
    ObstacleReply,
    ObstacleRequest,
    Plan,
    BodyStatus,
    Proprioception,
    RobotEntry,
    RobotState,
    Status,
    TrackedPose,
    WireError,
    WorldProgress,
    WorldState,
    decode,
    decode_as,
    message_types,
)

RNG = np.random.default_rng(7)


def unit_quaternion() -> np.ndarray:
    q = RNG.normal(size=4)
    return q / np.linalg.norm(q)


def proprioception(**changes: Any) -> Proprioception:
    fields = dict(
        robot="red", tick=12, time=0.12,
        joint_position=RNG.uniform(-1, 1, N_JOINTS), joint_velocity=RNG.uniform(-3, 3, N_JOINTS),
        accelerometer=np.array([0.1, -0.2, 9.81]), gyroscope=RNG.normal(size=3),
        torso_angles=np.array([0.01, -0.03]), foot_force=RNG.uniform(0, 30, len(FSR_NAMES)),
        center_of_pressure=RNG.uniform(-0.05, 0.05, (2, 2)),
        joint_stiffness=np.full(N_JOINTS, 0.8), joint_current=RNG.uniform(0, 1, N_JOINTS),
        joint_temperature=RNG.uniform(25, 60, N_JOINTS), joint_status=RNG.integers(0, 4, N_JOINTS).astype(float),
        battery_charge=0.9,
    )
    fields.update(changes)
    return Proprioception(**fields)


def robot_state(name: str, links: int | None = 5) -> RobotState:
    link_poses = None
    if links is not None:
        link_poses = np.hstack([RNG.normal(size=(links, 3)), [unit_quaternion() for _ in range(links)]])
    return RobotState(
        name=name, base_pose=np.concatenate([RNG.normal(size=3), unit_quaternion()]),
        com=RNG.normal(size=3), left_sole=RNG.normal(size=3), right_sole=RNG.normal(size=3),
        link_poses=link_poses,
    )


def one_of_each() -> list[Message]:
    """One instance of every message type, with optional fields both set and left out."""
    return [
        proprioception(),
        proprioception(center_of_pressure=None, joint_stiffness=None, joint_current=None,
                       joint_temperature=None, joint_status=None, battery_charge=None),
        JointCommand(robot="blue", tick=3, joint_position=RNG.uniform(-1, 1, N_JOINTS),
                     joint_velocity=np.zeros(N_JOINTS), stiffness=RNG.uniform(0, 1, N_JOINTS)),
        Plan(robot="red", tick=5, time=0.05, frame="odom", footsteps=RNG.normal(size=(6, 3)),
             support_foot=np.array([0.0, 0.05, 0.0]), support_side="left",
             com_prediction=RNG.normal(size=(100, 2)), zmp_prediction=RNG.normal(size=(100, 2)),
             com_estimate=np.array([0.0, 0.0, 0.26]), measured_zmp=np.array([0.01, 0.02])),
        Plan(robot="red", tick=0, time=0.0, frame="odom", footsteps=np.zeros((0, 3)),
             support_foot=np.zeros(3), support_side="right", com_prediction=np.zeros((0, 2)),
             zmp_prediction=np.zeros((0, 2)), com_estimate=np.zeros(3)),
        Status(robot="blue", tick=9, time=0.09, role="evader", evading=True, commanded_speed=0.1,
               commanded_turn_rate=-0.2, heading_error=0.3, tick_ms=2.5, mpc_solve_ms=1.2,
               qp_fallbacks=0, late_ticks=1, missed_ticks=2, fell=False, state="walking"),
        WorldState(tick=7, time=0.07, robots=(robot_state("red"), robot_state("blue", links=None))),
        WorldState(tick=0, time=0.0, robots=()),
        WorldProgress(tick=40, time=0.4, distance=1.25),
        WorldProgress(tick=0, time=0.0, distance=None),
        EpisodeInfo(scenario="two rooms", seed=42, fidelity="mujoco", clock="lockstep",
                    control_period=0.01, capture_radius=0.3,
                    robots=(RobotEntry("red", "pursuer"), RobotEntry("blue", "evader")),
                    obstacles=(Obstacle("box", np.array([1.0, 2.0, 0.5]), np.array([0.2, 0.3, 0.4])),
                               Obstacle("cylinder", np.array([-1.0, 0.0, 0.0]), np.array([0.1, 0.1, 0.5]))),
                    link_names=("torso", "l_sole", "r_sole")),
        EpisodeEvent(kind="capture", tick=300, time=3.0, detail="red caught blue at 0.29 m", robot="red"),
        EpisodeEvent(kind="start", tick=0, time=0.0, detail=""),
        BodyStatus(robot="red", tick=830, time=9.96, state="holding", reason="commands late", ramp=1.0,
                   command_age=3, cycle_ms=0.4, **{name: i for i, name in enumerate(INTERVENTIONS)},
                   hottest_joint="LKneePitch", hottest_temperature=51.5, worst_status_joint="LKneePitch",
                   worst_status=1, battery_charge=0.7, battery_current=-1.4, battery_temperature=33.0),
        BodyStatus(robot="red", tick=0, time=0.0, state="ramping_up", reason="", ramp=0.0, command_age=-1,
                   cycle_ms=0.0, **dict.fromkeys(INTERVENTIONS, 0), hottest_joint="HeadYaw",
                   hottest_temperature=30.0, worst_status_joint="HeadYaw", worst_status=0),
        TrackedPose(robot="red", time=1.5, base_pose=np.concatenate([[0.1, -0.2, 0.3], unit_quaternion()]),
                    source="lola-sim"),
        LineOfSightRequest(robot="red", tick=4),
        LineOfSightReply(robot="blue", target="red", tick=4, time=0.04, visible=True, bearing=-1.0, range=2.5),
        LineOfSightReply(robot="red", target="blue", tick=4, time=0.04, visible=True, bearing=math.pi),
        LineOfSightReply(robot="red", target="blue", tick=4, time=0.04, visible=False),
        ObstacleRequest(robot="red", tick=4),
        ObstacleReply(robot="red", tick=4, time=0.04, found=True, field_of_view=2.0, max_range=3.0,
                      range=1.5, bearing=0.2),
        ObstacleReply(robot="red", tick=4, time=0.04, found=False, field_of_view=2.0, max_range=3.0),
    ]


SAMPLES = one_of_each()


def test_every_message_type_has_a_sample() -> None:
    from test_template import template_samples  # the template fidelities' types, tested there

    assert {type(m).__name__ for m in SAMPLES + template_samples()} == set(message_types())


def assert_same_fields(a: Any, b: Any) -> None:
    assert type(a) is type(b)
    for name, _ in type(a)._specs:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray):
            assert isinstance(y, np.ndarray) and y.dtype == np.float64
            assert y.shape == x.shape and x.tobytes() == y.tobytes(), name  # bit for bit
            assert not y.flags.writeable
        elif isinstance(x, tuple) and x and hasattr(x[0], "_specs"):
            assert len(x) == len(y)
            for p, q in zip(x, y):
                assert_same_fields(p, q)
        else:
            assert type(x) is type(y) and x == y, name


@pytest.mark.parametrize("sample", SAMPLES, ids=lambda m: type(m).__name__)
def test_round_trip(sample: Message) -> None:
    payload = sample.encode()
    for decoded in (decode(payload), type(sample).decode(payload), decode_as(type(sample), payload)):
        assert decoded == sample
        assert_same_fields(sample, decoded)
    assert decode(bytearray(payload)) == sample
    assert decode(memoryview(payload)) == sample


def test_equality_notices_one_changed_element() -> None:
    a = proprioception()
    changed = a.joint_position.copy()
    changed[5] += 1e-12
    assert a != Proprioception(**{**_fields(a), "joint_position": changed})


def test_built_messages_are_frozen_copies() -> None:
    source = np.zeros(N_JOINTS)
    command = JointCommand(robot="red", tick=0, joint_position=source, joint_velocity=[0.0] * N_JOINTS,
                           stiffness=np.ones(N_JOINTS, dtype=np.float32))
    source[0] = 1.0
    assert command.joint_position[0] == 0.0
    assert command.joint_velocity.dtype == np.float64 and command.stiffness.dtype == np.float64
    with pytest.raises(ValueError):
        command.joint_position[0] = 2.0
    with pytest.raises(AttributeError):
        command.tick = 1  # type: ignore[misc]


def test_arrays_checked_together_are_still_frozen_copies_and_name_the_bad_value() -> None:
    """A constructor checks a record's many float64 arrays in one pass (Proprioception's):
    the message still owns read-only copies, and a bad value is still named exactly."""
    sources = {name: np.asarray(getattr(proprioception(), name), dtype=np.float64).copy()
               for name in ("joint_position", "joint_velocity", "accelerometer", "gyroscope", "torso_angles",
                            "foot_force", "center_of_pressure")}
    built = proprioception(**sources)
    originals = {name: source.copy() for name, source in sources.items()}
    for name, source in sources.items():
        original = source.copy()
        source[(0,) * source.ndim] += 1.0  # the caller's array changes afterwards
        held = getattr(built, name)
        assert held.shape == source.shape and np.array_equal(held, original), name
        assert not held.flags.writeable, name
    with pytest.raises(ValueError):
        built.center_of_pressure[1, 1] = 0.0
    for name, index, value, shown in (("foot_force", 3, 2000.0, "foot_force[3]"),
                                      ("center_of_pressure", (1, 0), math.nan, "center_of_pressure[1][0]"),
                                      ("gyroscope", 2, math.inf, "gyroscope[2]")):
        bad = {key: array.copy() for key, array in originals.items()}
        bad[name][index] = value
        with pytest.raises(WireError) as caught:
            proprioception(**bad)
        assert str(caught.value).startswith(f"Proprioception.{shown}"), str(caught.value)


def test_decode_as_rejects_another_valid_type() -> None:
    with pytest.raises(WireError, match=r"^JointCommand\.type: got a 'Proprioception'"):
        decode_as(JointCommand, proprioception().encode())


# ----- malformed input: each case names the field it breaks --------------------------------

def _fields(message: Any) -> dict[str, Any]:
    return {name: getattr(message, name) for name, _ in type(message)._specs}


def wire_map(message: Message) -> dict[str, Any]:
    return msgpack.unpackb(message.encode())


def with_changes(message: Message, **changes: Any) -> bytes:
    body = wire_map(message)
    for name, value in changes.items():
        if value is DELETE:
            del body[name]
        else:
            body[name] = value
    return msgpack.packb(body, use_bin_type=True)


DELETE = object()


def f64(*values: float) -> bytes:
    return np.array(values, dtype="<f8").tobytes()


def joints_with(index: int, value: float, base: float = 0.0) -> bytes:
    values = np.full(N_JOINTS, base)
    values[index] = value
    return values.tobytes()


PROPRIO = proprioception()
STATUS = next(m for m in SAMPLES if isinstance(m, Status))
PLAN = SAMPLES[3]
WORLD = next(m for m in SAMPLES if isinstance(m, WorldState))
EPISODE = next(m for m in SAMPLES if isinstance(m, EpisodeInfo))
PROGRESS = next(m for m in SAMPLES if isinstance(m, WorldProgress))
COMMAND = next(m for m in SAMPLES if isinstance(m, JointCommand))

BAD_PAYLOADS: list[tuple[str, Callable[[], Any], str]] = [
    ("not bytes", lambda: "hello", r"^message: payload must be bytes"),
    ("not msgpack", lambda: b"\xc1", r"^message: not msgpack"),
    ("empty", lambda: b"", r"^message: not msgpack"),
    ("truncated", lambda: PROPRIO.encode()[:-5], r"^message: not msgpack"),
    ("trailing bytes", lambda: PROPRIO.encode() + b"\x00", r"^message: not msgpack"),
    ("invalid utf-8", lambda: b"\x81\xa1a\xa1\xff", r"^message: not msgpack"),
    ("not a map", lambda: msgpack.packb([1, 2, 3]), r"^message: expected a map, got list"),
    ("oversize", lambda: msgpack.packb({"pad": b"\0" * MAX_PAYLOAD_BYTES}), r"^message: payload of \d+ bytes"),
    ("missing type", lambda: with_changes(PROPRIO, type=DELETE), r"^message\.type: missing"),
    ("type not a string", lambda: with_changes(PROPRIO, type=7), r"^message\.type: expected a string, got int"),
    ("unknown type", lambda: with_changes(PROPRIO, type="Teleport"), r"^message\.type: unknown message type 'Teleport'"),
    ("missing schema", lambda: with_changes(PROPRIO, schema=DELETE), r"^Proprioception\.schema: missing"),
    ("wrong schema", lambda: with_changes(PROPRIO, schema=SCHEMA_VERSION + 1),
     rf"^Proprioception\.schema: version {SCHEMA_VERSION + 1}, this build speaks {SCHEMA_VERSION}"),
    ("schema not an int", lambda: with_changes(PROPRIO, schema="1"), r"^Proprioception\.schema: expected an integer"),
    ("missing field", lambda: with_changes(PROPRIO, robot=DELETE), r"^Proprioception\.robot: missing field"),
    ("unknown field", lambda: with_changes(PROPRIO, colour="red"), r"^Proprioception\.colour: unknown field"),
    ("non-string key", lambda: msgpack.packb({**wire_map(PROPRIO), b"raw": 1}, use_bin_type=True),
     r"^Proprioception\.b'raw': unknown field"),
    ("int as string", lambda: with_changes(PROPRIO, tick="12"), r"^Proprioception\.tick: expected an integer, got str"),
    ("bool as int", lambda: with_changes(PROPRIO, tick=True), r"^Proprioception\.tick: expected an integer, got bool"),
    ("negative tick", lambda: with_changes(PROPRIO, tick=-1), r"^Proprioception\.tick: -1 out of range"),
    ("huge int", lambda: with_changes(PROPRIO, tick=2**64 - 1), r"^Proprioception\.tick: \d+ out of range"),
    ("float as string", lambda: with_changes(PROPRIO, time="0.1"), r"^Proprioception\.time: expected a number, got str"),
    ("float nil", lambda: with_changes(PROPRIO, time=None), r"^Proprioception\.time: expected a number, got nil"),
    ("float NaN", lambda: with_changes(PROPRIO, time=math.nan), r"^Proprioception\.time: not finite"),
    ("float inf", lambda: with_changes(STATUS, tick_ms=math.inf), r"^Status\.tick_ms: not finite"),
    ("float out of range", lambda: with_changes(STATUS, heading_error=4.0), r"^Status\.heading_error: 4\.0 out of range"),
    ("bool as int", lambda: with_changes(STATUS, fell=0), r"^Status\.fell: expected a bool, got int"),
    ("array as list", lambda: with_changes(PROPRIO, gyroscope=[0.0, 0.0, 0.0]),
     r"^Proprioception\.gyroscope: expected float64 bytes \(bin\), got list"),
    ("array as str", lambda: with_changes(PROPRIO, gyroscope="abc"), r"^Proprioception\.gyroscope: expected float64 bytes"),
    ("array too short", lambda: with_changes(PROPRIO, joint_position=f64(*range(N_JOINTS - 1))),
     r"^Proprioception\.joint_position: \d+ bytes do not make a \(23\) float64 array"),
    ("array ragged bytes", lambda: with_changes(PROPRIO, torso_angles=b"\0" * 15),
     r"^Proprioception\.torso_angles: 15 bytes"),
    ("wrong shape", lambda: with_changes(PROPRIO, center_of_pressure=f64(1, 2, 3)),
     r"^Proprioception\.center_of_pressure: 24 bytes do not make a \(2, 2\) float64 array"),
    ("free rows ragged", lambda: with_changes(PLAN, footsteps=f64(1, 2, 3, 4)),
     r"^Plan\.footsteps: 32 bytes do not make a \(M, 3\) float64 array"),
    ("too many rows", lambda: with_changes(PLAN, footsteps=np.zeros((65, 3)).tobytes()),
     r"^Plan\.footsteps: 65 rows, more than 64"),
    ("array NaN", lambda: with_changes(PROPRIO, joint_position=joints_with(3, math.nan)),
     r"^Proprioception\.joint_position\[3\]: not finite$"),
    ("array -inf", lambda: with_changes(PROPRIO, gyroscope=f64(0, -math.inf, 0)), r"^Proprioception\.gyroscope\[1\]: not finite$"),
    ("array 2-D NaN", lambda: with_changes(PLAN, footsteps=np.array([[0, 0, 0], [0, 0, math.nan]]).tobytes()),
     r"^Plan\.footsteps\[1\]\[2\]: not finite$"),
    ("array out of range", lambda: with_changes(COMMAND, stiffness=joints_with(4, 1.5, base=0.5)),
     r"^JointCommand\.stiffness\[4\]: 1\.5 out of range \(must be >= 0 and <= 1\)"),
    ("long array NaN", lambda: with_changes(PLAN, com_prediction=np.r_[np.zeros(150), math.nan, np.zeros(49)].tobytes()),
     r"^Plan\.com_prediction\[75\]\[0\]: not finite$"),
    ("long array out of range", lambda: with_changes(PLAN, com_prediction=np.zeros((100, 2)).tobytes(),
                                                     zmp_prediction=np.r_[np.zeros(199), 1e308 * 10].tobytes()),
     r"^Plan\.zmp_prediction\[99\]\[1\]: not finite$"),
    ("optional set to wrong type", lambda: with_changes(PROPRIO, battery_charge="full"),
     r"^Proprioception\.battery_charge: expected a number"),
    ("string too long", lambda: with_changes(STATUS, state="x" * 65),
     r"^Status\.state: string of 65 characters, longer than 64"),
    ("string as bytes", lambda: with_changes(STATUS, state=b"walking"), r"^Status\.state: expected a string, got bytes"),
    ("name too long", lambda: with_changes(PROPRIO, robot="r" * 65), r"^Proprioception\.robot: bad name: longer than 64"),
    ("name with slash", lambda: with_changes(PROPRIO, robot="red/blue"), r"^Proprioception\.robot: bad name: .* may only contain"),
    ("empty name", lambda: with_changes(PROPRIO, robot=""), r"^Proprioception\.robot: bad name: must not be empty"),
    ("bad choice", lambda: with_changes(STATUS, role="referee"), r"^Status\.role: 'referee' is not one of pursuer, evader"),
    ("tuple not an array", lambda: with_changes(WORLD, robots={"red": 1}), r"^WorldState\.robots: expected an array, got dict"),
    ("too many items", lambda: with_changes(EPISODE, link_names=[f"l{i}" for i in range(65)]),
     r"^EpisodeInfo\.link_names: 65 items, more than 64"),
    ("bad item", lambda: with_changes(EPISODE, link_names=["torso", "a*b"]), r"^EpisodeInfo\.link_names\[1\]: bad name"),
    ("nested not a map", lambda: with_changes(WORLD, robots=[1]), r"^WorldState\.robots\[0\]: expected a map, got int"),
    ("nested missing field", lambda: with_changes(WORLD, robots=[robot_map(com=DELETE)]),
     r"^WorldState\.robots\[0\]\.com: missing field"),
    ("nested NaN", lambda: with_changes(WORLD, robots=[robot_map(com=f64(0, 0, math.nan))]),
     r"^WorldState\.robots\[0\]\.com\[2\]: not finite$"),
    ("nested unknown field", lambda: with_changes(WORLD, robots=[robot_map(schema=1)]),
     r"^WorldState\.robots\[0\]\.schema: unknown field"),
    ("nested unnormalised quaternion", lambda: with_changes(WORLD, robots=[robot_map(base_pose=f64(0, 0, 0, 1, 1, 0, 0))]),
     r"^WorldState\.robots\[0\]\.base_pose\[3:7\]: quaternion of norm 1\.41421"),
    ("negative distance", lambda: with_changes(PROGRESS, distance=-0.5),
     r"^WorldProgress\.distance: -0\.5 out of range \(must be >= 0\)"),
    ("distance NaN", lambda: with_changes(PROGRESS, distance=math.nan), r"^WorldProgress\.distance: not finite"),
    ("duplicate robots", lambda: with_changes(WORLD, robots=[robot_map(), robot_map()]),
     r"^WorldState\.robots\[1\]: duplicate name 'red'"),
    ("few arrays NaN", lambda: with_changes(EPISODE, obstacles=[{"kind": "box", "pose": f64(0, math.nan, 0),
                                                                 "half_extents": f64(0.1, 0.2, 0.5)}]),
     r"^EpisodeInfo\.obstacles\[0\]\.pose\[1\]: not finite$"),
    ("few arrays out of range", lambda: with_changes(PLAN, measured_zmp=DELETE, com_estimate=f64(0, 0, -math.inf)),
     r"^Plan\.com_estimate\[2\]: not finite$"),
    ("negative size", lambda: with_changes(EPISODE, obstacles=[{"kind": "box", "pose": f64(0, 0, 0),
                                                               "half_extents": f64(0.1, -0.2, 0.5)}]),
     r"^EpisodeInfo\.obstacles\[0\]\.half_extents\[1\]: -0\.2 out of range \(must be >= 0\)"),
    ("cylinder not round", lambda: with_changes(EPISODE, obstacles=[{"kind": "cylinder", "pose": f64(0, 0, 0),
                                                                     "half_extents": f64(0.1, 0.2, 0.5)}]),
     r"^EpisodeInfo\.obstacles\[0\]\.half_extents: a cylinder's"),
    ("visible without bearing", lambda: msgpack.packb({"schema": SCHEMA_VERSION, "type": "LineOfSightReply", "robot": "red",
                                                       "target": "blue", "tick": 1, "time": 0.0, "visible": True}),
     r"^LineOfSightReply\.bearing: missing although visible"),
    ("range beyond max", lambda: with_changes(SAMPLES[-2], range=3.5), r"^ObstacleReply\.range: 3\.5 beyond max_range 3\.0"),
]


def robot_map(**changes: Any) -> dict[str, Any]:
    body = wire_map(WORLD)["robots"][0]
    for name, value in changes.items():
        if value is DELETE:
            del body[name]
        else:
            body[name] = value
    return body



@pytest.mark.parametrize("build, expected", [case[1:] for case in BAD_PAYLOADS], ids=[case[0] for case in BAD_PAYLOADS])
def test_malformed_input_names_the_field(build: Callable[[], Any], expected: str) -> None:
    payload = build()
    with pytest.raises(WireError, match=expected) as caught:
        decode(payload)
    assert isinstance(caught.value, ValueError)


def test_error_carries_type_and_path() -> None:
    with pytest.raises(WireError) as caught:
        decode(with_changes(PROPRIO, joint_position=joints_with(3, math.nan)))
    error = caught.value
    assert (error.message_type, error.path, error.reason) == ("Proprioception", "joint_position[3]", "not finite")


@pytest.mark.parametrize("changes, expected", [
    ({"joint_position": np.full(N_JOINTS, math.nan)}, r"^Proprioception\.joint_position\[0\]: not finite"),
    ({"joint_position": np.zeros(N_JOINTS - 1)}, r"^Proprioception\.joint_position: shape \(22,\), expected \(23\)"),
    ({"joint_position": ["a"] * N_JOINTS}, r"^Proprioception\.joint_position: not an array of real numbers"),
    ({"joint_position": [[0.0], [0.0, 1.0]]}, r"^Proprioception\.joint_position: not an array of numbers"),
    ({"foot_force": np.full(8, 5000.0)}, r"^Proprioception\.foot_force\[0\]: 5000\.0 out of range"),
    ({"tick": -3}, r"^Proprioception\.tick: -3 out of range"),
    ({"tick": 1.0}, r"^Proprioception\.tick: expected an integer, got float"),
    ({"robot": "a b"}, r"^Proprioception\.robot: bad name"),
    ({"battery_charge": 1.5}, r"^Proprioception\.battery_charge: 1\.5 out of range"),
])
def test_building_an_invalid_message_fails_at_the_sender(changes: dict[str, Any], expected: str) -> None:
    with pytest.raises(WireError, match=expected):
        proprioception(**changes)


def test_numpy_scalars_are_accepted_and_normalised() -> None:
    message = proprioception(tick=np.int64(5), time=np.float32(0.5), battery_charge=np.float64(0.25))
    assert type(message.tick) is int and type(message.time) is float and type(message.battery_charge) is float
    assert decode(message.encode()) == message


def test_finite_values_whose_sum_overflows_are_accepted() -> None:
    huge = np.full(3, 1e308)
    assert Proprioception.decode(proprioception(gyroscope=huge).encode()).gyroscope.tolist() == huge.tolist()


def test_biggest_legal_messages_fit_the_payload_limit() -> None:
    biggest_episode = EpisodeInfo(**{**_fields(EPISODE), "scenario": "s" * 64,
                                     "robots": tuple(RobotEntry(f"robot_{i}", "evader") for i in range(8)),
                                     "obstacles": (EPISODE.obstacles[0],) * 256,
                                     "link_names": tuple(f"link_{i:059d}" for i in range(64))})
    biggest_world = WorldState(tick=1, time=0.0, robots=tuple(robot_state(f"r{i}", links=64) for i in range(8)))
    biggest_plan = Plan(**{**_fields(PLAN), "footsteps": np.zeros((64, 3)),
                           "com_prediction": np.zeros((1000, 2)), "zmp_prediction": np.zeros((1000, 2))})
    for message in (biggest_episode, biggest_world, biggest_plan):
        assert len(message.encode()) < MAX_PAYLOAD_BYTES / 4


# ----- hostile input: nothing but WireError escapes ------------------------------------------

def decode_or_wire_error(payload: Any) -> None:
    try:
        decode(payload)
    except WireError:
        pass


def test_random_bytes_raise_only_wire_error() -> None:
    rng = random.Random(1)
    for _ in range(3000):
        decode_or_wire_error(rng.randbytes(rng.randrange(0, 300)))


def test_mutated_payloads_raise_only_wire_error() -> None:
    rng = random.Random(2)
    payloads = [sample.encode() for sample in SAMPLES]
    for _ in range(3000):
        data = bytearray(rng.choice(payloads))
        for _ in range(rng.randrange(1, 4)):
            at = rng.randrange(len(data))
            action = rng.randrange(3)
            if action == 0:
                data[at] = rng.randrange(256)
            elif action == 1:
                del data[at:at + rng.randrange(1, 16)]
            else:
                data[at:at] = rng.randbytes(rng.randrange(1, 8))
        decode_or_wire_error(bytes(data))


def junk_value(rng: random.Random, depth: int = 0) -> Any:
    choices: list[Callable[[], Any]] = [
        lambda: None, lambda: True, lambda: rng.randrange(-2**63, 2**64), lambda: rng.random() * 1e6,
        lambda: math.nan, lambda: -math.inf, lambda: rng.randbytes(rng.randrange(0, 40)),
        lambda: "".join(rng.choice("ab/*@ é\x00") for _ in range(rng.randrange(0, 80))),
        lambda: msgpack.ExtType(rng.randrange(0, 128), rng.randbytes(4)),
        lambda: np.array([math.nan, 1.0]).tobytes(),
    ]
    if depth < 3:
        choices += [lambda: [junk_value(rng, depth + 1) for _ in range(rng.randrange(0, 4))],
                    lambda: {rng.choice(["robot", "com", "kind", "x"]): junk_value(rng, depth + 1)}]
    return rng.choice(choices)()


def test_junk_field_values_raise_only_wire_error() -> None:
    rng = random.Random(3)
    bodies = [wire_map(sample) for sample in SAMPLES]
    for _ in range(3000):
        body = dict(rng.choice(bodies))
        for name in rng.sample(sorted(body), rng.randrange(1, 3)):
            body[name] = junk_value(rng)
        decode_or_wire_error(msgpack.packb(body, use_bin_type=True))
