"""`pursuit agent`: one robot's agent process (see `robot_agent.process`).

    pursuit agent --name red --role pursuer --session run-1 --fidelity unicycle
    pursuit agent --name blue --role evader --session run-1 --fidelity lip --connect tcp/10.0.0.5:7447 \\
                  --params my-controller.toml

Prints the agent's summary as one JSON line on stdout when it ends (the world went away,
SIGINT or SIGTERM); logs go to stderr.
"""

from __future__ import annotations

import argparse
import threading
from pathlib import Path

from deploy.commands.common import add_zenoh_options, check_names, log_to_stderr, print_summary
from deploy.errors import UsageError
from deploy.paths import CLIENT_CONFIG
from messages.runtime import stop_on_signals
from robot_agent.params import ControllerParams, ParamsError
from robot_agent.process import AgentOptions, run_agent
from world_sim.zenoh_session import SessionConfigError, load_config, open_session


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = ("One robot's controller as its own process: reads only its own body's sensors and "
        "its own sensing queries, commands its body, publishes its plan and status.")
    parser.add_argument("--name", required=True, metavar="ROBOT", help="the robot, as the scenario names it")
    parser.add_argument("--role", required=True, choices=("pursuer", "evader"))
    parser.add_argument("--session", required=True, metavar="NAME", help="the session name in every key")
    add_zenoh_options(parser, CLIENT_CONFIG)
    parser.add_argument("--fidelity", required=True, choices=("unicycle", "lip", "mujoco"),
                        help="what body the world simulates: the agent runs the layers that body needs")
    parser.add_argument("--params", type=Path, default=None, metavar="FILE",
                        help="controller parameters (TOML, tables as robot_agent.params) over the defaults")
    parser.add_argument("--sensor-rate", type=float, default=50.0, metavar="HZ",
                        help="exteroception (line of sight, closest obstacle) rate; 0: every tick (default 50)")
    parser.add_argument("--control-period", type=float, default=0.01, metavar="S",
                        help="the world's control period, to turn --sensor-rate into ticks (default 0.01)")
    parser.add_argument("--status-every", type=int, default=10, metavar="N",
                        help="publish the status every N ticks (default 10: 10 Hz at the 100 Hz control rate)")
    parser.add_argument("--plan-every", type=int, default=5, metavar="N", help="lip: publish the plan every N ticks")
    parser.add_argument("--stay", action="store_true",
                        help="stay when the world goes away, and start over when a world comes back (default: exit)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    log_to_stderr()
    check_names(name=args.name, session=args.session)
    try:
        params = ControllerParams.from_toml(args.params) if args.params else ControllerParams()
    except ParamsError as exc:
        raise UsageError(str(exc)) from None
    try:
        options = AgentOptions(
            name=args.name, role=args.role, session=args.session, fidelity=args.fidelity, params=params,
            sensor_rate_hz=args.sensor_rate or None, control_period_s=args.control_period,
            status_every=args.status_every, plan_every=args.plan_every, exit_when_world_leaves=not args.stay)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.fidelity in ("lip", "mujoco") and abs(params.mpc.delta - args.control_period) > 1e-9:
        raise UsageError(f"--params: mpc.delta {params.mpc.delta} differs from the control period {args.control_period}")
    try:
        config = load_config(args.config, connect=tuple(args.connect))
    except SessionConfigError as exc:
        raise UsageError(str(exc)) from None

    def opener(stop: threading.Event):
        return open_session(config, args.connect_retry, stop)

    stop = threading.Event()
    # Held until the summary is out: a SIGTERM right after the episode must not kill the
    # process mid-print (run_agent installs its own handlers inside these).
    with stop_on_signals(stop):
        try:
            summary = run_agent(options, opener, stop)
        except SessionConfigError as exc:
            raise UsageError(str(exc)) from None
        print_summary(summary, as_json=True)
    return 0
