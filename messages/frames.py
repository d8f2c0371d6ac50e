"""The frames that numbers on the wire are expressed in, and the names of a vector's
components, for the field declarations (``wire(..., frame="torso", axes=(XYZ,))``) and the
wire document.

Every frame is right-handed with z up; planar poses are [x, y, theta] with theta the yaw,
counter-clockwise positive.
"""

from __future__ import annotations

FRAMES: dict[str, str] = {
    "torso": "the robot's torso: origin in the torso, x forward, y left, z up",
    "sole": "one foot's sole: origin on the sole below the ankle, x forward along the foot, y left, z up",
    "odometry": "the robot's own odometry frame, anchored where it started: its start pose is (0, 0, 0), "
                "x forward and y left of it. Agents know only this frame, never world coordinates",
    "world": "the world's frame: z up, origin and x axis as the scenario defines them. "
             "Only the world's own messages (world state, episode) use it",
    "obstacle": "an obstacle's own frame: origin at its centre on the floor, x axis along its yaw",
}

XY: tuple[str, ...] = ("x", "y")
XYZ: tuple[str, ...] = ("x", "y", "z")
PLANAR_POSE: tuple[str, ...] = ("x", "y", "theta")
# A position and a unit quaternion, scalar first (MuJoCo's order).
SPATIAL_POSE: tuple[str, ...] = ("x", "y", "z", "qw", "qx", "qy", "qz")
ROLL_PITCH: tuple[str, ...] = ("roll", "pitch")

PLANAR_POSE_UNITS = "m, m, rad"
SPATIAL_POSE_UNITS = "m, m, m, 1, 1, 1, 1"
