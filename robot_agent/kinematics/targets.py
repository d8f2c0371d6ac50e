"""What the kinematic controller is asked for each tick, and what it commands.

Everything is in the agent's odometry frame: z up, the floor at z = 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from messages.robot import N_JOINTS
from robot_agent.kinematics.frames import FlatPose
from robot_agent.kinematics.task import finite, vector
from robot_agent.robot_model import Foot, check_foot

_ZERO3 = np.zeros(3)


@dataclass(frozen=True, eq=False)
class KinematicTargets:
    """References at the start of a tick, with their rates over it.

    `com_position[2]` is the constant CoM height of the MPC's model. In double support both
    feet are on the floor: the swing pose must then be that foot's resting pose, and its
    velocity is ignored (taken as zero)."""

    support: Foot
    support_pose: FlatPose
    com_position: np.ndarray
    swing_position: np.ndarray
    swing_yaw: float
    torso_yaw: float
    com_velocity: np.ndarray = field(default_factory=lambda: _ZERO3)
    swing_velocity: np.ndarray = field(default_factory=lambda: _ZERO3)
    swing_yaw_rate: float = 0.0
    torso_yaw_rate: float = 0.0
    double_support: bool = False

    def __post_init__(self) -> None:
        check_foot(self.support)
        if not isinstance(self.support_pose, FlatPose):
            raise ValueError(f"KinematicTargets.support_pose must be a FlatPose, got {type(self.support_pose).__name__}")
        for name in ("com_position", "com_velocity", "swing_position", "swing_velocity"):
            object.__setattr__(self, name, vector(getattr(self, name), 3, f"KinematicTargets.{name}"))
        for name in ("swing_yaw", "torso_yaw", "swing_yaw_rate", "torso_yaw_rate"):
            object.__setattr__(self, name, finite(getattr(self, name), f"KinematicTargets.{name}"))
        if not isinstance(self.double_support, bool):
            raise ValueError(f"KinematicTargets.double_support must be a bool, got {self.double_support!r}")


@dataclass(frozen=True, eq=False)
class JointTargets:
    """Servo targets in wire order (`messages.robot.JOINT_NAMES`): angles (rad) and the
    commanded joint rates (rad/s, a feed-forward for servos that take one)."""

    position: np.ndarray
    velocity: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", vector(self.position, N_JOINTS, "JointTargets.position"))
        object.__setattr__(self, "velocity", vector(self.velocity, N_JOINTS, "JointTargets.velocity"))
