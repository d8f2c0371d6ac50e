"""`pursuit record`: record every key of a session into a Rerun file, until SIGINT/SIGTERM.

    pursuit record --out runs/run-1.rrd --session run-1
    pursuit record --out run-1.rrd --session run-1 --connect tcp/10.0.0.5:7447 --scenario cylinder
    pursuit record --out run-1.rrd --session run-1 --view                 # and watch it live

Writes FILE.rrd and, at the end, FILE.counts.json (messages received per key, malformed
ones per key); prints the same summary as one JSON line on stdout. Open the recording
with `pursuit replay FILE.rrd`. `--scenario` only tells the drawings each robot's field
of view and obstacle range and the viewer the scenario's description (they are not on
the wire); without it the scenario defaults are drawn (full turn, 2 m). `--view` also
streams the recording into a Rerun viewer as it is written (see deploy/recording/live.py;
a spawned viewer's output goes to FILE.viewer.log).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from deploy.errors import UsageError
from deploy.commands.world import DEFAULT_CLIENT_CONFIG, DEPLOY_DIR, resolve_scenario
from deploy.recording import live
from deploy.recording.recorder import RecorderOptions, run_recorder
from deploy.recording.robots import Sensing
from messages.names import name_problem
from robot_agent.params import VelocityParams
from world_sim.scenario import Scenario
from world_sim.zenoh_session import SessionConfigError


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = ("Subscribe to every key of a session, decode each message and log it into a Rerun "
        "recording on the sim_time and tick timelines, until SIGINT or SIGTERM.")
    parser.add_argument("--out", required=True, type=Path, metavar="FILE.rrd", help="the recording to write")
    parser.add_argument("--session", required=True, metavar="NAME", help="the session name in every key")
    parser.add_argument("--config", type=Path, default=DEFAULT_CLIENT_CONFIG, metavar="FILE",
                        help=f"zenoh JSON5 config (default: {DEFAULT_CLIENT_CONFIG.relative_to(DEPLOY_DIR.parent)})")
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="replace the config's connect endpoints, e.g. tcp/127.0.0.1:7447 (repeatable)")
    parser.add_argument("--scenario", default=None, metavar="NAME|PATH",
                        help="the run's scenario, for the fields of view and obstacle range the drawings show "
                             "and the description the viewer shows")
    parser.add_argument("--connect-retry", type=float, default=10.0, metavar="S",
                        help="keep trying to reach the router for S seconds (default 10)")
    parser.add_argument("--name", default="recorder", metavar="NAME", help="this recorder's liveliness name")
    live.add_view_option(parser)
    parser.set_defaults(run=run)


def sensing_of(scenario: Scenario | None) -> Sensing:
    safety = VelocityParams().safety_radius
    if scenario is None:
        return Sensing(safety_radius=safety)
    return Sensing(field_of_view={r.name: scenario.field_of_view(r.name) for r in scenario.robots},
                   max_range=scenario.sensing.max_range_m, safety_radius=safety)


def run(args: argparse.Namespace) -> int:
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="%(asctime)s %(message)s")
    for option, value in (("--session", args.session), ("--name", args.name)):
        problem = name_problem(value)
        if problem is not None:
            raise UsageError(f"{option}: {problem}")
    scenario = resolve_scenario(args.scenario) if args.scenario is not None else None
    view = live.resolve_view(args.view, args.out.with_name(args.out.name + ".viewer.log"))
    options = RecorderOptions(out=args.out, session=args.session, config=args.config,
                              connect=tuple(args.connect), name=args.name, sensing=sensing_of(scenario),
                              descriptions={scenario.name: scenario.description} if scenario else {},
                              connect_retry_s=args.connect_retry, view=view)
    try:
        summary = run_recorder(options)
    except SessionConfigError as exc:
        raise UsageError(str(exc)) from None
    print(json.dumps(summary), flush=True)
    return 0
