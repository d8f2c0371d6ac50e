"""`pursuit replay FILE.rrd`: open a recorded session in the Rerun viewer.

Needs a display; without one (no DISPLAY nor WAYLAND_DISPLAY) it says what to run on a
machine that has one, and exits with status 2.
"""

from __future__ import annotations

import argparse
import subprocess
from pathlib import Path

from deploy.errors import UsageError
from deploy.recording.live import has_display, rerun_command


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = "Open the Rerun viewer on a recording written by `pursuit record`."
    parser.add_argument("file", type=Path, metavar="FILE.rrd")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    path: Path = args.file
    if not path.is_file():
        raise UsageError(f"no recording {path}")
    command = [*rerun_command(), str(path)]
    if not has_display():
        raise UsageError(
            f"no display here (neither DISPLAY nor WAYLAND_DISPLAY is set), so the viewer cannot open. "
            f"Copy {path} to a machine with a display and run `rerun {path.name}` there "
            f"(pip install rerun-sdk==0.41.*), or serve it to a browser with `{' '.join(command[:-1])} --web-viewer "
            f"{path}`, or check it here with `rerun rrd verify {path}` and `rerun rrd stats {path}`.")
    return subprocess.call(command)
