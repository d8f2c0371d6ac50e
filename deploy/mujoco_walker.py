"""The MuJoCo walker: one NAO in MuJoCo driven by the agent's `WalkingController`, both in
this process (the distributed version goes over Zenoh).

Each tick the body's proprioception (encoders, IMU, FSRs: what a NAO gives) goes to the
controller with a velocity command and, when the scene has obstacles, the closest obstacle
as the sensing oracle computes it from the scene geometry (range and bearing in the robot's
frame); the joint targets go back to the servos; the world steps one control period (10 ms;
a NAO's LoLA cycle is 12 ms). The controller never sees ground truth; this harness reads it
only to judge the walk.

Perturbations, in the simulated robot only (the controller keeps its own model): pushes on
the torso (a force at the torso's centre of mass for a while, in the torso's heading frame),
the torso's centre of mass moved, link masses scaled. A body that applies its commands
late (`actuation_delay` ticks, 1 on LoLA) is played by holding each command back that long.

How the walk is judged (the summary's keys):
- `cop_inside_fraction`: of the single-support ticks, those after which the measured CoP
  (the force-weighted centre of both soles' contacts) lies inside the support sole at least
  `COP_MARGIN` from its edges (a CoP on an edge means the foot is tipping). The last tick of
  each single support is not judged: at its end the plan has the swing foot on the floor.
- `swing_scuff_fraction`: of the same ticks, those after which the swing sole presses the
  floor with more than `TOUCH_FORCE`.
- `odometry_drift_m`: the estimator's CoM (its own odometry frame) against the true CoM, the
  two frames aligned at the start; `gait_frame_drift_m` the same for the gait's frame.
- `foot_slip_m`: summed over every contact period of a foot (landing to lift-off), how far
  its true sole moved; `landing_error_mean_m`: each landing relative to the support foot,
  true against planned.
- `feet_touched`: the two soles ever in contact with each other (the only parts of one
  robot that can collide with each other).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from messages import nao
from messages.angles import wrap_angle
from messages.body import JointCommand
from messages.robot import FOOT_NAMES, N_JOINTS
from messages.runtime import percentiles
from robot_agent.estimator import ProprioceptiveReading
from robot_agent.footsteps import ObstacleSighting
from robot_agent.joint_level import SETTLE_S, reading_of
from robot_agent.params import ControllerParams
from robot_agent.support_polygon import distance_outside, sole_corners
from robot_agent.velocity import VelocityCommand
from robot_agent.walking import WalkingController, WalkingOutput
from world_sim.contacts import COP_MARGIN, TOUCH_FORCE, foot_pressures
from world_sim.oracle import SensingOracle
from world_sim.physics import MujocoWorld, yaw_of_matrix
from world_sim.scenario import Scenario, scenario_from_mapping



@dataclass(frozen=True)
class Push:
    """A force on the torso from `start` for `duration` s: (forward, left) N in the torso's
    heading frame."""

    start: float
    forward: float
    left: float
    duration: float = 0.1


@dataclass(frozen=True)
class Perturbation:
    """How the simulated robot differs from the controller's model."""

    torso_com: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m, added to the torso's centre of mass
    mass_scale: float = 1.0  # every link
    mass_noise: float = 0.0  # each link also scaled by 1 + U(-noise, noise)
    seed: int = 0

    @property
    def any(self) -> bool:
        return any(self.torso_com) or self.mass_scale != 1.0 or self.mass_noise != 0.0


@dataclass(frozen=True)
class Segment:
    """A piece of the velocity command: (v, ω) from `start` s on."""

    start: float
    v: float
    omega: float


def single_robot_scenario(name: str = "nao", x: float = 0.0, y: float = 0.0, yaw: float = 0.0,
                          control_period_s: float = 0.01) -> Scenario:
    return scenario_from_mapping({
        "name": "walk", "duration_s": 1.0, "capture_radius_m": 0.3, "control_period_s": control_period_s,
        "robots": [{"name": name, "role": "pursuer", "x": x, "y": y, "yaw": yaw}],
    })


def only_robot(scenario: Scenario, robot: str | None = None) -> Scenario:
    """The scenario with one of its robots (the first by default) and all its obstacles."""
    chosen = scenario.robots[0] if robot is None else scenario.robot(robot)
    return dataclasses.replace(scenario, robots=(chosen,))


