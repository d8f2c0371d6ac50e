"""Field specifications: what one field of a message may hold, and how it looks on the wire.

Each message declares one spec per field (``wire(Array(N_JOINTS, lo=0.0, hi=1.0))``), so the
validation rules sit next to the field they guard and adding a field is one line. A spec
has three duties:

- ``check``: validate (and normalise) a value given to a message's constructor, so no
  invalid message exists in the sending process either.
- ``from_wire``: validate an unpacked msgpack value and turn it into the field's value
  (bytes into an array, a map into a nested record). Decoding uses only this, not
  ``check``: a second pass over values that were just validated would double the cost.
- ``to_wire``: the msgpack-ready form of a valid value.

Arrays travel as msgpack ``bin`` holding little-endian float64, with the shape taken from
the spec rather than from the payload: the receiver must know the shape to validate it
anyway, and a free leading dimension (a list of footsteps) follows from the byte count.
Raw bytes rather than float lists: msgpack copies a ``bin`` in one piece where a list
costs a Python float per element each way, so encoding and decoding take about half the
time; a float takes 8 bytes instead of 9 (a Proprioception's eleven arrays: 1330 bytes
instead of 1465); and ``frombuffer`` gives read-only arrays over msgpack's immutable bytes
for free.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from typing import Any, Mapping

import numpy as np

from messages.errors import WireError
from messages.frames import FRAMES
from messages.names import name_problem

_F64 = np.dtype("<f8")
_BIGGEST = sys.float_info.max
# Above this many elements numpy's reductions beat Python's builtins on a list.
_NUMPY_CHECK_SIZE = 64
# Signed 64-bit, so that peers in languages without big integers can read every integer.
_INT_MAX = 2**63 - 1


def wire(spec: Spec, *, unit: str | None = None, frame: str | None = None, doc: str | None = None,
         axes: tuple[tuple[str, ...] | None, ...] | None = None) -> Any:
    """Declare a dataclass field by its spec; optional fields default to None so a sender
    may leave out what its body does not measure (a real NAO has no centre of pressure).

    ``unit`` (SI, e.g. "rad/s"; "1" for a ratio; for an array whose components differ, one
    unit per component of the last axis, e.g. "m, m, rad"), ``frame`` (a name of
    ``messages.frames.FRAMES``), ``doc`` (one line for a reader of the wire in another
    language) and, for an array, ``axes`` (per dimension, the names of its entries, or None)
    travel with the spec, so the wire document is made from the declarations themselves
    and cannot drift from them. A declaration they contradict is refused here, at import.
    """
    _check_metadata(spec, unit, frame, axes)
    metadata = {"wire": spec, "unit": unit, "frame": frame, "doc": doc, "axes": axes}
    if spec.optional:
        return dataclasses.field(default=None, metadata=metadata)
    return dataclasses.field(metadata=metadata)


def _check_metadata(spec: Spec, unit: str | None, frame: str | None,
                    axes: tuple[tuple[str, ...] | None, ...] | None) -> None:
    if frame is not None and frame not in FRAMES:
        raise TypeError(f"unknown frame {frame!r}: one of {', '.join(FRAMES)} (or add it to messages/frames.py)")
    array = spec.inner if isinstance(spec, Optional) else spec
    shape = array.shape if isinstance(array, Array) else ()
    if axes is not None:
        if len(axes) != len(shape):
            raise TypeError(f"axes {axes!r} name {len(axes)} dimensions of an array of {len(shape)}")
        for size, names in zip(shape, axes):
            if names is not None and len(names) != size:
                raise TypeError(f"{len(names)} names {names!r} for a dimension of {size}")
    if unit is not None and ", " in unit:
        count = len(unit.split(", "))
        if not shape or shape[-1] != count:
            raise TypeError(f"{count} units {unit!r}, but the last axis has {shape[-1] if shape else 'no'} components")


class Spec:
    optional = False

    def check(self, value: Any, owner: str, path: str) -> Any:
        raise NotImplementedError

    def from_wire(self, raw: Any, owner: str, path: str) -> Any:
        # Scalars look the same on the wire and in Python.
        return self.check(raw, owner, path)

    def to_wire(self, value: Any) -> Any:
        return value


def type_name_of(value: Any) -> str:
    """A value's type as msgpack users know it (nil, not NoneType)."""
    return "nil" if value is None else type(value).__name__


def _range_reason(value: float, lo: float, hi: float) -> str:
    if not math.isfinite(value):
        return "not finite"
    bounds = []
    if lo > -_BIGGEST:
        bounds.append(f">= {lo:g}")
    if hi < _BIGGEST:
        bounds.append(f"<= {hi:g}")
    return f"{value!r} out of range (must be {' and '.join(bounds)})"


