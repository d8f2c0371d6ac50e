"""`pursuit gait`: the gait core closed-loop on the LIP model (see `deploy.lip_walker`)."""

from __future__ import annotations

import argparse

from deploy.commands.common import print_summary
from deploy.errors import UsageError
from deploy.lip_walker import Cylinder, LipWalker, summarize
from robot_agent.params import ControllerParams, ParamsError


def parse_obstacle(text: str) -> Cylinder:
    try:
        x, y, r = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected x,y,r in metres, got {text!r}") from None
    if not r > 0:
        raise argparse.ArgumentTypeError(f"radius must be > 0, got {r}")
    return Cylinder(x, y, r)


def load_params(path: str | None, tail: str | None = None) -> ControllerParams:
    try:
        params = ControllerParams.from_toml(path) if path else ControllerParams()
        return params.with_overrides({"mpc": {"tail": tail}}) if tail else params
    except ParamsError as exc:
        raise UsageError(str(exc)) from None


def add_walk_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--vx", type=float, default=0.1, help="driving velocity v, m/s (negative: backwards)")
    parser.add_argument("--omega", type=float, default=0.15, help="steering velocity ω, rad/s")
    parser.add_argument("--duration", type=float, default=30.0, help="seconds of walking")
    parser.add_argument("--obstacle", type=parse_obstacle, action="append", default=[], metavar="X,Y,R",
                        help="a cylindrical obstacle (repeatable)")
    parser.add_argument("--role", choices=("pursuer", "evader"), default="pursuer",
                        help="whose obstacle weighting w(θobs) to use")
    parser.add_argument("--params", metavar="FILE", help="controller parameters (TOML) over the defaults")
    parser.add_argument("--tail", choices=("truncated", "periodic", "anticipative", "none"),
                        help="stability constraint tail (overrides the parameter file)")


def run(args: argparse.Namespace) -> int:
    if args.duration <= 0:
        raise UsageError("--duration must be > 0")
    walker = LipWalker(load_params(args.params, args.tail), args.role, tuple(args.obstacle))
    walker.walk(args.vx, args.omega, args.duration)
    summary = summarize(walker, args.vx, args.omega)
    print_summary(summary, args.json, width=24)
    return 0


def configure(parser: argparse.ArgumentParser) -> None:
    add_walk_options(parser)
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    parser.set_defaults(run=run)
