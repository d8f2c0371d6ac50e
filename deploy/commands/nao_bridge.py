"""`pursuit nao-bridge`: a NAO v6's body on the wire, with its safety layer (see
`robot_agent.bridge` and robot_agent/bridge/README.md, the page to read before a first run).

    pursuit nao-bridge --robot red --session nao-1 --connect tcp/192.168.1.10:7447      # on the robot
    pursuit nao-bridge --robot red --session nao-1 --socket /tmp/lola-red --lockstep    # against lola-sim
    pursuit nao-bridge --robot red --session nao-1 --check    # never stiffens: prints readings to check signs

This module stays light (no MuJoCo, pinocchio, OSQP, SciPy, Rerun): it runs on the robot.
Prints the bridge's summary as one JSON line on stdout when it ends; logs go to stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import threading
from pathlib import Path

from deploy.commands.common import log_to_stderr
from deploy.errors import UsageError, require_names
from messages.lola import SOCKET_PATH, LolaConfig
from robot_agent.bridge.process import STATUS_EVERY, BridgeOptions, run_bridge
from robot_agent.bridge.safety import SafetySettings
from world_sim.zenoh_session import SessionConfigError, load_config, open_session

DEFAULT_CLIENT_CONFIG = Path(__file__).resolve().parents[1] / "zenoh" / "local-client.json5"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = ("The bridge between a NAO's LoLA socket and the robot's agent over Zenoh: publishes "
                          "sensors/<robot> and body/<robot>, takes command/<robot>, and keeps the robot safe "
                          "(stiffness ramps, watchdog, fall and safe pose, joint limit and speed clamps).")
    parser.add_argument("--robot", required=True, metavar="NAME", help="the robot's name, as its agent knows it")
    parser.add_argument("--session", required=True, metavar="NAME", help="the session name in every key")
    parser.add_argument("--socket", default=SOCKET_PATH, metavar="PATH", help=f"LoLA's socket (default {SOCKET_PATH})")
    parser.add_argument("--config", type=Path, default=DEFAULT_CLIENT_CONFIG, metavar="FILE",
                        help="zenoh JSON5 config (default: deploy/zenoh/local-client.json5)")
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="replace the config's connect endpoints (repeatable)")
    parser.add_argument("--lockstep", action="store_true",
                        help="simulation only: each cycle waits for the agent's answer while it is alive")
    parser.add_argument("--deadline-ms", type=float, default=200.0, metavar="N",
                        help="--lockstep: how long a cycle waits for the agent (default 200)")
    parser.add_argument("--answer-wait-ms", type=float, default=8.0, metavar="N",
                        help="real time: how long after a sensor packet a cycle waits for the agent's answer to it, "
                             "so that the motors get it one cycle later (default 8 of LoLA's 12; 0: never wait, "
                             "commands then reach the motors two cycles on: run the agent with --actuation-delay 2)")
    parser.add_argument("--accelerometer-signs", default=None, metavar="SX,SY,SZ",
                        help="this robot's LoLA accelerometer signs, as --accelerometer-signs=-1,1,-1 (the default; check with --check)")
    parser.add_argument("--gyroscope-signs", default=None, metavar="SX,SY,SZ", help="likewise, as --gyroscope-signs=1,1,1 (the default)")
    parser.add_argument("--battery-order", default=None, metavar="F,F,F,F",
                        help="this robot's Battery fields in order (default charge,status,current,temperature)")
    defaults = SafetySettings()
    parser.add_argument("--fall-tilt", type=float, default=math.degrees(defaults.fall_tilt), metavar="DEG",
                        help=f"torso tilt that is a fall (default {math.degrees(defaults.fall_tilt):g})")
    parser.add_argument("--watchdog", type=float, default=defaults.watchdog_s, metavar="S",
                        help=f"no command on time this long: safe stop (default {defaults.watchdog_s:g})")
    parser.add_argument("--ramp", type=float, default=defaults.ramp_up_s, metavar="S",
                        help=f"stiffness ramp up and down (default {defaults.ramp_up_s:g})")
    parser.add_argument("--safe-stiffness", type=float, default=defaults.safe_stiffness, metavar="S",
                        help=f"of the safe pose (default {defaults.safe_stiffness:g})")
    parser.add_argument("--no-foot-check", action="store_true",
                        help="no fall from lost foot force (a robot on a hanger, lifted and set down)")
    parser.add_argument("--check", action="store_true",
                        help="never stiffen: print the converted readings twice a second (once-per-robot checks)")
    parser.add_argument("--status-every", type=int, default=STATUS_EVERY, metavar="N",
                        help=f"publish the body status every N cycles (default {STATUS_EVERY}), and on every change")
    parser.add_argument("--connect-timeout", type=float, default=10.0, metavar="S",
                        help="keep trying LoLA's socket and the router for S seconds")
    parser.set_defaults(run=run)


def options_from(args: argparse.Namespace) -> BridgeOptions:
    require_names({"--robot": args.robot, "--session": args.session})
    try:
        lola = LolaConfig.parse(args.accelerometer_signs, args.battery_order, args.gyroscope_signs)
        safety = SafetySettings(fall_tilt=math.radians(args.fall_tilt), watchdog_s=args.watchdog,
                                ramp_up_s=args.ramp, ramp_down_s=args.ramp, safe_stiffness=args.safe_stiffness,
                                foot_check=not args.no_foot_check)
        return BridgeOptions(robot=args.robot, session=args.session, socket_path=args.socket, lola=lola,
                             safety=safety, lockstep=args.lockstep, deadline_s=args.deadline_ms / 1e3,
                            answer_wait_s=args.answer_wait_ms / 1e3,
                             status_every=args.status_every, connect_timeout_s=args.connect_timeout, check=args.check)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    log_to_stderr()
    options = options_from(args)
    try:
        config = load_config(args.config, connect=tuple(args.connect))
    except SessionConfigError as exc:
        raise UsageError(str(exc)) from None

    def opener(stop: threading.Event):
        return open_session(config, args.connect_timeout, stop)

    try:
        summary = run_bridge(options, opener)
    except SessionConfigError as exc:
        raise UsageError(str(exc)) from None
    print(json.dumps(summary), flush=True)
    return 0 if summary.get("error") is None else 1
