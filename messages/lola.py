"""LoLA, the NAO v6's low-level interface, as a wire format: the robot's own, not ours.

A NAO v6 runs LoLA behind the Unix stream socket `/tmp/robocup`. Every 12 ms it writes one
sensor packet; the client answers with one actuator packet, which the motors take at the
next cycle. Both packets are msgpack maps in the old-spec compatible mode (strings as raw,
no bin type) with single-precision floats, keyed by the names below. Every array that has
one value per joint has 25 entries in `JOINTS` order: `messages.robot.JOINT_NAMES` (LoLA's
order without the hands) followed by LHand and RHand. There is no RHipYawPitch: on a NAO
the two hip yaw-pitch joints are one motor, RHipYawPitch follows LHipYawPitch.

The sensor packet (robot → client):

    Position[25] rad      Stiffness[25] 0..1   Current[25] A         Temperature[25] °C
    Status[25] int 0..3   Accelerometer[3]     Gyroscope[3] rad/s    Angles[2] rad (roll, pitch)
    FSR[8] kg             Touch[14] 0..1       Sonar[2] m            Battery[4]
    RobotConfig[4] str (body id, body version, head id, head version)

It is 896 bytes on a real NAO v6, and that size follows from the encoding: a 13-entry map
(1 byte), the key strings (1 byte + their length each), the 25-entry arrays behind a
3-byte array16 header, the shorter arrays behind a 1-byte fixarray header, every float a
5-byte float32, every Status a 1-byte positive fixint, and RobotConfig's four strings of
20, 5, 20 and 5 characters (ids like "P0000073A03S83I00011", versions "6.0.0") behind
their 1-byte fixstr headers. `pack_sensors` encodes exactly that way, so a packet with
such a RobotConfig is `SENSOR_PACKET_BYTES` long (tested).

The actuator packet (client → robot): Position[25], Stiffness[25], Chest[3] RGB,
LEar[10], REar[10], LEye[24] and REye[24] (8 LEDs × RGB), LFoot[3] and RFoot[3] RGB,
Skull[12], and optionally Sonar[2] booleans (emitters on). LED values are 0..1.

Two things differ between robots and between the teams' readings of the vendor's notes,
and are configuration (`LolaConfig`), not constants:
- Accelerometer signs. Our wire carries the specific force in the torso frame, about
  (0, 0, +9.81) m/s² standing still (`messages.body.Proprioception`). A public raw packet
  of a NAO leaning forward by 0.99 rad reads (8.67, 0.29, −5.49), which means x and z are
  reported negated; the default (−1, +1, −1) is B-Human's, who read it so. Check it on
  each robot (robot_agent/bridge/README.md).
- The Battery fields' order. Several teams note that the vendor's document has it wrong
  and read [charge, status, current, temperature]: that is the default.

Decoding never trusts the bytes: a packet that is not such a map, misses a key, has an
unknown one, or holds a value of the wrong type, length or range raises `WireError`
naming the packet, the key and the index (``LolaSensorPacket.Position[3]: not finite``).
`PacketStream` cuts packets out of a byte stream (the socket) without assuming how the
kernel splits it. Only numpy, msgpack and the standard library here: this module runs on
the robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterator

import msgpack
import numpy as np

from messages.errors import WireError
from messages.robot import JOINT_NAMES, N_JOINTS

CYCLE_S = 0.012  # s, one LoLA cycle (83⅓ Hz)
SOCKET_PATH = "/tmp/robocup"
SENSOR_PACKET_BYTES = 896  # a real NAO v6's sensor packet (see the module docstring)

HANDS: tuple[str, str] = ("LHand", "RHand")
JOINTS: tuple[str, ...] = JOINT_NAMES + HANDS
N_LOLA_JOINTS = len(JOINTS)  # 25

# The Touch array, in LoLA's order.
TOUCH_NAMES: tuple[str, ...] = (
    "ChestBoard/Button", "Head/Touch/Front", "Head/Touch/Middle", "Head/Touch/Rear",
    "LFoot/Bumper/Left", "LFoot/Bumper/Right", "LHand/Touch/Back", "LHand/Touch/Left", "LHand/Touch/Right",
    "RFoot/Bumper/Left", "RFoot/Bumper/Right", "RHand/Touch/Back", "RHand/Touch/Left", "RHand/Touch/Right",
)
CHEST_BUTTON = TOUCH_NAMES.index("ChestBoard/Button")

BATTERY_FIELDS: tuple[str, ...] = ("charge", "status", "current", "temperature")
DEFAULT_BATTERY_ORDER: tuple[str, ...] = ("charge", "status", "current", "temperature")
DEFAULT_ACCELEROMETER_SIGNS: tuple[float, float, float] = (-1.0, 1.0, -1.0)
DEFAULT_GYROSCOPE_SIGNS: tuple[float, float, float] = (1.0, 1.0, 1.0)

JOINT_STATUS_MAX = 3  # 0 normal … 3 critical
# |roll|, |pitch| ≤ π, as float32 rounds it: float32(π) is a little above π.
ANGLE_BOUND = float(np.nextafter(np.float32(math.pi), np.float32(4.0)))
MAX_TEXT = 64  # a RobotConfig entry; ids are 20 characters
# Far beyond any packet of either kind (the actuator packet is about 1 kB): a bound on what
# a broken peer can make a reader buffer.
MAX_PACKET_BYTES = 64 * 1024

SENSOR_PACKET = "LolaSensorPacket"
ACTUATOR_PACKET = "LolaActuatorPacket"

_PACK_OPTIONS = dict(use_bin_type=False, use_single_float=True)
_UNPACK_OPTIONS = dict(raw=False, use_list=True, strict_map_key=True)

if JOINTS[:N_JOINTS] != JOINT_NAMES:
    raise ImportError("messages.robot.JOINT_NAMES must be LoLA's joint order without the hands")


@dataclass(frozen=True)
class _Array:
    """One key of a packet: its field name here, its length, what its values are, and
    their bounds."""

    key: str
    name: str
    length: int
    kind: str  # "float", "int", "text" or "bool"
    lo: float = -math.inf
    hi: float = math.inf


_SENSOR_ARRAYS: tuple[_Array, ...] = (
    _Array("Stiffness", "stiffness", N_LOLA_JOINTS, "float", 0.0, 1.0),
    _Array("Position", "position", N_LOLA_JOINTS, "float"),
    _Array("Temperature", "temperature", N_LOLA_JOINTS, "float"),
    _Array("Current", "current", N_LOLA_JOINTS, "float"),
    _Array("Battery", "battery", len(BATTERY_FIELDS), "float"),
    _Array("Accelerometer", "accelerometer", 3, "float"),
    _Array("Gyroscope", "gyroscope", 3, "float"),
    _Array("Angles", "angles", 2, "float", -ANGLE_BOUND, ANGLE_BOUND),
    _Array("Sonar", "sonar", 2, "float", 0.0),
    _Array("FSR", "fsr", 8, "float"),
    _Array("Touch", "touch", len(TOUCH_NAMES), "float", 0.0, 1.0),
    _Array("Status", "status", N_LOLA_JOINTS, "int", 0, JOINT_STATUS_MAX),
    _Array("RobotConfig", "robot_config", 4, "text"),
)

_ACTUATOR_ARRAYS: tuple[_Array, ...] = (
    _Array("Position", "position", N_LOLA_JOINTS, "float"),
    _Array("Stiffness", "stiffness", N_LOLA_JOINTS, "float", 0.0, 1.0),
    _Array("Chest", "chest", 3, "float", 0.0, 1.0),
    _Array("LEar", "l_ear", 10, "float", 0.0, 1.0),
    _Array("REar", "r_ear", 10, "float", 0.0, 1.0),
    _Array("LEye", "l_eye", 24, "float", 0.0, 1.0),
    _Array("REye", "r_eye", 24, "float", 0.0, 1.0),
    _Array("LFoot", "l_foot", 3, "float", 0.0, 1.0),
    _Array("RFoot", "r_foot", 3, "float", 0.0, 1.0),
    _Array("Skull", "skull", 12, "float", 0.0, 1.0),
)
_SONAR_SWITCH = _Array("Sonar", "sonar", 2, "bool")
_ROBOT_CONFIG = next(spec for spec in _SENSOR_ARRAYS if spec.kind == "text")

SENSOR_KEYS: dict[str, int] = {a.key: a.length for a in _SENSOR_ARRAYS}
ACTUATOR_KEYS: dict[str, int] = {a.key: a.length for a in _ACTUATOR_ARRAYS}  # Sonar[2] optional besides


def _readonly(values: Any, dtype: type = float) -> np.ndarray:
    array = np.array(values, dtype=dtype)
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class SensorPacket:
    """One LoLA sensor packet, as LoLA sent it (LoLA's units and order; `LolaConfig`
    turns the accelerometer and the battery into ours)."""

    position: np.ndarray  # (25,) rad
    stiffness: np.ndarray  # (25,) 0..1, as applied
    temperature: np.ndarray  # (25,) °C
    current: np.ndarray  # (25,) A
    status: np.ndarray  # (25,) int, 0 normal … 3 critical
    battery: np.ndarray  # (4,) in the robot's Battery order (LolaConfig.battery_order)
    accelerometer: np.ndarray  # (3,) m/s², LoLA's signs
    gyroscope: np.ndarray  # (3,) rad/s
    angles: np.ndarray  # (2,) rad: torso roll, pitch from the IMU's filter
    sonar: np.ndarray  # (2,) m
    fsr: np.ndarray  # (8,) kg: left FL, FR, RL, RR, then right
    touch: np.ndarray  # (14,) 0..1, TOUCH_NAMES order
    robot_config: tuple[str, str, str, str]

    def __post_init__(self) -> None:
        values = {spec.name: getattr(self, spec.name) for spec in _SENSOR_ARRAYS}
        for spec in _SENSOR_ARRAYS:
            if spec.kind == "text":
                continue
            checked = _checked_array(spec, values[spec.name], SENSOR_PACKET)
            object.__setattr__(self, spec.name, checked)
        config = values["robot_config"]
        _check_list(_ROBOT_CONFIG, list(config) if isinstance(config, (list, tuple)) else config, SENSOR_PACKET)
        object.__setattr__(self, "robot_config", tuple(config))

    @property
    def chest_button(self) -> float:
        return float(self.touch[CHEST_BUTTON])


@dataclass(frozen=True, eq=False)
class ActuatorPacket:
    """One LoLA actuator packet. LEDs off and sonar left as it is unless given."""

    position: np.ndarray  # (25,) rad
    stiffness: np.ndarray  # (25,) 0..1
    chest: np.ndarray = field(default_factory=lambda: np.zeros(3))
    l_ear: np.ndarray = field(default_factory=lambda: np.zeros(10))
    r_ear: np.ndarray = field(default_factory=lambda: np.zeros(10))
    l_eye: np.ndarray = field(default_factory=lambda: np.zeros(24))
    r_eye: np.ndarray = field(default_factory=lambda: np.zeros(24))
    l_foot: np.ndarray = field(default_factory=lambda: np.zeros(3))
    r_foot: np.ndarray = field(default_factory=lambda: np.zeros(3))
    skull: np.ndarray = field(default_factory=lambda: np.zeros(12))
    sonar: tuple[bool, bool] | None = None  # emitters on; None leaves the key out

    def __post_init__(self) -> None:
        for spec in _ACTUATOR_ARRAYS:
            object.__setattr__(self, spec.name, _checked_array(spec, getattr(self, spec.name), ACTUATOR_PACKET))
        if self.sonar is not None:
            _check_list(_SONAR_SWITCH, list(self.sonar) if isinstance(self.sonar, tuple) else self.sonar,
                        ACTUATOR_PACKET)
            object.__setattr__(self, "sonar", tuple(self.sonar))


# --- checks -------------------------------------------------------------------------------


def _checked_array(spec: _Array, value: Any, owner: str) -> np.ndarray:
    """A constructor's array: the right length, numbers of the right kind, in bounds."""
    dtype = int if spec.kind == "int" else float
    try:
        given = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise WireError(owner, spec.key, f"not an array of numbers ({exc})") from None
    if given.shape != (spec.length,):
        raise WireError(owner, spec.key, f"shape {given.shape}, expected ({spec.length},)")
    if given.dtype.kind not in ("iu" if spec.kind == "int" else "fiu"):
        raise WireError(owner, spec.key, f"not an array of {'integers' if spec.kind == 'int' else 'numbers'} "
                                         f"(dtype {given.dtype})")
    array = _readonly(given, dtype)
    _check_bounds(spec, array.tolist(), owner)
    return array


