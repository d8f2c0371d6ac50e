"""The NAO as the agent's kinematics sees it: pinocchio's model of our MJCF, and the maps
between the wire's joint order and pinocchio's configuration and velocity vectors.

The reduced velocity u (29) is what the kinematic controller solves for: the free-flyer
twist in pinocchio's convention (linear then angular, both in the torso frame) followed by
the 23 wire joint rates. RHipYawPitch has no entry of its own: on a NAO it is one motor
with LHipYawPitch, so pinocchio's velocity is v = S u with S copying the LHipYawPitch rate
into the RHipYawPitch slot. Every Jacobian the controller uses is J S, so no solution can
ever ask the two joints to differ.

Speed limits are not in pinocchio's MJCF reader (it leaves velocityLimit infinite); the
MJCF carries them as the ctrlrange of the `vel_<Joint>` servos, so that is where we read
them, keeping the model file the single source of robot data.
"""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import pinocchio as pin

from messages import nao
from messages.robot import COUPLED_JOINT, COUPLED_TO, FOOT_NAMES, JOINT_NAMES, N_JOINTS

Foot = Literal["left", "right"]

BASE_DOF = 6
REDUCED_DOF = BASE_DOF + N_JOINTS


def other_foot(foot: Foot) -> Foot:
    return "right" if foot == "left" else "left"


def check_foot(foot: str) -> Foot:
    if foot not in FOOT_NAMES:
        raise ValueError(f"foot must be one of {FOOT_NAMES}, got {foot!r}")
    return foot  # type: ignore[return-value]


@dataclass(frozen=True, eq=False)
class RobotModel:
    """Index maps and limits, all arrays in wire order (`messages.robot.JOINT_NAMES`)."""

    model: pin.Model
    q_index: np.ndarray  # (23,) wire joint -> index in pinocchio's q
    v_index: np.ndarray  # (23,) wire joint -> index in pinocchio's v
    coupled_q_index: int  # RHipYawPitch in q
    coupled_v_index: int
    coupled_to_wire: int  # LHipYawPitch in the wire order
    selection: np.ndarray  # (nv, 29): v = selection @ u
    lower: np.ndarray  # rad
    upper: np.ndarray
    speed: np.ndarray  # rad/s, no-load speed
    sole_frames: dict[str, int]
    imu_frame: int
    stand: np.ndarray  # joint angles of the `stand` keyframe

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    def wire_positions(self, q: np.ndarray) -> np.ndarray:
        return q[self.q_index].copy()

    def configuration(self, joints: np.ndarray, base: pin.SE3 | None = None) -> np.ndarray:
        """Pinocchio's q for wire joint angles and a torso pose (identity by default).
        RHipYawPitch is set from LHipYawPitch, whatever a measurement might say."""
        joints = np.asarray(joints, dtype=float)
        if joints.shape != (N_JOINTS,):
            raise ValueError(f"joints must have shape ({N_JOINTS},), got {joints.shape}")
        q = np.zeros(self.nq)
        q[self.q_index] = joints
        q[self.coupled_q_index] = joints[self.coupled_to_wire]
        q[:7] = pin.SE3ToXYZQUAT(base if base is not None else pin.SE3.Identity())
        return q

    def expand(self, u: np.ndarray) -> np.ndarray:
        """Pinocchio's v for a reduced velocity u."""
        v = np.empty(self.nv)
        v[:BASE_DOF] = u[:BASE_DOF]
        v[self.v_index] = u[BASE_DOF:]
        v[self.coupled_v_index] = u[BASE_DOF + self.coupled_to_wire]
        return v

    def reduce(self, jacobian: np.ndarray) -> np.ndarray:
        """J S: a Jacobian over pinocchio's v as one over the reduced velocity u."""
        return jacobian @ self.selection

    def sole_frame(self, foot: str) -> int:
        return self.sole_frames[check_foot(foot)]


def _speed_limits(path: Path) -> np.ndarray:
    root = ElementTree.parse(path).getroot()
    speeds: dict[str, float] = {}
    for servo in root.iter("velocity"):
        lo, hi = (float(x) for x in servo.attrib["ctrlrange"].split())
        speeds[servo.attrib["joint"]] = min(-lo, hi)
    missing = [name for name in JOINT_NAMES if name not in speeds]
    if missing:
        raise ValueError(f"{path}: no velocity servo (speed limit) for {missing}")
    return np.array([speeds[name] for name in JOINT_NAMES])


def load_robot_model(path: str | Path = nao.MODEL_PATH) -> RobotModel:
    path = Path(path)
    model = pin.buildModelFromMJCF(str(path))
    if model.names[1] != "root" or model.joints[1].shortname() != "JointModelFreeFlyer":
        raise ValueError(f"{path}: the first joint must be the torso's free joint")

    def joint_id(name: str) -> int:
        if not model.existJointName(name):
            raise ValueError(f"{path}: no joint {name!r}")
        return model.getJointId(name)

    q_index = np.array([model.idx_qs[joint_id(name)] for name in JOINT_NAMES])
    v_index = np.array([model.idx_vs[joint_id(name)] for name in JOINT_NAMES])
    coupled = joint_id(COUPLED_JOINT)
    selection = np.zeros((model.nv, REDUCED_DOF))
    selection[:BASE_DOF, :BASE_DOF] = np.eye(BASE_DOF)
    selection[v_index, BASE_DOF + np.arange(N_JOINTS)] = 1.0
    coupled_to_wire = JOINT_NAMES.index(COUPLED_TO)
    selection[model.idx_vs[coupled], BASE_DOF + coupled_to_wire] = 1.0
    for name in FOOT_NAMES:
        if not model.existFrame(nao.sole_site_name(name)):
            raise ValueError(f"{path}: no sole frame {nao.sole_site_name(name)!r}")
    robot = RobotModel(
        model=model,
        q_index=q_index,
        v_index=v_index,
        coupled_q_index=int(model.idx_qs[coupled]),
        coupled_v_index=int(model.idx_vs[coupled]),
        coupled_to_wire=coupled_to_wire,
        selection=selection,
        lower=model.lowerPositionLimit[q_index].copy(),
        upper=model.upperPositionLimit[q_index].copy(),
        speed=_speed_limits(path),
        sole_frames={name: model.getFrameId(nao.sole_site_name(name)) for name in FOOT_NAMES},
        imu_frame=model.getFrameId(nao.IMU_SITE),
        stand=np.array(nao.stand_pose()),
    )
    for array in (robot.q_index, robot.v_index, robot.selection, robot.lower, robot.upper, robot.speed, robot.stand):
        array.flags.writeable = False  # shared by every user of the model
    return robot
