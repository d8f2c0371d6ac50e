"""`pursuit compare DIR_A DIR_B`: two runs' top-down paths on one figure (the paper's Fig. 8).

    pursuit compare runs/open runs/cyl                      # writes runs/open/compare-cyl.png
    pursuit compare runs/cyl-lip runs/cyl-mujoco --out cyl-fidelities.png --labels lip,mujoco

Run A solid, run B dashed, each labelled (by default: directory, scenario, fidelity).
Needs matplotlib (`pip install '.[report]'`). See `deploy.report.comparison`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from deploy.errors import UsageError
from deploy.report.run_data import ReportError, load_run


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = ("Overlay the CoM paths of two `pursuit run` directories (A solid, B dashed) with both "
        "scenarios' obstacles and start poses.")
    parser.add_argument("run_a", type=Path, metavar="DIR_A")
    parser.add_argument("run_b", type=Path, metavar="DIR_B")
    parser.add_argument("--out", type=Path, default=None, metavar="FILE",
                        help="default: DIR_A/compare-<name of DIR_B>.png")
    parser.add_argument("--labels", default=None, metavar="A,B", help="legend labels of the two runs")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    labels = None
    if args.labels is not None:
        parts = [part.strip() for part in args.labels.split(",")]
        if len(parts) != 2 or not all(parts):
            raise UsageError(f"--labels: expected two non-empty labels separated by a comma, got {args.labels!r}")
        labels = (parts[0], parts[1])
    out = args.out or args.run_a / f"compare-{args.run_b.resolve().name}.png"
    try:
        from deploy.report.comparison import write_comparison
        from deploy.report.plotting import pyplot

        pyplot()  # fail on a missing matplotlib before reading anything
        written = write_comparison(load_run(args.run_a), load_run(args.run_b), out, labels)
    except ReportError as exc:
        raise UsageError(str(exc)) from None
    print(written)
    return 0
