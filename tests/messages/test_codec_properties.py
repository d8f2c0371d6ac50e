"""Properties of the wire codec for every message type, with hypothesis: any message the
schema allows survives encode → decode bit for bit, and a payload with one field out of its
declared bounds (or of the wrong kind, or missing) is refused with a `WireError` that names
that field.

Messages are drawn from each type's own field declarations (`fields.wire(spec)`): the
bounds are the schema's data, read here to aim inside and just outside them. The rules
that tie fields together (a reply seen only with a bearing, a unit quaternion, unique
names) are written out below as repairs of a drawn message, from their documentation."""

from __future__ import annotations

import math
import sys

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from test_schema import assert_same_fields

from messages import fields as F
from messages.codec import SCHEMA_KEY, TYPE_KEY
from messages.names import MAX_NAME_LEN
from messages.schema import WireError, decode, message_types
from messages.version import SCHEMA_VERSION

TYPES = message_types()
FREE_ROWS_DRAWN = 6  # rows of a free-length array drawn (its bound is tested on its own)
BIGGEST = sys.float_info.max
SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def names() -> st.SearchStrategy[str]:
    return st.text(alphabet="abcXYZ019_-", min_size=1, max_size=MAX_NAME_LEN)


def floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def value_of(spec: F.Spec) -> st.SearchStrategy:
    """Any value the spec allows."""
    if isinstance(spec, F.Optional):
        return st.none() | value_of(spec.inner)
    if isinstance(spec, F.Float):
        return floats(spec.lo, spec.hi)
    if isinstance(spec, F.Int):
        return st.integers(spec.lo, spec.hi)
    if isinstance(spec, F.Bool):
        return st.booleans()
    if isinstance(spec, F.Text):
        return st.text(max_size=spec.max_len)
    if isinstance(spec, F.Name):
        return names()
    if isinstance(spec, F.Choice):
        return st.sampled_from(sorted(spec.options))
    if isinstance(spec, F.Array):
        rows = st.just(spec.shape[0]) if spec.fixed else st.integers(0, min(spec.max_rows, FREE_ROWS_DRAWN))
        return rows.flatmap(lambda n: hnp.arrays(np.float64, (n, *spec.shape[1:]), elements=floats(spec.lo, spec.hi)))
    if isinstance(spec, F.TupleOf):  # names unique, as the messages holding them require
        if isinstance(spec.item, F.Nested):
            named = "name" in spec.item.record_type._field_names
            unique = (lambda r: r.name) if named else None
        else:
            unique = lambda x: x  # noqa: E731
        return st.lists(value_of(spec.item), max_size=min(spec.max_len, 4), unique_by=unique).map(tuple)
    if isinstance(spec, F.Nested):
        return record_of(spec.record_type)
    raise TypeError(f"no strategy for {type(spec).__name__}")


def unit_quaternion(q: np.ndarray) -> np.ndarray:
    largest = float(np.max(np.abs(q)))
    if largest < 1e-3:
        return np.array([1.0, 0.0, 0.0, 0.0])
    scaled = q / largest  # no overflow squaring huge components
    return scaled / np.linalg.norm(scaled)


def _line_of_sight(v: dict) -> None:
    if not v["visible"]:
        v["bearing"] = v["range"] = None
    elif v["bearing"] is None:
        v["bearing"] = 0.0


def _obstacle_reply(v: dict) -> None:
    if not v["found"]:
        v["range"] = v["bearing"] = None
        return
    v["bearing"] = 0.0 if v["bearing"] is None else v["bearing"]
    v["range"] = min(v["max_range"], 0.5 if v["range"] is None else v["range"])


def _lip_command(v: dict) -> None:
    if (v["landing"] is None) != (v["landing_side"] is None):
        v["landing"] = v["landing_side"] = None


def _template_sensors(v: dict) -> None:
    for name in ("com", "com_velocity", "zmp", "left_foot", "right_foot"):
        if v["fidelity"] != "lip":
            v[name] = None
        elif v[name] is None:
            v[name] = np.zeros(3 if name.endswith("foot") else 2)


def _robot_state(v: dict) -> None:  # RobotState and TrackedPose: a unit quaternion
    v["base_pose"] = np.concatenate([v["base_pose"][:3], unit_quaternion(v["base_pose"][3:])])


def _obstacle(v: dict) -> None:
    if v["kind"] == "cylinder":
        v["half_extents"] = np.array([v["half_extents"][0], v["half_extents"][0], v["half_extents"][2]])


REPAIRS = {"LineOfSightReply": _line_of_sight, "ObstacleReply": _obstacle_reply, "LipCommand": _lip_command,
           "TemplateSensors": _template_sensors, "RobotState": _robot_state, "TrackedPose": _robot_state,
           "Obstacle": _obstacle}


def record_of(record_type: type) -> st.SearchStrategy:
    fields = {name: value_of(spec) for name, spec in record_type._specs}

    def build(values: dict):
        REPAIRS.get(record_type.__name__, lambda v: None)(values)
        return record_type(**values)

    return st.fixed_dictionaries(fields).map(build)


