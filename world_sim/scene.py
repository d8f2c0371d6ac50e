"""Build the MuJoCo world: a floor, static obstacles, and NAOs attached with a name prefix.

Every robot is our `messages.nao` MJCF attached as `<name>/...` ("red/LKneePitch",
"red/pos_LKneePitch", "red/left_sole"). The floor is the world body's first geom so it
comes before every sole. Obstacles are static geoms `obstacle/<i>` of the world body.
The scene's keyframe `start` holds every robot in the `stand` pose at its placement;
`initial_data` returns an MjData in it.

Collisions: the robot file's bits (see `messages.nao.COLLIDE_*`) keep a robot's limbs from
colliding with each other; here each robot also gets a bit of its own so that different
robots do collide, limbs included, while its own limbs still do not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real
from typing import Iterable, Literal, Sequence

import mujoco
import numpy as np

from messages import nao
from messages.robot import COUPLED_JOINT, FOOT_NAMES, FSR_NAMES, JOINT_NAMES

FIRST_ROBOT_BIT = 3  # bits 0..2 are the robot file's environment / body / foot classes
MAX_ROBOTS = 31 - FIRST_ROBOT_BIT
START_KEYFRAME = "start"
FLOOR_GEOM = "floor"


def _require_finite(field: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value):
        raise ValueError(f"{field} must be a finite number, got {value!r}")


def _require_positive(field: str, value: object) -> None:
    _require_finite(field, value)
    if value <= 0:
        raise ValueError(f"{field} must be positive, got {value!r}")


@dataclass(frozen=True)
class RobotPlacement:
    """Where a robot's torso starts: (x, y) in metres, yaw in radians about +z."""

    name: str
    x: float
    y: float
    yaw: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or not all(c.isalnum() or c in "_-" for c in self.name):
            raise ValueError(f"RobotPlacement.name must be a non-empty string of letters, digits, '_' or '-', got {self.name!r}")
        for field in ("x", "y", "yaw"):
            _require_finite(f"RobotPlacement.{field}", getattr(self, field))


@dataclass(frozen=True)
class Obstacle:
    """A static obstacle standing on the floor. A cylinder needs `radius`; a box needs
    `half_x` and `half_y` (half extents along its own axes, turned by `yaw`)."""

    kind: Literal["cylinder", "box"]
    x: float
    y: float
    yaw: float = 0.0
    radius: float | None = None
    half_x: float | None = None
    half_y: float | None = None
    height: float = 0.5

    def __post_init__(self) -> None:
        for field in ("x", "y", "yaw"):
            _require_finite(f"Obstacle.{field}", getattr(self, field))
        _require_positive("Obstacle.height", self.height)
        if self.kind == "cylinder":
            _require_positive("Obstacle.radius", self.radius)
            unused = ("half_x", "half_y")
        elif self.kind == "box":
            _require_positive("Obstacle.half_x", self.half_x)
            _require_positive("Obstacle.half_y", self.half_y)
            unused = ("radius",)
        else:
            raise ValueError(f"Obstacle.kind must be 'cylinder' or 'box', got {self.kind!r}")
        for field in unused:
            if getattr(self, field) is not None:
                raise ValueError(f"Obstacle.{field} does not apply to a {self.kind}")


def signed_distance(obstacle: Obstacle, x: float, y: float) -> float:
    """From the point (x, y) to the obstacle's outline in the floor plane, negative inside."""
    dx, dy = x - obstacle.x, y - obstacle.y
    if obstacle.kind == "cylinder":
        return math.hypot(dx, dy) - obstacle.radius
    c, s = math.cos(obstacle.yaw), math.sin(obstacle.yaw)
    qx, qy = abs(c * dx + s * dy) - obstacle.half_x, abs(-s * dx + c * dy) - obstacle.half_y
    return math.hypot(max(qx, 0.0), max(qy, 0.0)) + min(max(qx, qy), 0.0)


def _yaw_quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def _check_robots(robots: Sequence[RobotPlacement]) -> None:
    if not robots:
        raise ValueError("robots must hold at least one RobotPlacement")
    if len(robots) > MAX_ROBOTS:
        raise ValueError(f"robots: at most {MAX_ROBOTS} robots fit the collision bits, got {len(robots)}")
    seen: set[str] = set()
    for i, robot in enumerate(robots):
        if not isinstance(robot, RobotPlacement):
            raise ValueError(f"robots[{i}] must be a RobotPlacement, got {type(robot).__name__}")
        if robot.name in seen:
            raise ValueError(f"robots[{i}].name {robot.name!r} is not unique")
        seen.add(robot.name)


