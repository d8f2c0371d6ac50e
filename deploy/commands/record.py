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
from pathlib import Path

from deploy.commands.common import add_zenoh_options, check_names, log_to_stderr, print_summary
from deploy.commands.world import resolve_scenario
from deploy.errors import UsageError
from deploy.paths import CLIENT_CONFIG
from deploy.recording import live
from deploy.recording.recorder import RecorderOptions, run_recorder
from deploy.recording.robots import Sensing
from robot_agent.params import VelocityParams
from world_sim.scenario import Scenario
from world_sim.zenoh_session import SessionConfigError


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = ("Subscribe to every key of a session, decode each message and log it into a Rerun "
        "recording on the sim_time and tick timelines, until SIGINT or SIGTERM.")
    parser.add_argument("--out", required=True, type=Path, metavar="FILE.rrd", help="the recording to write")
    parser.add_argument("--session", required=True, metavar="NAME", help="the session name in every key")
    add_zenoh_options(parser, CLIENT_CONFIG)
    parser.add_argument("--scenario", default=None, metavar="NAME|PATH",
                        help="the run's scenario, for the fields of view and obstacle range the drawings show "
                             "and the description the viewer shows")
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
    log_to_stderr()
    check_names(session=args.session, name=args.name)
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
    print_summary(summary, as_json=True)
    return 0
