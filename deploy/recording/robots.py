"""Ground truth per tick (WorldState): the robots' links, CoM trails, placed footsteps,
the line of sight, the evader's safety area, each robot's field of view and closest
obstacle, and the pursuer–evader distances.

Sight, field of view and closest obstacle are what the world's oracle answers (noise
free), recomputed here from the ground truth with the same code (`world_sim.oracle`):
query replies travel only between an agent and the world, so no subscriber sees them.
The field of view and obstacle range are not on the wire; they come from the scenario
when the recorder is given one, else from the scenario defaults (full turn, 2 m).

Links, CoM and distances are drawn every tick; the overlays that change slowly (CoM
trail, field of view, closest obstacle, safety area, line of sight) every
`OVERLAY_EVERY`-th tick. Every drawing is a row buffered in the `Sink` (see columns.py);
the links' link poses are buffered as they came and placed for all buffered ticks at once.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from functools import partial
from typing import TYPE_CHECKING, Any, Iterable

import numpy as np
import rerun as rr

from deploy.recording.geometry import SOLE_HALF, AllShapes, circle, nao_link_shapes, quat_rotate, sole_boxes, \
    wedge, wxyz_to_xyzw
from deploy.recording.style import OTHER_COLOR, Color, Styles, rgba
from messages.angles import wrap_angle, yaw_of_quaternion
from messages.world import EpisodeInfo, RobotState, WorldState
from world_sim.oracle import Pose, SensingOracle
from world_sim.scene import Obstacle as SceneObstacle

if TYPE_CHECKING:
    from deploy.recording.columns import Sink

COM_TRAIL = 400  # samples of the CoM trail (4 s at 100 Hz)
PLACED_KEPT = 60  # placed footsteps drawn per robot
STILL_M = 1e-3  # a sole that moved less than this in a tick stands
NEW_STEP_M = 0.02  # a standing sole this far from its last placement is a new footstep
NEW_STEP_RAD = 0.05
OVERLAY_EVERY = 5  # ticks between redraws of trail, field of view, closest obstacle, safety area, sight
TORSO_HALF = (0.045, 0.06, 0.09)
TORSO_OFFSET = (-0.008, 0.0, 0.03)
_NO_POINTS = np.zeros((0, 3))


@dataclass(frozen=True)
class Sensing:
    """What the recorder assumes of each robot's sensors (not on the wire)."""

    field_of_view: dict[str, float] = field(default_factory=dict)  # by robot; absent: default
    default_field_of_view: float = 2 * math.pi
    max_range: float = 2.0
    safety_radius: float = 1.0  # m, the evader's safety area (robot_agent's default)

    def of(self, robot: str) -> float:
        return self.field_of_view.get(robot, self.default_field_of_view)


class Trail:
    """The last `kept` CoM samples, oldest first, as one contiguous array without moving
    them at each sample: every sample is written twice, at its slot and `kept` further on,
    so the latest `kept` always sit side by side somewhere in the doubled array."""

    def __init__(self, kept: int = COM_TRAIL) -> None:
        self.kept = kept
        self.points = np.empty((2 * kept, 3))
        self.count = 0
        self.next = 0  # the slot the next sample goes to

    def append(self, point: np.ndarray) -> None:
        self.points[self.next] = self.points[self.next + self.kept] = point
        self.next = (self.next + 1) % self.kept
        self.count = min(self.count + 1, self.kept)

    def __len__(self) -> int:
        return self.count

    def strip(self) -> np.ndarray:
        """A copy: the buffered row must not change with later samples."""
        end = self.next + self.kept
        return self.points[end - self.count:end].copy()


@dataclass
class _Robot:
    role: str
    color: Color
    trail: Trail = field(default_factory=Trail)
    last_soles: list[list[float] | None] = field(default_factory=lambda: [None, None])
    last_placed: list[list[float] | None] = field(default_factory=lambda: [None, None])  # [x, y, theta, side]
    placed: deque = field(default_factory=lambda: deque(maxlen=PLACED_KEPT))
    evading: bool = False
    links: Any = None  # this robot's `Sink.defer` expansion of its link poses (one object: a stable key)


