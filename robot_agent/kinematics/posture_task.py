"""Posture task: chosen joints held at given angles. At a low weight it only settles what
the other tasks leave free (arms and head), without competing with them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from messages.robot import JOINT_NAMES, N_JOINTS
from robot_agent.kinematics.configuration import Configuration
from robot_agent.kinematics.task import vector, weight
from robot_agent.robot_model import BASE_DOF, REDUCED_DOF

ARM_AND_HEAD_JOINTS: tuple[str, ...] = tuple(
    name for name in JOINT_NAMES if name.startswith(("Head", "LShoulder", "LElbow", "LWrist", "RShoulder", "RElbow", "RWrist"))
)


@dataclass(frozen=True, eq=False)
class PostureTask:
    joints: tuple[str, ...]
    angles: np.ndarray  # one per joint of `joints`
    weight: float | np.ndarray = 1.0

    def __post_init__(self) -> None:
        unknown = [name for name in self.joints if name not in JOINT_NAMES]
        if unknown:
            raise ValueError(f"PostureTask.joints: not wire joints: {unknown}")
        n = len(self.joints)
        object.__setattr__(self, "joints", tuple(self.joints))
        object.__setattr__(self, "angles", vector(self.angles, n, "PostureTask.angles"))
        object.__setattr__(self, "weight", weight(self.weight, n, "PostureTask.weight"))
        index = np.array([JOINT_NAMES.index(name) for name in self.joints], dtype=int)
        jacobian = np.zeros((n, REDUCED_DOF))
        jacobian[np.arange(n), BASE_DOF + index] = 1.0
        jacobian.flags.writeable = False
        object.__setattr__(self, "_index", index)
        object.__setattr__(self, "_jacobian", jacobian)
        zeros = np.zeros(n)
        zeros.flags.writeable = False
        object.__setattr__(self, "_zeros", zeros)

    @classmethod
    def from_pose(cls, joints: tuple[str, ...], pose: np.ndarray, weight: float = 1.0) -> PostureTask:
        """Hold `joints` at their angles in a full wire-order pose."""
        pose = vector(pose, N_JOINTS, "PostureTask pose")
        return cls(joints, pose[[JOINT_NAMES.index(name) for name in joints]], weight)

    def error(self, configuration: Configuration) -> np.ndarray:
        return configuration.joints[self._index] - self.angles  # type: ignore[attr-defined]

    def jacobian(self, configuration: Configuration) -> np.ndarray:
        return self._jacobian  # type: ignore[attr-defined]

    def feedforward(self, configuration: Configuration) -> np.ndarray:
        return self._zeros  # type: ignore[attr-defined]

    def terms(self, configuration: Configuration) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.error(configuration), self._jacobian, self._zeros  # type: ignore[attr-defined]

    def row_weights(self) -> np.ndarray:
        return self.weight
