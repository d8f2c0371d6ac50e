"""The top-down figure of a run, like the paper's Figs. 7-10: obstacles to scale, each
robot's CoM path (pursuers red, evaders blue), its footsteps as sole rectangles, the start
poses with heading arrows, time marks every `TIME_MARK_EVERY_S` along the paths, and the
capture point when there was one. World frame, metres, equal axis scales.

Sole rectangles: MuJoCo reports the sole frame (below the ankle; the sole reaches
`SOLE_FRONT` ahead of it and `SOLE_BACK` behind), the LIP template the footstep, which is
the sole's centre; both are drawn as the NAO's sole outline of `messages.nao`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from deploy.report.footsteps import detect_footsteps
from deploy.report.plotting import OBSTACLE_FACE, pyplot, robot_colours, save
from deploy.report.run_data import RobotTrack, RunData
from messages.nao import sole_rectangle
from world_sim.scenario import Scenario

TIME_MARK_EVERY_S = 10.0
START_ARROW_M = 0.25
MARGIN_FRACTION = 0.08  # of the data's extent, around it
FIGURE_SIZE_IN = (7.5, 7.0)


def write_topdown(run: RunData, path: Path) -> Path:
    plt = pyplot()
    figure, axes = plt.subplots(figsize=FIGURE_SIZE_IN, layout="constrained")
    colours = robot_colours({name: track.role for name, track in run.robots.items()})
    draw_obstacles(axes, run.scenario)
    for name, track in run.robots.items():
        draw_footsteps(axes, track, colours[name], sole_frame_at_ankle=run.summary.get("fidelity") == "mujoco")
    for name, track in run.robots.items():
        draw_path(axes, track, colours[name], label=f"{name} ({track.role})")
    draw_start_poses(axes, run.scenario, colours)
    draw_capture(axes, run)
    finish_axes(axes, f"{run.summary.get('scenario', run.scenario.name)} · {run.summary.get('fidelity', '?')} · "
                      f"{_duration(run):.0f} s{_outcome(run)}")
    save(figure, path)
    return path


def draw_obstacles(axes, scenario: Scenario, *, hatch: str | None = None, filled: bool = True) -> None:
    """Cylinders as circles, boxes as rectangles turned by their yaw, to scale."""
    from matplotlib.patches import Circle, Polygon

    style = dict(facecolor=OBSTACLE_FACE if filled else "none", edgecolor="#404040", linewidth=1.0,
                 hatch=hatch, alpha=0.8 if filled else 1.0, zorder=1)
    for obstacle in scenario.obstacles:
        if obstacle.kind == "cylinder":
            axes.add_patch(Circle((obstacle.x, obstacle.y), obstacle.radius, **style))
        else:
            corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [obstacle.half_x, obstacle.half_y]
            axes.add_patch(Polygon(_placed(corners, obstacle.x, obstacle.y, obstacle.yaw), closed=True, **style))


def draw_path(axes, track: RobotTrack, colour: str, *, label: str, linestyle: str = "-",
              time_marks: bool = True) -> None:
    """The CoM path, with a dot and its time every `TIME_MARK_EVERY_S`."""
    if len(track.time) == 0:
        return
    axes.plot(track.com_xy[:, 0], track.com_xy[:, 1], color=colour, linewidth=1.6, linestyle=linestyle,
              label=label, zorder=3)
    if not time_marks:
        return
    for mark in np.arange(TIME_MARK_EVERY_S, track.time[-1] + 1e-9, TIME_MARK_EVERY_S):
        i = int(np.searchsorted(track.time, mark))
        if i >= len(track.time):
            break
        x, y = track.com_xy[i]
        axes.plot([x], [y], marker="o", markersize=4, color=colour, markeredgecolor="black",
                  markeredgewidth=0.5, zorder=4)
        axes.annotate(f"{mark:.0f} s", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7,
                      color=colour, zorder=4)


def draw_footsteps(axes, track: RobotTrack, colour: str, *, sole_frame_at_ankle: bool) -> None:
    from matplotlib.patches import Polygon

    for foot, poses in (("left", track.left_sole), ("right", track.right_sole)):
        for x, y, yaw in detect_footsteps(track.time, poses):
            corners = sole_outline(foot, sole_frame_at_ankle)
            axes.add_patch(Polygon(_placed(corners, x, y, yaw), closed=True, facecolor="none", edgecolor=colour,
                                   linewidth=0.6, alpha=0.6, zorder=2))


def sole_outline(foot: str, sole_frame_at_ankle: bool) -> np.ndarray:
    """(4, 2) corners of the NAO sole of ``foot`` in the frame of its reported pose."""
    x_min, x_max, y_min, y_max = sole_rectangle(foot)
    corners = np.array([[x_max, y_max], [x_min, y_max], [x_min, y_min], [x_max, y_min]])
    if not sole_frame_at_ankle:
        corners = corners - corners.mean(axis=0)  # the pose is the sole's centre
    return corners


def draw_start_poses(axes, scenario: Scenario, colours: dict[str, str]) -> None:
    """A square at each robot's start, with an arrow along its initial heading."""
    for robot in scenario.robots:
        colour = colours.get(robot.name, "black")
        axes.plot([robot.x], [robot.y], marker="s", markersize=6, color=colour, markeredgecolor="black", zorder=5)
        axes.annotate("", xy=(robot.x + START_ARROW_M * math.cos(robot.yaw), robot.y + START_ARROW_M * math.sin(robot.yaw)),
                      xytext=(robot.x, robot.y), zorder=5,
                      arrowprops=dict(arrowstyle="-|>", color=colour, linewidth=1.4, shrinkA=0, shrinkB=0))


def draw_capture(axes, run: RunData) -> None:
    """A cross at each robot of the first pursuer-evader pair where the capture happened."""
    when = run.summary.get("capture_time_s")
    if not run.summary.get("captured") or when is None:
        return
    for pursuer, evader in run.pairs()[:1]:
        places = [_at_time(track, when) for track in (pursuer, evader)]
        places = [xy for xy in places if xy is not None]
        for xy in places:
            axes.plot([xy[0]], [xy[1]], marker="X", markersize=10, color="black", zorder=6,
                      label="capture" if xy is places[0] else None)
        if places:
            axes.annotate(f"capture {when:.1f} s", tuple(places[0]), textcoords="offset points", xytext=(6, -12),
                          fontsize=8, zorder=6)


def _at_time(track: RobotTrack, when: float) -> np.ndarray | None:
    """The torso's position at the first state at or after ``when`` (the last one if none)."""
    if len(track.time) == 0:
        return None
    return track.torso_xy[min(int(np.searchsorted(track.time, when)), len(track.time) - 1)]


def finish_axes(axes, title: str) -> None:
    axes.set_aspect("equal", adjustable="datalim")
    axes.autoscale_view()
    axes.margins(MARGIN_FRACTION)
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    axes.grid(True, linewidth=0.3, alpha=0.5)
    axes.legend(loc="best", fontsize=8)
    axes.set_title(title, fontsize=10)


def _placed(corners: np.ndarray, x: float, y: float, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return corners @ np.array([[c, s], [-s, c]]) + [x, y]


def _duration(run: RunData) -> float:
    return float(run.summary.get("sim_time_s") or max((t.time[-1] for t in run.robots.values() if len(t.time)),
                                                      default=0.0))


def _outcome(run: RunData) -> str:
    if run.summary.get("captured"):
        return f" · captured at {run.summary.get('capture_time_s'):.1f} s"
    distance = run.summary.get("min_distance_m")
    return "" if distance is None else f" · not captured, min distance {distance:.2f} m"
