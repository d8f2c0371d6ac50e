"""The `mujoco` fidelity's joint-level controller in the agent: a thin adapter between the
wire and `robot_agent.walking.WalkingController`, plugged into the agent as
`robot_agent.process.joint_controller_factory`.

Per tick: the body's `Proprioception` becomes the controller's `ProprioceptiveReading`
(encoders, IMU angles and rates, FSRs: what a NAO gives), the controller steps with the
agent's VelocityCommand (laws (1)-(2)) and closest-obstacle sighting (robot frame), and its
joint targets go back as a `JointCommand` (positions, velocity feed-forward, stiffness 1)
answering that tick.

Start, as the in-process harness does (`deploy.mujoco_walker`): the body first holds the
NAO's stand pose for `settle_s` (the world starts from the stand keyframe; its servos need
a moment to carry the load), then the controller resets on the reading of that instant and
walks from there. While settling, `tick` returns no GaitOutput.
"""

from __future__ import annotations

import numpy as np

from messages import nao
from messages.body import JointCommand, Proprioception
from messages.robot import JOINT_NAMES, N_JOINTS
from robot_agent.estimator import ProprioceptiveReading
from robot_agent.footsteps import ObstacleSighting
from robot_agent.gait import GaitOutput
from robot_agent.params import ControllerParams
from robot_agent.velocity import VelocityCommand
from robot_agent.walking import WalkingController, WalkingOutput, WalkingSettings

SETTLE_S = 0.2  # as deploy.mujoco_walker.SETTLE_S


def reading_of(sensed: Proprioception) -> ProprioceptiveReading:
    return ProprioceptiveReading(sensed.joint_position, sensed.torso_angles, sensed.foot_force,
                                 sensed.accelerometer, sensed.gyroscope)


class JointLevelController:
    """One robot's WalkingController behind the agent's joint-level plug."""

    def __init__(self, params: ControllerParams, role: str, first: Proprioception,
                 settings: WalkingSettings | None = None, settle_s: float = SETTLE_S) -> None:
        self.name = first.robot
        self.controller = WalkingController(params, role, settings)  # type: ignore[arg-type]
        self.settle_ticks = max(0, round(settle_s / params.mpc.delta))
        self.stand = np.array([nao.STAND_POSE.get(n, 0.0) for n in JOINT_NAMES])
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


def make_joint_controller(params: ControllerParams, role: str, first: Proprioception) -> JointLevelController:
    return JointLevelController(params, role, first)


__all__ = ["JointLevelController", "make_joint_controller", "reading_of"]
