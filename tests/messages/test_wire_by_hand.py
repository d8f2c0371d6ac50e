"""A client in another language, played by this test: it reads only the committed JSON
Schema (messages/wire.schema.json), never our message classes, builds payloads with plain
msgpack and struct, and the project's decoder must take them with the values given, and
refuse them once one value breaks a documented bound or rule."""

from __future__ import annotations

import json
import math
import random
import re
import struct
from pathlib import Path
from typing import Any, Callable

import msgpack
import pytest

from messages.schema import WireError, decode

SCHEMA = json.loads((Path(__file__).resolve().parents[2] / "messages" / "wire.schema.json").read_text("utf-8"))
DEFINITIONS: dict[str, dict[str, Any]] = SCHEMA["$defs"]
MESSAGES = [entry["$ref"].rsplit("/", 1)[1] for entry in SCHEMA["oneOf"]]
ENVELOPE = SCHEMA["x-wire"]["envelope"]
UNBOUNDED_SPAN = 1000.0  # how far from a missing bound values are drawn
NAME_CHARACTERS = "abcxyzABCXYZ0189_-"


class FloatArray:
    """An x-array value while it is built: its shape and its values, row-major."""

    def __init__(self, shape: tuple[int, ...], values: list[float]) -> None:
        self.shape, self.values = shape, values

    def packed(self) -> bytes:
        return struct.pack(f"<{len(self.values)}d", *self.values)


def referenced(schema: dict[str, Any]) -> str:
    return schema["$ref"].rsplit("/", 1)[1]


# --- what the documented rules (x-rules) ask of a payload, as a client reads them ------------------


def _line_of_sight(body: dict[str, Any], full: bool) -> None:
    body["visible"] = full  # bearing is present exactly when visible


def _obstacle(body: dict[str, Any], full: bool) -> None:
    body["found"] = full  # range and bearing are present exactly when found
    if full:
        body["range"] = body["max_range"] / 2  # at most max_range


def _template_sensors(body: dict[str, Any], full: bool) -> None:
    body["fidelity"] = "lip" if full else "unicycle"  # the lip fields come exactly at lip


def _robot_state(body: dict[str, Any], full: bool) -> None:
    pose = body["base_pose"].values  # a unit quaternion
    norm = math.sqrt(sum(q * q for q in pose[3:]))
    pose[3:] = [q / norm for q in pose[3:]]


def _obstacle_record(body: dict[str, Any], full: bool) -> None:
    if body["kind"] == "cylinder":  # first two half extents equal
        body["half_extents"].values[1] = body["half_extents"].values[0]


def _as_built(body: dict[str, Any], full: bool) -> None:
    """Rules the builder keeps anyway: names within a list differ (it numbers them), and
    optional fields that belong together are all present or all absent."""


RULES: dict[str, Callable[[dict[str, Any], bool], None]] = {
    "LineOfSightReply": _line_of_sight,
    "ObstacleReply": _obstacle,
    "TemplateSensors": _template_sensors,
    "LipCommand": _as_built,
    "RobotState": _robot_state,
    "TrackedPose": _robot_state,
    "Obstacle": _obstacle_record,
    "WorldState": _as_built,
    "EpisodeInfo": _as_built,
}


# --- building from the schema ------------------------------------------------------------------


