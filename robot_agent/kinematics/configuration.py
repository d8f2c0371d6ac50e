"""A configuration of the robot with its kinematics evaluated once, for tasks to read.

Holds pinocchio's q (torso pose in the odometry frame, then the joints) and one pinocchio
Data as a workspace. Every Jacobian here is over the reduced velocity u of
`robot_agent.robot_model` (RHipYawPitch folded into LHipYawPitch) and, for frames, in
world-aligned axes: linear velocity of the frame origin, then angular velocity.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from robot_agent.kinematics.frames import FlatPose, rebase
from robot_agent.robot_model import REDUCED_DOF, RobotModel

_WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_ROOT_JOINT = 1


class Configuration:
    def __init__(self, robot: RobotModel, q: np.ndarray, jacobians: bool = True):
        self.robot = robot
        self.data = robot.model.createData()
        self.update(q, jacobians)

    @classmethod
    def standing(cls, robot: RobotModel, joints: np.ndarray, foot: str, pose: FlatPose, jacobians: bool = False) -> Configuration:
        """Wire joint angles with the torso placed so that `foot`'s sole lies flat on `pose`."""
        configuration = cls(robot, robot.configuration(joints), jacobians=False)
        base = rebase(configuration.torso_pose(), configuration.sole_pose(foot), pose.se3())
        return configuration.update(robot.configuration(joints, base), jacobians)

    def update(self, q: np.ndarray, jacobians: bool = True) -> Configuration:
        """Re-evaluate at q; without `jacobians` only placements and the CoM (cheaper)."""
        model, data = self.robot.model, self.data
        self.q = np.array(q, dtype=float)
        if self.q.shape != (model.nq,):
            raise ValueError(f"q must have shape ({model.nq},), got {self.q.shape}")
        self.has_jacobians = jacobians
        self._joints: np.ndarray | None = None
        if jacobians:
            pin.computeJointJacobians(model, data, self.q)
            pin.updateFramePlacements(model, data)
            self._com_jacobian = self.robot.reduce(pin.jacobianCenterOfMass(model, data, False))
        else:
            pin.forwardKinematics(model, data, self.q)
            pin.updateFramePlacements(model, data)
            pin.centerOfMass(model, data, pin.KinematicLevel.POSITION, False)
        return self

    @property
    def joints(self) -> np.ndarray:
        """Wire-order joint angles (read-only: read several times a tick, taken once per update)."""
        if self._joints is None:
            self._joints = self.robot.wire_positions(self.q)
            self._joints.flags.writeable = False
        return self._joints

    def com(self) -> np.ndarray:
        return self.data.com[0].copy()

    def com_jacobian(self) -> np.ndarray:
        self._need_jacobians()
        return self._com_jacobian

    def frame_pose(self, frame: int) -> pin.SE3:
        return pin.SE3(self.data.oMf[frame])

    def frame_jacobian(self, frame: int) -> np.ndarray:
        self._need_jacobians()
        return self.robot.reduce(pin.getFrameJacobian(self.robot.model, self.data, frame, _WORLD))

    def sole_pose(self, foot: str) -> pin.SE3:
        return self.frame_pose(self.robot.sole_frame(foot))

    def torso_pose(self) -> pin.SE3:
        return pin.SE3(self.data.oMi[_ROOT_JOINT])

    def torso_angular_jacobian(self) -> np.ndarray:
        """World-axes angular velocity of the torso: the free flyer's local angular rate turned
        by the torso rotation, nothing else."""
        jacobian = np.zeros((3, REDUCED_DOF))
        jacobian[:, 3:6] = self.data.oMi[_ROOT_JOINT].rotation
        return jacobian

    def integrate(self, u: np.ndarray, dt: float) -> np.ndarray:
        """The configuration reached by holding the reduced velocity u for dt."""
        return pin.integrate(self.robot.model, self.q, self.robot.expand(u) * dt)

    def _need_jacobians(self) -> None:
        if not self.has_jacobians:
            raise RuntimeError("this Configuration was updated without Jacobians")
