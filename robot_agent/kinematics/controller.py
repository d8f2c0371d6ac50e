"""Pseudoinverse kinematic control (Fig. 2, last block): CoM and swing-foot references to
joint targets, one tick at a time.

The controller integrates its own commanded configuration, never the measured one: the
servos lag their targets, and feeding that lag back into the next target turns it into
drift (every tick would start from where the servos trailed, and the lags would add up).
Its torso pose lives in the odometry frame and is carried by the support foot: whenever
the support foot or its announced pose changes, the whole commanded configuration is
moved rigidly so that the support sole lies flat on that pose, and between such changes
the support-foot task holds it there.

Each tick of `dt` is split into `substeps` linearised steps; the references move at their
announced rates over the tick, so the configuration at the end of the tick is the command.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from messages.robot import N_JOINTS
from robot_agent.kinematics.com_task import ComTask
from robot_agent.kinematics.configuration import Configuration
from robot_agent.kinematics.foot_task import FootTask
from robot_agent.kinematics.frames import FlatPose, rebase
from robot_agent.kinematics.limits import RobotLimits
from robot_agent.kinematics.posture_task import ARM_AND_HEAD_JOINTS, PostureTask
from robot_agent.kinematics.solver import solve_box_least_squares, stack
from robot_agent.kinematics.targets import JointTargets, KinematicTargets
from robot_agent.kinematics.task import Task
from robot_agent.kinematics.torso_task import TorsoTask
from robot_agent.params import KinematicSettings, MpcParams
from robot_agent.robot_model import Foot, RobotModel, check_foot, load_robot_model, other_foot


class KinematicController:
    """``dt``: the control period (`mpc.delta`), one `step` each."""

    def __init__(self, robot: RobotModel | None = None, settings: KinematicSettings | None = None,
                 dt: float = MpcParams.delta):
        self.robot = robot if robot is not None else load_robot_model()
        self.settings = settings if settings is not None else KinematicSettings()
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"the kinematic control's time step must be > 0, got {dt!r}")
        self.settings.check_period(dt)
        self.dt = dt
        self._configuration: Configuration | None = None
        self._anchor: tuple[Foot, FlatPose] | None = None
        self._support_cache: tuple[tuple[Foot, FlatPose], FootTask] | None = None
        self._posture = PostureTask.from_pose(ARM_AND_HEAD_JOINTS, self.robot.stand, self.settings.weights.posture)
        self.limits = RobotLimits.of(self.settings.limits, self.robot)
        w = self.settings.weights
        self._torso_weights = np.array([w.torso_tilt, w.torso_tilt, w.torso_yaw])

    def reset(self, joints: np.ndarray, support: Foot, support_pose: FlatPose) -> JointTargets:
        """Start from measured joint angles (clipped into range), the support sole laid flat
        on `support_pose`. Returns the same angles at rest as the first command."""
        joints = np.array(joints, dtype=float)
        if joints.shape != (N_JOINTS,) or not np.all(np.isfinite(joints)):
            raise ValueError(f"joints must be {N_JOINTS} finite angles in wire order")
        joints = self.limits.clip(joints)
        self._configuration = Configuration.standing(self.robot, joints, check_foot(support), support_pose)
        self._anchor = (support, support_pose)
        return JointTargets(joints, np.zeros(N_JOINTS))

    def step(self, targets: KinematicTargets) -> JointTargets:
        configuration = self._require_reset()
        if self._anchor != (targets.support, targets.support_pose):
            self._anchor_to(targets.support, targets.support_pose)
        settings = self.settings
        dt = self.dt / settings.substeps
        start = configuration.joints
        q = configuration.q
        for i in range(settings.substeps):
            # The last tick left its command evaluated with Jacobians; a re-anchoring did not.
            if i > 0 or not configuration.has_jacobians:
                configuration.update(q, jacobians=True)
            jacobian, rate, weights = stack(self.tasks(targets, i * dt), configuration, settings.gain)
            lower, upper = self.limits.velocity_bounds(configuration.joints, dt)
            u = solve_box_least_squares(jacobian, rate, weights, settings.damping, lower, upper)
            q = configuration.integrate(u, dt)
        # With Jacobians: the next tick starts here, and the servo compensation reads them.
        configuration.update(q, jacobians=True)
        joints = configuration.joints
        position, velocity = self.limits.clamp(joints, (joints - start) / self.dt)
        return JointTargets(position, velocity)

    def tasks(self, targets: KinematicTargets, elapsed: float = 0.0) -> list[Task]:
        """The task stack for `targets`, references advanced by `elapsed` seconds."""
        weights = self.settings.weights
        swing_weight = weights.support_foot if targets.double_support else weights.swing_foot
        moving = 0.0 if targets.double_support else 1.0
        swing_velocity = moving * targets.swing_velocity
        swing_yaw_rate = moving * targets.swing_yaw_rate
        return [
            self._support_task(targets.support, targets.support_pose),
            FootTask.flat(self.robot.sole_frame(other_foot(targets.support)),
                          targets.swing_position + swing_velocity * elapsed,
                          targets.swing_yaw + swing_yaw_rate * elapsed,
                          swing_velocity, swing_yaw_rate, swing_weight, swing_weight),
            ComTask(targets.com_position + targets.com_velocity * elapsed, targets.com_velocity, weights.com),
            TorsoTask(targets.torso_yaw + targets.torso_yaw_rate * elapsed, targets.torso_yaw_rate, self._torso_weights),
            self._posture,
        ]

    # Forward kinematics of the commanded configuration, for the rest of the pipeline.

    @property
    def q(self) -> np.ndarray:
        """Pinocchio's configuration of the last command (torso pose in the odometry frame)."""
        return self._require_reset().q.copy()

    @property
    def joints(self) -> np.ndarray:
        return self._require_reset().joints

    @property
    def configuration(self) -> Configuration:
        """The last command, evaluated with Jacobians after each `step`. Read it, do not
        update it: the controller integrates from it."""
        return self._require_reset()

    def com(self) -> np.ndarray:
        return self._require_reset().com()

    def sole_pose(self, foot: Foot) -> pin.SE3:
        return self._require_reset().sole_pose(foot)

    def torso_pose(self) -> pin.SE3:
        return self._require_reset().torso_pose()

    def _support_task(self, support: Foot, pose: FlatPose) -> FootTask:
        if self._support_cache is None or self._support_cache[0] != (support, pose):
            weight = self.settings.weights.support_foot
            task = FootTask.flat(self.robot.sole_frame(support), (pose.x, pose.y, 0.0), pose.yaw,
                                 position_weight=weight, orientation_weight=weight)
            self._support_cache = ((support, pose), task)
        return self._support_cache[1]

    def _anchor_to(self, support: Foot, pose: FlatPose) -> None:
        configuration = self._require_reset()
        q = configuration.q
        base = rebase(configuration.torso_pose(), configuration.sole_pose(support), pose.se3())
        q[:7] = pin.SE3ToXYZQUAT(base)
        configuration.update(q, jacobians=False)
        self._anchor = (support, pose)

    def _require_reset(self) -> Configuration:
        if self._configuration is None:
            raise RuntimeError("KinematicController.reset must be called before use")
        return self._configuration
