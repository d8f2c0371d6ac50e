"""Poses on a flat floor, yaw, tilt and the SO(3) error every orientation task shares.

Orientation errors are log3(R R_ref^T): a rotation vector in world (odometry) axes, so its
x, y components are tilt and its z component is heading, and a task can weigh them apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin


def yaw_rotation(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def yaw_of(rotation: np.ndarray) -> float:
    """Heading of a rotation (the z of its Z-Y-X Euler angles)."""
    return math.atan2(rotation[1, 0], rotation[0, 0])


def roll_pitch_of(rotation: np.ndarray) -> tuple[float, float]:
    """Roll and pitch of the Z-Y-X Euler angles: the tilt an IMU reports, which depends only
    on where gravity points in the body (the rotation's last row)."""
    return math.atan2(rotation[2, 1], rotation[2, 2]), math.asin(max(-1.0, min(1.0, -rotation[2, 0])))


def rotation_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    tilt = np.array([[cp, sp * sr, sp * cr], [0.0, cr, -sr], [-sp, cp * sr, cp * cr]])
    return yaw_rotation(yaw) @ tilt


@dataclass(frozen=True)
class FlatPose:
    """A frame lying flat on the floor z = 0: position (x, y) and heading."""

    x: float
    y: float
    yaw: float

    def __post_init__(self) -> None:
        for name in ("x", "y", "yaw"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"FlatPose.{name} must be finite, got {getattr(self, name)!r}")

    def se3(self) -> pin.SE3:
        return pin.SE3(yaw_rotation(self.yaw), np.array([self.x, self.y, 0.0]))

    @classmethod
    def projected(cls, pose: pin.SE3) -> FlatPose:
        """The flat pose nearest a frame that should be flat: drop its height and tilt."""
        return cls(float(pose.translation[0]), float(pose.translation[1]), yaw_of(pose.rotation))

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.yaw])


def rotation_error(rotation: np.ndarray, reference: np.ndarray) -> np.ndarray:
    return pin.log3(rotation @ reference.T)


def rotation_error_terms(rotation: np.ndarray, reference: np.ndarray,
                         reference_omega: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The error, its Jacobian d error / d omega and its feed-forward, from one M = R R_ref^T.

    Jacobian, for a world-axes angular velocity omega of the frame: the frame turning by
    exp(omega dt) from the left is M exp(M^T omega dt) from the right, and pinocchio's Jlog3
    is the derivative under a right perturbation, so d error / d omega = Jlog3(M) M^T.

    Feed-forward, -d error / dt when the reference turns at reference_omega (world axes) and
    the frame stands still: R_ref^T gains exp(-omega dt) on the right, so the error moves by
    -Jlog3(M) omega dt; returned with the sign the controller adds, Jlog3(M) omega."""
    m = rotation @ reference.T
    jlog = pin.Jlog3(m)
    return pin.log3(m), jlog @ m.T, jlog @ reference_omega


def rebase(base: pin.SE3, frame: pin.SE3, frame_target: pin.SE3) -> pin.SE3:
    """The base pose that moves the whole robot rigidly so `frame` lands on `frame_target`."""
    return frame_target * frame.inverse() * base
