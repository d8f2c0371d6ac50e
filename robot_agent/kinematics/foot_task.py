"""Sole pose task (6D): the support foot held where it stands, the swing foot following its
trajectory. Rows are position (world axes) then orientation (world-axes rotation vector)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robot_agent.kinematics.configuration import Configuration
from robot_agent.kinematics.frames import rotation_error, rotation_error_terms, yaw_rotation
from robot_agent.kinematics.task import finite, vector, weight

_ZERO3 = np.zeros(3)
_EYE3 = np.eye(3)


@dataclass(frozen=True, eq=False)
class FootTask:
    frame: int
    position: np.ndarray
    rotation: np.ndarray
    linear_velocity: np.ndarray = field(default_factory=lambda: _ZERO3)
    angular_velocity: np.ndarray = field(default_factory=lambda: _ZERO3)
    position_weight: float = 1.0
    orientation_weight: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", vector(self.position, 3, "FootTask.position"))
        rotation = np.array(self.rotation, dtype=float)
        if rotation.shape != (3, 3) or not np.abs(rotation @ rotation.T - _EYE3).max() < 1e-9:
            raise ValueError("FootTask.rotation must be a 3x3 rotation matrix")
        object.__setattr__(self, "rotation", rotation)
        object.__setattr__(self, "linear_velocity", vector(self.linear_velocity, 3, "FootTask.linear_velocity"))
        object.__setattr__(self, "angular_velocity", vector(self.angular_velocity, 3, "FootTask.angular_velocity"))
        weights = np.concatenate([weight(self.position_weight, 3, "FootTask.position_weight"),
                                  weight(self.orientation_weight, 3, "FootTask.orientation_weight")])
        weights.flags.writeable = False
        object.__setattr__(self, "_weights", weights)

    @classmethod
    def flat(cls, frame: int, position, yaw: float, linear_velocity=_ZERO3, yaw_rate: float = 0.0,
             position_weight: float = 1.0, orientation_weight: float = 1.0) -> FootTask:
        """A sole kept parallel to the floor, turned by yaw about the vertical."""
        return cls(frame, position, yaw_rotation(finite(yaw, "FootTask yaw")), linear_velocity,
                   np.array([0.0, 0.0, finite(yaw_rate, "FootTask yaw_rate")]), position_weight, orientation_weight)

    def error(self, configuration: Configuration) -> np.ndarray:
        pose = configuration.frame_pose(self.frame)
        return np.concatenate([pose.translation - self.position, rotation_error(pose.rotation, self.rotation)])

    def jacobian(self, configuration: Configuration) -> np.ndarray:
        return self.terms(configuration)[1]

    def feedforward(self, configuration: Configuration) -> np.ndarray:
        return self.terms(configuration)[2]

    def terms(self, configuration: Configuration) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        pose = configuration.frame_pose(self.frame)
        rotation_error, rotation_jacobian, rotation_rate = rotation_error_terms(
            pose.rotation, self.rotation, self.angular_velocity)
        jacobian = configuration.frame_jacobian(self.frame)
        jacobian[3:] = rotation_jacobian @ jacobian[3:]
        error = np.concatenate([pose.translation - self.position, rotation_error])
        return error, jacobian, np.concatenate([self.linear_velocity, rotation_rate])

    def row_weights(self) -> np.ndarray:
        return self._weights  # type: ignore[attr-defined]

