"""LoLA's packets against the documented format: keys, lengths, types, the float32 and
old-spec msgpack encoding, the documented 896-byte sensor packet, and every kind of
malformed packet refused with the key and index named."""

from __future__ import annotations

import math
import struct

import msgpack
import numpy as np
import pytest

from messages.errors import WireError
from messages.lola import (
    ACTUATOR_KEYS, HANDS, JOINTS, SENSOR_KEYS, SENSOR_PACKET_BYTES, TOUCH_NAMES, ActuatorPacket, Battery,
    LolaConfig, PacketStream, actuators_from_map, lola_joints, pack_actuators, pack_sensors,
    sensors_from_map, unpack_actuators, unpack_sensors, wire_joints,
)
from messages.robot import JOINT_NAMES

# A real NAO v6's RobotConfig, as a public log of one shows it.
REAL_CONFIG = ("P0000073A03S83I00011", "6.0.0", "P0000074A03S84F00006", "6.0.0")
DOCUMENTED_SENSOR_KEYS = {
    "Position": 25, "Stiffness": 25, "Current": 25, "Temperature": 25, "Status": 25, "Accelerometer": 3,
    "Gyroscope": 3, "Angles": 2, "FSR": 8, "Touch": 14, "Sonar": 2, "Battery": 4, "RobotConfig": 4,
}
DOCUMENTED_ACTUATOR_KEYS = {
    "Position": 25, "Stiffness": 25, "Chest": 3, "LEar": 10, "REar": 10, "LEye": 24, "REye": 24, "LFoot": 3,
    "RFoot": 3, "Skull": 12,
}
RNG = np.random.default_rng(3)


def sensor_map(**changes) -> dict:
    """A sensor packet as plain msgpack values, written without our packer."""
    body = {
        "Position": RNG.uniform(-1, 1, 25).tolist(), "Stiffness": [1.0] * 25, "Current": RNG.uniform(0, 1, 25).tolist(),
        "Temperature": RNG.uniform(25, 60, 25).tolist(), "Status": [0] * 24 + [2],
        "Accelerometer": [0.1, -0.2, -9.8], "Gyroscope": [0.01, 0.0, -0.02], "Angles": [0.01, -0.02],
        "FSR": RNG.uniform(0, 1.5, 8).tolist(), "Touch": [0.0] * 14, "Sonar": [0.8, 2.5],
        "Battery": [0.93, 128.0, -1.2, 31.0], "RobotConfig": list(REAL_CONFIG),
    }
    body.update(changes)
    return body


def real_bytes(body: dict) -> bytes:
    """As LoLA encodes: old-spec msgpack (strings as raw), single-precision floats."""
    return msgpack.packb(body, use_bin_type=False, use_single_float=True)


def test_the_documented_keys_and_lengths():
    assert SENSOR_KEYS == DOCUMENTED_SENSOR_KEYS
    assert ACTUATOR_KEYS == DOCUMENTED_ACTUATOR_KEYS
    assert len(JOINTS) == 25 and JOINTS[:23] == JOINT_NAMES and JOINTS[23:] == HANDS == ("LHand", "RHand")
    assert "RHipYawPitch" not in JOINTS
    assert JOINTS[:8] == ("HeadYaw", "HeadPitch", "LShoulderPitch", "LShoulderRoll", "LElbowYaw", "LElbowRoll",
                          "LWristYaw", "LHipYawPitch")
    assert len(TOUCH_NAMES) == 14 and TOUCH_NAMES[0] == "ChestBoard/Button"


def test_a_real_v6_sensor_packet_is_896_bytes_and_reads_back():
    body = sensor_map()
    payload = real_bytes(body)
    assert len(payload) == SENSOR_PACKET_BYTES == 896  # the documented size, from a real robot's encoding
    packet = unpack_sensors(payload)
    assert packet.robot_config == REAL_CONFIG
    assert packet.status.dtype.kind == "i" and packet.status[-1] == 2
    # Values come back as float32 holds them.
    np.testing.assert_array_equal(packet.fsr, np.float32(body["FSR"]).astype(float))
    assert packet.battery.tolist() == pytest.approx([0.93, 128.0, -1.2, 31.0], abs=1e-6)
    # Our packer writes what LoLA writes (in its own key order, which a map leaves free).
    ours = pack_sensors(packet)
    assert len(ours) == 896
    assert msgpack.unpackb(ours, raw=False) == msgpack.unpackb(payload, raw=False)


