"""What several `pursuit` jobs share on their command line: the Zenoh options, the name
checks, logging to stderr, and printing a summary."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path
from typing import Any

from deploy.errors import UsageError
from deploy.paths import shown
from messages.names import name_problem


def add_zenoh_options(parser: argparse.ArgumentParser, default_config: Path, *, connect: bool = True,
                      listen: bool = False, retry: bool = True, config_note: str = "") -> None:
    """--config (a JSON5 Zenoh config), and the endpoint overrides --connect / --listen and
    --connect-retry that the job takes."""
    parser.add_argument("--config", type=Path, default=default_config, metavar="FILE",
                        help=f"zenoh JSON5 config (default: {shown(default_config)}){config_note}")
    if connect:
        parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                            help="replace the config's connect endpoints, e.g. tcp/127.0.0.1:7447 (repeatable)")
    if listen:
        parser.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                            help="replace the config's listen endpoints, e.g. tcp/127.0.0.1:7447 (repeatable)")
    if retry:
        parser.add_argument("--connect-retry", type=float, default=10.0, metavar="S",
                            help="keep trying to reach the router for S seconds (default 10)")


def check_names(**options: str | None) -> None:
    """Each given name (robot, session, ...) is a valid key chunk, else a UsageError naming
    the option (``check_names(session=...)`` says ``--session``)."""
    for option, value in options.items():
        if value is None:
            continue
        problem = name_problem(value)
        if problem is not None:
            raise UsageError(f"--{option.replace('_', '-')}: {problem}")


def log_to_stderr() -> None:
    """Log lines with a timestamp on stderr (stdout carries the job's JSON summary), unless
    the caller has set logging up already."""
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="%(asctime)s %(message)s")


def print_summary(summary: dict[str, Any], as_json: bool, width: int = 28) -> None:
    """One JSON object on one line, or one ``key: value`` line per entry."""
    if as_json:
        print(json.dumps(summary), flush=True)
    else:
        for key, value in summary.items():
            print(f"{key:>{width}}: {value}")