def for_every_type(test):
    """A property run for each message type, drawing with hypothesis's ``data``."""
    return pytest.mark.parametrize("name", sorted(TYPES))(SETTINGS(given(data=st.data())(test)))


def wire_body(message) -> dict:
    """The message's msgpack map, envelope included, as `encode` packs it."""
    body = message.to_map()
    body[SCHEMA_KEY], body[TYPE_KEY] = SCHEMA_VERSION, type(message).__name__
    return body


@for_every_type
def test_every_allowed_message_round_trips_bit_for_bit(name, data):
    message = data.draw(record_of(TYPES[name]))
    payload = message.encode()
    for decoded in (decode(payload), TYPES[name].decode(payload)):
        assert decoded == message
        assert_same_fields(message, decoded)


def out_of_bounds(spec: F.Spec, wire_value, draw) -> list:
    """Wire values the spec must refuse, given the field's valid wire value."""
    if isinstance(spec, F.Optional):
        # Left out: a map is no value of any optional field's kind.
        return out_of_bounds(spec.inner, wire_value, draw) if wire_value is not None else [{"k": 1}]
    if isinstance(spec, F.Float):
        bad = [math.nan, math.inf, -math.inf, "1.0", True]
        if spec.hi < BIGGEST:
            bad.append(math.nextafter(spec.hi, math.inf) if draw(st.booleans()) else spec.hi + 1.0 + abs(spec.hi))
        if spec.lo > -BIGGEST:
            bad.append(math.nextafter(spec.lo, -math.inf))
        return bad
    if isinstance(spec, F.Int):
        bad = [1.5, True, "3"]
        if spec.lo > -(2**63):
            bad.append(spec.lo - 1)
        if spec.hi < 2**63 - 1:
            bad.append(spec.hi + 1)
        return bad
    if isinstance(spec, F.Bool):
        return [1, 0, "true", None]
    if isinstance(spec, F.Text):
        return ["x" * (spec.max_len + 1), 3, b"text"]
    if isinstance(spec, F.Name):
        return ["", "a/b", "a*", "x" * (MAX_NAME_LEN + 1), 7]
    if isinstance(spec, F.Choice):
        return ["not-" + sorted(spec.options)[0], 1]
    if isinstance(spec, F.Array):
        raw = bytearray(wire_value)
        bad = [bytes(raw) + b"\x00", list(np.frombuffer(bytes(raw)).tolist()) or [0.0]]
        row = spec._row_bytes
        if spec.fixed:
            bad.append(bytes(raw[:-8]) if len(raw) >= 8 else b"")
        else:
            bad.append(np.zeros((spec.max_rows + 1, *spec.shape[1:])).tobytes())
        if raw:
            values = np.frombuffer(bytes(raw)).copy()
            index = draw(st.integers(0, len(values) - 1))
            for outside in (math.nan, math.inf, spec.hi + 1.0 + abs(spec.hi) if spec.hi < BIGGEST else -math.inf,
                            spec.lo - 1.0 - abs(spec.lo) if spec.lo > -BIGGEST else math.inf):
                changed = values.copy()
                changed[index] = outside
                bad.append(changed.tobytes())
        assert row > 0
        return bad
    if isinstance(spec, F.TupleOf):
        return [3, {"a": 1}]
    if isinstance(spec, F.Nested):
        return [3, [], {"no_such_field": 1}]
    raise TypeError(type(spec).__name__)


@for_every_type
def test_a_payload_with_one_field_out_of_bounds_is_refused_naming_the_field(name, data):
    message_type = TYPES[name]
    body = wire_body(data.draw(record_of(message_type)))
    field, spec = data.draw(st.sampled_from(message_type._specs))
    if spec.optional and data.draw(st.booleans()):
        return  # an optional field may be left out; the others are checked below
    for bad in out_of_bounds(spec, body.get(field), data.draw):
        changed = dict(body, **{field: bad})
        with pytest.raises(WireError) as caught:
            decode(msgpack.packb(changed, use_bin_type=True))
        assert caught.value.message_type == name
        assert caught.value.path.split("[")[0].split(".")[0] == field, (field, bad, caught.value)
    if not spec.optional:
        missing = {k: v for k, v in body.items() if k != field}
        with pytest.raises(WireError, match=rf"^{name}\.{field}: missing field$"):
            decode(msgpack.packb(missing, use_bin_type=True))


@for_every_type
def test_an_unknown_field_or_a_wrong_envelope_is_refused(name, data):
    message = data.draw(record_of(TYPES[name]))
    body = wire_body(message)
    extra = data.draw(st.text(min_size=1, max_size=20).filter(lambda k: k not in body))
    with pytest.raises(WireError, match="unknown field"):
        decode(msgpack.packb(dict(body, **{extra: 1}), use_bin_type=True))
    with pytest.raises(WireError, match=f"version {SCHEMA_VERSION + 1}"):
        decode(msgpack.packb(dict(body, **{SCHEMA_KEY: SCHEMA_VERSION + 1}), use_bin_type=True))
    other = data.draw(st.sampled_from(sorted(set(TYPES) - {name})))
    with pytest.raises(WireError, match=rf"^{other}\.type: got a '{name}'"):
        TYPES[other].decode(message.encode())