def test_floats_go_out_as_float32_and_statuses_as_fixints_after_raw_string_keys():
    packet = unpack_sensors(real_bytes(sensor_map()))
    payload = pack_sensors(packet)
    position = b"\xa8Position" + b"\xdc\x00\x19" + b"".join(b"\xca" + struct.pack(">f", v) for v in packet.position)
    status = b"\xa6Status" + b"\xdc\x00\x19" + bytes(packet.status.tolist())
    config = b"\xabRobotConfig\x94" + b"".join(bytes([0xa0 + len(s)]) + s.encode() for s in REAL_CONFIG)
    for run in (position, status, config):
        assert run in payload


def test_actuator_packets_have_the_documented_keys_lengths_and_encoding():
    packet = ActuatorPacket(position=np.linspace(-1, 1, 25), stiffness=np.full(25, 0.5), chest=np.array([0.0, 1.0, 0.0]),
                            sonar=(False, True))
    payload = pack_actuators(packet)
    body = msgpack.unpackb(payload, raw=False)
    assert {key: len(value) for key, value in body.items()} == {**DOCUMENTED_ACTUATOR_KEYS, "Sonar": 2}
    assert body["Sonar"] == [False, True]
    assert b"\xa5Chest\x93" + b"".join(b"\xca" + struct.pack(">f", v) for v in (0.0, 1.0, 0.0)) in payload
    back = unpack_actuators(payload)
    np.testing.assert_array_equal(back.position, np.float32(packet.position))
    assert back.sonar == (False, True)
    without = unpack_actuators(pack_actuators(ActuatorPacket(position=np.zeros(25), stiffness=np.zeros(25))))
    assert without.sonar is None and without.chest.tolist() == [0.0, 0.0, 0.0]


BAD_SENSOR_PACKETS = [
    ({"Position": [0.0] * 24}, "Position", "24 values, expected 25"),
    ({"Position": [0.0] * 3 + [math.nan] + [0.0] * 21}, r"Position\[3\]", "not finite"),
    ({"Gyroscope": [0.0, math.inf, 0.0]}, r"Gyroscope\[1\]", "not finite"),
    ({"FSR": [0.0] * 7 + [True]}, r"FSR\[7\]", "expected a number, got bool"),
    ({"Current": [0.0] * 24 + ["1"]}, r"Current\[24\]", "expected a number, got str"),
    ({"Stiffness": [1.5] + [0.0] * 24}, r"Stiffness\[0\]", "out of range"),
    ({"Status": [4] + [0] * 24}, r"Status\[0\]", "out of range"),
    ({"Status": [1.5] + [0] * 24}, r"Status\[0\]", "expected an integer"),
    ({"Angles": [4.0, 0.0]}, r"Angles\[0\]", "out of range"),
    ({"Touch": 0.0}, "Touch", "expected an array, got float"),
    ({"RobotConfig": ["a", "b", "c", 4]}, r"RobotConfig\[3\]", "expected a string, got int"),
    ({"Extra": [1.0]}, "Extra", "unknown key"),
]


@pytest.mark.parametrize("changes, where, why", BAD_SENSOR_PACKETS, ids=[w for _, w, _ in BAD_SENSOR_PACKETS])
def test_a_malformed_sensor_packet_is_refused_naming_the_key(changes, where, why):
    with pytest.raises(WireError, match=rf"LolaSensorPacket\.{where}: .*{why}"):
        unpack_sensors(real_bytes(sensor_map(**changes)))


