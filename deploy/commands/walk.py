"""`pursuit walk`: one NAO walking in MuJoCo, the agent's walking controller in this process
(see `deploy.mujoco_walker`), judged against ground truth.

    pursuit walk --vx 0.1 --omega 0.15 --duration 30 --json
    pursuit walk --scene wall-walk --vx 0.1 --duration 20 --json
    pursuit walk --push 4.0,15,0 --push 8.0,0,-10 --json          # t, forward N, left N [, s]
    pursuit walk --torso-com 0.02,0,0 --mass-scale 1.1 --json      # the simulated robot only

The command holds still for `--start` seconds, then walks (v, ω) until `--stop` (default:
the end), then stands. Prints a summary (one JSON object with --json).
"""

from __future__ import annotations

import argparse
import math

from deploy.commands.common import print_summary
from deploy.errors import UsageError
from deploy.mujoco_walker import MujocoWalker, Perturbation, Push, Segment, single_robot_scenario
from robot_agent.params import ControllerParams, ParamsError


def _floats(text: str, counts: tuple[int, ...], what: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if len(values) not in counts or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return values


def parse_push(text: str) -> Push:
    values = _floats(text, (3, 4), "T,FORWARD,LEFT[,DURATION] (s, N, N, s)")
    if values[0] < 0 or (len(values) == 4 and values[3] <= 0):
        raise argparse.ArgumentTypeError(f"push time must be >= 0 and duration > 0, got {text!r}")
    return Push(*values)


def parse_vector(text: str) -> tuple[float, float, float]:
    return _floats(text, (3,), "DX,DY,DZ in metres")  # type: ignore[return-value]


def add_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--vx", type=float, default=0.1, help="driving velocity v, m/s (negative: backwards)")
    parser.add_argument("--omega", type=float, default=0.15, help="steering velocity ω, rad/s")
    parser.add_argument("--duration", type=float, default=30.0, help="simulated seconds")
    parser.add_argument("--start", type=float, default=1.0, help="seconds standing before the walk starts")
    parser.add_argument("--stop", type=float, default=None, help="time at which to stop walking and stand (s)")
    parser.add_argument("--scene", metavar="NAME|PATH", help="a scenario TOML (its first robot and its obstacles), "
                        "or the name of one under deploy/scenarios (e.g. wall-walk)")
    parser.add_argument("--params", metavar="FILE", help="controller parameters (TOML) over the scene's [controller]")
    parser.add_argument("--push", type=parse_push, action="append", default=[], metavar="T,FWD,LEFT[,DUR]",
                        help="push the torso: at T s, forward and left force (N) in its heading frame, "
                             "for DUR s (default 0.1); repeatable")
    parser.add_argument("--torso-com", type=parse_vector, default=(0.0, 0.0, 0.0), metavar="DX,DY,DZ",
                        help="move the simulated torso's centre of mass (m); the controller keeps its model")
    parser.add_argument("--mass-scale", type=float, default=1.0, help="scale every simulated link mass")
    parser.add_argument("--mass-noise", type=float, default=0.0,
                        help="also scale each simulated link mass by 1 + U(-x, x)")
    parser.add_argument("--seed", type=int, default=0, help="seed of --mass-noise")
    parser.add_argument("--dcm-gain", type=float, default=None,
                        help="per-tick gain of the MPC's DCM correction (0: MPC open loop)")
    parser.add_argument("--viewer", action="store_true", help="show MuJoCo's passive viewer (needs a display)")


def build_walker(args: argparse.Namespace) -> MujocoWalker:
    if args.duration <= 0:
        raise UsageError("--duration must be > 0")
    if not args.mass_scale > 0 or not 0 <= args.mass_noise < 1:
        raise UsageError("--mass-scale must be > 0 and --mass-noise in [0, 1)")
    if args.scene:
        # Imports zenoh (the world process): only when a scene is asked for.
        from deploy.commands.world import controller_params, find_scenario, resolve_scenario

        path = find_scenario(args.scene)
        scenario = resolve_scenario(str(path))
        params = controller_params(scenario, path)
    else:
        scenario = single_robot_scenario()
        params = ControllerParams()
    try:
        if args.params:
            params = params.with_toml(args.params)
        if args.dcm_gain is not None:  # the command line over the files
            params = params.with_overrides({"walking": {"correction": {"gain": args.dcm_gain}}}, "--dcm-gain")
    except ParamsError as exc:
        raise UsageError(str(exc)) from None
    perturbation = Perturbation(tuple(args.torso_com), args.mass_scale, args.mass_noise, args.seed)
    return MujocoWalker(scenario, params, perturbation, tuple(args.push))


def segments(args: argparse.Namespace) -> tuple[Segment, ...]:
    plan = [Segment(0.0, 0.0, 0.0), Segment(max(args.start, 0.0), args.vx, args.omega)]
    if args.stop is not None:
        plan.append(Segment(args.stop, 0.0, 0.0))
    return tuple(plan)


def run(args: argparse.Namespace) -> int:
    walker = build_walker(args)
    if args.viewer:
        _run_with_viewer(walker, args)
    else:
        walker.run(segments(args), args.duration)
    summary = walker.summary()
    summary["command"] = {"v": args.vx, "omega": args.omega, "start_s": args.start, "stop_s": args.stop}
    print_summary(summary, args.json)
    return 0


def _run_with_viewer(walker: MujocoWalker, args: argparse.Namespace) -> None:
    import time

    import mujoco.viewer

    with mujoco.viewer.launch_passive(walker.world.model, walker.world.data) as viewer:
        dt = walker.scenario.control_period_s
        start = time.perf_counter()
        plan = segments(args)
        for k in range(round(args.duration / dt)):
            walker.step(walker.command_at(plan, k * dt))
            viewer.sync()
            lag = (k + 1) * dt - (time.perf_counter() - start)
            if lag > 0:
                time.sleep(lag)
            if walker.log.fell is not None or not viewer.is_running():
                break


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = __doc__.split("\n\n")[0]
    add_options(parser)
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    parser.set_defaults(run=run)
