"""A robot's pose as something outside it measures it (a pose source → the world, recorder).

For a robot the world does not simulate (a real NAO) the world needs its pose from
elsewhere: a motion-capture system, an overhead camera, or, for `pursuit lola-sim`, the
simulator's ground truth. `TrackedPose` on `pose/<robot>` carries it in the world frame,
like `messages.world.RobotState.base_pose`: the torso's [x, y, z, qw, qx, qy, qz] (m, unit
quaternion, scalar first). Only the world and the recorder may read it: like the world
state, it is ground truth no agent may act on.
"""

from __future__ import annotations

import math

import numpy as np

from messages.codec import Message, message
from messages.fields import Array, Float, Name, Text, wire
from messages.frames import SPATIAL_POSE, SPATIAL_POSE_UNITS
from messages.world import QUATERNION_NORM_TOLERANCE

MAX_SOURCE_TEXT = 64


@message
class TrackedPose(Message):
    """One measurement of a robot's torso pose in the world frame."""

    robot: str = wire(Name(), doc="the robot tracked")
    time: float = wire(Float(lo=0.0), unit="s", doc="when the pose was measured, on the source's clock")
    base_pose: np.ndarray = wire(Array(7), unit=SPATIAL_POSE_UNITS, frame="world", axes=(SPATIAL_POSE,),
                                 doc="the torso's pose: position and unit quaternion, scalar first")
    source: str = wire(Text(MAX_SOURCE_TEXT), doc="what measured it, e.g. lola-sim or a tracker's name")

    def _check_invariants(self) -> None:
        """base_pose's quaternion has norm 1 (within 1e-6)."""
        norm = math.sqrt(sum(q * q for q in self.base_pose[3:].tolist()))
        if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
            raise self._reject("base_pose[3:7]", f"quaternion of norm {norm:.6g}, expected 1")


__all__ = ["TrackedPose"]