def test_missing_keys_and_non_packets_are_refused():
    body = sensor_map()
    del body["Battery"]
    with pytest.raises(WireError, match="LolaSensorPacket.Battery: missing key"):
        sensors_from_map(body)
    for payload, why in ((b"\xc1", "not msgpack"), (msgpack.packb([1, 2]), "expected a map, got list"),
                         ("text", "payload must be bytes")):
        with pytest.raises(WireError, match=why):
            unpack_sensors(payload)  # type: ignore[arg-type]
    with pytest.raises(WireError, match="LolaActuatorPacket.Chest: missing key"):
        actuators_from_map({"Position": [0.0] * 25, "Stiffness": [0.0] * 25})
    bad = msgpack.unpackb(pack_actuators(ActuatorPacket(position=np.zeros(25), stiffness=np.zeros(25))), raw=False)
    bad["Sonar"] = [1, 0]
    with pytest.raises(WireError, match=r"LolaActuatorPacket.Sonar\[0\]: expected a bool"):
        actuators_from_map(bad)
    with pytest.raises(WireError, match=r"LolaActuatorPacket.Chest\[1\]"):
        ActuatorPacket(position=np.zeros(25), stiffness=np.zeros(25), chest=np.array([0.0, 2.0, 0.0]))


def test_integral_float_statuses_are_read_as_integers():
    # One team reads Status as floats; whole numbers either way are the same status.
    packet = unpack_sensors(real_bytes(sensor_map(Status=[0.0] * 24 + [3.0])))
    assert packet.status.dtype.kind == "i" and packet.status[-1] == 3


def test_a_stream_is_cut_into_packets_however_it_arrives_and_recovers_from_garbage():
    payloads = [real_bytes(sensor_map(Angles=[0.0, 0.1 * i])) for i in range(3)]
    stream = b"".join(payloads)
    reader = PacketStream("LolaSensorPacket")
    got = []
    for start in range(0, len(stream), 37):  # chunks that cut keys, headers and floats
        reader.feed(stream[start:start + 37])
        got += [sensors_from_map(p).angles[1] for p in reader.packets()]
    assert got == pytest.approx([0.0, 0.1, 0.2], abs=1e-6)
    reader.feed(b"\xc1\xc1\xc1")
    with pytest.raises(WireError, match="not msgpack"):
        list(reader.packets())
    reader.feed(payloads[1])
    assert [sensors_from_map(p).angles[1] for p in reader.packets()] == pytest.approx([0.1], abs=1e-6)


def test_joint_arrays_map_between_lola_and_the_wire():
    lola = np.arange(25.0)
    assert wire_joints(lola).tolist() == list(range(23))
    assert lola_joints(np.arange(23.0), (0.5, 0.25)).tolist() == list(range(23)) + [0.5, 0.25]


def test_the_per_robot_config_turns_signs_and_the_battery_order():
    default = LolaConfig()
    # B-Human's reading: LoLA reports x and z negated; standing, LoLA's z is about -9.81.
    assert default.accelerometer(np.array([0.2, 0.1, -9.81])).tolist() == [-0.2, 0.1, 9.81]
    assert default.battery(np.array([0.9, 128.0, -1.0, 30.0])) == Battery(0.9, 128.0, -1.0, 30.0)
    other = LolaConfig.parse("1,1,1", "charge,current,status,temperature", "1,1,-1")
    assert other.battery(np.array([0.9, -1.0, 128.0, 30.0])) == Battery(0.9, 128.0, -1.0, 30.0)
    assert other.battery_array(Battery(0.9, 128.0, -1.0, 30.0)).tolist() == [0.9, -1.0, 128.0, 30.0]
    assert other.gyroscope(np.array([1.0, 2.0, 3.0])).tolist() == [1.0, 2.0, -3.0]
    for bad in (dict(accelerometer_signs=(1.0, 2.0, 1.0)), dict(battery_order=("charge", "charge", "current", "status"))):
        with pytest.raises(ValueError, match="LolaConfig"):
            LolaConfig(**bad)
    with pytest.raises(ValueError, match="not three comma-separated signs"):
        LolaConfig.parse("x,y,z")
