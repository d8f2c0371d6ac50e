"""`pursuit`: one command line with a subcommand per job.

Each job lives in its own module exposing `register(subparsers)`; this file only wires
them, so a job's options sit next to the code that uses them."""

from __future__ import annotations

import argparse
import importlib
import sys

from deploy.errors import UsageError

# Modules (under deploy/) that contribute subcommands, in the order `--help` lists them.
COMMAND_MODULES: tuple[str, ...] = (
    "deploy.commands.demo",
    "deploy.commands.gait",
    "deploy.commands.walk",
    "deploy.commands.bench",
    "deploy.commands.router",
    "deploy.commands.world",
    "deploy.commands.agent",
    "deploy.commands.run",
    "deploy.commands.record",
    "deploy.commands.replay",
    "deploy.commands.report",
    "deploy.commands.compare",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pursuit",
        description="Humanoid pursuit-evasion among obstacles over Zenoh.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except UsageError as exc:
        print(f"pursuit {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
