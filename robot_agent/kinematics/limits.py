"""Joint position and speed limits as bounds on the reduced velocity u over one step dt.

A joint may move at most its speed limit, and no further in dt than its position limit
(less a small margin, so that rounding never leaves a commanded angle outside the range).
The torso's six free-flyer rates are unbounded. The coupled RHipYawPitch needs no row: it
moves with LHipYawPitch and has the same range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_agent.robot_model import BASE_DOF, REDUCED_DOF, RobotModel


@dataclass(frozen=True)
class JointLimits:
    speed_fraction: float = 1.0  # of the no-load speed that a command may ask for
    position_margin: float = 1e-4  # rad kept clear of each end of the range

    def __post_init__(self) -> None:
        if not 0.0 < self.speed_fraction <= 1.0:
            raise ValueError(f"JointLimits.speed_fraction must be in (0, 1], got {self.speed_fraction!r}")
        if not self.position_margin >= 0.0:
            raise ValueError(f"JointLimits.position_margin must be >= 0, got {self.position_margin!r}")

    def position_range(self, robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
        return robot.lower + self.position_margin, robot.upper - self.position_margin

    def speed(self, robot: RobotModel) -> np.ndarray:
        return self.speed_fraction * robot.speed

    def velocity_bounds(self, robot: RobotModel, joints: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) bounds on u for wire joint angles `joints` held over dt. A joint
        already outside its range may move back in but never further out."""
        low, high = self.position_range(robot)
        speed = self.speed(robot)
        lower = np.full(REDUCED_DOF, -np.inf)
        upper = np.full(REDUCED_DOF, np.inf)
        lower[BASE_DOF:] = np.clip((low - joints) / dt, -speed, 0.0)
        upper[BASE_DOF:] = np.clip((high - joints) / dt, 0.0, speed)
        return lower, upper

    def clamp(self, robot: RobotModel, position: np.ndarray, velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        low, high = self.position_range(robot)
        speed = self.speed(robot)
        return np.clip(position, low, high), np.clip(velocity, -speed, speed)
