"""Kinematic control: task-space references to joint targets (one concept per module).

- `configuration`: a configuration with its kinematics evaluated, Jacobians over the
  reduced velocity (RHipYawPitch folded into LHipYawPitch);
- `com_task`, `foot_task`, `torso_task`, `posture_task`: one task each (error, Jacobian,
  feed-forward, row weights);
- `limits`: joint position and speed limits as bounds on the velocity;
- their settings (`KinematicSettings`, `TaskWeights`, `JointLimits`) are part of the
  controller's parameter set (`robot_agent.params`, ``[walking.kinematics]``);
- `solver`: the weighted damped least squares under those bounds;
- `controller`: `KinematicController`, which integrates its own commanded configuration.
"""

from robot_agent.kinematics.com_task import ComTask
from robot_agent.kinematics.configuration import Configuration
from robot_agent.kinematics.controller import KinematicController
from robot_agent.kinematics.foot_task import FootTask
from robot_agent.kinematics.frames import FlatPose
from robot_agent.kinematics.limits import RobotLimits
from robot_agent.kinematics.posture_task import ARM_AND_HEAD_JOINTS, PostureTask
from robot_agent.kinematics.targets import JointTargets, KinematicTargets
from robot_agent.kinematics.torso_task import TorsoTask

__all__ = [
    "ARM_AND_HEAD_JOINTS", "ComTask", "Configuration", "FlatPose", "FootTask", "JointTargets", "KinematicController",
    "KinematicTargets", "PostureTask", "RobotLimits", "TorsoTask",
]
