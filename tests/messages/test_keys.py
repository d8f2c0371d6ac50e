"""The key layout: spelling, name validation, parsing, and how Zenoh itself matches it."""

from __future__ import annotations

import json
import queue

import pytest
import zenoh

from messages.keys import (
    LIVELINESS_PATTERN,
    PARTICIPANTS,
    PER_ROBOT_KINDS,
    SESSION_KINDS,
    Carried,
    Keys,
    Kind,
    ParsedKey,
    ParsedToken,
    Query,
    Route,
)
from messages.schema import FIDELITIES, Proprioception, Status, TemplateSensors, decode, message_types
from messages.version import SCHEMA_VERSION

KEYS = Keys("run-7")
PREFIX = f"pursuit/@v{SCHEMA_VERSION}/run-7"


def test_layout() -> None:
    assert KEYS.prefix == PREFIX
    assert KEYS.sensors("red") == f"{PREFIX}/sensors/red"
    assert KEYS.command("red") == f"{PREFIX}/command/red"
    assert KEYS.plan("red") == f"{PREFIX}/plan/red"
    assert KEYS.status("blue") == f"{PREFIX}/status/blue"
    assert KEYS.los_query("blue") == f"{PREFIX}/los/blue"
    assert KEYS.obstacle_query("blue") == f"{PREFIX}/obstacle/blue"
    assert KEYS.body("red") == f"{PREFIX}/body/red"
    assert KEYS.pose("red") == f"{PREFIX}/pose/red"
    assert KEYS.world_state() == f"{PREFIX}/world/state"
    assert KEYS.world_events() == f"{PREFIX}/world/events"
    assert KEYS.episode() == f"{PREFIX}/episode"
    assert KEYS.liveliness("agent", "red") == f"{PREFIX}/alive/agent/red"
    assert KEYS.everything() == f"{PREFIX}/**"
    assert KEYS.every(Kind.SENSORS) == f"{PREFIX}/sensors/*"
    assert KEYS.every(Kind.WORLD_STATE) == KEYS.world_state()
    assert KEYS.every_token() == f"{PREFIX}/alive/*/*"
    assert KEYS.key(Kind.PLAN, "red") == KEYS.plan("red")
    assert KEYS.key(Kind.EPISODE) == KEYS.episode()


def all_data_keys(keys: Keys) -> list[str]:
    return [keys.key(kind, "red") for kind in PER_ROBOT_KINDS] + [keys.key(kind) for kind in SESSION_KINDS]


@pytest.mark.parametrize("bad", ["", "a/b", "a*", "**", "$x", "a#b", "what?", "@v1", "a b", "é", "x" * 65, None, 3])
def test_bad_names_are_refused_naming_them(bad: object) -> None:
    with pytest.raises(ValueError, match=r"bad robot name") as caught:
        KEYS.sensors(bad)  # type: ignore[arg-type]
    assert repr(bad) in str(caught.value)
    with pytest.raises(ValueError, match=r"bad session name"):
        Keys(bad)  # type: ignore[arg-type]


def test_other_misuse_is_refused() -> None:
    with pytest.raises(ValueError, match="bad participant 'referee'"):
        KEYS.liveliness("referee", "x")
    with pytest.raises(ValueError, match="bad participant name"):
        KEYS.liveliness("agent", "a/b")
    with pytest.raises(ValueError, match="need a robot"):
        KEYS.key(Kind.SENSORS)
    with pytest.raises(ValueError, match="session-wide"):
        KEYS.key(Kind.EPISODE, "red")


def test_parse_inverts_every_key() -> None:
    for kind in PER_ROBOT_KINDS:
        assert KEYS.parse(KEYS.key(kind, "red_2")) == ParsedKey(kind, "red_2")
    for kind in SESSION_KINDS:
        assert KEYS.parse(KEYS.key(kind)) == ParsedKey(kind, None)
    for participant in PARTICIPANTS:
        assert KEYS.parse_token(KEYS.liveliness(participant, "n-1")) == ParsedToken(participant, "n-1")


@pytest.mark.parametrize("key", [
    "pursuit/@v2/other/sensors/red",  # another session
    f"pursuit/@v{SCHEMA_VERSION + 1}/run-7/sensors/red",  # another schema version
    "elsewhere/run-7/sensors/red",
    PREFIX,
    f"{PREFIX}/",
    f"{PREFIX}/sensors",
    f"{PREFIX}/sensors/red/extra",
    f"{PREFIX}/teleport/red",
    f"{PREFIX}/world/red",
    f"{PREFIX}/world/state/red",
    f"{PREFIX}/sensors/*",
    f"{PREFIX}/alive/agent/red",  # a token, not data
])
def test_parse_rejects_keys_outside_the_layout(key: str) -> None:
    with pytest.raises(ValueError):
        KEYS.parse(key)