def _check_bounds(spec: _Array, values: list, owner: str) -> None:
    # A NaN or inf anywhere makes the sum non-finite; a finite sum that overflowed only
    # sends us to the search below, which then finds nothing.
    if math.isfinite(sum(values)) and spec.lo <= min(values) and max(values) <= spec.hi:
        return
    for index, v in enumerate(values):
        if not spec.lo <= v <= spec.hi:  # NaN fails both
            reason = "not finite" if not math.isfinite(v) else f"{v!r} out of range [{spec.lo:g}, {spec.hi:g}]"
            raise WireError(owner, f"{spec.key}[{index}]", reason)
        if math.isinf(v):
            raise WireError(owner, f"{spec.key}[{index}]", "not finite")


def _check_list(spec: _Array, raw: Any, owner: str) -> None:
    """An unpacked value: a list of `spec.length` values of its kind, in bounds."""
    if type(raw) is not list:
        raise WireError(owner, spec.key, f"expected an array, got {_type_name(raw)}")
    if len(raw) != spec.length:
        raise WireError(owner, spec.key, f"{len(raw)} values, expected {spec.length}")
    if spec.kind == "float":
        if not all(type(v) is float for v in raw):
            for index, v in enumerate(raw):
                if type(v) is not float and (type(v) is not int):  # an int is a whole number; a bool is not
                    raise WireError(owner, f"{spec.key}[{index}]", f"expected a number, got {_type_name(v)}")
        _check_bounds(spec, raw, owner)
    elif spec.kind == "int":
        for index, v in enumerate(raw):
            if type(v) is not int and not (type(v) is float and v.is_integer()):
                raise WireError(owner, f"{spec.key}[{index}]", f"expected an integer, got {_type_name(v)} {v!r}")
        _check_bounds(spec, raw, owner)
    elif spec.kind == "text":
        for index, v in enumerate(raw):
            if type(v) is not str:
                raise WireError(owner, f"{spec.key}[{index}]", f"expected a string, got {_type_name(v)}")
            if len(v) > MAX_TEXT:
                raise WireError(owner, f"{spec.key}[{index}]", f"string of {len(v)} characters, longer than {MAX_TEXT}")
    else:
        for index, v in enumerate(raw):
            if type(v) is not bool:
                raise WireError(owner, f"{spec.key}[{index}]", f"expected a bool, got {_type_name(v)}")