@dataclass
class WalkLog:
    """Per tick, judged against ground truth."""

    single_support: list[bool] = field(default_factory=list)
    cop_margin: list[float] = field(default_factory=list)  # single support: m inside the support sole (< 0 outside)
    fsr_zmp_error: list[float] = field(default_factory=list)  # |measured ZMP (FSRs, estimate) − true CoP|, m
    scuff: list[bool] = field(default_factory=list)  # single support: the swing sole presses the floor
    com: list[np.ndarray] = field(default_factory=list)  # true, world
    odometry_error: list[float] = field(default_factory=list)  # |estimated CoM − true CoM| in the world, m
    plan_error: list[float] = field(default_factory=list)  # gait frame: |CoM estimate mapped − true|, m
    tick_ms: list[float] = field(default_factory=list)
    kinematics_ms: list[float] = field(default_factory=list)
    compensation_ms: list[float] = field(default_factory=list)
    gait_ms: list[float] = field(default_factory=list)
    estimator_ms: list[float] = field(default_factory=list)
    physics_ms: list[float] = field(default_factory=list)
    fallback: list[int] = field(default_factory=list)
    corrected: list[bool] = field(default_factory=list)  # the DCM correction moved the MPC state
    clearance: list[float] = field(default_factory=list)
    sightings: int = 0
    slips: list[float] = field(default_factory=list)  # per contact period of a foot, m
    landing_errors: list[float] = field(default_factory=list)  # true landing vs planned footstep (gait frame), m
    touchdowns: int = 0
    feet_touched_ticks: int = 0
    obstacle_contact_ticks: int = 0
    fell: str | None = None
    fell_at: float | None = None
    max_tilt: float = 0.0


