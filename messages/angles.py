"""Planar angles, wrapped one way everywhere (the agent's laws, the world's oracle and the
tools that read both must agree on which of ±π a direction is), and the heading of a
wire quaternion."""

from __future__ import annotations

import math

FULL_CIRCLE = 2.0 * math.pi


def wrap_angle(angle: float) -> float:
    """The same direction in [−π, π)."""
    wrapped = (angle + math.pi) % FULL_CIRCLE - math.pi
    # The modulo of a tiny negative number rounds up to the full circle itself: that is −π.
    return wrapped if wrapped < math.pi else -math.pi


def yaw_of_quaternion(q) -> float:
    """The heading (Z-Y-X yaw) of a unit quaternion in wire order [w, x, y, z]."""
    w, x, y, z = (float(c) for c in q)
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


__all__ = ["FULL_CIRCLE", "wrap_angle", "yaw_of_quaternion"]
