"""`pursuit demo`: the main job — a pursuit-evasion session between two NAOs walking in
MuJoCo around the paper's cylinder, every robot its own process over Zenoh, recorded for
Rerun; the session's files land in `runs/demo/`, with its figures (`pursuit report`).
`--view` also shows the recording live in a Rerun viewer (see deploy/recording/live.py)."""

from __future__ import annotations

import argparse
from pathlib import Path

from deploy.commands import report as report_command
from deploy.commands import run as run_command
from deploy.errors import UsageError
from deploy.recording import live

DEMO_OUT = Path("runs") / "demo"


def run(args: argparse.Namespace) -> int:
    print(f"demo: pursuit-evasion around a cylinder, {args.duration:g} s of two NAOs in MuJoCo, "
          f"files in {args.out}/ (replay: pursuit replay {args.out}/session.rrd)", flush=True)
    # As `pursuit run` parses it, so that every option of that command has its default here too.
    parser = argparse.ArgumentParser(prog="pursuit run")
    run_command.configure(parser)
    session = parser.parse_args(["--scenario", "cylinder", "--fidelity", "mujoco", "--duration", repr(args.duration),
                                 "--out", str(args.out)])
    session.view = args.view
    code = run_command.run(session)
    if code == 0:
        try:
            report_command.run(argparse.Namespace(directory=args.out))
        except UsageError as exc:  # e.g. matplotlib not installed: the session itself is fine
            print(f"demo: no figures: {exc}", flush=True)
    return code


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--duration", type=float, default=20.0, metavar="S", help="simulated seconds")
    parser.add_argument("--out", type=Path, default=DEMO_OUT, metavar="DIR", help="where the session's files go")
    live.add_view_option(parser)
    parser.set_defaults(run=run)
