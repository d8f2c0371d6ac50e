"""`pursuit pose-relay`: a tracker's CSV lines (stdin or UDP) → `TrackedPose` on
`pose/<robot>` (see `deploy.pose_relay` for the line formats).

    mytracker | pursuit pose-relay --robot red --session lab-1 --connect tcp/192.168.1.10:7447
    pursuit pose-relay --robot red --robot blue --session lab-1 --udp 0.0.0.0:5005 --connect ...
    echo "red,12.5,0.3,-0.1,1.57" | pursuit pose-relay --robot red --session lab-1
    pursuit pose-relay --robot red --session lab-1 --odometry --scenario mixed   # no tracker: its odometry

In the secure layout each robot's pose source has its own credentials (`pose-<robot>`,
made by `pursuit credentials --nao ROBOT`): run one relay per robot with its `--config`.
Prints its summary (lines read, published, refused by reason) as one JSON line at the end.
"""

from __future__ import annotations

import argparse
import threading
from pathlib import Path

from deploy.commands.world import resolve_scenario
from deploy.commands.common import add_zenoh_options, check_names, log_to_stderr, print_summary
from deploy.errors import UsageError
from deploy.paths import CLIENT_CONFIG
from deploy.pose_relay import DEFAULT_TORSO_HEIGHT, RelayOptions, run_relay
from messages.runtime import stop_on_signals
from world_sim.oracle import Pose
from world_sim.zenoh_session import SessionConfigError, load_config, open_session


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = ("Relay a tracker's poses, one CSV line each (robot,t,x,y,z,qw,qx,qy,qz or robot,t,x,y,yaw; "
                          "world frame, t in s on the tracker's clock, empty: now), from stdin or UDP, as "
                          "TrackedPose on pose/<robot>.")
    parser.add_argument("--robot", action="append", required=True, metavar="NAME",
                        help="a robot to relay (repeatable); lines of other robots are refused")
    parser.add_argument("--session", required=True, metavar="NAME", help="the session name in every key")
    add_zenoh_options(parser, CLIENT_CONFIG)
    parser.add_argument("--udp", default=None, metavar="HOST:PORT", help="read UDP datagrams here instead of stdin")
    parser.add_argument("--source", default="pose-relay", metavar="TEXT", help="TrackedPose.source (default pose-relay)")
    parser.add_argument("--odometry", action="store_true",
                        help="no tracker: the robot's odometry (its plan/<robot>) anchored at its start pose in --scenario")
    parser.add_argument("--scenario", default=None, metavar="NAME|PATH", help="--odometry: where each robot starts")
    parser.add_argument("--record", type=Path, default=None, metavar="FILE.npz",
                        help="write every pose published here at the end (time, pose)")
    parser.add_argument("--torso-height", type=float, default=DEFAULT_TORSO_HEIGHT, metavar="M",
                        help=f"z of the planar form's poses (default {DEFAULT_TORSO_HEIGHT:g})")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    log_to_stderr()
    check_names(session=args.session)
    for robot in args.robot:
        check_names(robot=robot)
    if args.udp is not None:
        host, sep, port = args.udp.rpartition(":")
        if not sep or not port.isdigit() or not 0 < int(port) < 65536:
            raise UsageError(f"--udp {args.udp!r}: expected HOST:PORT")
    odometry = None
    if args.odometry:
        if args.scenario is None:
            raise UsageError("--odometry needs --scenario (the robots' start poses)")
        scenario = resolve_scenario(args.scenario)
        try:
            odometry = {robot: Pose(scenario.robot(robot).x, scenario.robot(robot).y, scenario.robot(robot).yaw)
                        for robot in args.robot}
        except KeyError as exc:
            raise UsageError(f"--robot: {exc.args[0]}") from None
    try:
        options = RelayOptions(robots=tuple(args.robot), session=args.session, source=args.source, udp=args.udp,
                               torso_height=args.torso_height, odometry=odometry, record=args.record)
        config = load_config(args.config, connect=tuple(args.connect))
    except (ValueError, SessionConfigError) as exc:
        raise UsageError(str(exc)) from None
    stop = threading.Event()
    with stop_on_signals(stop):
        session = open_session(config, args.connect_retry, stop)
        try:
            summary = run_relay(options, session, stop)
        finally:
            session.close()
        print_summary(summary, as_json=True)
    return 0
