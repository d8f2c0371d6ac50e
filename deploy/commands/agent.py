"""`pursuit agent`: one robot's agent process (see `robot_agent.process`).

    pursuit agent --name red --role pursuer --session run-1 --fidelity unicycle
    pursuit agent --name blue --role evader --session run-1 --fidelity lip --connect tcp/10.0.0.5:7447 \\
                  --params my-controller.toml
    pursuit agent --name red --role pursuer --session lab-1 --fidelity mujoco --body lola --velocity 0.1,0

`--body lola`: the body is a NAO through its LoLA bridge (`pursuit nao-bridge`, on a robot or
on `pursuit lola-sim`): the control period is LoLA's 12 ms and the body applies each command
one cycle late, so the gait timing follows the period (`ControllerParams.at_period`) and the
controller reads its references one tick ahead (`walking.actuation_delay`). `--body world`
(the default) is the world's simulated bodies: 10 ms, no delay. `--control-period` and
`--actuation-delay` override either. `--velocity V,W` drives the robot by a given (v, ω) in
place of laws (1)-(2), changed at run time by lines "v w" on the standard input
(`robot_agent.teleop`).

Prints the agent's summary as one JSON line on stdout when it ends (the world went away,
SIGINT or SIGTERM); logs go to stderr.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import tomllib
from pathlib import Path

from deploy.commands.common import add_zenoh_options, check_names, log_to_stderr, print_summary
from deploy.errors import UsageError
from deploy.paths import CLIENT_CONFIG
from messages.runtime import stop_on_signals
from robot_agent.params import ControllerParams, ParamsError
from robot_agent.process import Agent, AgentOptions, run_agent
from robot_agent.teleop import parse_velocity, read_velocities
from world_sim.zenoh_session import SessionConfigError, load_config, open_session


# --body: (control period s, actuation delay ticks).
BODIES = {"world": (0.01, 0), "lola": (0.012, 1)}


def _read_stdin(agent: Agent) -> None:
    """Lines "v w" on the standard input change the driven agent's velocity."""
    read_velocities(sys.stdin, agent.set_velocity, agent.stop)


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
    parser.add_argument("--body", choices=tuple(BODIES), default="world",
                        help="what plays the body: the world's simulated NAO (10 ms, no delay) or a NAO's LoLA "
                             "bridge (12 ms, one cycle of actuation delay); default world")
    parser.add_argument("--control-period", type=float, default=None, metavar="S",
                        help="the body's control period: the gait's timing and --sensor-rate's ticks follow it "
                             "(default: the --body's, 0.01 or 0.012)")
    parser.add_argument("--actuation-delay", type=int, default=None, metavar="TICKS",
                        help="ticks the body applies a command late (mujoco fidelity; default: the --params "
                             "file's walking.actuation_delay if it sets one, else the --body's, 0 or 1)")
    parser.add_argument("--velocity", default=None, metavar="V,W",
                        help="drive by this (v m/s, ω rad/s) instead of laws (1)-(2), asking the world nothing; "
                             "lines 'v w' on the standard input change it")
    parser.add_argument("--status-every", type=int, default=10, metavar="N",
                        help="publish the status every N ticks (default 10: 10 Hz at the 100 Hz control rate)")
    parser.add_argument("--plan-every", type=int, default=5, metavar="N", help="lip: publish the plan every N ticks")
    parser.add_argument("--stay", action="store_true",
                        help="stay when the world goes away, and start over when a world comes back (default: exit)")
    parser.set_defaults(run=run)


def controller_params(args: argparse.Namespace) -> tuple[ControllerParams, float]:
    """The controller's parameters for the body (the file, then the body's period and delay)
    and the control period; a UsageError naming the option or the file's field."""
    period, delay = BODIES[args.body]
    period = period if args.control_period is None else args.control_period
    if not (math.isfinite(period) and period > 0.0):
        raise UsageError(f"--control-period: must be > 0 s, got {period}")
    try:
        params = ControllerParams.from_toml(args.params) if args.params else ControllerParams()
        if args.actuation_delay is not None:
            params = params.with_actuation_delay(args.actuation_delay)
        elif not _sets_actuation_delay(args.params):
            params = params.with_actuation_delay(delay)
        params = params.at_period(period)
    except ParamsError as exc:
        option = "--actuation-delay" if args.actuation_delay is not None and "actuation_delay" in str(exc) else None
        raise UsageError(f"{option}: {exc}" if option else str(exc)) from None
    return params, period


def _sets_actuation_delay(path: Path | None) -> bool:
    """Whether the parameter file ``path`` names walking.actuation_delay (read already)."""
    if path is None:
        return False
    walking = tomllib.loads(path.read_text()).get("walking", {})
    return isinstance(walking, dict) and "actuation_delay" in walking


def run(args: argparse.Namespace) -> int:
    log_to_stderr()
    check_names(name=args.name, session=args.session)
    params, period = controller_params(args)
    velocity = None
    if args.velocity is not None:
        try:
            velocity = parse_velocity(args.velocity, "--velocity")
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    try:
        options = AgentOptions(
            name=args.name, role=args.role, session=args.session, fidelity=args.fidelity, params=params,
            sensor_rate_hz=args.sensor_rate or None, control_period_s=period,
            status_every=args.status_every, plan_every=args.plan_every, velocity=velocity,
            exit_when_world_leaves=not args.stay)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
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
            summary = run_agent(options, opener, stop, on_agent=_read_stdin if velocity is not None else None)
        except SessionConfigError as exc:
            raise UsageError(str(exc)) from None
        print_summary(summary, as_json=True)
    return 0
