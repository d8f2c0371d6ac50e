"""Torso orientation task: upright (roll = pitch = 0) and heading at the reference yaw.

The weight is per world axis (x, y tilt, z heading): with the hip yaw-pitch joints coupled
the legs have one freedom fewer than feet, CoM and torso orientation ask for, and heading is
the one to give way."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_agent.kinematics.configuration import Configuration
from robot_agent.kinematics.frames import rotation_error, rotation_error_terms, yaw_rotation
from robot_agent.kinematics.task import finite, weight


@dataclass(frozen=True, eq=False)
class TorsoTask:
    yaw: float
    yaw_rate: float = 0.0
    weight: float | np.ndarray = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "yaw", finite(self.yaw, "TorsoTask.yaw"))
        object.__setattr__(self, "yaw_rate", finite(self.yaw_rate, "TorsoTask.yaw_rate"))
        object.__setattr__(self, "weight", weight(self.weight, 3, "TorsoTask.weight"))

    def error(self, configuration: Configuration) -> np.ndarray:
        return rotation_error(configuration.torso_pose().rotation, yaw_rotation(self.yaw))

    def jacobian(self, configuration: Configuration) -> np.ndarray:
        return self.terms(configuration)[1]

    def feedforward(self, configuration: Configuration) -> np.ndarray:
        return self.terms(configuration)[2]

    def terms(self, configuration: Configuration) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        error, rotation_jacobian, rate = rotation_error_terms(
            configuration.torso_pose().rotation, yaw_rotation(self.yaw), np.array([0.0, 0.0, self.yaw_rate]))
        return error, rotation_jacobian @ configuration.torso_angular_jacobian(), rate

    def row_weights(self) -> np.ndarray:
        return self.weight