class Builder:
    """Values for fields, read off their JSON Schema alone. ``full``: optional fields too;
    ``edge``: "low" or "high" puts every bounded value on its documented bound (every
    number, element, length, row and item count), which must be taken too, so that a
    document looser than the code fails here; ``whole``: numbers as msgpack integers where
    the bounds allow (the document says a float field takes one)."""

    def __init__(self, seed: int, full: bool, edge: str | None = None, whole: bool = False) -> None:
        self.rng = random.Random(seed)
        self.full = full
        self.edge = edge
        self.whole = whole

    def record(self, type_name: str, index: int = 0) -> dict[str, Any]:
        """A record's map; ``index``, its place in a list, keeps its names unique there."""
        definition = DEFINITIONS[type_name]
        body: dict[str, Any] = {}
        for field, schema in definition["properties"].items():
            if field in ENVELOPE:
                body[field] = schema["const"]
            elif field in definition["required"] or self.full:
                body[field] = self.value(schema, index)
        if "x-rules" in definition:
            RULES[type_name](body, self.full)
        return body

    def value(self, schema: dict[str, Any], index: int = 0) -> Any:
        if "x-array" in schema:
            return self.array(schema["x-array"])
        if "$ref" in schema:
            return self.record(referenced(schema), index)
        kind = schema["type"]
        if kind in ("number", "integer"):
            lo, hi = self._span(schema)
            if self.edge is not None and self._bound(schema) is not None:
                return self._bound(schema)
            if kind == "integer":
                return self.rng.randint(lo, min(hi, lo + 10**6))
            if self.whole and math.ceil(lo) <= math.floor(hi):
                return self.rng.randint(math.ceil(lo), math.floor(hi))
            return self.rng.uniform(lo, hi)
        if kind == "boolean":
            return self.rng.random() < 0.5
        if kind == "string":
            return self.string(schema, index)
        if kind == "array":
            # At the lower bounds one item, not none, so that its fields are at theirs.
            count = {"low": 1, "high": schema["maxItems"]}.get(self.edge, self.rng.randint(0, min(schema["maxItems"], 3)))
            return [self.value(schema["items"], i) for i in range(count)]
        raise AssertionError(f"the schema has a type this client does not know: {schema}")

    def string(self, schema: dict[str, Any], index: int) -> str:
        if "enum" in schema:
            return self.rng.choice(schema["enum"])
        if "pattern" in schema:
            if self.edge == "low":
                name = NAME_CHARACTERS[index % len(NAME_CHARACTERS)] * schema["minLength"]
            else:  # unique within a list: the index comes before the first underscore
                length = schema["maxLength"] if self.edge == "high" else 12
                name = f"n{index}_"
                name += "".join(self.rng.choice(NAME_CHARACTERS) for _ in range(length - len(name)))
            assert schema["minLength"] <= len(name) <= schema["maxLength"]
            assert re.fullmatch(schema["pattern"], name), "this client's names no longer fit the pattern"
            return name
        length = {"low": 0, "high": schema["maxLength"]}.get(self.edge, min(schema["maxLength"], 20))
        return "".join(self.rng.choice("état ✓ abc") for _ in range(length))

    def array(self, array: dict[str, Any]) -> FloatArray:
        assert (array["dtype"], array["byte-order"]) == ("float64", "little")
        rows = {"low": 0, "high": array.get("max-rows")}.get(self.edge, 3)  # of a free leading dimension
        shape = tuple(rows if size is None else size for size in array["shape"])
        lo, hi = self._span(array)
        bound = self._bound(array) if self.edge is not None else None
        values = [self.rng.uniform(lo, hi) if bound is None else bound for _ in range(math.prod(shape))]
        return FloatArray(shape, values)

    def _bound(self, bounds: dict[str, Any]) -> Any:
        return bounds.get("minimum" if self.edge == "low" else "maximum")

    def _span(self, bounds: dict[str, Any]) -> tuple[Any, Any]:
        lo, hi = bounds.get("minimum"), bounds.get("maximum")
        lo = lo if lo is not None else (hi if hi is not None else 0.0) - UNBOUNDED_SPAN
        hi = hi if hi is not None else lo + UNBOUNDED_SPAN
        return lo, hi


def wire(value: Any) -> Any:
    """A built value as msgpack takes it: arrays into their bytes."""
    if isinstance(value, FloatArray):
        return value.packed()
    if isinstance(value, dict):
        return {key: wire(item) for key, item in value.items()}
    if isinstance(value, list):
        return [wire(item) for item in value]
    return value


def packed(body: dict[str, Any]) -> bytes:
    return msgpack.packb(wire(body), use_bin_type=True)


