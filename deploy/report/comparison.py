"""Two runs' top-down paths on one figure, for comparisons like the paper's Fig. 8 (open
field against the cylinder, or one scenario at two fidelities). Run A's paths are solid,
run B's dashed; each keeps pursuers red and evaders blue. Both runs' obstacles are drawn
(A's filled, B's hatched outline), so runs of different scenarios stay readable."""

from __future__ import annotations

from pathlib import Path

from deploy.report.plotting import pyplot, robot_colours, save
from deploy.report.run_data import RunData
from deploy.report.topdown import FIGURE_SIZE_IN, draw_obstacles, draw_path, draw_start_poses, finish_axes

LINE_STYLES = ("-", "--")


def write_comparison(run_a: RunData, run_b: RunData, path: Path, labels: tuple[str, str] | None = None) -> Path:
    plt = pyplot()
    labels = labels or (run_a.label, run_b.label)
    figure, axes = plt.subplots(figsize=FIGURE_SIZE_IN, layout="constrained")
    draw_obstacles(axes, run_a.scenario)
    draw_obstacles(axes, run_b.scenario, hatch="//", filled=False)
    for run, label, linestyle in zip((run_a, run_b), labels, LINE_STYLES):
        colours = robot_colours({name: track.role for name, track in run.robots.items()})
        for name, track in run.robots.items():
            draw_path(axes, track, colours[name], label=f"{label}: {name} ({track.role})", linestyle=linestyle)
        draw_start_poses(axes, run.scenario, colours)
    finish_axes(axes, f"{labels[0]}  vs  {labels[1]}")
    save(figure, path)
    return path
