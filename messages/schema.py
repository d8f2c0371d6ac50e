"""The wire schema in one import: every message type, ``decode`` for any of them, and the
one exception. Importing this module registers all types, so ``decode`` knows them all.

    payload = Proprioception(...).encode()
    message = decode(payload)                    # any type, by its tag
    sensed = decode_as(Proprioception, payload)  # or Proprioception.decode(payload)
"""

from __future__ import annotations

from typing import TypeVar

from messages.body import JointCommand, Proprioception
from messages.codec import MAX_PAYLOAD_BYTES, Message, Record, decode_any, message_types
from messages.errors import WireError
from messages.safety import BODY_STATES, BodyStatus
from messages.sensing import LineOfSightReply, LineOfSightRequest, ObstacleReply, ObstacleRequest
from messages.telemetry import ROLES, SIDES, Plan, Status
from messages.template import TEMPLATE_FIDELITIES, BodyVelocityCommand, LipCommand, TemplateSensors
from messages.tracking import TrackedPose
from messages.version import SCHEMA_VERSION
from messages.world import (
    CLOCK_MODES,
    EVENT_KINDS,
    FIDELITIES,
    OBSTACLE_KINDS,
    EpisodeEvent,
    EpisodeInfo,
    Obstacle,
    RobotEntry,
    RobotState,
    WorldProgress,
    WorldState,
)

__all__ = [
    "BODY_STATES", "CLOCK_MODES", "EVENT_KINDS", "FIDELITIES", "MAX_PAYLOAD_BYTES", "OBSTACLE_KINDS", "ROLES",
    "SCHEMA_VERSION", "SIDES", "TEMPLATE_FIDELITIES",
    "BodyStatus", "BodyVelocityCommand", "EpisodeEvent", "EpisodeInfo", "JointCommand", "LipCommand", "LineOfSightReply", "LineOfSightRequest",
    "Message", "Obstacle", "ObstacleReply", "ObstacleRequest", "Plan", "Proprioception", "Record",
    "RobotEntry", "RobotState", "Status", "TemplateSensors", "TrackedPose", "WireError", "WorldProgress", "WorldState",
    "decode", "decode_as", "message_types",
]

M = TypeVar("M", bound=Message)


def decode(payload: bytes) -> Message:
    """Any message from bytes, by its type tag; raises only ``WireError``."""
    return decode_any(payload)


def decode_as(message_type: type[M], payload: bytes) -> M:
    """A message of exactly ``message_type``; any other type is a ``WireError``."""
    return message_type.decode(payload)