class Float(Spec):
    """A finite float, optionally bounded; never NaN: absence is spelled ``Optional``."""

    def __init__(self, lo: float = -_BIGGEST, hi: float = _BIGGEST) -> None:
        self.lo, self.hi = float(lo), float(hi)

    def check(self, value: Any, owner: str, path: str) -> float:
        if type(value) is not float:
            # Peers in other languages may write a whole number as an int; numpy scalars
            # come from local code. Both are fine, bools are not numbers here.
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise WireError(owner, path, f"expected a number, got {type_name_of(value)}")
            try:
                value = float(value)
            except OverflowError:
                raise WireError(owner, path, "integer too large for a float") from None
        if not self.lo <= value <= self.hi:
            raise WireError(owner, path, _range_reason(value, self.lo, self.hi))
        return value


class Int(Spec):
    def __init__(self, lo: int = -_INT_MAX - 1, hi: int = _INT_MAX) -> None:
        self.lo, self.hi = lo, hi

    def check(self, value: Any, owner: str, path: str) -> int:
        if type(value) is not int:
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise WireError(owner, path, f"expected an integer, got {type_name_of(value)}")
            value = int(value)
        if not self.lo <= value <= self.hi:
            raise WireError(owner, path, f"{value} out of range [{self.lo}, {self.hi}]")
        return value


class Bool(Spec):
    def check(self, value: Any, owner: str, path: str) -> bool:
        if type(value) is not bool:
            if not isinstance(value, np.bool_):
                raise WireError(owner, path, f"expected a bool, got {type_name_of(value)}")
            value = bool(value)
        return value


class Text(Spec):
    """Free text for humans (a state label, an event's detail); bounded so a log line stays
    a line and a peer cannot fill the recorder with one field."""

    def __init__(self, max_len: int) -> None:
        self.max_len = max_len

    def check(self, value: Any, owner: str, path: str) -> str:
        if type(value) is not str:
            raise WireError(owner, path, f"expected a string, got {type_name_of(value)}")
        if len(value) > self.max_len:
            raise WireError(owner, path, f"string of {len(value)} characters, longer than {self.max_len}")
        return value


class Name(Spec):
    """A robot or frame name: the same rule as a key-expression chunk, so that any name found
    in a message can also be used to build a key."""

    def check(self, value: Any, owner: str, path: str) -> str:
        problem = name_problem(value)
        if problem is not None:
            raise WireError(owner, path, f"bad name: {problem}")
        return value


class Choice(Spec):
    """One of a few strings; ``options`` may map each to its meaning, for the wire document."""

    def __init__(self, options: tuple[str, ...] | Mapping[str, str]) -> None:
        self.choices = tuple(options)  # in their declared order
        self.meanings = dict(options) if isinstance(options, Mapping) else {}
        self.options = frozenset(options)
        self._listed = ", ".join(options)

    def check(self, value: Any, owner: str, path: str) -> str:
        if type(value) is not str:
            raise WireError(owner, path, f"expected a string, got {type_name_of(value)}")
        if value not in self.options:
            shown = value if len(value) <= 32 else value[:32] + "..."
            raise WireError(owner, path, f"{shown!r} is not one of {self._listed}")
        return value


class Optional(Spec):
    optional = True

    def __init__(self, inner: Spec) -> None:
        self.inner = inner

    def check(self, value: Any, owner: str, path: str) -> Any:
        return None if value is None else self.inner.check(value, owner, path)

    def from_wire(self, raw: Any, owner: str, path: str) -> Any:
        return None if raw is None else self.inner.from_wire(raw, owner, path)

    def to_wire(self, value: Any) -> Any:
        return self.inner.to_wire(value)


def _index_text(flat_index: int, shape: tuple[int, ...]) -> str:
    return "".join(f"[{i}]" for i in np.unravel_index(flat_index, shape))


