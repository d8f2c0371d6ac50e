"""`pursuit lola-sim`: a MuJoCo NAO behind a LoLA socket (see `world_sim.lola_sim`).

    pursuit lola-sim --robot red --session nao-1 --socket /tmp/lola-red            # real time
    pursuit lola-sim --robot red --session nao-1 --socket /tmp/lola-red --lockstep --trace runs/red.npz
    pursuit lola-sim --robot red --session nao-1 --hang 0.45 --start-stiffness 0    # on a hanger, limp

Prints its summary as one JSON line on stdout when it ends; logs go to stderr.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from deploy.commands.world import resolve_scenario
from deploy.commands.common import log_to_stderr
from deploy.errors import UsageError, require_names
from messages.lola import SOCKET_PATH, LolaConfig
from world_sim.lola_body import DEFAULT_PUSH_S, Press, Push, SensorNoise
from world_sim.lola_sim import LolaSimOptions, run_lola_sim
from world_sim.zenoh_session import SessionConfigError

DEFAULT_CLIENT_CONFIG = Path(__file__).resolve().parents[1] / "zenoh" / "local-client.json5"
_NOISE_FLAGS = {  # flag: SensorNoise field
    "--encoder-resolution": "encoder_resolution", "--gyro-noise": "gyro_noise", "--gyro-bias": "gyro_bias",
    "--accel-noise": "accel_noise", "--accel-bias": "accel_bias", "--angle-noise": "angle_noise",
    "--angle-bias": "angle_bias", "--fsr-noise": "fsr_noise_kg", "--fsr-scale-error": "fsr_scale_error",
}


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = ("A simulated NAO v6 that serves LoLA's Unix socket from MuJoCo, at LoLA's 12 ms "
                          "cycle, with the real robot's delay and sensor imperfections; publishes its ground "
                          "truth pose on pose/<robot>.")
    parser.add_argument("--robot", required=True, metavar="NAME", help="the robot's name (in the pose key)")
    parser.add_argument("--session", required=True, metavar="NAME", help="the session name in every key")
    parser.add_argument("--socket", default=SOCKET_PATH, metavar="PATH", help=f"the socket to serve (default {SOCKET_PATH})")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--realtime", dest="clock", action="store_const", const="realtime",
                      help="a cycle every 12 ms whatever the client does (default)")
    mode.add_argument("--lockstep", dest="clock", action="store_const", const="lockstep",
                      help="each cycle waits for the client's answer: deterministic, for tests")
    parser.set_defaults(clock="realtime")
    parser.add_argument("--scenario", default=None, metavar="NAME|PATH",
                        help="obstacles and the robot's start pose (the robot named --robot, else the origin)")
    parser.add_argument("--seed", type=int, default=0, metavar="N", help="of the sensor noise and biases")
    parser.add_argument("--ideal-sensors", action="store_true", help="no quantisation, noise, bias or scale error")
    defaults = SensorNoise()
    for flag, name in _NOISE_FLAGS.items():
        parser.add_argument(flag, type=float, default=None, metavar="X",
                            help=f"SensorNoise.{name} (default {getattr(defaults, name):g})")
    parser.add_argument("--accelerometer-signs", default=None, metavar="SX,SY,SZ",
                        help="LoLA value = sign × specific force, per axis, as --accelerometer-signs=-1,1,-1 (the default)")
    parser.add_argument("--battery-order", default=None, metavar="F,F,F,F",
                        help="the Battery array's fields in order (default charge,status,current,temperature)")
    parser.add_argument("--start-stiffness", type=float, default=1.0, metavar="S",
                        help="stiffness in force before the first actuator packet (default 1: standing held)")
    parser.add_argument("--hang", type=float, default=None, metavar="HEIGHT",
                        help="hold the torso on a hanger at HEIGHT m (feet off the floor above ~0.36)")
    parser.add_argument("--push", action="append", default=[], metavar="T,FX,FY[,DUR]",
                        help=f"push the torso at sim time T s with (FX, FY) N for DUR s (default {DEFAULT_PUSH_S})")
    parser.add_argument("--press-chest", action="append", default=[], metavar="T[,DUR]",
                        help="press the chest button at sim time T s for DUR s (default 0.3)")
    parser.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S s of simulated time")
    parser.add_argument("--answer-timeout", type=float, default=10.0, metavar="S",
                        help="lockstep: how long a cycle waits for the client (default 10)")
    parser.add_argument("--pose-every", type=int, default=1, metavar="N",
                        help="publish the ground-truth pose every N cycles (default 1: 83 Hz)")
    parser.add_argument("--no-pose", action="store_true",
                        help="publish no pose (another source, e.g. the robot's odometry, has pose/<robot>)")
    parser.add_argument("--trace", type=Path, default=None, metavar="FILE.npz", help="write every cycle's truth at the end")
    parser.add_argument("--exit-when-client-leaves", action="store_true", help="stop when the client disconnects")
    parser.add_argument("--config", type=Path, default=DEFAULT_CLIENT_CONFIG, metavar="FILE",
                        help="zenoh JSON5 config (default: deploy/zenoh/local-client.json5)")
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="replace the config's connect endpoints (repeatable)")
    parser.set_defaults(run=run)


def _floats(flag: str, text: str, least: int, most: int) -> list[float]:
    try:
        values = [float(part) for part in text.split(",")]
    except ValueError:
        raise UsageError(f"{flag} {text!r}: expected numbers separated by commas") from None
    if not least <= len(values) <= most:
        raise UsageError(f"{flag} {text!r}: expected {least} to {most} numbers")
    return values


def options_from(args: argparse.Namespace) -> LolaSimOptions:
    require_names({"--robot": args.robot, "--session": args.session})
    pushes = []
    for text in args.push:
        t, fx, fy, *rest = _floats("--push", text, 3, 4)
        pushes.append(Push(t, (fx, fy), *rest))
    presses = [Press(*_floats("--press-chest", text, 1, 2)) for text in args.press_chest]
    try:
        noise = SensorNoise.ideal() if args.ideal_sensors else SensorNoise()
        changes = {name: getattr(args, flag[2:].replace("-", "_")) for flag, name in _NOISE_FLAGS.items()}
        noise = SensorNoise(**{**vars(noise), **{k: v for k, v in changes.items() if v is not None}})
        lola = LolaConfig.parse(args.accelerometer_signs, args.battery_order)
        return LolaSimOptions(
            robot=args.robot, session=args.session, socket_path=args.socket, clock=args.clock,
            scenario=resolve_scenario(args.scenario) if args.scenario else None, seed=args.seed, noise=noise,
            lola=lola, start_stiffness=args.start_stiffness, hang_height=args.hang, pushes=tuple(pushes),
            presses=tuple(presses), duration_s=args.duration, answer_timeout_s=args.answer_timeout,
            pose_every=args.pose_every, publish_pose=not args.no_pose, trace=args.trace, exit_when_client_leaves=args.exit_when_client_leaves,
            config=args.config, connect=tuple(args.connect))
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    log_to_stderr()
    options = options_from(args)
    try:
        summary = run_lola_sim(options)
    except (SessionConfigError, OSError) as exc:
        raise UsageError(str(exc)) from None
    print(json.dumps(summary), flush=True)
    return 0