def _type_name(value: Any) -> str:
    return "nil" if value is None else type(value).__name__


def _check_keys(body: Any, specs: tuple[_Array, ...], owner: str, optional: frozenset[str] = frozenset()) -> None:
    if type(body) is not dict:
        raise WireError(owner, "", f"expected a map, got {_type_name(body)}")
    wanted = {spec.key for spec in specs}
    missing = sorted(wanted - body.keys())
    if missing:
        raise WireError(owner, missing[0], "missing key")
    extra = sorted(str(key)[:40] for key in body.keys() - wanted - optional)
    if extra:
        raise WireError(owner, extra[0], "unknown key")


# --- sensor packets ---------------------------------------------------------------------


def sensors_from_map(body: Any) -> SensorPacket:
    """The sensor packet in an unpacked msgpack map; `WireError` for anything else."""
    _check_keys(body, _SENSOR_ARRAYS, SENSOR_PACKET)
    values: dict[str, Any] = {}
    for spec in _SENSOR_ARRAYS:
        raw = body[spec.key]
        _check_list(spec, raw, SENSOR_PACKET)
        if spec.kind == "text":
            values[spec.name] = tuple(raw)
        else:
            values[spec.name] = _readonly(raw, int if spec.kind == "int" else float)
    # Every value is checked: build without the constructor's second pass.
    packet = object.__new__(SensorPacket)
    for name, value in values.items():
        object.__setattr__(packet, name, value)
    return packet


