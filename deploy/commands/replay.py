"""`pursuit replay FILE.rrd`: open a recorded session in the Rerun viewer.

Needs a display; without one (no DISPLAY nor WAYLAND_DISPLAY) it says what to run on a
machine that has one, and exits with status 2.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

from deploy.errors import UsageError


def viewer_command(path: Path) -> list[str]:
    """The `rerun` CLI next to this Python (the venv's), else on PATH, else `python -m rerun`."""
    beside = Path(sys.executable).with_name("rerun")
    if beside.is_file():
        return [str(beside), str(path)]
    found = shutil.which("rerun")
    return [found, str(path)] if found else [sys.executable, "-m", "rerun", str(path)]


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = "Open the Rerun viewer on a recording written by `pursuit record`."
    parser.add_argument("file", type=Path, metavar="FILE.rrd")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    path: Path = args.file
    if not path.is_file():
        raise UsageError(f"no recording {path}")
    command = viewer_command(path)
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise UsageError(
            f"no display here (neither DISPLAY nor WAYLAND_DISPLAY is set), so the viewer cannot open. "
            f"Copy {path} to a machine with a display and run `rerun {path.name}` there "
            f"(pip install rerun-sdk==0.41.*), or serve it to a browser with `{' '.join(command[:-1])} --web-viewer "
            f"{path}`, or check it here with `rerun rrd verify {path}` and `rerun rrd stats {path}`.")
    return subprocess.call(command)
