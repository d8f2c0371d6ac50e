"""The static scene (floor, obstacles) and the layout the viewer opens on."""

from __future__ import annotations

import math

import rerun as rr
import rerun.blueprint as rrb

from messages.world import EpisodeInfo

FLOOR_MARGIN = 3.0  # m around everything the episode places
OBSTACLE_COLOR = (140, 110, 90)
FLOOR_COLOR = (225, 225, 218)


def log_scene(rec: rr.RecordingStream, info: EpisodeInfo, extent: tuple[float, float, float, float]) -> None:
    """Floor and obstacles, static. ``extent`` is (xmin, xmax, ymin, ymax) of what the
    floor must cover (obstacles and robots' start poses)."""
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    xmin, xmax, ymin, ymax = extent
    rec.log("world/floor", rr.Boxes3D(
        centers=[[(xmin + xmax) / 2, (ymin + ymax) / 2, -0.005]],
        half_sizes=[[(xmax - xmin) / 2 + FLOOR_MARGIN, (ymax - ymin) / 2 + FLOOR_MARGIN, 0.005]],
        colors=[FLOOR_COLOR], fill_mode="solid"), static=True)
    for i, o in enumerate(info.obstacles):
        x, y, yaw = (float(v) for v in o.pose)
        hx, hy, hz = (float(v) for v in o.half_extents)
        path = f"world/obstacles/{i}"
        if o.kind == "cylinder":
            rec.log(path, rr.Cylinders3D(lengths=[2 * hz], radii=[hx], centers=[[x, y, hz]], colors=[OBSTACLE_COLOR],
                                         fill_mode="solid", labels=[f"cylinder {i}"]), static=True)
        else:
            rec.log(path, rr.Boxes3D(centers=[[x, y, hz]], half_sizes=[[hx, hy, hz]],
                                     quaternions=[[0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]],
                                     colors=[OBSTACLE_COLOR], fill_mode="solid", labels=[f"box {i}"]), static=True)
    rec.log("episode", rr.TextDocument(_episode_text(info), media_type="text/markdown"), static=True)


def scene_extent(info: EpisodeInfo, points: list[tuple[float, float]]) -> tuple[float, float, float, float]:
    xs = [p[0] for p in points] + [float(o.pose[0]) + s * float(max(o.half_extents[:2]))
                                   for o in info.obstacles for s in (-1, 1)]
    ys = [p[1] for p in points] + [float(o.pose[1]) + s * float(max(o.half_extents[:2]))
                                   for o in info.obstacles for s in (-1, 1)]
    if not xs:
        return (-1.0, 1.0, -1.0, 1.0)
    return (min(xs), max(xs), min(ys), max(ys))


def _episode_text(info: EpisodeInfo) -> str:
    robots = ", ".join(f"{r.name} ({r.role})" for r in info.robots)
    return (f"# {info.scenario}\n\nseed {info.seed}, {info.fidelity}, {info.clock}, "
            f"control period {info.control_period * 1e3:g} ms, capture radius {info.capture_radius:g} m\n\n"
            f"robots: {robots}\n\nobstacles: {len(info.obstacles)}\n")


def blueprint() -> rrb.Blueprint:
    """The 3D scene large on the left; plots and the text log beside it."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="scene"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="plots/distance", name="pursuer–evader distance (m)"),
                rrb.TimeSeriesView(origin="plots/commands", name="v (m/s), ω (rad/s)"),
                rrb.TimeSeriesView(origin="plots/heading", name="heading error, footstep θ (rad)"),
                rrb.TimeSeriesView(origin="plots/timing", name="QP solve and tick (ms)"),
                rrb.TimeSeriesView(origin="plots/late", name="late / missed ticks, QP fallbacks"),
                rrb.TimeSeriesView(origin="plots/feet", name="foot forces (N)"),
                rrb.TextLogView(origin="log", name="events"),
                row_shares=[2, 2, 2, 2, 1, 1, 2],
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="sim_time"),
        collapse_panels=False,
    )
