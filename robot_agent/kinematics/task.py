"""What every kinematic task offers the solver, and the checks their constructors share.

A task is a small frozen value: a reference and its weight. Given a `Configuration` it
returns its error e (current minus reference), the Jacobian de/du over the reduced
velocity, and the feed-forward: the rate at which the reference itself moves, in error
coordinates. The solver then asks J u = feedforward - K e of every task at once.

`terms` gives all three from one evaluation (a task's error, Jacobian and feed-forward share
their pose and rotation algebra); `error`, `jacobian` and `feedforward` are each on their own
for tests and for callers that need one.
"""

from __future__ import annotations

import functools
import math
from typing import Protocol

import numpy as np

from robot_agent.kinematics.configuration import Configuration


class Task(Protocol):
    def error(self, configuration: Configuration) -> np.ndarray: ...

    def jacobian(self, configuration: Configuration) -> np.ndarray: ...

    def feedforward(self, configuration: Configuration) -> np.ndarray: ...

    def row_weights(self) -> np.ndarray: ...

    def terms(self, configuration: Configuration) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(error, Jacobian, feed-forward) at once."""
        ...


def all_finite(array: np.ndarray) -> bool:
    """Whether every entry is finite. The squared norm is one cheap reduction and is finite
    unless an entry is not (or is beyond 1e154, which the exact check then settles)."""
    return math.isfinite(float(array @ array)) or bool(np.isfinite(array).all())


def vector(value: object, size: int, name: str) -> np.ndarray:
    array = np.array(value, dtype=float)
    if array.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {array.shape}")
    if not all_finite(array):
        raise ValueError(f"{name} must be finite, got {array}")
    array.flags.writeable = False
    return array


def weight(value: object, size: int, name: str) -> np.ndarray:
    """A scalar weight for every row, or one per row; never negative."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        return _scalar_weight(float(value), size)
    array = np.array(value, dtype=float)
    if array.shape != (size,):
        raise ValueError(f"{name} must be a number or have shape ({size},), got {array.shape}")
    if not np.isfinite(array).all() or (array < 0.0).any():
        raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
    array.flags.writeable = False
    return array


@functools.lru_cache(maxsize=64)
def _scalar_weight(value: float, size: int) -> np.ndarray:
    """Shared read-only rows of one weight: tasks are rebuilt every tick with the same few."""
    array = np.full(size, value)
    array.flags.writeable = False
    return array


def finite(value: float, name: str) -> float:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return float(value)