class RobotsView:
    """Draws every WorldState; keeps the little history the drawings need."""

    def __init__(self, sink: Sink, sensing: Sensing, overlay_every: int = OVERLAY_EVERY) -> None:
        self.sink = sink
        self.sensing = sensing
        self.info: EpisodeInfo | None = None
        self.shapes = AllShapes.of(())
        self.oracle = SensingOracle(())
        self.robots: dict[str, _Robot] = {}
        self.styles = Styles(sink)
        self.overlay_every = max(1, overlay_every)

    def set_episode(self, info: EpisodeInfo, colors: dict[str, Color]) -> None:
        """The episode, and each of its robots' colour (`style.robot_colors`)."""
        self.sink.flush()  # buffered link poses are placed with the shapes they came with
        self.info = info
        self.shapes = AllShapes.of(nao_link_shapes(tuple(info.link_names)) if info.link_names else ())
        obstacles = []
        for o in info.obstacles:
            x, y, yaw = (float(v) for v in o.pose)
            hx, hy, hz = (float(v) for v in o.half_extents)
            if o.kind == "cylinder":
                obstacles.append(SceneObstacle("cylinder", x, y, yaw, radius=hx, height=max(2 * hz, 1e-3)))
            else:
                obstacles.append(SceneObstacle("box", x, y, yaw, half_x=hx, half_y=hy, height=max(2 * hz, 1e-3)))
        self.oracle = SensingOracle(obstacles)
        self.styles.done.clear()  # the roles may have changed the colours
        for entry in info.robots:
            robot = self._robot(entry.name)
            robot.role, robot.color = entry.role, colors.get(entry.name, OTHER_COLOR)

    def set_evading(self, robot: str, evading: bool) -> None:
        self._robot(robot).evading = evading

    def _robot(self, name: str) -> _Robot:
        if name not in self.robots:
            robot = self.robots[name] = _Robot(role="unknown", color=OTHER_COLOR)
            robot.links = partial(self._link_rows, f"world/robots/{name}")
        return self.robots[name]

    def log(self, state: WorldState) -> None:
        overlays = state.tick % self.overlay_every == 0
        poses: dict[str, Pose] = {}
        for robot_state in state.robots:
            pose = Pose(float(robot_state.base_pose[0]), float(robot_state.base_pose[1]),
                        yaw_of_quaternion(robot_state.base_pose[3:]))
            poses[robot_state.name] = pose
            self._log_robot(robot_state, pose, overlays)
        self._log_pairs(poses, {r.name: float(r.base_pose[2]) for r in state.robots}, overlays)

    def _log_robot(self, s: RobotState, pose: Pose, overlays: bool) -> None:
        sink, robot, styles = self.sink, self._robot(s.name), self.styles
        base = f"world/robots/{s.name}"
        color = rgba(robot.color)
        if s.link_poses is not None and self.shapes.groups and self.info is not None \
                and len(s.link_poses) == len(self.info.link_names):
            self._style_links(base, color)
            sink.defer(f"{base}/links", s.link_poses, robot.links)
        else:  # no links on the wire: the torso as a box at the base pose
            q = s.base_pose[3:][None, :]
            center = s.base_pose[:3] + quat_rotate(q, np.array(TORSO_OFFSET))[0]
            styles.once(f"{base}/base", lambda: rr.Boxes3D.from_fields(half_sizes=[TORSO_HALF], colors=[color],
                                                               fill_mode="solid", labels=[s.name]))
            sink.row(f"{base}/base", rr.Boxes3D, centers=center[None, :], quaternions=wxyz_to_xyzw(q))
        com = np.asarray(s.com, dtype=float)
        robot.trail.append(com)
        styles.once(f"{base}/com", lambda: rr.Points3D.from_fields(radii=[0.012], colors=[color]))
        sink.row(f"{base}/com", rr.Points3D, positions=com[None, :])
        self._log_soles(s, robot, base)
        if not overlays:
            return
        if len(robot.trail) > 1:
            styles.once(f"{base}/com_trail", lambda: rr.LineStrips3D.from_fields(radii=[0.003], colors=[color]))
            sink.row(f"{base}/com_trail", rr.LineStrips3D, strips=[robot.trail.strip()])
        fov = self.sensing.of(s.name)
        styles.once(f"{base}/field_of_view", lambda: rr.LineStrips3D.from_fields(radii=[0.002], colors=[rgba(robot.color, 120)]))
        sink.row(f"{base}/field_of_view", rr.LineStrips3D,
                 strips=[wedge(pose.x, pose.y, pose.yaw, fov, self.sensing.max_range)])
        sighting = self.oracle.closest_obstacle(pose, fov, self.sensing.max_range)
        # Its range is a label shown on hover: beside the sight line's it would pile up between the robots.
        styles.once(f"{base}/closest_obstacle", lambda: rr.Points3D.from_fields(radii=[0.025], colors=[rgba((240, 160, 20))],
                                                                            show_labels=False))
        if sighting.found:
            angle = pose.yaw + sighting.bearing
            point = [pose.x + sighting.range * math.cos(angle), pose.y + sighting.range * math.sin(angle), 0.01]
            sink.row(f"{base}/closest_obstacle", rr.Points3D, positions=[point], labels=[f"{sighting.range:.2f} m"])
        else:
            sink.row(f"{base}/closest_obstacle", rr.Points3D, positions=_NO_POINTS, labels=[])
        if robot.role == "evader":
            ring = (250, 140, 0) if robot.evading else (150, 150, 150)
            styles.once(f"{base}/safety_area", lambda: rr.LineStrips3D.from_fields(radii=[0.004]))
            sink.row(f"{base}/safety_area", rr.LineStrips3D,
                     strips=[circle(pose.x, pose.y, self.sensing.safety_radius)], colors=[rgba(ring)])

    def _style_links(self, base: str, color: int) -> None:
        styles = self.styles
        for shape, _ in self.shapes.groups:
            path = f"{base}/links/{_link_entity(shape.kind)}"
            if path in styles.done:
                continue
            if shape.kind == "box":
                styles.once(path, lambda: rr.Boxes3D.from_fields(half_sizes=shape.sizes, colors=[color], fill_mode="solid"))
            elif shape.kind == "sphere":
                styles.once(path, lambda: rr.Ellipsoids3D.from_fields(half_sizes=np.repeat(shape.sizes[:, :1], 3, axis=1),
                                                              colors=[color], fill_mode="solid"))
            elif shape.kind == "cylinder":
                styles.once(path, lambda: rr.Cylinders3D.from_fields(lengths=2 * shape.sizes[:, 1], radii=shape.sizes[:, 0],
                                                             colors=[color], fill_mode="solid"))
            else:
                styles.once(path, lambda: rr.Capsules3D.from_fields(lengths=2 * shape.sizes[:, 1], radii=shape.sizes[:, 0],
                                                            colors=[color], fill_mode="solid"))

    def _link_rows(self, base: str, link_poses: list[np.ndarray]) -> Iterable[Any]:
        """Every buffered tick's geoms placed at once, then one entity per shape kind
        (Rerun's archetypes), one row per tick."""
        n = len(link_poses)
        all_centers, all_quats, all_xyzw = self.shapes.place(np.stack(link_poses))  # (ticks, geoms, ...)
        for shape, rows in self.shapes.groups:
            centers, xyzw = all_centers[:, rows], all_xyzw[:, rows].reshape(-1, 4)
            lengths = np.full(n, centers.shape[1])
            path = f"{base}/links/{_link_entity(shape.kind)}"
            if shape.kind == "capsule":  # Rerun's starts at one cap's centre and extends along +z
                half = shape.sizes[:, 1]
                axis = quat_rotate(all_quats[:, rows], np.array([0.0, 0.0, 1.0]))
                yield path, rr.Capsules3D, {"translations": ((centers - axis * half[:, None]).reshape(-1, 3), lengths),
                                            "quaternions": (xyzw, lengths)}, None
            else:
                archetype = {"box": rr.Boxes3D, "sphere": rr.Ellipsoids3D, "cylinder": rr.Cylinders3D}[shape.kind]
                yield path, archetype, {"centers": (centers.reshape(-1, 3), lengths), "quaternions": (xyzw, lengths)}, None

    def _log_soles(self, s: RobotState, robot: _Robot, base: str) -> None:
        """Placed footsteps: a sole that stands (moved < 1 mm since the last tick) away
        from where that foot last stood is a new footstep. (In Python floats: a handful
        of numbers, where numpy's per-element overhead would dominate.)"""
        new = False
        for side, sole in enumerate((s.left_sole.tolist(), s.right_sole.tolist())):
            last = robot.last_soles[side]
            robot.last_soles[side] = sole
            if last is None or math.hypot(sole[0] - last[0], sole[1] - last[1]) >= STILL_M:
                continue
            placed = robot.last_placed[side]
            if placed is None or math.hypot(sole[0] - placed[0], sole[1] - placed[1]) > NEW_STEP_M \
                    or abs(wrap_angle(sole[2] - placed[2])) > NEW_STEP_RAD:
                placed = robot.last_placed[side] = [*sole, side]
                robot.placed.append(placed)
                new = True
        if new:
            placed = np.array(robot.placed)
            centers, quats = sole_boxes(placed[:, :3], np.where(placed[:, 3] == 0, 1.0, -1.0))
            self.styles.once(f"{base}/footsteps_placed", lambda: rr.Boxes3D.from_fields(
                half_sizes=[SOLE_HALF], colors=[rgba(robot.color)], radii=[0.002]))
            self.sink.row(f"{base}/footsteps_placed", rr.Boxes3D, centers=centers, quaternions=quats)

    def _log_pairs(self, poses: dict[str, Pose], heights: dict[str, float], overlays: bool) -> None:
        for p_name, p_pose in poses.items():
            for e_name, e_pose in poses.items():
                if self._robot(p_name).role != "pursuer" or self._robot(e_name).role != "evader":
                    continue
                pair = f"{p_name}-{e_name}"
                distance = math.hypot(p_pose.x - e_pose.x, p_pose.y - e_pose.y)
                self.sink.row(f"plots/distance/{pair}", rr.Scalars, scalars=(distance,))
                if not overlays:
                    continue
                pursuer_sees = self.oracle.line_of_sight(p_pose, e_pose, self.sensing.of(p_name), False).visible
                evader_sees = self.oracle.line_of_sight(e_pose, p_pose, self.sensing.of(e_name), True).visible
                color = (40, 180, 60) if pursuer_sees and evader_sees else \
                    (230, 190, 30) if pursuer_sees or evader_sees else (200, 40, 40)
                label = ("both see" if pursuer_sees and evader_sees else f"{p_name} sees" if pursuer_sees
                         else f"{e_name} sees" if evader_sees else "no sight")
                self.styles.once(f"world/sight/{pair}", lambda: rr.LineStrips3D.from_fields(radii=[0.004]))
                self.sink.row(f"world/sight/{pair}", rr.LineStrips3D, strips=[
                    [[p_pose.x, p_pose.y, heights.get(p_name, 0.3)], [e_pose.x, e_pose.y, heights.get(e_name, 0.3)]]],
                    colors=[rgba(color)], labels=[f"{distance:.2f} m, {label}"])


def _link_entity(kind: str) -> str:
    return f"{kind}{'es' if kind == 'box' else 's'}"
