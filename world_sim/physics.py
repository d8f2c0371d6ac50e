"""The MuJoCo physics backend: N simulated NAOs among the scenario's obstacles.

It plays the part of each robot's body (what its sensors read, how its servos follow a
`JointCommand`) and of the world's ground truth (poses, falls, obstacle contacts). Nothing
here talks to the network; `world_sim.process` does.

Decisions:
- One control step is `control_period / timestep` MuJoCo steps (5 × 2 ms at 100 Hz),
  followed by `mj_forward`, so that sensors, contacts and body poses all describe the
  instant the agents are told about (MuJoCo's sensors otherwise lag one substep).
- Servos: each joint has a position servo (kp) and a velocity servo (kv) in the model, so
  a command's position target and velocity feed-forward give the torque
  kp·(q* − q) + kv·(q̇* − q̇). Stiffness s ∈ [0, 1] scales both gains (s·kp, s·kv),
  like a NAO's stiffness scales its motors' torque: 0 is limp, 1 is the model's servo.
- Torso angles are the IMU's roll and pitch as a NAO's inertial unit reports them: the
  roll (about x) and pitch (about y, positive leaning forward) of the torso's orientation
  relative to gravity, independent of its yaw (Z-Y-X Euler angles).
- A body never sends what the wire rejects: readings beyond the schema's sanity bounds
  (a joint spinning after a fall, an impact above 1000 N) are clipped to them.
- Fallen: the torso origin below `fall_height` or the torso's z axis tilted more than
  `fall_tilt` from the vertical.
- Obstacle contacts are MuJoCo's contacts between a robot's geoms and the obstacle geoms;
  clearance is `mj_geomDistance` between the robot's colliding geoms and every obstacle
  (negative when penetrating), saturated at `clearance_horizon`.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from messages import nao
from messages.body import (
    CENTER_OF_PRESSURE_BOUND, FOOT_FORCE_RANGE, JOINT_ANGLE_BOUND, JOINT_SPEED_BOUND, JointCommand, Proprioception,
)
from messages.robot import FOOT_NAMES, N_JOINTS
from messages.world import RobotState, WorldState
from world_sim.contacts import foot_system, sole_reading
from world_sim.oracle import Pose
from world_sim.scenario import Scenario
from world_sim.scene import RobotHandles, all_robot_handles, build_scene, initial_data

FIDELITY = "mujoco"
DEFAULT_FALL_HEIGHT = nao.FALL_HEIGHT
DEFAULT_FALL_TILT = nao.FALL_TILT
DEFAULT_CLEARANCE_HORIZON = 1.0  # m; farther obstacles all read this


def yaw_of_matrix(rotation) -> float:
    """Heading of a body whose rotation matrix (body to world) is ``rotation``, flat and
    row-major (9 values, as MuJoCo's `xmat` rows hold it)."""
    return math.atan2(rotation[3], rotation[0])


def roll_pitch_of_quaternion(w: float, x: float, y: float, z: float) -> tuple[float, float]:
    """Roll and pitch of orientation (w, x, y, z), from the bottom row of its rotation matrix
    as `mju_quat2Mat` makes it (unnormalised, like it), without building the rest."""
    r20, r21, r22 = 2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z
    return math.atan2(r21, r22), math.asin(max(-1.0, min(1.0, -r20)))


class MujocoWorld:
    fidelity = FIDELITY

    def __init__(self, scenario: Scenario, fall_height: float = DEFAULT_FALL_HEIGHT,
                 fall_tilt: float = DEFAULT_FALL_TILT, clearance_horizon: float = DEFAULT_CLEARANCE_HORIZON,
                 model: mujoco.MjModel | None = None) -> None:
        """``model``: the scenario's scene compiled by the caller, who may have added to
        it (`world_sim.scene.scene_spec`: a hanger for lola-sim); by default built here."""
        self.scenario = scenario
        self.model = model if model is not None else build_scene(scenario.placements(), scenario.obstacles)
        self.data = initial_data(self.model)
        self.handles: dict[str, RobotHandles] = all_robot_handles(self.model)
        self.robots: tuple[str, ...] = tuple(self.handles)
        substeps = scenario.control_period_s / self.model.opt.timestep
        if abs(substeps - round(substeps)) > 1e-6 or round(substeps) < 1:
            raise ValueError(f"control_period_s {scenario.control_period_s!r} is not a whole number of "
                             f"physics steps of {self.model.opt.timestep!r} s")
        self.substeps = round(substeps)
        self.fall_height = fall_height
        self.fall_tilt = fall_tilt
        self.clearance_horizon = clearance_horizon
        self._bodies = {name: self._robot_bodies(name) for name in self.robots}
        self._link_names = tuple(self.model.body(b).name.split("/", 1)[1] for b in self._bodies[self.robots[0]])
        obstacle_geoms = [i for i in range(self.model.ngeom) if self.model.geom(i).name.startswith("obstacle/")]
        self._obstacle_geoms = np.array(obstacle_geoms, dtype=int)
        self._colliding_geoms = {name: self._robot_colliding_geoms(name) for name in self.robots}
        self._robot_of_geom = np.full(self.model.ngeom, -1)
        for index, name in enumerate(self.robots):
            self._robot_of_geom[np.isin(self.model.geom_bodyid, self._bodies[name])] = index
        self._is_obstacle_geom = np.zeros(self.model.ngeom, dtype=bool)
        self._is_obstacle_geom[self._obstacle_geoms] = True
        self._base_kp = {name: self.model.actuator_gainprm[h.position_actuators, 0].copy() for name, h in self.handles.items()}
        self._base_kv = {name: self.model.actuator_gainprm[h.velocity_actuators, 0].copy() for name, h in self.handles.items()}
        self._stiffness = {name: np.ones(N_JOINTS) for name in self.robots}
        self._fromto = np.zeros(6)
        self._sensing = {name: _ProprioceptionLayout(h) for name, h in self.handles.items()}
        self._links = _LinkPoses(np.concatenate([self._bodies[name] for name in self.robots]),
                                 [site for name in self.robots for site in self.handles[name].sole_sites])
        self._states = {name: _StateLayout(self.handles[name], self._links.rows(self._bodies[name]),
                                           self._links.soles[6 * i:6 * i + 6])
                        for i, name in enumerate(self.robots)}

    # --- time --------------------------------------------------------------------------

    @property
    def time(self) -> float:
        return float(self.data.time)

    def step(self) -> None:
        """Advance one control period."""
        for _ in range(self.substeps):
            mujoco.mj_step(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)

    # --- the bodies ----------------------------------------------------------------------

    def apply(self, robot: str, command: JointCommand) -> None:
        """Servo targets from ``command`` for ``robot`` until the next one."""
        if command.robot != robot:
            raise ValueError(f"a command for {command.robot!r} cannot drive {robot!r}")
        handles = self.handles[robot]
        if not np.array_equal(command.stiffness, self._stiffness[robot]):
            self._set_stiffness(robot, handles, command.stiffness)
        handles.command(self.data, command.joint_position, command.joint_velocity)

    def _set_stiffness(self, robot: str, handles: RobotHandles, stiffness: np.ndarray) -> None:
        kp = stiffness * self._base_kp[robot]
        kv = stiffness * self._base_kv[robot]
        # Position servo: force = kp·ctrl − kp·q; velocity servo: force = kv·ctrl − kv·q̇.
        self.model.actuator_gainprm[handles.position_actuators, 0] = kp
        self.model.actuator_biasprm[handles.position_actuators, 1] = -kp
        self.model.actuator_gainprm[handles.velocity_actuators, 0] = kv
        self.model.actuator_biasprm[handles.velocity_actuators, 2] = -kv
        self._stiffness[robot] = np.array(stiffness, dtype=float)

    def proprioception(self, robot: str, tick: int) -> Proprioception:
        """What ``robot``'s own sensors read now, as its body would send it."""
        layout = self._sensing[robot]
        data = self.data
        layout.joint_position[:] = data.qpos[layout.qpos_adr]
        layout.joint_velocity[:] = data.qvel[layout.qvel_adr]
        sensors = data.sensordata[layout.sensor_start:layout.sensor_stop].tolist()
        roll, pitch = roll_pitch_of_quaternion(*sensors[layout.orientation:layout.orientation + 4])
        forces: list[float] = []
        cops: list[float] = []
        for adr, site, system in layout.soles:
            sole = sole_reading(sensors[adr:adr + 10], data.site_xpos[site].tolist(), data.site_xmat[site].tolist(),
                                system)
            if sole is None:
                forces += (0.0, 0.0, 0.0, 0.0)
                cops += (0.0, 0.0)
            else:
                forces += sole[3]
                cops += sole[1:3]
        layout.floats[:] = [*sensors[layout.accelerometer:layout.accelerometer + 3],
                            *sensors[layout.gyro:layout.gyro + 3],
                            roll, pitch, *forces, *cops]
        # Every reading clipped to its schema bound at once, so the wire never rejects it;
        # the two ufuncs are np.clip without its Python wrapper, which costs more than they do.
        np.maximum(layout.buffer, layout.lo, out=layout.buffer)
        np.minimum(layout.buffer, layout.hi, out=layout.buffer)
        return Proprioception(
            robot=robot, tick=tick, time=self.time,
            joint_position=layout.joint_position, joint_velocity=layout.joint_velocity,
            accelerometer=layout.accelerometer_view, gyroscope=layout.gyro_view, torso_angles=layout.torso_angles,
            foot_force=layout.foot_force, center_of_pressure=layout.center_of_pressure,
            joint_stiffness=self._stiffness[robot],
        )

    # --- ground truth ----------------------------------------------------------------------

    def robot_pose(self, robot: str) -> Pose:
        """The robot frame for the sensing oracle: torso ground projection and yaw."""
        body = self.handles[robot].torso_body
        x, y, _ = self.data.xpos[body]
        return Pose(float(x), float(y), yaw_of_matrix(self.data.xmat[body]))

    def poses(self) -> dict[str, Pose]:
        return {name: self.robot_pose(name) for name in self.robots}

    @property
    def link_names(self) -> tuple[str, ...]:
        """Rows of `RobotState.link_poses`: every body of a robot, without its prefix."""
        return self._link_names

    def world_state(self, tick: int, with_links: bool = True) -> WorldState:
        data = self.data
        links = self._links
        # Every robot's link poses and sole poses in one set of numpy calls, rather than one
        # set per robot.
        quats = data.xquat[links.bodies]
        np.copyto(links.positions, data.xpos[links.bodies])
        # The quaternions' norms without np.linalg.norm's Python wrapper, which costs more
        # than the arithmetic.
        np.vecdot(quats, quats, out=links.norms)
        np.sqrt(links.norms, out=links.norms)
        np.divide(quats, links.norm_column, out=links.quats)
        soles = []
        site_xpos, site_xmat = data.site_xpos, data.site_xmat
        for site in links.sole_sites:
            x, y, _ = site_xpos[site].tolist()
            rotation = site_xmat[site].tolist()
            soles += (x, y, yaw_of_matrix(rotation))
        links.soles[:] = soles
        return WorldState(tick=tick, time=self.time,
                          robots=tuple(self._robot_state(name, with_links) for name in self.robots))

    def _robot_state(self, name: str, with_links: bool) -> RobotState:
        """``name``'s state from the link and sole poses `world_state` has just computed."""
        layout = self._states[name]
        return RobotState(
            name=name, base_pose=layout.base_pose, com=self.data.subtree_com[layout.torso_body],
            left_sole=layout.left_sole, right_sole=layout.right_sole,
            link_poses=layout.link_poses if with_links else None)

    def fall_reason(self, robot: str) -> str | None:
        """Why ``robot`` counts as fallen, or None while it stands."""
        body = self.handles[robot].torso_body
        height = float(self.data.xpos[body][2])
        if height < self.fall_height:
            return f"torso at {height:.2f} m, below {self.fall_height:.2f} m"
        tilt = math.acos(max(-1.0, min(1.0, float(self.data.xmat[body][8]))))
        if tilt > self.fall_tilt:
            return f"torso tilted {math.degrees(tilt):.0f} degrees"
        return None

    def obstacle_contacts(self) -> dict[str, int]:
        """Per robot, how many MuJoCo contacts its geoms have with obstacles now."""
        counts = dict.fromkeys(self.robots, 0)
        n = self.data.ncon
        if n == 0 or not len(self._obstacle_geoms):
            return counts
        g1 = self.data.contact.geom1[:n]
        g2 = self.data.contact.geom2[:n]
        for robot_geom, other in ((g1, g2), (g2, g1)):
            owners = self._robot_of_geom[robot_geom]
            hit = (owners >= 0) & self._is_obstacle_geom[other]
            for index in owners[hit].tolist():
                counts[self.robots[index]] += 1
        return counts

    def obstacle_clearance(self, robot: str) -> float:
        """The smallest distance between ``robot``'s colliding geoms and any obstacle (m;
        negative when penetrating), at most the clearance horizon; inf without obstacles."""
        if not len(self._obstacle_geoms):
            return math.inf
        best = self.clearance_horizon
        for geom in self._colliding_geoms[robot]:
            for obstacle in self._obstacle_geoms.tolist():
                distance = mujoco.mj_geomDistance(self.model, self.data, geom, obstacle, self.clearance_horizon,
                                                  self._fromto)
                best = min(best, distance)
        return float(best)

    # --- lookups ------------------------------------------------------------------------

    def _robot_bodies(self, name: str) -> np.ndarray:
        """The robot's bodies, torso first, in model order."""
        torso = self.handles[name].torso_body
        return np.array([b for b in range(self.model.nbody)
                         if b == torso or self._is_descendant(b, torso)], dtype=int)

    def _is_descendant(self, body: int, ancestor: int) -> bool:
        while body > 0:
            body = int(self.model.body_parentid[body])
            if body == ancestor:
                return True
        return False

    def _robot_colliding_geoms(self, name: str) -> list[int]:
        bodies = set(self._bodies[name].tolist())
        model = self.model
        return [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in bodies
                and (model.geom_contype[g] or model.geom_conaffinity[g])]


class _ProprioceptionLayout:
    """Where one robot's readings sit in the sensor buffer, and a scratch buffer holding a
    Proprioception's arrays as views, so that a reading takes a few numpy calls rather than
    one per field. The message copies its arrays when built, so the scratch is reused."""

    def __init__(self, h: RobotHandles) -> None:
        blocks = [(h.accelerometer_adr, 3), (h.gyro_adr, 3), (h.orientation_adr, 4),
                  *((adr, 10) for adr in h.foot_contact_adr)]
        self.sensor_start = min(adr for adr, _ in blocks)
        self.sensor_stop = max(adr + size for adr, size in blocks)
        self.accelerometer = h.accelerometer_adr - self.sensor_start
        self.gyro = h.gyro_adr - self.sensor_start
        self.orientation = h.orientation_adr - self.sensor_start
        self.soles = tuple((adr - self.sensor_start, site, foot_system(foot))
                           for adr, site, foot in zip(h.foot_contact_adr, h.sole_sites, FOOT_NAMES))
        self.qpos_adr = np.asarray(h.qpos_adr, dtype=np.intp)
        self.qvel_adr = np.asarray(h.qvel_adr, dtype=np.intp)
        # (field, size, bounds): the IMU readings go out as measured, the rest within the schema.
        unbounded = (-math.inf, math.inf)
        layout = (("joint_position", N_JOINTS, (-JOINT_ANGLE_BOUND, JOINT_ANGLE_BOUND)),
                  ("joint_velocity", N_JOINTS, (-JOINT_SPEED_BOUND, JOINT_SPEED_BOUND)),
                  ("accelerometer", 3, unbounded), ("gyro", 3, unbounded), ("torso_angles", 2, unbounded),
                  ("foot_force", 4 * len(FOOT_NAMES), FOOT_FORCE_RANGE),
                  ("center_of_pressure", 2 * len(FOOT_NAMES), (-CENTER_OF_PRESSURE_BOUND, CENTER_OF_PRESSURE_BOUND)))
        self.buffer = np.zeros(sum(size for _, size, _ in layout))
        self.lo = np.empty_like(self.buffer)
        self.hi = np.empty_like(self.buffer)
        views = {}
        start = 0
        for field, size, (lo, hi) in layout:
            views[field] = self.buffer[start:start + size]
            self.lo[start:start + size], self.hi[start:start + size] = lo, hi
            start += size
        self.joint_position = views["joint_position"]
        self.joint_velocity = views["joint_velocity"]
        self.accelerometer_view = views["accelerometer"]
        self.gyro_view = views["gyro"]
        self.torso_angles = views["torso_angles"]
        self.foot_force = views["foot_force"]
        self.center_of_pressure = views["center_of_pressure"].reshape(len(FOOT_NAMES), 2)
        # Everything after the joints, filled from Python floats in one assignment.
        self.floats = self.buffer[2 * N_JOINTS:]


class _LinkPoses:
    """Scratch for every robot's link and sole poses (a RobotState copies its arrays when
    built), with the bodies as a slice when they are consecutive, which numpy reads faster
    than an index array."""

    def __init__(self, bodies: np.ndarray, sole_sites: list[int]) -> None:
        first = int(bodies[0])
        consecutive = np.array_equal(bodies, np.arange(first, first + len(bodies)))
        self._row_of = {int(b): row for row, b in enumerate(bodies.tolist())}
        self.bodies: slice | np.ndarray = slice(first, first + len(bodies)) if consecutive else bodies
        self.poses = np.zeros((len(bodies), 7))
        self.positions = self.poses[:, :3]
        self.quats = self.poses[:, 3:]
        self.norms = np.zeros(len(bodies))
        self.norm_column = self.norms[:, None]
        self.sole_sites = tuple(sole_sites)
        self.soles = np.zeros(3 * len(sole_sites))  # planar poses, in sole_sites order

    def rows(self, bodies: np.ndarray) -> np.ndarray:
        """The poses of ``bodies``, one robot's, which are consecutive in the scratch."""
        start = self._row_of[int(bodies[0])]
        return self.poses[start:start + len(bodies)]


class _StateLayout:
    """One robot's RobotState arrays as views of the scratch buffers."""

    def __init__(self, h: RobotHandles, link_poses: np.ndarray, soles: np.ndarray) -> None:
        self.torso_body = h.torso_body
        self.link_poses = link_poses
        self.base_pose = link_poses[0]
        self.left_sole, self.right_sole = soles[:3], soles[3:]
