"""Template physics backends: the `unicycle` and `lip` fidelities, and the one small
interface every backend of the world process offers (the MuJoCo backend,
`world_sim.physics.MujocoWorld`, is the third).

    physics = make_physics(scenario, "unicycle")
    physics.apply(robot, command)           # a physics.command_type, validated from the wire
    physics.step()                          # one control period
    physics.proprioception(robot, tick)     # what the robot's body reports, in its own frame
    physics.poses(), physics.world_state(tick), physics.fall_reason(robot),
    physics.obstacle_contacts(), physics.obstacle_clearance(robot)   # ground truth

Frames. Each robot has its own odometry frame, anchored at the pose where it starts: the
template state is kept in that frame (so what the body reports needs no conversion) and
carried into the world frame, ``world = start ∘ odom``, only for the ground truth and the
sensing oracle. No world coordinate leaves through `proprioception`.

Decisions:
- `unicycle`: x' = v cos θ, y' = v sin θ, θ' = ω, integrated exactly over each period
  (an arc) with the newest (v, ω) held (zero before the first command).
- `lip`: per axis the LIP (4) with the ZMP velocity as input, integrated exactly over the
  period (the same discretisation as the agent's MPC); the foot a `LipCommand` names as
  landed last is placed there at the end of the tick (again, unchanged, on every command
  until the next lands); the torso takes the commanded heading
  and stands above the CoM. The LIP's CoM height and the initial stance width are the
  controller's (`[controller] mpc.com_height`, `mpc.step_width`, else the agent's
  defaults), so that the world's model is the one the agent plans with.
- A template robot "falls" only when its state leaves any sane range: a LIP whose CoM is
  more than `LIP_FALL_DISTANCE` from its ZMP, or anything non-finite.
- Clearance and contacts treat a robot as a disc of `BODY_RADIUS` around its torso
  (LIP: also each foot, as a point): clearance is the signed distance from that disc to
  the nearest obstacle; a contact is a negative clearance.
"""

from __future__ import annotations

import math
from typing import Mapping, Protocol

import numpy as np

from messages import nao
from messages.angles import wrap_angle
from messages.body import JointCommand
from messages.codec import Message
from messages.template import BodyVelocityCommand, LipCommand, TemplateSensors
from messages.world import FIDELITIES, RobotState, WorldState
from world_sim.oracle import Pose
from world_sim.scenario import Scenario
from world_sim.scene import signed_distance

BODY_RADIUS = 0.1  # m, a NAO's torso and arms seen from above
TORSO_HEIGHT = 0.3  # m, for the ground truth's base pose
LIP_FALL_DISTANCE = 0.3  # m, CoM to ZMP
FOOT_OFFSET = 0.05  # m, unicycle: where its soles are drawn, either side of the torso
CLEARANCE_HORIZON = 1.0  # m, as the MuJoCo backend's


class Physics(Protocol):
    """What the world process needs of a backend."""

    fidelity: str
    command_type: type[Message]
    robots: tuple[str, ...]
    link_names: tuple[str, ...]

    @property
    def time(self) -> float: ...
    def step(self) -> None: ...
    def apply(self, robot: str, command: Message) -> None: ...
    def proprioception(self, robot: str, tick: int) -> Message: ...
    def poses(self) -> dict[str, Pose]: ...
    def world_state(self, tick: int) -> WorldState: ...
    def fall_reason(self, robot: str) -> str | None: ...
    def obstacle_contacts(self) -> dict[str, int]: ...
    def obstacle_clearance(self, robot: str) -> float: ...


# --- frames -------------------------------------------------------------------------------


def compose(frame: Pose, x: float, y: float, theta: float) -> Pose:
    """The pose (x, y, theta) given in ``frame`` (a pose in the world), in the world."""
    c, s = math.cos(frame.yaw), math.sin(frame.yaw)
    return Pose(frame.x + c * x - s * y, frame.y + s * x + c * y, wrap_angle(frame.yaw + theta))


def relative(frame: Pose, pose: Pose) -> tuple[float, float, float]:
    """The world pose ``pose`` in ``frame``: the inverse of `compose`."""
    dx, dy = pose.x - frame.x, pose.y - frame.y
    c, s = math.cos(frame.yaw), math.sin(frame.yaw)
    return c * dx + s * dy, -s * dx + c * dy, wrap_angle(pose.yaw - frame.yaw)


