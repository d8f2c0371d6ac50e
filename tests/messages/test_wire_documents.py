"""The wire documents (messages/WIRE.md, messages/wire.schema.json): the committed copies are
what `pursuit schema` makes now, every type and field is documented, the JSON Schema is
valid JSON Schema that what the project sends satisfies, and the command stays light."""

from __future__ import annotations

import dataclasses
import json
import math
import re
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

import jsonschema
import msgpack
import pytest

from deploy.cli import main
from deploy.commands.schema import REGENERATE, documents
from messages.describe import MARKDOWN_FILE, SCHEMA_FILE, described_types, docstring_of, rules_of, wire_schema
from messages.fields import Array, Float, Optional, wire
from messages.schema import message_types
from test_schema import one_of_each
from test_template import template_samples

ROOT = Path(__file__).resolve().parents[2]
MESSAGES_DIR = ROOT / "messages"
HEAVY = ("zenoh", "mujoco", "rerun", "pinocchio", "osqp", "scipy", "matplotlib", "pyarrow")


def test_the_documents_do_not_depend_on_which_module_was_imported_first() -> None:
    """Types register as their modules are imported, in whatever order a process does."""
    probe = ("import sys; import messages.world, messages.template, messages.telemetry; "
             "from deploy.commands.schema import documents; sys.stdout.write(documents('json')['wire.schema.json'])")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert done.stdout == documents("json")[SCHEMA_FILE]


@pytest.mark.parametrize("name", [MARKDOWN_FILE, SCHEMA_FILE])
def test_the_committed_documents_are_current(name: str) -> None:
    fresh = documents()[name]
    committed = (MESSAGES_DIR / name).read_text("utf-8")
    assert committed == fresh, f"messages/{name} differs from the declarations: regenerate it with `{REGENERATE}`"


def test_the_command_writes_both_files_or_prints_one(tmp_path: Path, capsysbinary) -> None:
    assert main(["schema", "--out", str(tmp_path / "new")]) == 0
    assert {p.name: p.read_text("utf-8") for p in (tmp_path / "new").iterdir()} == documents()
    capsysbinary.readouterr()
    assert main(["schema", "--format", "json"]) == 0
    assert json.loads(capsysbinary.readouterr().out.decode("utf-8")) == wire_schema()
    assert main(["schema"]) == 0
    assert capsysbinary.readouterr().out.decode("utf-8") == documents("markdown")[MARKDOWN_FILE]
    assert main(["schema", "--format", "both"]) == 2  # two files need a directory
    (tmp_path / "file").write_text("")
    assert main(["schema", "--out", str(tmp_path / "file")]) == 2


def test_the_command_imports_nothing_heavy(tmp_path: Path) -> None:
    probe = (f"import sys\nfrom deploy.cli import main\nassert main(['schema', '--out', {str(tmp_path)!r}]) == 0\n"
             f"print(sorted(m for m in sys.modules if m.split('.')[0] in {HEAVY!r}))\n")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "[]"


# --- complete ---------------------------------------------------------------------------------


def test_every_type_field_and_rule_is_documented() -> None:
    undocumented = []
    for cls in described_types():
        if not docstring_of(cls):
            undocumented.append(f"{cls.__name__}: no docstring")
        if rules_of(cls) == "":
            undocumented.append(f"{cls.__name__}._check_invariants: no docstring (the document's rules)")
        for field in dataclasses.fields(cls):
            meta = field.metadata
            if not meta["doc"]:
                undocumented.append(f"{cls.__name__}.{field.name}: no doc")
            spec = meta["wire"].inner if isinstance(meta["wire"], Optional) else meta["wire"]
            if isinstance(spec, (Float, Array)) and not meta["unit"]:
                undocumented.append(f"{cls.__name__}.{field.name}: no unit")
    assert not undocumented, "declare them with wire(..., unit=, doc=): " + "; ".join(undocumented)


def test_every_message_type_is_described_with_every_field() -> None:
    schema = wire_schema()
    assert sorted(ref["$ref"].rsplit("/", 1)[1] for ref in schema["oneOf"]) == sorted(message_types())
    for cls in described_types():
        properties = schema["$defs"][cls.__name__]["properties"]
        assert [name for name in properties if name not in ("schema", "type")] == \
               [field.name for field in dataclasses.fields(cls)]