def _robot_spec(index: int, n_robots: int) -> mujoco.MjSpec:
    spec = mujoco.MjSpec.from_file(str(nao.MODEL_PATH))
    own = 1 << (FIRST_ROBOT_BIT + index)
    others = sum(1 << (FIRST_ROBOT_BIT + j) for j in range(n_robots)) & ~own
    for geom in spec.geoms:
        if geom.contype or geom.conaffinity:
            geom.contype |= own
            geom.conaffinity |= others
    for key in list(spec.keys):
        spec.delete(key)  # a per-robot key would put the other robots at their qpos0
    return spec


def scene_spec(robots: Sequence[RobotPlacement], obstacles: Iterable[Obstacle] = (), floor_size: float = 10.0) -> mujoco.MjSpec:
    """The uncompiled scene, for callers that want to add to it (cameras, markers)."""
    robots = list(robots)
    obstacles = list(obstacles)
    _check_robots(robots)
    for i, obstacle in enumerate(obstacles):
        if not isinstance(obstacle, Obstacle):
            raise ValueError(f"obstacles[{i}] must be an Obstacle, got {type(obstacle).__name__}")
    _require_positive("floor_size", floor_size)

    template = mujoco.MjSpec.from_file(str(nao.MODEL_PATH))
    stand = template.key(nao.STAND_KEYFRAME)
    spec = mujoco.MjSpec()
    spec.modelname = "pursuit_scene"
    for option in ("timestep", "integrator", "cone", "impratio"):
        setattr(spec.option, option, getattr(template.option, option))

    robot_bits = sum(1 << (FIRST_ROBOT_BIT + j) for j in range(len(robots)))
    environment = dict(contype=nao.COLLIDE_ENVIRONMENT, conaffinity=nao.COLLIDE_BODY | nao.COLLIDE_FOOT | robot_bits)
    # The plane collides everywhere; floor_size (side length, m) only bounds its drawing.
    spec.worldbody.add_geom(
        name=FLOOR_GEOM, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[floor_size / 2, floor_size / 2, 0.05],
        rgba=[0.55, 0.6, 0.55, 1.0], **environment,
    )
    spec.worldbody.add_light(pos=[0.0, 0.0, 6.0], dir=[0.0, 0.0, -1.0], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    for i, obstacle in enumerate(obstacles):
        if obstacle.kind == "cylinder":
            kind, size = mujoco.mjtGeom.mjGEOM_CYLINDER, [obstacle.radius, obstacle.height / 2, 0.0]
        else:
            kind, size = mujoco.mjtGeom.mjGEOM_BOX, [obstacle.half_x, obstacle.half_y, obstacle.height / 2]
        spec.worldbody.add_geom(
            name=f"obstacle/{i}", type=kind, size=size, pos=[obstacle.x, obstacle.y, obstacle.height / 2],
            quat=_yaw_quat(obstacle.yaw), rgba=[0.6, 0.45, 0.3, 1.0], **environment,
        )

    qpos: list[float] = []
    ctrl: list[float] = []
    for i, robot in enumerate(robots):
        frame = spec.worldbody.add_frame()
        spec.attach(_robot_spec(i, len(robots)), prefix=f"{robot.name}/", frame=frame)
        robot_qpos = list(stand.qpos)
        robot_qpos[0:2] = [robot.x, robot.y]
        robot_qpos[3:7] = _yaw_quat(robot.yaw)  # the stand key's root is upright, identity
        qpos += robot_qpos
        ctrl += list(stand.ctrl)
    spec.add_key(name=START_KEYFRAME, qpos=qpos, ctrl=ctrl)
    return spec


def build_scene(robots: Sequence[RobotPlacement], obstacles: Iterable[Obstacle] = (), floor_size: float = 10.0) -> mujoco.MjModel:
    """Compile the scene; raises ValueError naming the offending field on bad input."""
    return scene_spec(robots, obstacles, floor_size).compile()


def initial_data(model: mujoco.MjModel) -> mujoco.MjData:
    """MjData with every robot standing at its placement, servo targets at the pose."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(START_KEYFRAME).id)
    mujoco.mj_forward(model, data)
    return data


def robot_names(model: mujoco.MjModel) -> list[str]:
    """Names of the robots in the scene, in attach order."""
    suffix = "/" + nao.TORSO_BODY
    return [model.body(i).name[: -len(suffix)] for i in range(model.nbody) if model.body(i).name.endswith(suffix)]


@dataclass(frozen=True)
class RobotHandles:
    """Indices of one robot's state, commands and sensors in a scene, looked up once.

    Joint arrays follow `messages.robot.JOINT_NAMES`. The root qpos block is x, y, z,
    qw, qx, qy, qz (world); the root qvel block is the world-frame linear velocity of the
    torso origin then the torso-frame angular velocity (MuJoCo's free-joint convention).
    """

    name: str
    qpos_adr: np.ndarray
    qvel_adr: np.ndarray
    coupled_qpos_adr: int
    root_qpos_adr: int
    root_qvel_adr: int
    position_actuators: np.ndarray
    velocity_actuators: np.ndarray
    torso_body: int
    imu_site: int
    sole_sites: tuple[int, int]
    sole_geoms: tuple[int, int]
    fsr_sites: np.ndarray
    accelerometer_adr: int
    gyro_adr: int
    orientation_adr: int
    foot_contact_adr: tuple[int, int]

    @classmethod
    def find(cls, model: mujoco.MjModel, name: str) -> "RobotHandles":
        def full(item: str) -> str:
            return f"{name}/{item}"

        joints = [model.joint(full(j)) for j in JOINT_NAMES]
        free = model.body(full(nao.TORSO_BODY)).jntadr[0]
        return cls(
            name=name,
            qpos_adr=np.array([j.qposadr[0] for j in joints]),
            qvel_adr=np.array([j.dofadr[0] for j in joints]),
            coupled_qpos_adr=int(model.joint(full(COUPLED_JOINT)).qposadr[0]),
            root_qpos_adr=int(model.jnt_qposadr[free]),
            root_qvel_adr=int(model.jnt_dofadr[free]),
            position_actuators=np.array([model.actuator(full(nao.position_actuator_name(j))).id for j in JOINT_NAMES]),
            velocity_actuators=np.array([model.actuator(full(nao.velocity_actuator_name(j))).id for j in JOINT_NAMES]),
            torso_body=model.body(full(nao.TORSO_BODY)).id,
            imu_site=model.site(full(nao.IMU_SITE)).id,
            sole_sites=tuple(model.site(full(nao.sole_site_name(f))).id for f in FOOT_NAMES),
            sole_geoms=tuple(model.geom(full(nao.sole_geom_name(f))).id for f in FOOT_NAMES),
            fsr_sites=np.array([model.site(full(nao.fsr_site_name(n))).id for n in FSR_NAMES]),
            accelerometer_adr=int(model.sensor(full(nao.IMU_ACCELEROMETER)).adr[0]),
            gyro_adr=int(model.sensor(full(nao.IMU_GYRO)).adr[0]),
            orientation_adr=int(model.sensor(full(nao.IMU_ORIENTATION)).adr[0]),
            foot_contact_adr=tuple(int(model.sensor(full(nao.foot_contact_sensor_name(f))).adr[0]) for f in FOOT_NAMES),
        )

    def joint_positions(self, data: mujoco.MjData) -> np.ndarray:
        return data.qpos[self.qpos_adr]

    def root_pose(self, data: mujoco.MjData) -> np.ndarray:
        return data.qpos[self.root_qpos_adr : self.root_qpos_adr + 7].copy()

    def command(self, data: mujoco.MjData, positions: np.ndarray, velocities: np.ndarray) -> None:
        """Servo targets: joint angles and the commanded joint velocities (feed-forward)."""
        data.ctrl[self.position_actuators] = positions
        data.ctrl[self.velocity_actuators] = velocities

    def accelerometer(self, data: mujoco.MjData) -> np.ndarray:
        return data.sensordata[self.accelerometer_adr : self.accelerometer_adr + 3].copy()

    def gyro(self, data: mujoco.MjData) -> np.ndarray:
        return data.sensordata[self.gyro_adr : self.gyro_adr + 3].copy()

    def orientation(self, data: mujoco.MjData) -> np.ndarray:
        """IMU (= torso) orientation in the world, quaternion w, x, y, z."""
        return data.sensordata[self.orientation_adr : self.orientation_adr + 4].copy()


def all_robot_handles(model: mujoco.MjModel) -> dict[str, RobotHandles]:
    return {name: RobotHandles.find(model, name) for name in robot_names(model)}