class Array(Spec):
    """A float64 array of fixed shape, or with a free leading dimension (``None``) bounded by
    ``max_rows``. Checked arrays are private read-only copies, so a frozen message stays
    frozen and the sender cannot change it after validation."""

    def __init__(self, *shape: int | None, lo: float = -_BIGGEST, hi: float = _BIGGEST,
                 max_rows: int | None = None) -> None:
        if None in shape[1:]:
            raise TypeError("only the leading dimension may be free")
        if (shape[0] is None) != (max_rows is not None):
            raise TypeError("a free leading dimension needs max_rows, and only it")
        self.shape = shape
        self.lo, self.hi = float(lo), float(hi)
        self.max_rows = max_rows
        self._row_bytes = 8 * math.prod(shape[1:])
        self._fixed_shape = shape if shape[0] is not None else None
        self._ranged = self.lo > -_BIGGEST or self.hi < _BIGGEST

    def _shape_text(self) -> str:
        return "(" + ", ".join("M" if d is None else str(d) for d in self.shape) + ")"

    @property
    def fixed(self) -> bool:
        return self._fixed_shape is not None

    def rows_on_wire(self, raw: Any, owner: str, path: str) -> int:
        """The number of rows in ``raw``, once its type and length fit this array."""
        if type(raw) is not bytes:
            raise WireError(owner, path, f"expected float64 bytes (bin), got {type_name_of(raw)}")
        rows, remainder = divmod(len(raw), self._row_bytes)
        if remainder or (self.shape[0] is not None and rows != self.shape[0]):
            raise WireError(owner, path, f"{len(raw)} bytes do not make a {self._shape_text()} float64 array")
        if self.max_rows is not None and rows > self.max_rows:
            raise WireError(owner, path, f"{rows} rows, more than {self.max_rows}")
        return rows

    def from_wire(self, raw: Any, owner: str, path: str) -> np.ndarray:
        rows = self.rows_on_wire(raw, owner, path)
        # A read-only view on the immutable bytes msgpack made: no copy needed to keep
        # the message frozen.
        array = np.frombuffer(raw, dtype=_F64)
        if len(self.shape) > 1:
            array = array.reshape((rows, *self.shape[1:]))
        self._check_values(array, owner, path)
        return array

    def check(self, value: Any, owner: str, path: str) -> np.ndarray:
        if type(value) is np.ndarray and value.dtype == _F64 and value.shape == self._fixed_shape:
            array = value.copy()  # the common case, worth skipping the general path for
            array.flags.writeable = False
            self._check_values(array, owner, path)
            return array
        try:
            given = np.asarray(value)
        except (TypeError, ValueError) as exc:
            raise WireError(owner, path, f"not an array of numbers ({exc})") from None
        if given.dtype.kind not in "fiu":
            raise WireError(owner, path, f"not an array of real numbers (dtype {given.dtype})")
        array = np.array(given, dtype=_F64)
        array.flags.writeable = False
        self._check_shape(array.shape, owner, path)
        self._check_values(array, owner, path)
        return array

    def _check_shape(self, shape: tuple[int, ...], owner: str, path: str) -> None:
        want = self.shape
        if len(shape) == len(want) and all(w is None or w == s for w, s in zip(want, shape)):
            if want[0] is None and shape[0] > self.max_rows:
                raise WireError(owner, path, f"{shape[0]} rows, more than {self.max_rows}")
            return
        raise WireError(owner, path, f"shape {shape}, expected {self._shape_text()}")

    def _check_values(self, array: np.ndarray, owner: str, path: str) -> None:
        if array.size == 0:
            return
        if array.size > _NUMPY_CHECK_SIZE:
            finite = bool(np.isfinite(array).all())
            in_range = finite and (not self._ranged or (self.lo <= array.min() and array.max() <= self.hi))
        else:
            flat = array.tolist() if array.ndim == 1 else array.ravel().tolist()
            # A NaN or inf anywhere makes the sum non-finite; a finite sum that overflowed
            # only sends us to the exact search below, which then finds nothing.
            finite = math.isfinite(sum(flat))
            in_range = finite and (not self._ranged or (self.lo <= min(flat) and max(flat) <= self.hi))
        if not in_range:
            self.find_bad_value(array, owner, path)

    def find_bad_value(self, array: np.ndarray, owner: str, path: str) -> None:
        """Raise for the first value out of bounds (NaN and inf are), if any."""
        for flat_index, value in enumerate(array.ravel().tolist()):
            if not self.lo <= value <= self.hi:
                raise WireError(owner, path + _index_text(flat_index, array.shape),
                                _range_reason(value, self.lo, self.hi))

    def to_wire(self, value: np.ndarray) -> bytes:
        return value.tobytes()