def test_parse_token_rejects_data_keys() -> None:
    with pytest.raises(ValueError):
        KEYS.parse_token(KEYS.sensors("red"))
    with pytest.raises(ValueError):
        KEYS.parse_token(f"{PREFIX}/alive/referee/x")


def test_zenoh_matches_the_layout_as_intended() -> None:
    data = [zenoh.KeyExpr(key) for key in all_data_keys(KEYS)]  # every key is a valid expression
    everything = zenoh.KeyExpr(KEYS.everything())
    assert all(everything.includes(key) for key in data)
    sensors = zenoh.KeyExpr(KEYS.every(Kind.SENSORS))
    assert [key for key in data if sensors.intersects(key)] == [zenoh.KeyExpr(KEYS.sensors("red"))]
    assert zenoh.KeyExpr(KEYS.every_token()).includes(zenoh.KeyExpr(KEYS.liveliness("world", "world")))
    # The version chunk is verbatim-only: no wildcard reaches across it, nor across sessions.
    for foreign in ("**", "pursuit/**", "pursuit/*/run-7/**", Keys("run-8").everything()):
        assert not any(zenoh.KeyExpr(foreign).intersects(key) for key in data), foreign


def test_a_proprioception_travels_through_a_real_zenoh_session() -> None:
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps("peer"))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("listen/endpoints", json.dumps(["tcp/127.0.0.1:0"]))
    sent = Proprioception(
        robot="red", tick=1, time=0.01, joint_position=[0.1] * 23, joint_velocity=[0.0] * 23,
        accelerometer=[0.0, 0.0, 9.81], gyroscope=[0.0, 0.0, 0.0], torso_angles=[0.0, 0.0],
        foot_force=[6.5] * 8,
    )
    received: queue.Queue[tuple[str, bytes]] = queue.Queue()
    session = zenoh.open(config)
    try:
        session.declare_subscriber(
            KEYS.everything(), lambda sample: received.put((str(sample.key_expr), sample.payload.to_bytes())))
        session.declare_publisher(KEYS.sensors("red"), encoding=zenoh.Encoding("application/msgpack")).put(sent.encode())
        key, payload = received.get(timeout=5.0)
    finally:
        session.close()
    assert KEYS.parse(key) == ParsedKey(Kind.SENSORS, "red")
    assert decode(payload) == sent


# --- the layout as data -------------------------------------------------------------------------


def test_every_pattern_spells_the_key_it_stands_for() -> None:
    for kind in Kind:
        robot = "red" if kind.per_robot else None
        assert kind.pattern.replace("<session>", "run-7").replace("<robot>", "red") == KEYS.key(kind, robot)
    assert LIVELINESS_PATTERN.replace("<session>", "run-7").replace("<participant>", "agent").replace(
        "<name>", "red") == KEYS.liveliness("agent", "red")


def test_every_published_kind_carries_one_type_at_every_fidelity() -> None:
    for kind in Kind:
        if kind.types:
            carried = [kind.type_at(fidelity) for fidelity in FIDELITIES]
            assert set(carried) == set(kind.types), kind
            assert all(cls in message_types().values() for cls in carried)
        else:
            assert kind.route.query is not None, f"{kind} neither carries samples nor is asked"
            with pytest.raises(ValueError, match="carries nothing"):
                kind.type_at("lip")
    assert Kind.SENSORS.type_at("mujoco") is Proprioception
    assert Kind.SENSORS.type_at("lip") is Kind.SENSORS.type_at("unicycle") is TemplateSensors


def test_a_route_that_the_layout_cannot_hold_is_refused() -> None:
    with pytest.raises(TypeError, match="unknown participants"):
        Route("x", per_robot=True, carries=(Carried(Status),), publishers=("referee",))
    with pytest.raises(TypeError, match="needs publishers"):
        Route("x", per_robot=True, carries=(Carried(Status),))
    with pytest.raises(TypeError, match="at most one type"):
        Route("x", per_robot=True, carries=(Carried(Status), Carried(Proprioception, ("lip",))), publishers=("agent",))
    with pytest.raises(TypeError, match="unknown participants"):
        Route("x", per_robot=True, query=Query(None, Status, askers=("agent",), answerers=("oracle",)))
