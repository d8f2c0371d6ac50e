"""Joint position and speed limits as bounds on the reduced velocity u over one step dt.

A joint may move at most its speed limit, and no further in dt than its position limit
(less a small margin, so that rounding never leaves a commanded angle outside the range).
The torso's six free-flyer rates are unbounded. The coupled RHipYawPitch needs no row: it
moves with LHipYawPitch and has the same range.
"""

from __future__ import annotations

import numpy as np

from robot_agent.params import JointLimits
from robot_agent.robot_model import BASE_DOF, REDUCED_DOF, RobotModel


class RobotLimits:
    """`JointLimits` (the settings) evaluated for one robot: wire-order ranges (margin
    included) and speeds."""

    def __init__(self, low: np.ndarray, high: np.ndarray, speed: np.ndarray) -> None:
        self.low, self.high, self.speed = low, high, speed
        self._unbounded = (np.full(REDUCED_DOF, -np.inf), np.full(REDUCED_DOF, np.inf))

    @classmethod
    def of(cls, limits: JointLimits, robot: RobotModel) -> RobotLimits:
        """The limits as arrays for one robot, computed once (the controller asks every tick)."""
        return cls(robot.lower + limits.position_margin, robot.upper - limits.position_margin,
                   limits.speed_fraction * robot.speed)

    def velocity_bounds(self, joints: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) bounds on u for wire joint angles `joints` held over dt. A joint
        already outside its range may move back in but never further out."""
        lower, upper = self._unbounded[0].copy(), self._unbounded[1].copy()
        lower[BASE_DOF:] = np.minimum(np.maximum((self.low - joints) / dt, -self.speed), 0.0)
        upper[BASE_DOF:] = np.maximum(np.minimum((self.high - joints) / dt, self.speed), 0.0)
        return lower, upper

    def clip(self, position: np.ndarray) -> np.ndarray:
        return np.minimum(np.maximum(position, self.low), self.high)

    def clamp(self, position: np.ndarray, velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.clip(position), np.minimum(np.maximum(velocity, -self.speed), self.speed)