class MujocoWalker:
    def __init__(self, scenario: Scenario | None = None, params: ControllerParams | None = None,
                 perturbation: Perturbation = Perturbation(), pushes: tuple[Push, ...] = (),
                 clearance_every: int = 5, actuation_delay: int = 0) -> None:
        """``params``: the controller's whole parameter set (walking settings included);
        None: the scenario's [controller] table over the defaults. Either way the gait
        timing follows the scenario's control period (`ControllerParams.at_period`).
        ``actuation_delay``: ticks the body applies each command late, as LoLA does (1):
        until then the previous command stays in force. The controller is told only what
        its parameters say (`walking.actuation_delay`)."""
        scenario = only_robot(scenario if scenario is not None else single_robot_scenario())
        self.scenario = scenario
        self.world = MujocoWorld(scenario)
        self.name = scenario.robots[0].name
        self.handles = self.world.handles[self.name]
        params = params if params is not None else ControllerParams.from_mapping(dict(scenario.controller))
        self.params = params.at_period(scenario.control_period_s)
        if actuation_delay < 0:
            raise ValueError(f"actuation_delay: must be >= 0 ticks, got {actuation_delay}")
        self.actuation_delay = actuation_delay
        self._in_flight: list = []  # the commands sent and not yet applied, oldest first
        self.controller = WalkingController(self.params, scenario.robots[0].role)
        self.perturbation = perturbation
        self.pushes = pushes
        self.clearance_every = clearance_every
        self.oracle = SensingOracle(scenario.obstacles) if scenario.obstacles else None
        self.fov = scenario.field_of_view(self.name)
        self.max_range = scenario.sensing.max_range_m
        self.log = WalkLog()
        self.tick = 0
        self.last: WalkingOutput | None = None
        self._perturb(perturbation)
        model = self.world.model
        self._sole_geoms = self.handles.sole_geoms
        self._robot_body_ids = set(int(b) for b in self.world._bodies[self.name])
        self._floor = model.geom("floor").id
        self._torso = self.handles.torso_body
        self._contact_start: dict[str, np.ndarray | None] = {foot: None for foot in FOOT_NAMES}
        self._settle()
        reading = self._reading()
        self._send(self.controller.reset(reading))
        self._gait_to_world = self._initial_gait_frame()
        self.start_com = self._true_com()
        self.wall_s = 0.0
        self.sim_s = 0.0

    # -- setup --------------------------------------------------------------------------

    def _perturb(self, p: Perturbation) -> None:
        if not p.any:
            return
        model = self.world.model
        rng = np.random.default_rng(p.seed)
        for body in self.world._bodies[self.name]:
            scale = p.mass_scale * (1.0 + rng.uniform(-p.mass_noise, p.mass_noise))
            model.body_mass[body] *= scale
            model.body_inertia[body] *= scale
        model.body_ipos[self.handles.torso_body] += np.asarray(p.torso_com)
        mujoco.mj_setConst(model, mujoco.MjData(model))  # on scratch data: it overwrites qpos
        mujoco.mj_forward(model, self.world.data)

    def _settle(self) -> None:
        stand = np.array(nao.stand_pose())
        for _ in range(round(SETTLE_S / self.scenario.control_period_s)):
            self.world.apply(self.name, JointCommand(robot=self.name, tick=0, joint_position=stand,
                                                     joint_velocity=np.zeros(N_JOINTS), stiffness=np.ones(N_JOINTS)))
            self.world.step()

    def _initial_gait_frame(self) -> np.ndarray:
        """World pose (x, y, yaw) of the controller's gait frame: midway between the true
        soles' footstep points (`sole_offset` ahead of each sole frame), along their heading."""
        offset = self.controller.settings.sole_offset
        points = []
        for foot in FOOT_NAMES:
            x, y, yaw = self._true_sole(foot)
            points.append(np.array([x + offset * math.cos(yaw), y + offset * math.sin(yaw), yaw]))
        mid = 0.5 * (points[0] + points[1])
        return mid

    # -- sensing and acting ------------------------------------------------------------

    def _reading(self) -> ProprioceptiveReading:
        return reading_of(self.world.proprioception(self.name, self.tick))

    def _send(self, joints) -> None:
        self._in_flight.append(joints)
        if len(self._in_flight) <= self.actuation_delay:
            return
        joints = self._in_flight.pop(0)
        self.world.apply(self.name, JointCommand(robot=self.name, tick=self.tick, joint_position=joints.position,
                                                 joint_velocity=joints.velocity, stiffness=np.ones(N_JOINTS)))

    def _obstacle(self) -> ObstacleSighting | None:
        if self.oracle is None:
            return None
        seen = self.oracle.closest_obstacle(self.world.robot_pose(self.name), self.fov, self.max_range)
        if not seen.found:
            return None
        self.log.sightings += 1
        return ObstacleSighting(seen.range, seen.bearing)

    # -- ground truth ---------------------------------------------------------------------

    def _true_com(self) -> np.ndarray:
        return self.world.data.subtree_com[self._torso].copy()

    def _true_sole(self, foot: str) -> np.ndarray:
        site = self.handles.sole_sites[FOOT_NAMES.index(foot)]
        data = self.world.data
        return np.array([*data.site_xpos[site][:2], yaw_of_matrix(data.site_xmat[site])])

    def gait_to_world(self, xy: np.ndarray) -> np.ndarray:
        x, y, yaw = self._gait_to_world
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([x + c * xy[0] - s * xy[1], y + s * xy[0] + c * xy[1]])

    # -- the loop -----------------------------------------------------------------------

    def step(self, command: VelocityCommand) -> WalkingOutput:
        t0 = time.perf_counter()
        reading = self._reading()
        out = self.controller.step(reading, command, self._obstacle())
        self._send(out.joints)
        self._push()
        t1 = time.perf_counter()
        self.world.step()
        t2 = time.perf_counter()
        self.tick += 1
        self.wall_s += t2 - t0
        self.sim_s += self.scenario.control_period_s
        self.log.physics_ms.append((t2 - t1) * 1e3)
        self._judge(out)
        self.last = out
        return out

    def _push(self) -> None:
        data = self.world.data
        data.xfrc_applied[self._torso, :] = 0.0
        now = self.tick * self.scenario.control_period_s
        yaw = yaw_of_matrix(data.xmat[self._torso])
        c, s = math.cos(yaw), math.sin(yaw)
        for push in self.pushes:
            if push.start <= now < push.start + push.duration - 1e-9:
                data.xfrc_applied[self._torso, 0] += c * push.forward - s * push.left
                data.xfrc_applied[self._torso, 1] += s * push.forward + c * push.left

    def _judge(self, out: WalkingOutput) -> None:
        """After the world stepped: how the tick's command came out."""
        log, world, data = self.log, self.world, self.world.data
        dt = self.scenario.control_period_s
        window = out.gait.window
        single = window.single_support
        pressures = foot_pressures(data, self.handles)
        support = window.support.side
        swing = "right" if support == "left" else "left"
        total = sum(p.normal_force for p in pressures.values())
        cop = sum(p.normal_force * p.cop_world[:2] for p in pressures.values()) / total if total > 0 else None
        log.single_support.append(single)
        # The last tick of a single support ends at touchdown: the plan has the swing foot on
        # the floor at its end, so it is not judged as single support.
        landing = single and window.swing_progress + dt / self.params.mpc.single_support > 1.0 - 1e-9
        if single and not landing:
            sole = self._true_sole(support)
            corners = sole_corners(sole[0], sole[1], sole[2], nao.sole_rectangle(support))
            log.cop_margin.append(-1.0 if cop is None else _margin(cop, corners))  # no contact: far outside
            log.scuff.append(pressures[swing].normal_force > TOUCH_FORCE)
        if cop is not None and out.zmp is not None:
            # Both relative to the support sole, as the estimate and as the truth has it.
            sole = out.estimate.sole(support)
            estimated = (sole.rotation.T @ (out.estimate.zmp - sole.translation))[:2]
            true_sole = self._true_sole(support)
            c, s = math.cos(true_sole[2]), math.sin(true_sole[2])
            d = cop - true_sole[:2]
            log.fsr_zmp_error.append(float(np.linalg.norm(estimated - np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]]))))
        com = self._true_com()
        log.com.append(com)
        log.plan_error.append(float(np.linalg.norm(self.gait_to_world(out.com[:2]) - com[:2])))
        log.odometry_error.append(float(np.linalg.norm(self.gait_to_world(out.estimate.com[:2]) - com[:2])))
        log.tick_ms.append(out.tick_ms)
        log.kinematics_ms.append(out.kinematics_ms)
        log.compensation_ms.append(out.compensation_ms)
        log.gait_ms.append(out.gait_ms)
        log.estimator_ms.append(out.estimator_ms)
        log.fallback.append(out.gait.solution.fallback)
        log.corrected.append(bool(np.any(out.dcm_shift != 0.0)))
        self._track_slip(window)
        if out.gait.touchdown is not None:
            log.touchdowns += 1
            # Where the foot landed relative to the support foot, against the plan's step.
            landed, base = out.gait.touchdown, out.gait.support
            offset = self.controller.settings.sole_offset
            planned = _relative(landed.x, landed.y, base.x, base.y, base.theta)
            tl, tb = self._true_sole(landed.side), self._true_sole(base.side)
            true = _relative(tl[0] + offset * math.cos(tl[2]), tl[1] + offset * math.sin(tl[2]),
                             tb[0] + offset * math.cos(tb[2]), tb[1] + offset * math.sin(tb[2]), tb[2])
            log.landing_errors.append(float(np.linalg.norm(true - planned)))
        if self._feet_touch():
            log.feet_touched_ticks += 1
        if self.oracle is not None:
            contacts = world.obstacle_contacts()[self.name]
            log.obstacle_contact_ticks += contacts > 0
            if self.tick % self.clearance_every == 0:
                log.clearance.append(world.obstacle_clearance(self.name))
        tilt = math.acos(max(-1.0, min(1.0, float(data.xmat[self._torso][8]))))
        log.max_tilt = max(log.max_tilt, tilt)
        reason = world.fall_reason(self.name)
        if reason is not None and log.fell is None:
            log.fell, log.fell_at = reason, self.tick * self.scenario.control_period_s

    def _final_pose(self) -> dict[str, float]:
        """The torso's ground projection and heading now (world), and how far it turned."""
        pose = self.world.robot_pose(self.name)
        start = self.scenario.robots[0]
        return {"x": pose.x, "y": pose.y, "yaw": pose.yaw, "turned_rad": wrap_angle(pose.yaw - start.yaw)}

    def _track_slip(self, window) -> None:
        """A foot's contact period: from the touchdown that made it support to its lift-off.
        Its slip is how far the true sole moved over the floor meanwhile."""
        in_contact = {window.support.side: True,
                      window.previous.side: not window.single_support}
        for foot in FOOT_NAMES:
            now = self._true_sole(foot)[:2]
            start = self._contact_start[foot]
            if in_contact[foot] and start is None:
                self._contact_start[foot] = now
            elif not in_contact[foot] and start is not None:
                self.log.slips.append(float(np.linalg.norm(now - start)))
                self._contact_start[foot] = None

    def _feet_touch(self) -> bool:
        data = self.world.data
        left, right = self._sole_geoms
        robot_geoms = self.world.model.geom_bodyid
        for i in range(data.ncon):
            g1, g2 = int(data.contact.geom1[i]), int(data.contact.geom2[i])
            if {g1, g2} == {left, right}:
                return True
            # Any other part of this robot touching another part of it (shins, knees).
            if g1 != self._floor and g2 != self._floor and int(robot_geoms[g1]) in self._robot_body_ids \
                    and int(robot_geoms[g2]) in self._robot_body_ids:
                return True
        return False

    @staticmethod
    def command_at(segments: tuple[Segment, ...], now: float) -> VelocityCommand:
        """The command of the last segment begun by `now` (standing before the first)."""
        current = Segment(0.0, 0.0, 0.0)
        for seg in sorted(segments, key=lambda s: s.start):
            if seg.start <= now + 1e-9:
                current = seg
        return VelocityCommand(current.v, current.omega, 0.0, False)

    def run(self, segments: tuple[Segment, ...], duration: float, stop_on_fall: bool = True) -> WalkLog:
        dt = self.scenario.control_period_s
        for k in range(round(duration / dt)):
            self.step(self.command_at(segments, k * dt))
            if stop_on_fall and self.log.fell is not None:
                break
        return self.log

    # -- the summary ----------------------------------------------------------------------

    def summary(self) -> dict:
        log, dt = self.log, self.scenario.control_period_s
        com = np.array(log.com) if log.com else np.zeros((1, 3))
        # Path length of the CoM averaged over 0.6 s (two steps), which removes the sway.
        window = max(1, round(0.6 / dt))
        if len(com) > window:
            kernel = np.ones(window) / window
            smooth = np.column_stack([np.convolve(com[:, a], kernel, mode="valid") for a in range(2)])
            path = float(np.sum(np.linalg.norm(np.diff(smooth[::10], axis=0), axis=1)))
        else:
            path = 0.0
        margins = np.array(log.cop_margin)
        single_ticks = len(margins)
        walked = float(np.linalg.norm(com[-1, :2] - self.start_com[:2]))
        summary = {
            "fell": log.fell is not None,
            "fall_reason": log.fell,
            "fell_at_s": log.fell_at,
            "duration_s": len(log.com) * dt,
            "cop_inside_fraction": float(np.mean(margins >= COP_MARGIN)) if single_ticks else 1.0,
            "cop_margin_min_m": float(margins.min()) if single_ticks else None,
            "cop_margin_p01_m": float(np.percentile(margins, 1)) if single_ticks else None,
            "distance_m": walked,
            "path_m": path,
            "mean_speed_mps": path / max(len(log.com) * dt, dt),
            "odometry_drift_m": float(log.odometry_error[-1]) if log.odometry_error else 0.0,
            "odometry_drift_max_m": float(max(log.odometry_error, default=0.0)),
            "gait_frame_drift_m": float(log.plan_error[-1]) if log.plan_error else 0.0,
            "foot_slip_m": float(np.sum(log.slips)),
            "foot_slip_max_step_m": float(max(log.slips, default=0.0)),
            "landing_error_mean_m": float(np.mean(log.landing_errors)) if log.landing_errors else 0.0,
            "swing_scuff_fraction": float(np.mean(log.scuff)) if log.scuff else 0.0,
            "feet_touched": log.feet_touched_ticks > 0,
            "footsteps": log.touchdowns,
            "single_support_ticks": single_ticks,
            "fsr_zmp_error_m": percentiles(log.fsr_zmp_error),
            "max_tilt_rad": log.max_tilt,
            "final_pose": self._final_pose(),
            "qp_fallbacks": int(np.count_nonzero(log.fallback)),
            "mpc_corrected_ticks": int(np.count_nonzero(log.corrected)),
            "tick_ms": percentiles(log.tick_ms),
            "kinematics_ms": percentiles(log.kinematics_ms),
            "compensation_ms": percentiles(log.compensation_ms),
            "gait_ms": percentiles(log.gait_ms),
            "estimator_ms": percentiles(log.estimator_ms),
            "physics_ms": percentiles(log.physics_ms),
            "real_time_factor": self.sim_s / self.wall_s if self.wall_s > 0 else None,
            "physics_real_time_factor": (self.sim_s / (sum(log.physics_ms) / 1e3)) if log.physics_ms else None,
        }
        if self.oracle is not None:
            summary["obstacle_contact"] = log.obstacle_contact_ticks > 0
            summary["min_clearance_m"] = float(min(log.clearance, default=math.inf))
            summary["obstacle_sightings"] = log.sightings
        return summary


def _relative(x: float, y: float, bx: float, by: float, yaw: float) -> np.ndarray:
    """(x, y) in the frame at (bx, by) turned by yaw."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * (x - bx) + s * (y - by), -s * (x - bx) + c * (y - by)])


def _margin(point: np.ndarray, corners: np.ndarray) -> float:
    """Signed distance of a point inside a convex quadrilateral (> 0 inside)."""
    outside = distance_outside(point, corners)
    if outside > 0.0:
        return -outside
    edges = np.roll(corners, -1, axis=0) - corners
    rel = point - corners
    cross = edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0]
    return float(np.min(np.abs(cross) / np.linalg.norm(edges, axis=1)))