def yaw_quaternion(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


# --- the shared part ------------------------------------------------------------------------


class TemplateWorld:
    """Robots as points with a heading, in their own odometry frames, among the obstacles."""

    fidelity = ""
    command_type: type[Message] = Message
    link_names: tuple[str, ...] = ()

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.robots: tuple[str, ...] = tuple(r.name for r in scenario.robots)
        self.starts: dict[str, Pose] = {r.name: Pose(r.x, r.y, r.yaw) for r in scenario.robots}
        self.period = scenario.control_period_s
        self.obstacles = scenario.obstacles
        self.ticks = 0
        self._velocity = {robot: (0.0, 0.0) for robot in self.robots}  # (v, ω) over the last tick

    @property
    def time(self) -> float:
        return self.ticks * self.period

    def step(self) -> None:
        for robot in self.robots:
            self._step_robot(robot)
        self.ticks += 1

    def _check(self, robot: str, command: Message) -> None:
        if not isinstance(command, self.command_type):
            raise TypeError(f"a {self.fidelity} body takes {self.command_type.__name__}, not {type(command).__name__}")
        if command.robot != robot:
            raise ValueError(f"a command for {command.robot!r} cannot drive {robot!r}")

    # Per robot, in its odometry frame: (x, y, theta) of the torso.
    def odometry(self, robot: str) -> tuple[float, float, float]:
        raise NotImplementedError

    def _step_robot(self, robot: str) -> None:
        raise NotImplementedError

    def robot_pose(self, robot: str) -> Pose:
        return compose(self.starts[robot], *self.odometry(robot))

    def poses(self) -> dict[str, Pose]:
        return {robot: self.robot_pose(robot) for robot in self.robots}

    def _points(self, robot: str) -> list[tuple[float, float, float]]:
        """World points (x, y, radius) that make up the robot's footprint."""
        pose = self.robot_pose(robot)
        return [(pose.x, pose.y, BODY_RADIUS)]

    def obstacle_clearance(self, robot: str) -> float:
        if not self.obstacles:
            return math.inf
        best = CLEARANCE_HORIZON
        for x, y, radius in self._points(robot):
            for obstacle in self.obstacles:
                best = min(best, signed_distance(obstacle, x, y) - radius)
        return best

    def obstacle_contacts(self) -> dict[str, int]:
        counts = {}
        for robot in self.robots:
            counts[robot] = sum(1 for x, y, radius in self._points(robot) for o in self.obstacles
                                if signed_distance(o, x, y) < radius)
        return counts

    def fall_reason(self, robot: str) -> str | None:
        if not all(math.isfinite(v) for v in self.odometry(robot)):
            return "its state is not finite"
        return None

    def world_state(self, tick: int) -> WorldState:
        return WorldState(tick=tick, time=self.time, robots=tuple(self._robot_state(r) for r in self.robots))

    def _robot_state(self, robot: str) -> RobotState:
        pose = self.robot_pose(robot)
        left, right = self._soles(robot)
        return RobotState(name=robot, base_pose=np.array([pose.x, pose.y, TORSO_HEIGHT, *yaw_quaternion(pose.yaw)]),
                          com=np.array([*self._com_world(robot), self._com_height()]),
                          left_sole=np.array([left.x, left.y, left.yaw]),
                          right_sole=np.array([right.x, right.y, right.yaw]))

    def _com_height(self) -> float:
        return TORSO_HEIGHT

    def _com_world(self, robot: str) -> tuple[float, float]:
        pose = self.robot_pose(robot)
        return pose.x, pose.y

    def _soles(self, robot: str) -> tuple[Pose, Pose]:
        pose = self.robot_pose(robot)
        return (compose(pose, 0.0, FOOT_OFFSET, 0.0), compose(pose, 0.0, -FOOT_OFFSET, 0.0))


# --- unicycle --------------------------------------------------------------------------------


class UnicycleWorld(TemplateWorld):
    fidelity = "unicycle"
    command_type = BodyVelocityCommand

    def __init__(self, scenario: Scenario) -> None:
        super().__init__(scenario)
        self._odometry = {robot: [0.0, 0.0, 0.0] for robot in self.robots}
        self._command = {robot: (0.0, 0.0) for robot in self.robots}

    def odometry(self, robot: str) -> tuple[float, float, float]:
        x, y, theta = self._odometry[robot]
        return x, y, theta

    def apply(self, robot: str, command: BodyVelocityCommand) -> None:
        self._check(robot, command)
        self._command[robot] = (command.v, command.omega)

    def _step_robot(self, robot: str) -> None:
        v, omega = self._command[robot]
        x, y, theta = self._odometry[robot]
        dt = self.period
        turn = omega * dt
        if abs(turn) < 1e-9:
            x += v * dt * math.cos(theta + turn / 2)
            y += v * dt * math.sin(theta + turn / 2)
        else:  # the exact arc
            radius = v / omega
            x += radius * (math.sin(theta + turn) - math.sin(theta))
            y -= radius * (math.cos(theta + turn) - math.cos(theta))
        self._odometry[robot] = [x, y, wrap_angle(theta + turn)]
        self._velocity[robot] = (v, omega)

    def proprioception(self, robot: str, tick: int) -> TemplateSensors:
        v, omega = self._velocity[robot]
        return TemplateSensors(robot=robot, tick=tick, time=self.time, fidelity="unicycle",
                               pose=np.array(self.odometry(robot)), v=v, omega=omega)


# --- lip ---------------------------------------------------------------------------------------


def lip_matrices(eta: float, delta: float) -> tuple[np.ndarray, np.ndarray]:
    """s⁺ = A s + B u for s = (c, ċ, z) and u = ż, exact over δ (as robot_agent.lip)."""
    ch, sh = math.cosh(eta * delta), math.sinh(eta * delta)
    a = np.array([[ch, sh / eta, 1.0 - ch], [eta * sh, ch, -eta * sh], [0.0, 0.0, 1.0]])
    b = np.array([delta - sh / eta, 1.0 - ch, delta])
    return a, b


def _controller_number(scenario: Scenario, key: str, default: float) -> float:
    mpc = scenario.controller.get("mpc", {}) if isinstance(scenario.controller, Mapping) else {}
    value = mpc.get(key, default) if isinstance(mpc, Mapping) else default
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        raise ValueError(f"controller.mpc.{key}: expected a positive number, got {value!r}")
    return float(value)


class LipWorld(TemplateWorld):
    fidelity = "lip"
    command_type = LipCommand

    def __init__(self, scenario: Scenario) -> None:
        super().__init__(scenario)
        self.com_height = _controller_number(scenario, "com_height", nao.COM_HEIGHT)
        half_width = _controller_number(scenario, "step_width", nao.STEP_WIDTH) / 2
        self.a, self.b = lip_matrices(math.sqrt(nao.GRAVITY / self.com_height), self.period)
        # Per robot and axis, rows x and y of (c, ċ, z), in its odometry frame.
        self._state = {robot: np.zeros((2, 3)) for robot in self.robots}
        self._heading = dict.fromkeys(self.robots, 0.0)
        self._feet = {robot: {"left": np.array([0.0, half_width, 0.0]), "right": np.array([0.0, -half_width, 0.0])}
                      for robot in self.robots}
        self._command: dict[str, LipCommand | None] = dict.fromkeys(self.robots)

    def odometry(self, robot: str) -> tuple[float, float, float]:
        state = self._state[robot]
        return float(state[0, 0]), float(state[1, 0]), wrap_angle(self._heading[robot])

    def apply(self, robot: str, command: LipCommand) -> None:
        self._check(robot, command)
        self._command[robot] = command

    def _zmp_velocity(self, command: LipCommand | None) -> np.ndarray:
        """The ZMP velocity the command's plan gives for the tick being stepped: its first
        sample for the tick it answers, then the next ones (a command held through ticks
        that brought none, or applied late); past the plan it carried, the ZMP held."""
        if command is None:
            return np.zeros(2)
        age = self.ticks - command.tick
        if age <= 0:
            return command.zmp_velocity
        ahead = command.zmp_velocity_ahead
        return ahead[age - 1] if ahead is not None and age <= len(ahead) else np.zeros(2)

    def _step_robot(self, robot: str) -> None:
        command = self._command[robot]
        before = self.odometry(robot)
        state = self._state[robot]
        u = self._zmp_velocity(command)
        for axis in range(2):
            state[axis] = self.a @ state[axis] + self.b * u[axis]
        if command is not None:
            self._heading[robot] = command.heading
            if command.landing is not None:
                self._feet[robot][command.landing_side] = np.array(command.landing)
        after = self.odometry(robot)
        c, s = math.cos(before[2]), math.sin(before[2])
        dx, dy = after[0] - before[0], after[1] - before[1]
        self._velocity[robot] = ((c * dx + s * dy) / self.period, wrap_angle(after[2] - before[2]) / self.period)

    def proprioception(self, robot: str, tick: int) -> TemplateSensors:
        state = self._state[robot]
        v, omega = self._velocity[robot]
        feet = self._feet[robot]
        return TemplateSensors(robot=robot, tick=tick, time=self.time, fidelity="lip",
                               pose=np.array(self.odometry(robot)), v=v, omega=omega,
                               com=state[:, 0].copy(), com_velocity=state[:, 1].copy(), zmp=state[:, 2].copy(),
                               left_foot=feet["left"].copy(), right_foot=feet["right"].copy())

    def fall_reason(self, robot: str) -> str | None:
        state = self._state[robot]
        if not np.all(np.isfinite(state)):
            return "its LIP state is not finite"
        gap = float(np.hypot(*(state[:, 0] - state[:, 2])))
        if gap > LIP_FALL_DISTANCE:
            return f"its CoM is {gap:.2f} m from its ZMP"
        return None

    def _com_height(self) -> float:
        return self.com_height

    def _soles(self, robot: str) -> tuple[Pose, Pose]:
        start = self.starts[robot]
        return tuple(compose(start, *self._feet[robot][side]) for side in ("left", "right"))  # type: ignore[return-value]

    def _points(self, robot: str) -> list[tuple[float, float, float]]:
        return super()._points(robot) + [(sole.x, sole.y, 0.0) for sole in self._soles(robot)]


# --- choosing one ------------------------------------------------------------------------------


def make_physics(scenario: Scenario, fidelity: str) -> Physics:
    """The backend of ``fidelity`` for ``scenario``, with ``command_type`` set."""
    if fidelity == "unicycle":
        return UnicycleWorld(scenario)
    if fidelity == "lip":
        return LipWorld(scenario)
    if fidelity == "mujoco":
        from world_sim.physics import MujocoWorld  # MuJoCo loads only when asked for

        world = MujocoWorld(scenario)
        world.command_type = JointCommand  # type: ignore[attr-defined]
        return world  # type: ignore[return-value]
    raise ValueError(f"fidelity must be one of {', '.join(FIDELITIES)}, got {fidelity!r}")
