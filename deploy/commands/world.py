"""`pursuit world`: run the world process (MuJoCo, sensing oracle, episode) for one session.

    pursuit world --scenario cylinder --session run-1
    pursuit world --scenario path/to/my.toml --session run-1 --connect tcp/10.0.0.5:7447 --realtime

Also runnable without the full CLI: `python -m deploy.commands.world --scenario ...`.
Prints the episode's summary as one JSON line on stdout; logs go to stderr.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from deploy.commands.common import add_zenoh_options, check_names, log_to_stderr, print_summary
from deploy.errors import UsageError
from deploy.paths import CLIENT_CONFIG, SCENARIO_DIR
from robot_agent.params import ControllerParams, ParamsError
from world_sim.clock import MAX_DELAY_TICKS
from world_sim.process import MAX_PROGRESS_EVERY, PROGRESS_EVERY, WorldOptions, check_progress_every, run_world
from world_sim.scenario import Scenario, ScenarioError, load_scenario
from world_sim.zenoh_session import SessionConfigError


def find_scenario(name_or_path: str) -> Path:
    """A scenario file: an existing path as given, else a shipped scenario's name
    (``cylinder`` is ``deploy/scenarios/cylinder.toml``)."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    shipped = SCENARIO_DIR / f"{name_or_path}.toml"
    if "/" not in name_or_path and path.suffix == "" and shipped.is_file():
        return shipped
    known = ", ".join(sorted(p.stem for p in SCENARIO_DIR.glob("*.toml")))
    raise UsageError(f"no scenario {name_or_path!r}: not a file, nor a shipped scenario ({known})")


def resolve_scenario(name_or_path: str) -> Scenario:
    """The scenario, checked whole before any process starts: its own fields, and its
    [controller] table as the agents will read it (the world never reads that table)."""
    path = find_scenario(name_or_path)
    try:
        scenario = load_scenario(path)
    except ScenarioError as exc:
        raise UsageError(str(exc)) from None
    controller_params(scenario, path)
    return scenario


def controller_params(scenario: Scenario, path: Path | str) -> ControllerParams:
    """The agents' parameters from the scenario's [controller] table; a bad table is a
    UsageError naming the file and the field."""
    try:
        return ControllerParams.from_mapping(dict(scenario.controller), f"{path} [controller]")
    except ParamsError as exc:
        raise UsageError(str(exc)) from None


def with_overrides(scenario: Scenario, seed: int | None, duration: float | None) -> Scenario:
    """The scenario with the command line's --seed and --duration, when given."""
    try:
        if seed is not None:
            scenario = scenario.with_seed(seed)
        if duration is not None:
            scenario = scenario.with_duration(duration)
    except ScenarioError as exc:
        raise UsageError(f"--seed/--duration: {exc}") from None
    return scenario


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = ("Simulate the scenario's robots and obstacles for one session: publish each robot's "
        "proprioception, apply its joint commands, answer its sensing queries, publish the "
        "ground truth and the episode's events.")
    parser.add_argument("--scenario", required=True, metavar="NAME|PATH",
                        help="a TOML file, or the name of one under deploy/scenarios")
    parser.add_argument("--session", required=True, metavar="NAME", help="the session name in every key")
    add_zenoh_options(parser, CLIENT_CONFIG, listen=True)
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", dest="clock", action="store_const", const="lockstep",
                      help="each tick waits for every robot's command, up to the deadline (default)")
    mode.add_argument("--realtime", dest="clock", action="store_const", const="realtime",
                      help="keep to the wall clock and use each robot's newest command")
    parser.set_defaults(clock="lockstep")
    parser.add_argument("--deadline-ms", type=float, default=100.0, metavar="N",
                        help="lockstep: how long a tick waits for the commands (default 100)")
    parser.add_argument("--pose-deadline-ms", type=float, default=None, metavar="N",
                        help="lockstep: how long a tick waits for the external robots' poses (default: --deadline-ms)")
    parser.add_argument("--actuation-delay", type=int, default=0, metavar="TICKS",
                        help="the simulated bodies apply each command this many ticks after the sensors it answers, "
                             "as a NAO through LoLA does (1); in real time the agents then have that many more "
                             "periods to answer. Start the agents with the same --actuation-delay (default 0)")
    parser.add_argument("--seed", type=int, default=None, metavar="N", help="replace the scenario's seed")
    parser.add_argument("--duration", type=float, default=None, metavar="S", help="replace the scenario's duration")
    parser.add_argument("--wait-recorder", action="store_true",
                        help="before tick 0 also wait (up to --wait-agents) for a recorder, so it misses nothing")
    parser.add_argument("--wait-agents", type=float, default=30.0, metavar="S",
                        help="wait up to S seconds for every robot's agent before tick 0 (0: start at once)")
    parser.add_argument("--fidelity", choices=("mujoco", "unicycle", "lip"), default="mujoco",
                        help="what simulates the robots: MuJoCo NAOs (default), unicycles, or LIPs with kinematic feet")
    parser.add_argument("--tracks", type=Path, default=None, metavar="FILE.npz",
                        help="at the end, write the ground truth's track (every world state's robot poses) here")
    parser.add_argument("--state-every", type=int, default=1, metavar="N",
                        help="publish the ground truth every N-th tick (default 1)")
    parser.add_argument("--progress-every", type=int, default=PROGRESS_EVERY, metavar="N",
                        help=f"publish the progress (world/progress) every N-th tick and at the last, N from 1 to "
                             f"{MAX_PROGRESS_EVERY} (default {PROGRESS_EVERY})")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    log_to_stderr()
    check_names(session=args.session)
    if not args.deadline_ms > 0:
        raise UsageError("--deadline-ms must be positive")
    if args.pose_deadline_ms is not None and not args.pose_deadline_ms > 0:
        raise UsageError("--pose-deadline-ms must be positive")
    if args.state_every < 1:
        raise UsageError("--state-every must be at least 1")
    try:
        check_progress_every(args.progress_every)
    except ValueError as exc:
        raise UsageError(f"--progress-every: {exc}") from None
    if not 0 <= args.actuation_delay <= MAX_DELAY_TICKS:
        raise UsageError(f"--actuation-delay must be 0 to {MAX_DELAY_TICKS} ticks")
    scenario = with_overrides(resolve_scenario(args.scenario), args.seed, args.duration)
    options = WorldOptions(
        scenario=scenario, session=args.session, config=args.config, connect=tuple(args.connect),
        listen=tuple(args.listen), clock=args.clock, deadline_s=args.deadline_ms / 1e3,
        pose_deadline_s=None if args.pose_deadline_ms is None else args.pose_deadline_ms / 1e3,
        wait_agents_s=args.wait_agents, wait_recorder=args.wait_recorder, state_every=args.state_every,
        progress_every=args.progress_every, actuation_delay=args.actuation_delay,
        fidelity=args.fidelity, connect_retry_s=args.connect_retry, tracks=args.tracks)
    try:
        summary = run_world(options)
    except SessionConfigError as exc:
        raise UsageError(str(exc)) from None
    print_summary(summary, as_json=True)
    return 0