def test_every_frame_named_is_defined_and_every_key_carries_described_types() -> None:
    schema = wire_schema()
    for definition in schema["$defs"].values():
        for described in definition["properties"].values():
            if "x-frame" in described:
                assert described["x-frame"] in schema["x-frames"]
    named = {sample["type"] for entry in schema["x-keys"] for sample in entry.get("samples", ())}
    named |= {entry["query"][part] for entry in schema["x-keys"] if "query" in entry for part in ("request", "reply")}
    assert named - {None} <= set(schema["$defs"])
    assert set(message_types()) <= named, "a message type that travels on no key"


def test_the_markdown_shows_every_field_of_every_type() -> None:
    text = documents("markdown")[MARKDOWN_FILE]
    for name, definition in wire_schema()["$defs"].items():
        section = text.split(f"\n#### {name}\n", 1)[1].split("\n#### ", 1)[0].split("\n## ", 1)[0]
        rows = re.findall(r"^\| `(\w+)`", section, flags=re.MULTILINE)
        assert rows == list(definition["properties"]), name
    for kind in wire_schema()["x-keys"]:
        assert f"`{kind['key']}`" in text


# --- valid JSON Schema, and true of what we send ------------------------------------------------------


def test_the_json_schema_is_valid_json_schema() -> None:
    jsonschema.Draft202012Validator.check_schema(json.loads((MESSAGES_DIR / SCHEMA_FILE).read_text("utf-8")))


def check_arrays(body: dict[str, Any], definition: dict[str, Any], definitions: dict[str, Any]) -> None:
    """What a generic validator cannot check: every x-array field's bytes against its shape
    and bounds, in records too."""
    for name, value in body.items():
        described = definition["properties"][name]
        if "x-array" in described:
            array = described["x-array"]
            row = 8 * math.prod(array["shape"][1:])
            rows, rest = divmod(len(value), row)
            assert rest == 0 and rows == (array["shape"][0] if array["shape"][0] is not None else rows), name
            assert rows <= array.get("max-rows", rows), name
            values = [v for (v,) in struct.iter_unpack("<d", value)]
            assert all(array.get("minimum", -math.inf) <= v <= array.get("maximum", math.inf) for v in values), name
        elif "$ref" in described.get("items", {}):
            record = definitions[described["items"]["$ref"].rsplit("/", 1)[1]]
            for item in value:
                check_arrays(item, record, definitions)


@pytest.mark.parametrize("message", one_of_each() + template_samples(), ids=lambda m: type(m).__name__)
def test_what_the_project_sends_satisfies_the_schema(message) -> None:
    schema = json.loads((MESSAGES_DIR / SCHEMA_FILE).read_text("utf-8"))
    body = msgpack.unpackb(message.encode(), raw=False)
    jsonschema.Draft202012Validator(schema).validate(body)
    check_arrays(body, schema["$defs"][type(message).__name__], schema["$defs"])


def test_the_schema_refuses_what_the_decoder_refuses() -> None:
    """The validator is not vacuous: a bad value, an unknown field, a missing one."""
    validator = jsonschema.Draft202012Validator(json.loads((MESSAGES_DIR / SCHEMA_FILE).read_text("utf-8")))
    sample = next(m for m in one_of_each() if type(m).__name__ == "Status")
    body = msgpack.unpackb(sample.encode(), raw=False)
    for bad in ({**body, "role": "referee"}, {**body, "tick": -1}, {**body, "extra": 0},
                {k: v for k, v in body.items() if k != "fell"}, {**body, "robot": "a/b"}, {**body, "schema": body["schema"] + 1}):
        assert not validator.is_valid(bad), bad


# --- declarations the document could not describe are refused at once --------------------------------


def test_a_declaration_that_contradicts_its_metadata_is_refused() -> None:
    with pytest.raises(TypeError, match="unknown frame 'pelvis'"):
        wire(Array(3), unit="m", frame="pelvis")
    with pytest.raises(TypeError, match="name 2 dimensions"):
        wire(Array(3), axes=(("x", "y", "z"), None))
    with pytest.raises(TypeError, match="2 names"):
        wire(Array(3), axes=(("x", "y"),))
    with pytest.raises(TypeError, match="3 units"):
        wire(Optional(Array(None, 2, max_rows=4)), unit="m, m, rad")
    with pytest.raises(TypeError, match="3 units"):
        wire(Float(), unit="m, m, rad")