def unpack_sensors(payload: bytes) -> SensorPacket:
    return sensors_from_map(_unpack(payload, SENSOR_PACKET))


def pack_sensors(packet: SensorPacket) -> bytes:
    """The packet as LoLA writes it (float32 floats, fixint statuses, raw strings)."""
    body: dict[str, Any] = {}
    for spec in _SENSOR_ARRAYS:
        value = getattr(packet, spec.name)
        body[spec.key] = list(value) if spec.kind == "text" else value.tolist()
    return msgpack.packb(body, **_PACK_OPTIONS)


# --- actuator packets -------------------------------------------------------------------


def actuators_from_map(body: Any) -> ActuatorPacket:
    """The actuator packet in an unpacked msgpack map; `WireError` for anything else."""
    _check_keys(body, _ACTUATOR_ARRAYS, ACTUATOR_PACKET, optional=frozenset({_SONAR_SWITCH.key}))
    values: dict[str, Any] = {}
    for spec in _ACTUATOR_ARRAYS:
        raw = body[spec.key]
        _check_list(spec, raw, ACTUATOR_PACKET)
        values[spec.name] = _readonly(raw)
    sonar = body.get(_SONAR_SWITCH.key)
    if sonar is not None:
        _check_list(_SONAR_SWITCH, sonar, ACTUATOR_PACKET)
        sonar = tuple(sonar)
    packet = object.__new__(ActuatorPacket)
    for name, value in values.items():
        object.__setattr__(packet, name, value)
    object.__setattr__(packet, "sonar", sonar)
    return packet


