"""Servo compliance compensation: joint targets raised by the sag the load will cause.

A position servo holding a load τ settles at q = q* − τ/kp. On a NAO-sized robot the
single-support load (≈ 2.5 N·m at the stance knee, ≈ 1-2 N·m at hip and ankle roll) makes
errors of 10-20 mrad at kp 150, which put the swing foot several millimetres lower than
commanded, where it scuffs and lands early. The load is known from the model and the plan:
the joint torques that hold the commanded configuration while its CoM accelerates as the
LIP says, c̈ = η²(c − z), against the ground reaction m(c̈, g) through the planned ZMP z.
Sending q* = q + τ/kp makes the servos settle where the kinematic controller wanted them.

Which foot carries how much is measured, not planned (a feed-forward from the planned
contact state destabilised the walk whenever the real contacts differed): the load share
comes from the FSRs. Each foot carries its share at a centre of pressure shifted from
its sole origin by the same offset, the one that puts the combined centre at the ZMP.
Measured centres of pressure are not used: feeding them back made the walk oscillate.

Statics in the CoM's accelerating frame: every link weighs m(g − c̈). The links' own
accelerations relative to the CoM (the swinging leg) are ignored.

Servo stiffness is robot data: read from the MJCF's position servos (`pos_<Joint>` kp),
the file the agent's kinematics already loads; on a real NAO an identified value.
"""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np
import pinocchio as pin

from messages import nao
from messages.robot import FOOT_NAMES, JOINT_NAMES
from robot_agent.kinematics.configuration import Configuration
from robot_agent.robot_model import BASE_DOF, RobotModel



def servo_stiffness(path: str | Path = nao.MODEL_PATH) -> np.ndarray:
    """kp (N·m/rad) of every wire joint's position servo in the MJCF."""
    root = ElementTree.parse(Path(path)).getroot()
    gains = {servo.attrib["joint"]: float(servo.attrib["kp"]) for servo in root.iter("position")}
    missing = [name for name in JOINT_NAMES if name not in gains]
    if missing:
        raise ValueError(f"{path}: no position servo for {missing}")
    return np.array([gains[name] for name in JOINT_NAMES])


class ComplianceCompensation:
    def __init__(self, robot: RobotModel, stiffness: np.ndarray | None = None) -> None:
        self.robot = robot
        self.stiffness = servo_stiffness() if stiffness is None else np.asarray(stiffness, dtype=float)
        self._model = pin.Model(robot.model)  # our own copy: its gravity changes per call
        self._data = self._model.createData()
        self.mass = float(sum(inertia.mass for inertia in robot.model.inertias))
        self._sole_frames = tuple(robot.sole_frame(foot) for foot in FOOT_NAMES)

    def torques(self, configuration: Configuration, zmp: np.ndarray, com_acceleration: np.ndarray,
                left_share: float) -> np.ndarray:
        """Wire-order joint torques (N·m) holding `configuration` (pinocchio's q, odometry
        frame, floor at z = 0, evaluated with Jacobians) with the CoM accelerating
        horizontally at `com_acceleration` (2,) and the ground reaction through `zmp` (2,),
        `left_share` of it on the left sole.

        Generalised forces over the reduced velocity u (v = S u) are Sᵀ τ_v: the coupled
        hip yaw-pitch's two torques add up on its one motor. Each sole's share of the ground
        reaction is a wrench at the sole origin in world axes, which the world-aligned sole
        Jacobian (the kinematic tasks' own) maps to joint torques."""
        if not configuration.has_jacobians:
            raise ValueError("ComplianceCompensation needs a Configuration evaluated with Jacobians")
        model = self._model
        ax, ay = float(com_acceleration[0]), float(com_acceleration[1])
        model.gravity.linear = np.array([-ax, -ay, -nao.GRAVITY])
        total = self.robot.reduce(pin.computeGeneralizedGravity(model, self._data, configuration.q))
        fx, fy, fz = self.mass * ax, self.mass * ay, self.mass * nao.GRAVITY
        left = min(max(float(left_share), 0.0), 1.0)
        shares = (left, 1.0 - left)
        soles = [configuration.data.oMf[frame].translation for frame in self._sole_frames]
        # The offset from each sole origin that puts the combined centre of pressure at the ZMP.
        offset_x = float(zmp[0]) - (shares[0] * soles[0][0] + shares[1] * soles[1][0])
        offset_y = float(zmp[1]) - (shares[0] * soles[0][1] + shares[1] * soles[1][1])
        for frame, sole, share in zip(self._sole_frames, soles, shares):
            if share <= 0.0:
                continue
            f = (share * fx, share * fy, share * fz)
            r = (offset_x, offset_y, -float(sole[2]))  # where f acts, from the sole origin
            wrench = np.array([*f, r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]])
            total -= wrench @ configuration.frame_jacobian(frame)
        return total[BASE_DOF:]

    def offsets(self, configuration: Configuration, zmp: np.ndarray, com_acceleration: np.ndarray,
                left_share: float) -> np.ndarray:
        """What to add to the joint targets so that the servos settle at `configuration`
        under that load."""
        return self.torques(configuration, zmp, com_acceleration, left_share) / self.stiffness
