"""The time plots of a run: pursuer-evader distance (torso to torso, the world's capture
rule) with the capture radius, and each robot's commanded forward speed v and turn rate
omega, as its agent reported them. Intervals where an evader was evading are shaded on
the distance plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from deploy.report.plotting import pyplot, robot_colours, save
from deploy.report.run_data import RobotTrack, RunData

FIGURE_SIZE_IN = (8.0, 7.5)


def write_timeplots(run: RunData, path: Path) -> Path:
    plt = pyplot()
    figure, (distance_axes, speed_axes, turn_axes) = plt.subplots(3, 1, sharex=True, figsize=FIGURE_SIZE_IN,
                                                                   layout="constrained")
    colours = robot_colours({name: track.role for name, track in run.robots.items()})
    for pursuer, evader in run.pairs():
        time, distance = pair_distance(pursuer, evader)
        distance_axes.plot(time, distance, color=colours[pursuer.name], linewidth=1.4,
                           label=f"{pursuer.name} – {evader.name}")
    for track in run.robots.values():
        if track.role == "evader":
            _shade(distance_axes, track, colours[track.name])
    distance_axes.axhline(run.scenario.capture_radius_m, color="black", linestyle="--", linewidth=1.0,
                          label=f"capture radius {run.scenario.capture_radius_m:g} m")
    distance_axes.set_ylabel("distance (m)")
    distance_axes.set_ylim(bottom=0.0)
    for name, track in run.robots.items():
        label = f"{name} ({track.role})"
        speed_axes.plot(track.status_time, track.speed, color=colours[name], linewidth=1.2, label=label)
        turn_axes.plot(track.status_time, track.turn_rate, color=colours[name], linewidth=1.2, label=label)
    speed_axes.set_ylabel("commanded v (m/s)")
    turn_axes.set_ylabel("commanded ω (rad/s)")
    turn_axes.set_xlabel("time (s)")
    for axes in (distance_axes, speed_axes, turn_axes):
        axes.grid(True, linewidth=0.3, alpha=0.5)
        axes.legend(loc="best", fontsize=8)
    distance_axes.set_title(f"{run.summary.get('scenario', run.scenario.name)} · {run.summary.get('fidelity', '?')}",
                            fontsize=10)
    save(figure, path)
    return path


def pair_distance(pursuer: RobotTrack, evader: RobotTrack) -> tuple[np.ndarray, np.ndarray]:
    """(times both robots were observed, torso-to-torso distance at those times)."""
    time, in_pursuer, in_evader = np.intersect1d(pursuer.time, evader.time, return_indices=True)
    return time, np.linalg.norm(pursuer.torso_xy[in_pursuer] - evader.torso_xy[in_evader], axis=1)


def _shade(axes, evader: RobotTrack, colour: str) -> None:
    """Light spans over the times the evader reported evading."""
    flags = evader.evading.astype(np.int8)
    if len(flags) == 0:
        return
    edges = np.diff(np.concatenate([[0], flags, [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    for k, (first, last) in enumerate(zip(starts, ends)):
        axes.axvspan(evader.status_time[first], evader.status_time[last], color=colour, alpha=0.08, linewidth=0,
                     label=f"{evader.name} evading" if k == 0 else None)