def unpack_actuators(payload: bytes) -> ActuatorPacket:
    return actuators_from_map(_unpack(payload, ACTUATOR_PACKET))


def pack_actuators(packet: ActuatorPacket) -> bytes:
    body: dict[str, Any] = {spec.key: getattr(packet, spec.name).tolist() for spec in _ACTUATOR_ARRAYS}
    if packet.sonar is not None:
        body[_SONAR_SWITCH.key] = list(packet.sonar)
    return msgpack.packb(body, **_PACK_OPTIONS)


def _unpack(payload: Any, owner: str) -> Any:
    if not isinstance(payload, (bytes, bytearray, memoryview)):
        raise WireError(owner, "", f"payload must be bytes, got {_type_name(payload)}")
    if len(payload) > MAX_PACKET_BYTES:
        raise WireError(owner, "", f"{len(payload)} bytes, more than {MAX_PACKET_BYTES}")
    try:
        return msgpack.unpackb(payload, **_UNPACK_OPTIONS)
    except Exception as exc:  # msgpack raises a zoo (ExtraData, StackError, UnicodeDecodeError, ...)
        raise WireError(owner, "", f"not msgpack ({type(exc).__name__}: {str(exc)[:80]})") from None


class PacketStream:
    """Cuts msgpack maps out of a byte stream (a LoLA socket): `feed` what was read, then
    take the complete packets from `packets`. Bytes that are not msgpack raise `WireError`
    and are dropped with whatever was buffered, so the stream starts afresh with the next
    read (LoLA writes each packet whole, so the next read starts a packet again)."""

    def __init__(self, owner: str) -> None:
        self.owner = owner
        self._unpacker = self._fresh()

    def _fresh(self) -> msgpack.Unpacker:
        return msgpack.Unpacker(max_buffer_size=MAX_PACKET_BYTES, **_UNPACK_OPTIONS)

    def feed(self, data: bytes) -> None:
        try:
            self._unpacker.feed(data)
        except msgpack.BufferFull:
            self._unpacker = self._fresh()
            raise WireError(self.owner, "", f"more than {MAX_PACKET_BYTES} bytes without a whole packet") from None

    def packets(self) -> Iterator[Any]:
        """The complete objects buffered so far, oldest first (each still to be checked)."""
        while True:
            try:
                yield next(self._unpacker)
            except StopIteration:
                return
            except Exception as exc:  # noqa: BLE001 - any malformed byte sequence
                self._unpacker = self._fresh()
                raise WireError(self.owner, "", f"not msgpack ({type(exc).__name__}: {str(exc)[:80]})") from None


# --- 25 LoLA joints ⇄ our 23 ------------------------------------------------------------


def wire_joints(values: np.ndarray) -> np.ndarray:
    """A 25-entry LoLA joint array as our 23-entry wire order (the hands dropped)."""
    return values[:N_JOINTS]


