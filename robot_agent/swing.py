"""Swing-foot trajectory: from where the swing foot lifted off to the footstep the MPC
placed, over the single support.

In the plane and in yaw a quintic blend (position, velocity and acceleration continuous,
at rest at both ends); in height 16·h·s²(1 − s)², which peaks at h at mid-swing and
leaves and reaches the floor with zero vertical velocity. The target may move while the
foot swings (the MPC replans every tick): the blend then follows it smoothly, and it is
frozen shortly before touchdown (see `timeline`), so the foot lands where planned.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SwingSample:
    position: np.ndarray  # (3,) odometry frame, z up from the floor
    yaw: float
    velocity: np.ndarray  # (3,)
    yaw_rate: float


def _blend(s: float) -> tuple[float, float]:
    """Quintic 10s³ − 15s⁴ + 6s⁵ and its derivative."""
    return s**3 * (10 - 15 * s + 6 * s * s), 30 * s * s * (1 - s) ** 2


def swing_sample(
    lift_xy: np.ndarray, lift_yaw: float, target_xy: np.ndarray, target_yaw: float,
    progress: float, duration: float, height: float,
) -> SwingSample:
    """The swing foot at `progress` ∈ [0, 1] of a single support lasting `duration` s."""
    s = min(max(progress, 0.0), 1.0)
    b, db = _blend(s)
    rate = 1.0 / duration
    delta = np.asarray(target_xy, dtype=float) - np.asarray(lift_xy, dtype=float)
    z = 16.0 * height * s * s * (1 - s) ** 2
    dz = 32.0 * height * s * (1 - s) * (1 - 2 * s)
    xy = lift_xy + b * delta
    return SwingSample(
        position=np.array([xy[0], xy[1], z]),
        yaw=lift_yaw + b * (target_yaw - lift_yaw),
        velocity=np.array([db * delta[0] * rate, db * delta[1] * rate, dz * rate]),
        yaw_rate=db * (target_yaw - lift_yaw) * rate,
    )
