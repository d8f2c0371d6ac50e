"""`pursuit run`: a whole session on this machine (router, world, agents, recorder), each
its own process (see `deploy.launcher`).

    pursuit run --scenario open --fidelity unicycle --duration 20 --out runs/open-uni
    pursuit run --scenario cylinder --fidelity lip --duration 60 --out runs/cyl-lip --realtime --seed 3
    pursuit run --scenario cylinder --fidelity mujoco --duration 30 --out runs/cyl-mujoco
    pursuit run --scenario cylinder --fidelity lip --out runs/cyl-lip --view   # watched live
    pursuit run --scenario mixed --fidelity mujoco --out runs/mixed --realtime  # red on lola-sim + nao-bridge
    pursuit run --scenario external --fidelity mujoco --out runs/ext --pose-source odometry
    pursuit run --scenario on-path --fidelity lip --out runs/on-path --in-process   # one process, no Zenoh

Writes DIR/summary.json (and prints it), DIR/controller.toml (the scenario's controller
table, as the agents read it), DIR/session.rrd and DIR/logs/. The run's credentials live in
DIR/credentials/ while it goes on (deploy/zenoh/README.md). `--view` also streams the
recording into a Rerun viewer while the session runs (see deploy/recording/live.py).
`--in-process` runs the same world and agents in this one process without Zenoh, lockstep
and unrecorded (deploy/inprocess.py): the same tracks, several times faster, for sweeps.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from deploy.commands.common import check_names, log_to_stderr
from deploy.errors import UsageError
from deploy.commands.world import find_scenario, resolve_scenario, with_overrides
from deploy.launcher import POSE_SOURCES, SECURE_TOPOLOGY, TOPOLOGIES, RunOptions, run_session
from deploy.recording import live  # without Rerun: a run that does not record needs none


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = ("Start the router, the world and one agent per robot as separate processes on a free "
        "loopback port (and, per robot marked external in the scenario, lola-sim and nao-bridge as its body), show "
        "progress, stop them all at the end or on Ctrl-C, write DIR/summary.json.")
    parser.add_argument("--scenario", required=True, metavar="NAME|PATH")
    parser.add_argument("--fidelity", required=True, choices=("unicycle", "lip", "mujoco"))
    parser.add_argument("--duration", type=float, default=None, metavar="S", help="replace the scenario's duration")
    parser.add_argument("--out", required=True, type=Path, metavar="DIR")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", dest="clock", action="store_const", const="lockstep", help="(default)")
    mode.add_argument("--realtime", dest="clock", action="store_const", const="realtime")
    parser.set_defaults(clock="lockstep")
    parser.add_argument("--seed", type=int, default=None, metavar="N")
    parser.add_argument("--session", default=None, metavar="NAME", help="default: a fresh name")
    parser.add_argument("--deadline-ms", type=float, default=100.0, metavar="N", help="lockstep deadline per tick")
    parser.add_argument("--sensor-rate", type=float, default=50.0, metavar="HZ", help="agents' exteroception rate")
    parser.add_argument("--actuation-delay", type=int, default=None, metavar="TICKS",
                        help="ticks the simulated robots apply each command late, the world and their agents told "
                             "alike (default: 1 with --realtime at mujoco, as a NAO's LoLA does, which gives the "
                             "agents a whole period more to answer; else 0)")
    parser.add_argument("--topology", choices=TOPOLOGIES, default=SECURE_TOPOLOGY,
                        help="star (default): every process a client of the router, each with its own fresh "
                             "password, and the router lets each do only its part (access control); open-star: the "
                             "same star, OPEN (no authentication, no access control); peer: processes find each "
                             "other through the router and talk directly, OPEN (faster, for a trusted machine)")
    parser.add_argument("--pose-source", choices=POSE_SOURCES, default="sim",
                        help="robots marked external in the scenario: their pose from lola-sim's ground truth "
                             "(sim, the default: a tracker's stand-in) or from their own odometry (odometry: "
                             "the summary reports its drift against lola-sim's truth)")
    parser.add_argument("--quiet", action="store_true", help="no progress line, no summary on stdout")
    parser.add_argument("--no-record", dest="record", action="store_false",
                        help="no recorder, no session.rrd (the summary and tracks.npz are still written)")
    parser.add_argument("--in-process", action="store_true",
                        help="the world and the agents in this one process, without Zenoh (lockstep, no recording, "
                             "simulated robots only): the same tracks as the processes', for sweeps")
    live.add_view_option(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    log_to_stderr()
    check_names(session=args.session)
    path = find_scenario(args.scenario)
    scenario = with_overrides(resolve_scenario(str(path)), args.seed, args.duration)
    if args.in_process:
        if args.clock != "lockstep" or args.view is not None:
            raise UsageError("--in-process: lockstep only, and nothing to view (it does not record)")
        if scenario.external_robots:
            raise UsageError(f"--in-process: {', '.join(scenario.external_robots)} is external (a body of its own "
                             "process); run it without --in-process")
    view = None if args.in_process else live.resolve_view(args.view, args.out / "logs" / "viewer.log")
    try:
        options = RunOptions(scenario=scenario, scenario_path=path.resolve(), fidelity=args.fidelity, out=args.out,
                             clock=args.clock, session=args.session, deadline_ms=args.deadline_ms,
                             sensor_rate_hz=args.sensor_rate, progress=None if args.quiet else sys.stderr,
                             topology=args.topology, record=args.record and not args.in_process,
                             pose_source=args.pose_source, actuation_delay=args.actuation_delay, view=view)
    except ValueError as exc:  # the options' own checks, named as the command's
        raise UsageError(str(exc).replace("actuation_delay", "--actuation-delay")) from None
    if args.in_process:
        from deploy.inprocess import run_inprocess

        summary = run_inprocess(options)
    else:
        summary = run_session(options)
    if not args.quiet:
        print(json.dumps(summary, indent=2))
    return 0 if summary.get("end") is not None and summary.get("failure") is None else 1