def assert_decoded_as_given(decoded: Any, body: dict[str, Any], type_name: str) -> None:
    assert type(decoded).__name__ == type_name
    for field, schema in DEFINITIONS[type_name]["properties"].items():
        if field in ENVELOPE:
            continue
        value = getattr(decoded, field)
        if field not in body:
            assert value is None, field
            continue
        given = body[field]
        if isinstance(given, FloatArray):
            assert value.shape == given.shape, field
            assert value.ravel().tolist() == given.values, field
        elif "$ref" in schema:
            assert_decoded_as_given(value, given, referenced(schema))
        elif schema["type"] == "array":
            assert len(value) == len(given), field
            for item, given_item in zip(value, given):
                if "$ref" in schema["items"]:
                    assert_decoded_as_given(item, given_item, referenced(schema["items"]))
                else:
                    assert item == given_item, field
        else:
            assert value == given and type(value) is (float if schema["type"] == "number" else type(given)), field


# --- (a) valid payloads, as documented, are taken with their values -------------------------------


def test_every_documented_rule_is_followed_here() -> None:
    """A new rule in the document is a rule this client must learn to follow."""
    assert {name for name, d in DEFINITIONS.items() if "x-rules" in d} == set(RULES)


VARIANTS = {  # (every field, edge, whole numbers)
    "every-field": (True, None, False),
    "every-field-at-lower-bounds": (True, "low", False),
    "every-field-at-upper-bounds": (True, "high", False),
    "required-only": (False, None, False),
    "whole-numbers": (True, None, True),
}


@pytest.mark.parametrize("type_name", MESSAGES)
@pytest.mark.parametrize("variant", VARIANTS)
def test_a_payload_built_from_the_schema_alone_decodes_with_its_values(type_name: str, variant: str) -> None:
    full, edge, whole = VARIANTS[variant]
    for seed in range(3):
        body = Builder(seed, full, edge, whole).record(type_name)
        assert_decoded_as_given(decode(packed(body)), body, type_name)


def test_the_envelope_is_as_documented() -> None:
    assert SCHEMA["x-wire"]["float-arrays"] == {"msgpack": "bin", "dtype": "float64", "byte-order": "little",
                                                "order": "row-major"}
    for type_name in MESSAGES:
        body = Builder(0, full=False).record(type_name)
        assert body["type"] == type_name and body["schema"] == SCHEMA["x-wire"]["schema-version"]


# --- (b) a payload that breaks a documented bound or rule is refused ------------------------------


def broken_values(schema: dict[str, Any], valid: Any, builder: Builder) -> list[tuple[str, Any]]:
    """(what is broken, a value just beyond it) for every bound the schema documents."""
    cases: list[tuple[str, Any]] = []
    if "x-array" in schema:
        array = schema["x-array"]
        if "minimum" in array:
            cases.append(("element minimum", _with_first(valid, math.nextafter(array["minimum"], -math.inf))))
        if "maximum" in array:
            cases.append(("element maximum", _with_first(valid, math.nextafter(array["maximum"], math.inf))))
        cases.append(("finite", _with_first(valid, math.nan)))
        row = math.prod(valid.shape[1:])
        if "max-rows" in array:
            rows = array["max-rows"] + 1
            cases.append(("max-rows", FloatArray((rows, *valid.shape[1:]), [0.0] * (rows * row))))
        if "max-rows" not in array or row > 1:  # bytes that make no whole number of rows
            cases.append(("shape", FloatArray(valid.shape, valid.values + [0.0])))
        return cases
    kind = schema.get("type")
    if kind in ("number", "integer"):
        step = (lambda v, d: math.nextafter(v, d * math.inf)) if kind == "number" else (lambda v, d: v + d)
        lowest = SCHEMA["x-wire"]["integers"]["minimum"]  # msgpack has no integer below it
        if "minimum" in schema and (kind == "number" or schema["minimum"] > lowest):
            cases.append(("minimum", step(schema["minimum"], -1)))
        if "maximum" in schema:
            cases.append(("maximum", step(schema["maximum"], 1)))
        cases.append(("type", True))
        if kind == "number":
            cases += [("finite", math.nan), ("finite", math.inf)]
    elif kind == "string":
        if "enum" in schema:
            cases.append(("enum", "none-of-these"))
        if "pattern" in schema:
            cases += [("pattern", "a b"), ("pattern", "a/b"), ("minLength", "")]
        if "maxLength" in schema:
            cases.append(("maxLength", "x" * (schema["maxLength"] + 1)))
    elif kind == "array":
        cases.append(("maxItems", [builder.value(schema["items"], i) for i in range(schema["maxItems"] + 1)]))
    return cases


