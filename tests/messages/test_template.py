"""The template fidelities' messages (unicycle, lip): round trips and malformed input."""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest

from messages.schema import (
    BodyVelocityCommand, LipCommand, Message, TemplateSensors, WireError, decode, decode_as,
)


def template_samples() -> list[Message]:
    """One of each template message, optional fields set and left out (also used by
    test_schema's every-type check)."""
    return [
        BodyVelocityCommand(robot="red", tick=3, v=0.1, omega=-0.2),
        LipCommand(robot="red", tick=4, zmp_velocity=np.array([0.2, -0.1]), heading=0.3),
        LipCommand(robot="blue", tick=5, zmp_velocity=np.zeros(2), heading=-0.1,
                   landing=np.array([0.1, 0.06, 0.05]), landing_side="left"),
        TemplateSensors(robot="red", tick=6, time=0.06, fidelity="unicycle", pose=np.array([0.1, 0.0, 0.2]),
                        v=0.1, omega=0.0),
        TemplateSensors(robot="blue", tick=7, time=0.07, fidelity="lip", pose=np.array([0.1, 0.0, 0.2]),
                        v=0.1, omega=0.0, com=np.array([0.1, 0.0]), com_velocity=np.array([0.1, 0.01]),
                        zmp=np.array([0.09, 0.02]), left_foot=np.array([0.1, 0.06, 0.2]),
                        right_foot=np.array([0.05, -0.06, 0.2])),
    ]


@pytest.mark.parametrize("sample", template_samples(), ids=lambda m: type(m).__name__)
def test_round_trip(sample: Message) -> None:
    payload = sample.encode()
    assert decode(payload) == sample
    assert decode_as(type(sample), payload) == sample


def _mutated(sample: Message, **changes) -> bytes:
    body = msgpack.unpackb(sample.encode(), raw=False)
    for key, value in changes.items():
        if value is KeyError:
            body.pop(key)
        else:
            body[key] = value
    return msgpack.packb(body, use_bin_type=True)


VEL, LIP, UNI, FULL = (template_samples()[i] for i in (0, 2, 3, 4))


@pytest.mark.parametrize("payload, expected", [
    (_mutated(VEL, v=math.nan), "BodyVelocityCommand.v: not finite"),
    (_mutated(VEL, omega=99.0), "BodyVelocityCommand.omega: 99.0 out of range"),
    (_mutated(VEL, tick=-1), "BodyVelocityCommand.tick: -1 out of range"),
    (_mutated(VEL, robot="a/b"), "BodyVelocityCommand.robot: bad name"),
    (_mutated(VEL, v=KeyError), "BodyVelocityCommand.v: missing field"),
    (_mutated(VEL, extra=1), "BodyVelocityCommand.extra: unknown field"),
    (_mutated(LIP, zmp_velocity=b"\x00" * 8), "LipCommand.zmp_velocity: 8 bytes do not make a (2) float64 array"),
    (_mutated(LIP, zmp_velocity=np.array([np.inf, 0.0]).tobytes()), "LipCommand.zmp_velocity[0]: not finite"),
    (_mutated(LIP, landing_side=KeyError), "LipCommand.landing_side: landing and landing_side come together"),
    (_mutated(LIP, landing_side="middle"), "LipCommand.landing_side: 'middle' is not one of left, right"),
    (_mutated(UNI, fidelity="mujoco"), "TemplateSensors.fidelity: 'mujoco' is not one of unicycle, lip"),
    (_mutated(UNI, com=np.zeros(2).tobytes()), "TemplateSensors.com: only a lip body reports it"),
    (_mutated(FULL, zmp=KeyError), "TemplateSensors.zmp: missing for a lip body"),
    (_mutated(FULL, pose=[0.0, 0.0, 0.0]), "TemplateSensors.pose: expected float64 bytes"),
])
def test_malformed_input_names_the_field(payload: bytes, expected: str) -> None:
    with pytest.raises(WireError) as caught:
        decode(payload)
    assert str(caught.value).startswith(expected)


def test_a_velocity_command_is_not_a_lip_command() -> None:
    with pytest.raises(WireError, match="LipCommand.type: got a 'BodyVelocityCommand'"):
        LipCommand.decode(VEL.encode())


def test_invalid_messages_fail_at_the_sender() -> None:
    with pytest.raises(WireError, match="landing and landing_side"):
        LipCommand(robot="red", tick=0, zmp_velocity=np.zeros(2), heading=0.0, landing=np.zeros(3))
    with pytest.raises(WireError, match="BodyVelocityCommand.v"):
        BodyVelocityCommand(robot="red", tick=0, v=float("inf"), omega=0.0)
