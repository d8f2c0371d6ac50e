"""Centre-of-mass position task: where the MPC wants the CoM, and how fast it moves."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robot_agent.kinematics.configuration import Configuration
from robot_agent.kinematics.task import vector, weight

_ZERO3 = np.zeros(3)


@dataclass(frozen=True, eq=False)
class ComTask:
    position: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: _ZERO3)
    weight: float | np.ndarray = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", vector(self.position, 3, "ComTask.position"))
        object.__setattr__(self, "velocity", vector(self.velocity, 3, "ComTask.velocity"))
        object.__setattr__(self, "weight", weight(self.weight, 3, "ComTask.weight"))

    def error(self, configuration: Configuration) -> np.ndarray:
        return configuration.com() - self.position

    def jacobian(self, configuration: Configuration) -> np.ndarray:
        return configuration.com_jacobian()

    def feedforward(self, configuration: Configuration) -> np.ndarray:
        return self.velocity

    def terms(self, configuration: Configuration) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return configuration.com() - self.position, configuration.com_jacobian(), self.velocity

    def row_weights(self) -> np.ndarray:
        return self.weight
