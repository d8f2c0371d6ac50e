"""The LIP walker: the gait core closed on its own model, in-process.

Each tick the walker senses the closest obstacle from the scene geometry (as a robot
would, in its own frame), runs the gait generator, and applies the first ZMP-velocity
sample to the LIP for one δ. Feet are placed exactly where the MPC put them. It is the
fastest check that the gait core walks, turns, starts, stops and avoids obstacles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from messages.angles import wrap_angle
from messages.runtime import percentiles
from robot_agent.footsteps import ObstacleSighting
from robot_agent.gait import GaitGenerator, GaitOutput
from robot_agent.lip import LipState
from robot_agent.params import ControllerParams
from robot_agent.support_polygon import distance_outside, support_region
from robot_agent.timeline import Footstep
from robot_agent.velocity import Role, VelocityCommand


@dataclass(frozen=True)
class Cylinder:
    x: float
    y: float
    radius: float

    def closest_point(self, point: np.ndarray) -> tuple[np.ndarray, float]:
        """Closest surface point to `point` and the distance to it (negative inside)."""
        offset = point - np.array([self.x, self.y])
        norm = float(np.linalg.norm(offset))
        direction = offset / norm if norm > 1e-12 else np.array([1.0, 0.0])
        return np.array([self.x, self.y]) + self.radius * direction, norm - self.radius


@dataclass
class WalkLog:
    """What a walk did, tick by tick (odometry frame = world frame in the LIP walker)."""

    com: list[np.ndarray] = field(default_factory=list)
    com_velocity: list[np.ndarray] = field(default_factory=list)
    zmp: list[np.ndarray] = field(default_factory=list)
    zmp_violation: list[float] = field(default_factory=list)
    single_support: list[bool] = field(default_factory=list)
    heading: list[float] = field(default_factory=list)
    footsteps: list[Footstep] = field(default_factory=list)
    footstep_ms: list[float] = field(default_factory=list)
    mpc_ms: list[float] = field(default_factory=list)
    tick_ms: list[float] = field(default_factory=list)
    fallback: list[int] = field(default_factory=list)
    half_planes: list = field(default_factory=list)


class LipWalker:
    def __init__(self, params: ControllerParams, role: Role = "pursuer", obstacles: tuple[Cylinder, ...] = ()) -> None:
        half_width = params.mpc.step_width / 2.0
        self.params = params
        self.gait = GaitGenerator(params, role, Footstep(0.0, half_width, 0.0, "left"), Footstep(0.0, -half_width, 0.0, "right"))
        self.state = LipState.at_rest(np.zeros(2))
        self.obstacles = obstacles
        self.log = WalkLog()
        self.a, self.b = self.gait.mpc.a, self.gait.mpc.b

    def sense_obstacle(self) -> ObstacleSighting | None:
        """The closest obstacle point from the CoM, as range and bearing in the robot frame."""
        best = None
        for obstacle in self.obstacles:
            point, distance = obstacle.closest_point(self.state.com)
            if best is None or distance < best[1]:
                best = (point, distance)
        if best is None:
            return None
        offset = best[0] - self.state.com
        bearing = wrap_angle(math.atan2(offset[1], offset[0]) - self.gait.heading())
        return ObstacleSighting(max(best[1], 0.0), bearing)

    def tick(self, command: VelocityCommand) -> GaitOutput:
        out = self.gait.tick(self.state, command, self.sense_obstacle())
        self.state = self.state.step(out.solution.zmp_velocity[0], self.a, self.b)
        log = self.log
        log.com.append(self.state.com.copy())
        log.com_velocity.append(self.state.com_velocity.copy())
        log.zmp.append(self.state.zmp.copy())
        log.zmp_violation.append(distance_outside(self.state.zmp, support_region(out.window)))
        log.single_support.append(out.window.single_support)
        log.heading.append(self.gait.heading())
        if out.touchdown is not None:
            log.footsteps.append(out.touchdown)
        log.footstep_ms.append(out.footstep_ms)
        log.mpc_ms.append(out.mpc_ms)
        log.tick_ms.append(out.tick_ms)
        log.fallback.append(out.solution.fallback)
        log.half_planes.append(out.obstacle)
        return out

    def walk(self, v: float, omega: float, duration: float) -> WalkLog:
        for _ in range(int(round(duration / self.params.mpc.delta))):
            self.tick(VelocityCommand(v, omega, 0.0, False))
        return self.log


def summarize(walker: LipWalker, v: float, omega: float, settle: float = 3.0) -> dict:
    """The JSON summary of `pursuit gait`."""
    log = walker.log
    delta = walker.params.mpc.delta
    com = np.array(log.com)
    start = min(int(settle / delta), max(len(com) - 1, 0))
    velocity = np.array(log.com_velocity)[start:]
    heading = np.array(log.heading)[start:]
    along = velocity[:, 0] * np.cos(heading) + velocity[:, 1] * np.sin(heading) if len(velocity) else np.array([])
    supports = [(f.x, f.y) for f in log.footsteps]
    bounded = bool(np.all(np.isfinite(com))) and all(
        float(np.linalg.norm(c - np.array(s))) < 0.5 for c, s in zip(com[:: 10], _support_track(log, len(com))[:: 10])
    )
    summary = {
        "duration_s": len(com) * delta,
        "command": {"v": v, "omega": omega},
        "com_bounded": bounded,
        "max_zmp_violation_m": float(max(log.zmp_violation, default=0.0)),
        "mean_velocity_mps": float(np.mean(along)) if along.size else 0.0,
        "mean_speed_mps": float(np.mean(np.linalg.norm(velocity, axis=1))) if len(velocity) else 0.0,
        "footsteps": len(supports),
        "qp_fallbacks": int(walker.gait.stats.fallbacks),
        "qp_failures": int(walker.gait.stats.failures),
        "qp_inexact": int(walker.gait.stats.inexact),
        "final_com": com[-1].tolist() if len(com) else None,
        "final_heading_rad": float(log.heading[-1]) if log.heading else 0.0,
        "mpc_ms": percentiles(log.mpc_ms),
        "footstep_ms": percentiles(log.footstep_ms),
        "tick_ms": percentiles(log.tick_ms),
    }
    if walker.obstacles:
        clearances = [min(o.closest_point(np.array([f.x, f.y]))[1] for o in walker.obstacles) for f in log.footsteps]
        com_clearance = [min(o.closest_point(c)[1] for o in walker.obstacles) for c in com]
        summary["min_footstep_clearance_m"] = float(min(clearances, default=math.inf))
        summary["min_com_clearance_m"] = float(min(com_clearance, default=math.inf))
    return summary


def _support_track(log: WalkLog, n: int) -> list[tuple[float, float]]:
    """The support foot's position at each tick (the initial midpoint until the first landing)."""
    track, current, k = [], (0.0, 0.0), 0
    steps = iter(log.footsteps)
    pending = next(steps, None)
    single = log.single_support
    for i in range(n):
        # A landing shows as a change from single to double support.
        if i > 0 and single[i - 1] and not single[i] and pending is not None:
            current = (pending.x, pending.y)
            pending = next(steps, None)
            k += 1
        track.append(current)
    return track
