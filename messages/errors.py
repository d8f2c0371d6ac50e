"""The one exception that the wire schema raises."""

from __future__ import annotations


class WireError(ValueError):
    """A message that must not cross the wire: malformed bytes from a peer, or a message
    built locally with a value the schema forbids.

    The text names the message type and the field path, so a log line alone says which
    sender and which field to look at, e.g. ``Proprioception.joint_position[3]: not finite``.
    """

    def __init__(self, message_type: str, path: str, reason: str) -> None:
        self.message_type = message_type
        self.path = path
        self.reason = reason
        where = f"{message_type}.{path}" if path else message_type
        super().__init__(f"{where}: {reason}")

    def nested_in(self, message_type: str, path: str) -> WireError:
        """The same error seen from the record that contains the failing one, so that a
        fault deep inside a ``WorldState`` still reads ``WorldState.robots[1].com[2]``."""
        inner = f"{path}.{self.path}" if self.path else path
        return WireError(message_type, inner, self.reason)
