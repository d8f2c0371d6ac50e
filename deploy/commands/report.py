"""`pursuit report DIR`: the figures of a finished run, next to its summary.

    pursuit run --scenario cylinder --fidelity lip --duration 40 --out runs/cyl
    pursuit report runs/cyl      # writes runs/cyl/topdown.png and runs/cyl/timeplots.png

Reads DIR/summary.json, DIR/tracks.npz and DIR/scenario.toml (all written by `pursuit
run`); needs matplotlib (`pip install '.[report]'`). See `deploy.report`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from deploy.errors import UsageError
from deploy.report.run_data import ReportError, load_run

TOPDOWN_FILE = "topdown.png"
TIMEPLOTS_FILE = "timeplots.png"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = ("Draw the top-down figure (obstacles, CoM paths, footsteps, start poses, time marks, capture) "
        "and the time plots (distance, commanded v and omega) of a `pursuit run` directory.")
    parser.add_argument("directory", type=Path, metavar="DIR", help="the --out DIR of `pursuit run`")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    try:
        from deploy.report.plotting import pyplot
        from deploy.report.timeplots import write_timeplots
        from deploy.report.topdown import write_topdown

        pyplot()  # fail on a missing matplotlib before reading anything
        data = load_run(args.directory)
        written = [write_topdown(data, args.directory / TOPDOWN_FILE),
                   write_timeplots(data, args.directory / TIMEPLOTS_FILE)]
    except ReportError as exc:
        raise UsageError(str(exc)) from None
    for path in written:
        print(path)
    return 0
