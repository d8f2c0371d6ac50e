"""The `mujoco` fidelity's joint-level controller in the agent: a thin adapter between the
wire and `robot_agent.walking.WalkingController`, which the agent (`robot_agent.process`)
imports when its first proprioception comes (it loads the robot model).

Per tick: the body's `Proprioception` becomes the controller's `ProprioceptiveReading`
(encoders, IMU angles and rates, FSRs: what a NAO gives), the controller steps with the
agent's VelocityCommand (laws (1)-(2)) and closest-obstacle sighting (robot frame), and its
joint targets go back as a `JointCommand` (positions, velocity feed-forward, stiffness 1)
answering that tick.

Start, as the in-process harness does (`deploy.mujoco_walker`): the body first holds the
NAO's stand pose for `SETTLE_S` (the world starts from the stand keyframe; its servos need
a moment to carry the load), then the controller resets on the reading of that instant and
walks from there. While settling, `tick` returns no GaitOutput.
"""

from __future__ import annotations

import numpy as np

from messages import nao
from messages.body import JointCommand, Proprioception
from messages.robot import N_JOINTS
from robot_agent.estimator import ProprioceptiveReading
from robot_agent.footsteps import ObstacleSighting
from robot_agent.gait import GaitOutput
from robot_agent.params import ControllerParams
from robot_agent.velocity import VelocityCommand
from robot_agent.walking import WalkingController, WalkingOutput

SETTLE_S = 0.2  # s: the body holds the stand pose this long before the controller starts


def reading_of(sensed: Proprioception) -> ProprioceptiveReading:
    return ProprioceptiveReading(sensed.joint_position, sensed.torso_angles, sensed.foot_force,
                                 sensed.accelerometer, sensed.gyroscope)


class JointLevelController:
    """One robot's WalkingController behind the wire's joint-level messages."""

    def __init__(self, params: ControllerParams, role: str, first: Proprioception, settle_s: float = SETTLE_S) -> None:
        self.name = first.robot
        self.controller = WalkingController(params, role)  # type: ignore[arg-type]
        self.settle_ticks = max(0, round(settle_s / params.mpc.delta))
        self.stand = np.array(nao.stand_pose())
        self.stiffness = np.ones(N_JOINTS)
        self.ticks = 0
        self.started = False
        self.last: WalkingOutput | None = None

    @property
    def gait(self):
        return self.controller.gait

    def _command(self, tick: int, position: np.ndarray, velocity: np.ndarray) -> JointCommand:
        return JointCommand(robot=self.name, tick=tick, joint_position=np.asarray(position, dtype=float),
                            joint_velocity=np.asarray(velocity, dtype=float), stiffness=self.stiffness)

    def tick(self, sensed: Proprioception, command: VelocityCommand,
             obstacle: ObstacleSighting | None) -> tuple[JointCommand, GaitOutput | None]:
        self.ticks += 1
        if self.ticks <= self.settle_ticks:
            return self._command(sensed.tick, self.stand, np.zeros(N_JOINTS)), None
        if not self.started:
            self.started = True
            joints = self.controller.reset(reading_of(sensed))
            return self._command(sensed.tick, joints.position, joints.velocity), None
        out = self.controller.step(reading_of(sensed), command, obstacle)
        self.last = out
        return self._command(sensed.tick, out.joints.position, out.joints.velocity), out.gait


__all__ = ["JointLevelController", "SETTLE_S", "reading_of"]
