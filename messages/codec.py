"""The msgpack envelope and the machinery that turns a dataclass with field specs into a
wire message.

A payload is one msgpack map: ``schema`` (the schema version), ``type`` (the message's
class name) and one entry per field, named as the dataclass field. Optional fields that
are None are left out. Decoding rejects anything else with a ``WireError``: a peer's
bytes can make us drop a message, never crash a control loop with a stray exception.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar, Self, TypeVar

import msgpack
import numpy as np

from messages.errors import WireError
from messages.fields import Array, FixedArrays, Optional, Spec, type_name_of
from messages.version import SCHEMA_VERSION

# The biggest legal messages (eight robots with 64 link poses each, a plan with the
# longest preview) encode to about 35 kB; anything far beyond that is a bug or an attack,
# and refusing it before unpacking bounds the memory and time a peer can make us spend.
MAX_PAYLOAD_BYTES = 256 * 1024

SCHEMA_KEY = "schema"
TYPE_KEY = "type"
_ENVELOPE_KEYS = frozenset((SCHEMA_KEY, TYPE_KEY))
_UNKNOWN_TYPE = "message"
_ABSENT = object()
# Below this many fixed-shape arrays, checking them one by one is cheaper than the numpy
# call overhead of checking them together.
_BATCH_FROM = 3

_MESSAGE_TYPES: dict[str, type[Message]] = {}

R = TypeVar("R", bound="Record")
M = TypeVar("M", bound="Message")


class Record:
    """A frozen dataclass whose fields are declared with ``fields.wire(spec)``.

    Every instance is validated when built, whatever built it; equality compares arrays
    element by element (a dataclass's default ``==`` cannot compare numpy arrays)."""

    __slots__ = ()
    _specs: ClassVar[tuple[tuple[str, Spec], ...]]
    _field_names: ClassVar[frozenset[str]]
    _specs_by_name: ClassVar[dict[str, Spec]]
    _fixed_arrays: ClassVar[FixedArrays]

    def __post_init__(self) -> None:
        owner = type(self).__name__
        fixed = self._fixed_arrays
        batch: list[tuple[str, np.ndarray]] | None = [] if len(fixed.arrays) >= _BATCH_FROM else None
        for name, spec in self._specs:
            value = getattr(self, name)
            if batch is not None and fixed.takes(name, value):
                batch.append((name, value))  # the common case: float64 arrays of the right shape
                continue
            checked = spec.check(value, owner, name)
            if checked is not value:
                object.__setattr__(self, name, checked)
        if batch is not None:
            if len(batch) >= _BATCH_FROM:
                for name, array in fixed.check(batch, owner):
                    object.__setattr__(self, name, array)
            else:
                for name, value in batch:
                    object.__setattr__(self, name, self._specs_by_name[name].check(value, owner, name))
        self._check_invariants()

    def _check_invariants(self) -> None:
        """Rules that tie fields together (a reply without a bearing cannot be 'visible');
        override and raise ``self._reject(...)``."""

    def _reject(self, path: str, reason: str) -> WireError:
        return WireError(type(self).__name__, path, reason)

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return all(_equal(getattr(self, name), getattr(other, name)) for name, _ in self._specs)

    __hash__ = None  # type: ignore[assignment]  # array fields are mutable types

    def to_map(self) -> dict[str, Any]:
        body: dict[str, Any] = {}
        for name, spec in self._specs:
            value = getattr(self, name)
            if value is not None:
                body[name] = spec.to_wire(value)
        return body

    @classmethod
    def from_map(cls, body: Any, skip: frozenset[str] = frozenset()) -> Self:
        """The record from an unpacked map; keys in ``skip`` (the envelope) are ignored."""
        owner = cls.__name__
        if type(body) is not dict:
            raise WireError(owner, "", f"expected a map, got {type_name_of(body)}")
        extra = body.keys() - cls._field_names - skip
        if extra:
            shown = sorted((key if type(key) is str else repr(key))[:40] for key in extra)
            raise WireError(owner, shown[0], "unknown field")
        # Built without __init__: from_wire has validated every value already, and running
        # the constructor's checks again would double the cost of decoding.
        made = object.__new__(cls)
        fixed_arrays = cls._fixed_arrays.arrays
        batch = []
        for name, spec in cls._specs:
            raw = body.get(name, _ABSENT)
            if raw is _ABSENT:
                if not spec.optional:
                    raise WireError(owner, name, "missing field")
                object.__setattr__(made, name, None)
            elif name in fixed_arrays and raw is not None:
                batch.append((name, raw))
            else:
                object.__setattr__(made, name, spec.from_wire(raw, owner, name))
        if len(batch) >= _BATCH_FROM:
            for name, array in cls._fixed_arrays.decode(batch, owner):
                object.__setattr__(made, name, array)
        else:
            for name, raw in batch:
                object.__setattr__(made, name, cls._specs_by_name[name].from_wire(raw, owner, name))
        made._check_invariants()
        return made


class Message(Record):
    """A record that travels on its own: it carries the envelope and can be decoded from
    bytes without knowing its type in advance."""

    __slots__ = ()

    def encode(self) -> bytes:
        body = self.to_map()
        body[SCHEMA_KEY] = SCHEMA_VERSION
        body[TYPE_KEY] = type(self).__name__
        payload = msgpack.packb(body, use_bin_type=True)
        if len(payload) > MAX_PAYLOAD_BYTES:
            # Refuse on the sender's side too, or every receiver would drop it silently.
            raise WireError(type(self).__name__, "", f"encoded to {len(payload)} bytes, "
                                                     f"more than {MAX_PAYLOAD_BYTES}")
        return payload

    @classmethod
    def decode(cls, payload: bytes) -> Self:
        """This message type from bytes; any other type, even a valid one, is rejected."""
        body, type_name = _open_envelope(payload, expected=cls.__name__)
        if type_name != cls.__name__:
            raise WireError(cls.__name__, TYPE_KEY, f"got a {_shown(type_name)}")
        return cls.from_map(body, _ENVELOPE_KEYS)


def record(cls: type[R]) -> type[R]:
    """Make a frozen, slotted dataclass of ``cls`` and collect its field specs."""
    made = dataclasses.dataclass(frozen=True, eq=False, slots=True)(cls)
    specs = tuple((f.name, f.metadata["wire"]) for f in dataclasses.fields(made))
    clash = {name for name, _ in specs} & _ENVELOPE_KEYS
    if clash:
        raise TypeError(f"{cls.__name__}: field names {sorted(clash)} are reserved for the envelope")
    made._specs = specs
    made._field_names = frozenset(name for name, _ in specs)
    made._specs_by_name = dict(specs)
    made._fixed_arrays = FixedArrays({name: array for name, array in map(_fixed_array, specs) if array is not None})
    return made


def _fixed_array(field: tuple[str, Spec]) -> tuple[str, Array | None]:
    name, spec = field
    if isinstance(spec, Optional):
        spec = spec.inner
    return name, spec if isinstance(spec, Array) and spec.fixed else None


def message(cls: type[M]) -> type[M]:
    """``record`` plus registration under its class name, the payload's type tag."""
    made = record(cls)
    if made.__name__ in _MESSAGE_TYPES:
        raise TypeError(f"message type {made.__name__} registered twice")
    _MESSAGE_TYPES[made.__name__] = made
    return made


def decode_any(payload: bytes) -> Message:
    """Any registered message from bytes, dispatched on its type tag. Types are registered
    when their module is imported: use ``messages.schema.decode``, which imports them all."""
    body, type_name = _open_envelope(payload, expected=None)
    cls = _MESSAGE_TYPES.get(type_name)
    if cls is None:
        raise WireError(_UNKNOWN_TYPE, TYPE_KEY, f"unknown message type {_shown(type_name)}")
    return cls.from_map(body, _ENVELOPE_KEYS)


def message_types() -> dict[str, type[Message]]:
    return dict(_MESSAGE_TYPES)


def _open_envelope(payload: Any, expected: str | None) -> tuple[dict[Any, Any], str]:
    """The unpacked map and its type tag, after every check that does not need the type."""
    owner = expected or _UNKNOWN_TYPE
    if not isinstance(payload, (bytes, bytearray, memoryview)):
        raise WireError(owner, "", f"payload must be bytes, got {type_name_of(payload)}")
    size = memoryview(payload).nbytes
    if size > MAX_PAYLOAD_BYTES:
        raise WireError(owner, "", f"payload of {size} bytes, more than {MAX_PAYLOAD_BYTES}")
    try:
        body = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises a zoo (ExtraData, StackError, UnicodeDecodeError, ...)
        raise WireError(owner, "", f"not msgpack ({type(exc).__name__}: {str(exc)[:80]})") from None
    if type(body) is not dict:
        raise WireError(owner, "", f"expected a map, got {type_name_of(body)}")
    type_name = body.get(TYPE_KEY)
    if type(type_name) is not str:
        raise WireError(owner, TYPE_KEY, "missing" if type_name is None else
                        f"expected a string, got {type_name_of(type_name)}")
    owner = expected or (type_name if type_name in _MESSAGE_TYPES else _UNKNOWN_TYPE)
    version = body.get(SCHEMA_KEY)
    if type(version) is not int:
        raise WireError(owner, SCHEMA_KEY, "missing" if version is None else
                        f"expected an integer, got {type_name_of(version)}")
    if version != SCHEMA_VERSION:
        raise WireError(owner, SCHEMA_KEY, f"version {version}, this build speaks {SCHEMA_VERSION}")
    return body, type_name


def _equal(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and np.array_equal(a, b)
    return a == b


def _shown(text: str) -> str:
    return repr(text if len(text) <= 40 else text[:40] + "...")
