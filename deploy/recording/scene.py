"""The static scene (floor, obstacles, the episode's description) and the layout the
viewer opens on."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from messages.world import EpisodeInfo

FLOOR_MARGIN = 3.0  # m around everything the episode places
OBSTACLE_COLOR = (140, 110, 90)
FLOOR_COLOR = (225, 225, 218)
CAMERA_ELEVATION = math.radians(35)  # above the floor, seen from the target
CAMERA_TARGET_Z = 0.25  # m: a NAO's middle
# From the target: 2 m and 0.8 m more per metre between the robots, within these bounds.
CAMERA_DISTANCE_M = (2.5, 8.0)
CAMERA_BASE_M, CAMERA_PER_SPREAD = 2.0, 0.8


def log_scene(rec: rr.RecordingStream, info: EpisodeInfo, extent: tuple[float, float, float, float],
              description: str = "") -> None:
    """Floor, obstacles and the episode's text (`episode_text`), static. ``extent`` is
    (xmin, xmax, ymin, ymax) of what the floor must cover (obstacles and robots' start
    poses)."""
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    xmin, xmax, ymin, ymax = extent
    rec.log("world/floor", rr.Boxes3D(
        centers=[[(xmin + xmax) / 2, (ymin + ymax) / 2, -0.005]],
        half_sizes=[[(xmax - xmin) / 2 + FLOOR_MARGIN, (ymax - ymin) / 2 + FLOOR_MARGIN, 0.005]],
        colors=[FLOOR_COLOR], fill_mode="solid"), static=True)
    for i, o in enumerate(info.obstacles):  # named on hover: labels would cover the robots beside them
        x, y, yaw = (float(v) for v in o.pose)
        hx, hy, hz = (float(v) for v in o.half_extents)
        path = f"world/obstacles/{i}"
        if o.kind == "cylinder":
            rec.log(path, rr.Cylinders3D(lengths=[2 * hz], radii=[hx], centers=[[x, y, hz]], colors=[OBSTACLE_COLOR],
                                         fill_mode="solid", labels=[f"cylinder {i}"], show_labels=False), static=True)
        else:
            rec.log(path, rr.Boxes3D(centers=[[x, y, hz]], half_sizes=[[hx, hy, hz]],
                                     quaternions=[[0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]],
                                     colors=[OBSTACLE_COLOR], fill_mode="solid", labels=[f"box {i}"], show_labels=False),
                    static=True)
    rec.log("episode", rr.TextDocument(episode_text(info, description), media_type="text/markdown"), static=True)


def scene_extent(info: EpisodeInfo, points: list[tuple[float, float]]) -> tuple[float, float, float, float]:
    xs = [p[0] for p in points] + [float(o.pose[0]) + s * float(max(o.half_extents[:2]))
                                   for o in info.obstacles for s in (-1, 1)]
    ys = [p[1] for p in points] + [float(o.pose[1]) + s * float(max(o.half_extents[:2]))
                                   for o in info.obstacles for s in (-1, 1)]
    if not xs:
        return (-1.0, 1.0, -1.0, 1.0)
    return (min(xs), max(xs), min(ys), max(ys))


def episode_text(info: EpisodeInfo, description: str = "") -> str:
    """The episode in a few lines of Markdown: what the viewer shows beside the scene."""
    robots = ", ".join(f"**{r.name}** ({r.role})" for r in info.robots)
    lines = [f"# {info.scenario}"] + ([description] if description else []) + [
        f"robots: {robots}",
        f"{info.fidelity} fidelity, {info.clock} clock, seed {info.seed}",
        f"control period {info.control_period * 1e3:g} ms, capture radius {info.capture_radius:g} m, "
        f"{len(info.obstacles)} obstacle{'' if len(info.obstacles) == 1 else 's'}",
    ]
    return "\n\n".join(lines) + "\n"


@dataclass(frozen=True)
class Camera:
    position: tuple[float, float, float]
    target: tuple[float, float, float]


def camera_on(robots: Sequence[tuple[float, float]], obstacles: Sequence[tuple[float, float]] = ()) -> Camera:
    """A camera a few metres from the robots (planar positions), from above at an angle,
    looking at their middle across the line they stand on, so that they stand side by
    side in the picture; from the side away from the obstacles (planar centres), which
    then stand beyond the robots, in view."""
    points = np.asarray(robots, dtype=float).reshape(-1, 2)
    if not len(points):
        points = np.zeros((1, 2))
    middle = points.mean(axis=0)
    spread = float(np.linalg.norm(points[:, None] - points[None, :], axis=2).max())
    along = np.linalg.svd(points - middle)[2][0] if spread > 0 else np.array([1.0, 0.0])
    across = np.array([-along[1], along[0]])  # from the middle towards the camera, on the floor
    if len(obstacles):
        towards_obstacles = across @ (np.asarray(obstacles, dtype=float).reshape(-1, 2).mean(axis=0) - middle) > 0
        if towards_obstacles:
            across = -across
    elif across[1] > 0:
        across = -across  # from the -y side: x to the right
    distance = min(max(CAMERA_DISTANCE_M[0], CAMERA_BASE_M + CAMERA_PER_SPREAD * spread), CAMERA_DISTANCE_M[1])
    up, out = math.sin(CAMERA_ELEVATION), math.cos(CAMERA_ELEVATION)
    target = (float(middle[0]), float(middle[1]), CAMERA_TARGET_Z)
    position = (target[0] + distance * out * float(across[0]), target[1] + distance * out * float(across[1]),
                target[2] + distance * up)
    return Camera(position=position, target=target)


def blueprint(camera: Camera | None = None) -> rrb.Blueprint:
    """The layout the viewer opens on: the 3D scene large (seen from ``camera``, else
    Rerun's view of the whole floor), the episode's description and the event log under
    it; beside it the pursuer–evader distance, v and ω, and the controller's diagnostics
    (heading, timing, late ticks, foot forces) as tabs. The side panels start collapsed,
    the time panel shows its bar on the simulation time."""
    eye = None if camera is None else rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=camera.position,
                                                        look_target=camera.target, eye_up=(0.0, 0.0, 1.0))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="world", name="scene", eye_controls=eye),
                rrb.Horizontal(
                    rrb.TextDocumentView(origin="episode", name="episode"),
                    rrb.TextLogView(origin="log", name="events", columns=rrb.TextLogColumns(text_log_columns=[
                        rrb.encodings.TextLogColumn("LogLevel"), rrb.encodings.TextLogColumn("Body"),
                        rrb.encodings.TextLogColumn("EntityPath", visible=False)])),
                    column_shares=[2, 3],
                ),
                row_shares=[3, 1],
            ),
            rrb.Vertical(
                # One series per robot (or pair) in its colour: no legend needed over the data.
                _plot("plots/distance", "pursuer–evader distance (m)", legend=False),
                _plot("plots/speed", "forward speed v (m/s)", legend=False),
                _plot("plots/turn_rate", "turn rate ω (rad/s)", legend=False),
                rrb.Tabs(
                    _plot("plots/heading", "heading error, next step θ (rad)"),
                    _plot("plots/timing", "MPC solve and tick (ms)"),
                    _plot("plots/late", "late, missed ticks, QP fallbacks"),
                    _plot("plots/feet", "foot forces (N)"),
                    active_tab=0,
                ),
            ),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline="sim_time"),
    )


def _plot(origin: str, name: str, legend: bool = True) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(origin=origin, name=name, plot_legend=rrb.PlotLegend(corner="LeftTop", visible=legend))
