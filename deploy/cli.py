"""`pursuit`: one command line with a subcommand per job.

Each job lives in its own module under `deploy/commands/` exposing `configure(parser)`
(its options and its `run`); this file lists the jobs and imports only the one asked for.
That keeps `pursuit nao-bridge` on a robot free of what the robot does not install
(MuJoCo, pinocchio, OSQP, Rerun): a job's module is imported only when it runs, and a
job whose dependencies are missing says which package to install.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from dataclasses import dataclass

from deploy.errors import UsageError


@dataclass(frozen=True)
class Command:
    name: str
    module: str  # under deploy/, exposing configure(parser)
    help: str  # the one line `pursuit --help` shows


# In the order `pursuit --help` lists them.
COMMANDS: tuple[Command, ...] = (
    Command("demo", "deploy.commands.demo", "run the main job: a recorded pursuit-evasion session"),
    Command("gait", "deploy.commands.gait", "walk the gait core on the LIP model and summarise"),
    Command("walk", "deploy.commands.walk", "walk one NAO in MuJoCo with the walking controller in-process"),
    Command("bench", "deploy.commands.bench", "run a timing benchmark (JSON output)"),
    Command("router", "deploy.commands.router", "run the zenoh router every process of a run connects to"),
    Command("credentials", "deploy.commands.credentials",
            "make a session's passwords, access rules (and TLS certificates) for the router and every process"),
    Command("world", "deploy.commands.world", "run the world: MuJoCo physics, sensing oracle, episode"),
    Command("agent", "deploy.commands.agent", "run one robot's agent: its own sensing, velocity laws, gait"),
    Command("nao-bridge", "deploy.commands.nao_bridge",
            "run on a NAO v6: its LoLA socket on the wire, with the safety layer between agent and motors"),
    Command("lola-sim", "deploy.commands.lola_sim", "serve LoLA's socket from a simulated NAO (MuJoCo), as a NAO v6 does"),
    Command("pose-relay", "deploy.commands.pose_relay",
            "relay a tracker's poses (CSV lines on stdin or UDP) to the world as TrackedPose on pose/<robot>"),
    Command("run", "deploy.commands.run",
            "run a whole session here: router, world, agents (and recorder) as processes"),
    Command("record", "deploy.commands.record", "record a session into a Rerun file (.rrd)"),
    Command("replay", "deploy.commands.replay", "open a recorded session (.rrd) in the Rerun viewer"),
    Command("report", "deploy.commands.report",
            "draw a run's figures: DIR/topdown.png (paths, footsteps, obstacles) and DIR/timeplots.png"),
    Command("scenario", "deploy.commands.scenario", "make a random obstacle field as a scenario file, or check one"),
    Command("sweep", "deploy.commands.sweep", "run many scenario x seed x fidelity sessions and tabulate them"),
    Command("compare", "deploy.commands.compare", "overlay two runs' top-down paths in one figure"),
    Command("schema", "deploy.commands.schema",
            "write the wire (messages, encoding, key layout) as Markdown and JSON Schema for other languages"),
)

# The packages a job may need that a robot or a lean install may lack, and where they come from.
OPTIONAL_PACKAGES = {"mujoco": "mujoco", "pinocchio": "pin", "osqp": "osqp", "rerun": "rerun-sdk",
                     "scipy": "scipy", "matplotlib": "matplotlib", "pyarrow": "pyarrow",
                     "cryptography": "cryptography"}


def _command_named(argv: list[str]) -> Command | None:
    """The job the arguments ask for: the first one that is not an option."""
    for arg in argv:
        if not arg.startswith("-"):
            return next((c for c in COMMANDS if c.name == arg), None)
    return None


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The command line; the options of job ``only`` (of every job when None, which imports
    them all)."""
    parser = argparse.ArgumentParser(prog="pursuit", description="Humanoid pursuit-evasion among obstacles over Zenoh.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for command in COMMANDS:
        job = sub.add_parser(command.name, help=command.help, description=command.help)
        if only is None or command.name == only:
            _load(command).configure(job)
    return parser


def _load(command: Command):
    try:
        return importlib.import_module(command.module)
    except ModuleNotFoundError as exc:
        package = OPTIONAL_PACKAGES.get((exc.name or "").split(".")[0])
        if package is None:
            raise
        raise UsageError(f"needs the Python package {package!r}, which is not installed here "
                         f"(pip install {package})") from None


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    command = _command_named(argv)
    try:
        parser = build_parser(only=command.name if command is not None else "")
    except UsageError as exc:
        print(f"pursuit {command.name if command else ''}: error: {exc}", file=sys.stderr)
        return 2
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
