"""What every kinematic task offers the solver, and the checks their constructors share.

A task is a small frozen value: a reference and its weight. Given a `Configuration` it
returns its error e (current minus reference), the Jacobian de/du over the reduced
velocity, and the feed-forward: the rate at which the reference itself moves, in error
coordinates. The solver then asks J u = feedforward - K e of every task at once.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from robot_agent.kinematics.configuration import Configuration


class Task(Protocol):
    def error(self, configuration: Configuration) -> np.ndarray: ...

    def jacobian(self, configuration: Configuration) -> np.ndarray: ...

    def feedforward(self, configuration: Configuration) -> np.ndarray: ...

    def row_weights(self) -> np.ndarray: ...


def vector(value: object, size: int, name: str) -> np.ndarray:
    array = np.array(value, dtype=float)
    if array.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} must be finite, got {array}")
    array.flags.writeable = False
    return array


def weight(value: object, size: int, name: str) -> np.ndarray:
    """A scalar weight for every row, or one per row; never negative."""
    if isinstance(value, (int, float)):
        array = np.full(size, float(value))
    else:
        array = np.array(value, dtype=float)
        if array.shape != (size,):
            raise ValueError(f"{name} must be a number or have shape ({size},), got {array.shape}")
    if not np.isfinite(array).all() or (array < 0.0).any():
        raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
    array.flags.writeable = False
    return array


def finite(value: float, name: str) -> float:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return float(value)