def _with_first(array: FloatArray, value: float) -> FloatArray:
    return FloatArray(array.shape, [value] + array.values[1:])


def bound_cases() -> list[tuple[str, str, str, Any]]:
    """(type, field path, what, payload body) for every bound of every message's fields and of
    the fields of the first record in its lists."""
    cases = []
    for type_name in MESSAGES:
        builder = Builder(1, full=True)
        body = builder.record(type_name)
        for field, schema in DEFINITIONS[type_name]["properties"].items():
            if field in ENVELOPE:
                continue
            if schema.get("type") == "array" and not body[field]:
                body[field] = [builder.value(schema["items"])]  # a first item to break
            for what, bad in broken_values(schema, body[field], builder):
                cases.append((type_name, field, what, {**body, field: bad}))
            if schema.get("type") == "array" and "$ref" in schema["items"]:
                record = referenced(schema["items"])
                for inner, inner_schema in DEFINITIONS[record]["properties"].items():
                    for what, bad in broken_values(inner_schema, body[field][0][inner], builder):
                        items = [{**body[field][0], inner: bad}, *body[field][1:]]
                        cases.append((type_name, f"{field}[0].{inner}", what, {**body, field: items}))
    return cases


BOUND_CASES = bound_cases()


@pytest.mark.parametrize("type_name, path, what, body", BOUND_CASES,
                         ids=[f"{t}.{p}-{w}" for t, p, w, _ in BOUND_CASES])
def test_a_value_beyond_a_documented_bound_is_refused_naming_its_field(type_name, path, what, body) -> None:
    with pytest.raises(WireError) as refused:
        decode(packed(body))
    assert str(refused.value).startswith(f"{type_name}.{path}"), str(refused.value)


@pytest.mark.parametrize("type_name", MESSAGES)
def test_a_missing_required_field_or_an_unknown_one_is_refused(type_name: str) -> None:
    body = Builder(2, full=True).record(type_name)
    for field in DEFINITIONS[type_name]["required"]:
        with pytest.raises(WireError):
            decode(packed({key: value for key, value in body.items() if key != field}))
    with pytest.raises(WireError, match="unknown field"):
        decode(packed({**body, "extra": 1}))
    with pytest.raises(WireError, match="version"):
        decode(packed({**body, "schema": body["schema"] + 1}))


@pytest.mark.parametrize("type_name, change", [
    ("LineOfSightReply", {"visible": False}),  # a bearing although not visible
    ("ObstacleReply", {"found": False}),  # a range although not found
    ("TemplateSensors", {"fidelity": "unicycle"}),  # lip fields from a unicycle
    ("LipCommand", {"landing_side": None}),  # a landing without its side
])
def test_a_payload_that_breaks_a_documented_rule_is_refused(type_name: str, change: dict[str, Any]) -> None:
    body = Builder(3, full=True).record(type_name)
    body.update(change)
    body = {key: value for key, value in body.items() if value is not None}
    with pytest.raises(WireError):
        decode(packed(body))


def test_a_record_that_breaks_its_rule_inside_a_message_is_refused() -> None:
    body = Builder(4, full=True).record("WorldState")
    body["robots"][0]["base_pose"].values[3:] = [2.0, 0.0, 0.0, 0.0]  # not a unit quaternion
    with pytest.raises(WireError, match=r"^WorldState\.robots\[0\]\.base_pose"):
        decode(packed(body))
    body = Builder(4, full=True).record("EpisodeInfo")
    body["robots"][1]["name"] = body["robots"][0]["name"]
    with pytest.raises(WireError, match=r"^EpisodeInfo\.robots\[1\]"):
        decode(packed(body))


def test_a_payload_beyond_the_documented_size_is_refused() -> None:
    body = Builder(5, full=False).record("EpisodeEvent")
    with pytest.raises(WireError, match="bytes, more than"):
        decode(packed({**body, "pad": b"\0" * SCHEMA["x-wire"]["max-payload-bytes"]}))