class FixedArrays:
    """Decodes (and, for a constructor, checks) every fixed-shape array field of one record
    type in a single numpy pass.

    Checked one by one, each array costs a few numpy calls, mostly interpreter overhead,
    which made a full Proprioception (eleven arrays) the most expensive message to decode.
    Joining their bytes and comparing against per-element bound vectors does them all in
    the calls of one; the per-field search then runs only to name the culprit of a failure.
    """

    def __init__(self, arrays: dict[str, Array]) -> None:
        if not all(spec.fixed for spec in arrays.values()):
            raise TypeError("only fixed-shape arrays can be decoded together")
        self.arrays = arrays
        self._sizes = {name: math.prod(spec.shape) for name, spec in arrays.items()}
        # One pair of bound vectors per combination of present optional arrays.
        self._bounds: dict[tuple[str, ...], tuple[np.ndarray, np.ndarray]] = {}

    def decode(self, present: list[tuple[str, Any]], owner: str) -> list[tuple[str, np.ndarray]]:
        """The arrays of ``present`` (field name, raw wire value), in that order."""
        for name, raw in present:
            self.arrays[name].rows_on_wire(raw, owner, name)
        values = np.frombuffer(b"".join(raw for _, raw in present), dtype=_F64)
        return self._split_checked(tuple(name for name, _ in present), values, owner)

    def check(self, given: list[tuple[str, np.ndarray]], owner: str) -> list[tuple[str, np.ndarray]]:
        """A constructor's arrays of ``given`` (field name, float64 array of the field's
        shape), in that order: copied together into one read-only buffer (the message's own,
        so that the caller's arrays can change afterwards) and checked in one pass."""
        values = np.concatenate([array.ravel() for _, array in given])
        values.flags.writeable = False
        return self._split_checked(tuple(name for name, _ in given), values, owner)

    def _split_checked(self, names: tuple[str, ...], values: np.ndarray, owner: str) -> list[tuple[str, np.ndarray]]:
        """``values`` (every array of ``names``, flat, in that order) as the fields' arrays
        (views of it), after one bounds check of the whole buffer."""
        lo, hi = self._bounds.get(names) or self._make_bounds(names)
        split = []
        start = 0
        for name in names:
            shape = self.arrays[name].shape
            size = self._sizes[name]
            array = values[start:start + size]
            start += size
            split.append((name, array.reshape(shape) if len(shape) > 1 else array))
        # NaN fails both comparisons and inf lies beyond the largest float bound.
        if not (np.less_equal(lo, values).all() and np.less_equal(values, hi).all()):
            for name, array in split:
                self.arrays[name].find_bad_value(array, owner, name)
        return split

    def takes(self, name: str, value: Any) -> bool:
        """Whether ``value`` is the common case `check` handles for field ``name``."""
        spec = self.arrays.get(name)
        return (spec is not None and type(value) is np.ndarray and value.dtype == _F64
                and value.shape == spec._fixed_shape)

    def _make_bounds(self, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
        lo = np.concatenate([np.full(self._sizes[name], self.arrays[name].lo) for name in names])
        hi = np.concatenate([np.full(self._sizes[name], self.arrays[name].hi) for name in names])
        self._bounds[names] = (lo, hi)
        return lo, hi


class TupleOf(Spec):
    """A bounded sequence (robots of a world state, link names); a tuple once checked, so the
    message stays immutable."""

    def __init__(self, item: Spec, max_len: int) -> None:
        self.item = item
        self.max_len = max_len

    def _check_length(self, value: Any, owner: str, path: str) -> None:
        if not isinstance(value, (list, tuple)):
            raise WireError(owner, path, f"expected an array, got {type_name_of(value)}")
        if len(value) > self.max_len:
            raise WireError(owner, path, f"{len(value)} items, more than {self.max_len}")

    def from_wire(self, raw: Any, owner: str, path: str) -> tuple[Any, ...]:
        self._check_length(raw, owner, path)
        return tuple(self.item.from_wire(item, owner, f"{path}[{i}]") for i, item in enumerate(raw))

    def check(self, value: Any, owner: str, path: str) -> tuple[Any, ...]:
        self._check_length(value, owner, path)
        return tuple(self.item.check(item, owner, f"{path}[{i}]") for i, item in enumerate(value))

    def to_wire(self, value: tuple[Any, ...]) -> list[Any]:
        return [self.item.to_wire(item) for item in value]


class Nested(Spec):
    """A record inside a message (one robot of a world state): a msgpack map without the
    envelope, validated by the record's own specs."""

    def __init__(self, record_type: type) -> None:
        self.record_type = record_type

    def from_wire(self, raw: Any, owner: str, path: str) -> Any:
        try:
            return self.record_type.from_map(raw)
        except WireError as error:
            raise error.nested_in(owner, path) from None

    def check(self, value: Any, owner: str, path: str) -> Any:
        if type(value) is not self.record_type:
            raise WireError(owner, path, f"expected a {self.record_type.__name__}, got {type_name_of(value)}")
        return value

    def to_wire(self, value: Any) -> dict[str, Any]:
        return value.to_map()