def lola_joints(values: np.ndarray, hands: tuple[float, float] | np.ndarray) -> np.ndarray:
    """Our 23-entry joint array with LoLA's two hand values appended: 25 entries."""
    out = np.empty(N_LOLA_JOINTS)
    out[:N_JOINTS] = values
    out[N_JOINTS:] = hands
    return out


# --- what differs between robots ----------------------------------------------------------


@dataclass(frozen=True)
class Battery:
    charge: float  # fraction of full, 0..1
    status: float  # LoLA's status bits, as a number
    current: float  # A
    temperature: float  # °C


@dataclass(frozen=True)
class LolaConfig:
    """The per-robot facts about LoLA's readings (see the module docstring)."""

    accelerometer_signs: tuple[float, float, float] = DEFAULT_ACCELEROMETER_SIGNS
    gyroscope_signs: tuple[float, float, float] = DEFAULT_GYROSCOPE_SIGNS
    battery_order: tuple[str, ...] = DEFAULT_BATTERY_ORDER

    def __post_init__(self) -> None:
        for name in ("accelerometer_signs", "gyroscope_signs"):
            signs = tuple(getattr(self, name))
            if len(signs) != 3 or any(s not in (-1.0, 1.0) for s in signs):
                raise ValueError(f"LolaConfig.{name} must be three signs (+1 or -1), got {signs!r}")
            object.__setattr__(self, name, tuple(float(s) for s in signs))
        order = tuple(self.battery_order)
        if sorted(order) != sorted(BATTERY_FIELDS):
            raise ValueError(f"LolaConfig.battery_order must order {', '.join(BATTERY_FIELDS)}, got {order!r}")
        object.__setattr__(self, "battery_order", order)

    def accelerometer(self, lola: np.ndarray) -> np.ndarray:
        """LoLA's accelerometer as the specific force in the torso frame (and back: the
        signs are their own inverse)."""
        return np.asarray(lola, dtype=float) * self.accelerometer_signs

    def gyroscope(self, lola: np.ndarray) -> np.ndarray:
        return np.asarray(lola, dtype=float) * self.gyroscope_signs

    def battery(self, lola: np.ndarray) -> Battery:
        values = dict(zip(self.battery_order, np.asarray(lola, dtype=float).tolist()))
        return Battery(**values)

    def battery_array(self, battery: Battery) -> np.ndarray:
        """The Battery array a robot with this config sends for ``battery``."""
        return np.array([getattr(battery, name) for name in self.battery_order])

    @classmethod
    def parse(cls, accelerometer_signs: str | None = None, battery_order: str | None = None,
              gyroscope_signs: str | None = None) -> LolaConfig:
        """From command-line text: signs as "-1,1,-1", the order as "charge,status,current,temperature"."""
        fields: dict[str, Any] = {}
        for name, text in (("accelerometer_signs", accelerometer_signs), ("gyroscope_signs", gyroscope_signs)):
            if text is not None:
                try:
                    fields[name] = tuple(float(part) for part in text.split(","))
                except ValueError:
                    raise ValueError(f"{name.replace('_', ' ')}: {text!r} is not three comma-separated signs") from None
        if battery_order is not None:
            fields["battery_order"] = tuple(part.strip() for part in battery_order.split(","))
        return cls(**fields)


__all__ = [
    "ACTUATOR_KEYS", "BATTERY_FIELDS", "CHEST_BUTTON", "CYCLE_S", "DEFAULT_ACCELEROMETER_SIGNS",
    "DEFAULT_BATTERY_ORDER", "DEFAULT_GYROSCOPE_SIGNS", "HANDS", "JOINTS", "JOINT_STATUS_MAX", "N_LOLA_JOINTS",
    "SENSOR_KEYS", "SENSOR_PACKET_BYTES", "SOCKET_PATH", "TOUCH_NAMES",
    "ActuatorPacket", "Battery", "LolaConfig", "PacketStream", "SensorPacket",
    "actuators_from_map", "lola_joints", "pack_actuators", "pack_sensors", "sensors_from_map",
    "unpack_actuators", "unpack_sensors", "wire_joints",
]
