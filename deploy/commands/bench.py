"""`pursuit bench TARGET`: timing benchmarks with JSON output (medians and p99 of one run),
and the mutation score of the control core (`bench mutation`, minutes per module).

Speed is measured here, never asserted in tests: the machines are shared and noisy."""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

from deploy.errors import UsageError
from deploy.lip_walker import Cylinder, LipWalker
from deploy.recording import live
from messages.runtime import percentiles
from robot_agent.params import ControllerParams
from robot_agent.velocity import VelocityCommand

GAIT_WARMUP = 50


def _gait_run(params: ControllerParams, ticks: int) -> tuple[LipWalker, float]:
    walker = LipWalker(params, "pursuer", (Cylinder(0.9, 0.55, 0.2),))
    command = VelocityCommand(0.1, 0.15, 0.0, False)
    start = time.perf_counter()
    for _ in range(ticks + GAIT_WARMUP):
        walker.tick(command)
    return walker, time.perf_counter() - start


def _gait_figures(walker: LipWalker) -> dict:
    log = walker.log
    return {
        "footstep_qp_ms": percentiles(log.footstep_ms[GAIT_WARMUP:]),
        "mpc_update_solve_ms": percentiles(log.mpc_ms[GAIT_WARMUP:]),
        "core_tick_ms": percentiles(log.tick_ms[GAIT_WARMUP:]),
        "qp_fallbacks": walker.gait.stats.fallbacks,
        "qp_inexact": walker.gait.stats.inexact,
        "max_zmp_violation_m": max(log.zmp_violation[GAIT_WARMUP:], default=0.0),
        "min_footstep_clearance_m": min(
            (walker.obstacles[0].closest_point([f.x, f.y])[1] for f in log.footsteps), default=None
        ),
    }


def bench_gait(ticks: int) -> dict:
    """A turning walk that passes near an obstacle: footstep QP, MPC update + solve, and
    the whole core tick, per tick; with the default ZMP blocking and, in the same run for
    the ratio, with the paper's unblocked problem (`mpc.zmp_block = delta`)."""
    blocked, wall = _gait_run(ControllerParams(), ticks)
    figures = _gait_figures(blocked)
    delta = blocked.gait.params.mpc.delta
    unblocked, _ = _gait_run(ControllerParams.from_mapping({"mpc": {"zmp_block": delta}}), ticks)
    reference = _gait_figures(unblocked)
    return {
        "benchmark": "gait",
        "ticks": ticks,
        "scenario": "LIP walker, v=0.1 m/s, omega=0.15 rad/s, cylinder r=0.2 m at (0.9, 0.55)",
        **figures,
        "unblocked": reference,
        "mpc_speedup_p50": reference["mpc_update_solve_ms"]["p50"] / figures["mpc_update_solve_ms"]["p50"],
        "wall_s": wall,
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "processor": platform.machine()},
    }


def bench_record(ticks: int, view: str | None = None) -> dict:
    """The recorder's cost per message at the full rate of two robots: every tick one world
    state (with link poses) and per robot one proprioception, command, plan and status,
    decoded and logged into a .rrd file exactly as `pursuit record` does (without Zenoh,
    whose share is a queue put per sample), and streamed live into the viewer at ``view``
    too if given. The drawings are buffered rows sent in batches
    (deploy.recording.columns), so a message's time is its decode and drawing, plus, for
    the one that fills the buffer, the send; the CPU per tick counts every thread of the
    process (Rerun encodes and writes in its own) from the first timed message through the
    last row sent and the file flushed."""
    from collections import defaultdict

    import rerun as rr

    from deploy.recording import live, synthetic
    from deploy.recording.recorder import APP_ID, SessionLog
    from deploy.recording.scene import blueprint
    from messages.keys import Keys

    warmup = 20
    messages = list(synthetic.messages("bench", ticks + warmup))
    keys = Keys("bench")
    by_kind: dict[str, list[float]] = defaultdict(list)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.rrd"
        rec = rr.RecordingStream(APP_ID)
        live.open_sinks(rec, out, view, blueprint())
        book = SessionLog(rec, keys, live=view is not None)
        per_message = []
        states = [i for i, (key, _) in enumerate(messages) if key == keys.world_state()]
        first_timed = states[warmup]  # after the episode, the styles and the first ticks
        start = cpu_start = main_start = None
        for i, (key, payload) in enumerate(messages):
            if i == first_timed:
                book.flush()
                rec.flush()
                start, cpu_start, main_start = time.perf_counter(), time.process_time(), time.thread_time()
            t0 = time.perf_counter()
            book.sample(key, payload)
            dt = time.perf_counter() - t0
            if start is not None:
                per_message.append(dt)
                by_kind[keys.parse(key).kind.value].append(dt)
        t0 = time.perf_counter()
        book.flush()  # the rows still buffered: part of the work of the timed ticks
        last_send_s = time.perf_counter() - t0
        wall = time.perf_counter() - start
        main_cpu = time.thread_time() - main_start
        t0 = time.perf_counter()
        rec.flush()
        flush_s = time.perf_counter() - t0
        cpu = time.process_time() - cpu_start
        live.close(rec, view)
        size = out.stat().st_size
    n = len(per_message)
    return {
        "benchmark": "record",
        "ticks": ticks,
        "scenario": ("2 robots (25 links, 27 geoms each) at 100 Hz: per tick 1 world state + 2 x (sensors, command, plan, "
                     "status), and the world's progress every 10th tick"),
        "live_view": view is not None,
        "messages": n,
        "messages_per_s": round(n / wall, 1),
        "ticks_per_s": round(ticks / wall, 1),  # the ticks timed: from the first timed world state on
        "realtime_factor": round(ticks / wall * synthetic.PERIOD, 2),
        "per_message_us": percentiles(per_message, scale=1e6),
        "per_kind_us": {kind: percentiles(values, scale=1e6) for kind, values in sorted(by_kind.items())},
        "mean_message_us": round(1e6 * sum(per_message) / n, 1),
        "cpu_per_tick_us": round(1e6 * cpu / ticks, 1),
        "main_thread_cpu_per_tick_us": round(1e6 * main_cpu / ticks, 1),
        "last_send_s": round(last_send_s, 3),
        "final_flush_s": round(flush_s, 3),
        "rrd_bytes_per_tick": round(size / (ticks + warmup)),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "processor": platform.machine()},
    }


def bench_walk(ticks: int) -> dict:
    """One NAO in MuJoCo walking a turn (v = 0.1 m/s, ω = 0.15 rad/s) with the walking
    controller in-process (`deploy.mujoco_walker`): per tick the kinematic controller's step,
    the whole controller tick (estimator + footstep QP + MPC + kinematic control + servo
    compensation), and the physics' real-time factor (10 ms of MuJoCo at 2 ms steps)."""
    from deploy.mujoco_walker import MujocoWalker, Segment

    warmup = 100  # the first second: standing, then the first steps
    walker = MujocoWalker()
    start = time.perf_counter()
    walker.run((Segment(0.0, 0.0, 0.0), Segment(0.5, 0.1, 0.15)), (ticks + warmup) * walker.scenario.control_period_s)
    wall = time.perf_counter() - start
    log = walker.log
    physics_s = sum(log.physics_ms[warmup:]) / 1e3
    sim_s = len(log.physics_ms[warmup:]) * walker.scenario.control_period_s
    return {
        "benchmark": "walk",
        "ticks": ticks,
        "scenario": "MuJoCo, one NAO, v=0.1 m/s, omega=0.15 rad/s, controller in-process",
        "fell": log.fell is not None,
        "kinematic_control_ms": percentiles(log.kinematics_ms[warmup:]),
        "compensation_ms": percentiles(log.compensation_ms[warmup:]),
        "estimator_ms": percentiles(log.estimator_ms[warmup:]),
        "gait_ms": percentiles(log.gait_ms[warmup:]),
        "controller_tick_ms": percentiles(log.tick_ms[warmup:]),
        "physics_tick_ms": percentiles(log.physics_ms[warmup:]),
        "physics_real_time_factor": sim_s / physics_s if physics_s > 0 else None,
        "loop_real_time_factor": walker.sim_s / walker.wall_s if walker.wall_s > 0 else None,
        "qp_fallbacks": int(sum(1 for f in log.fallback[warmup:] if f)),
        "wall_s": wall,
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "processor": platform.machine()},
    }


def bench_system(ticks: int) -> dict:
    """The distributed runtime end to end (`deploy.bench_system`): world→agent→world tick
    latency, and the real-time factor of lockstep runs with the recorder for 2, 4 and 8
    robots, in the secure star and, for two robots, the open star and peers beside it; each
    run ``ticks`` control ticks long, at most 1000 (10 s)."""
    from deploy.bench_system import bench_system as run_system

    return run_system(ticks)


def bench_bridge(ticks: int) -> dict:
    """The NAO bridge's cycle, packet in to packet out, and its CPU per cycle, at LoLA's
    real-time pace against `pursuit lola-sim` (`deploy.bench_bridge`); ``ticks`` cycles."""
    from deploy.bench_bridge import bench_bridge as run_bridge

    return run_bridge(ticks)


def bench_mutation(modules: tuple[str, ...] | None, rerun: bool, jobs: int) -> dict:
    """Mutation scores of the control core and the sensing oracle (`deploy.mutation`): per
    module killed, survived, timeout and the score, with the survivors' names."""
    from deploy.mutation import bench_mutation as run_mutation

    return run_mutation(modules, run=rerun, max_children=jobs)


def bench_agent(ticks: int) -> dict:
    """The real agent's CPU per tick, all in (Zenoh's threads included), at LoLA's 12 ms
    through `pursuit nao-bridge` and `pursuit lola-sim` in real time, against the controller's
    own tick in-process (`deploy.bench_agent`); ``ticks`` cycles."""
    from deploy.bench_agent import bench_agent as run_agent

    return run_agent(ticks)


def bench_soak(minutes: float, fidelity: str) -> dict:
    """A real-time run of two robots ``minutes`` long with the recorder (`deploy.bench_soak`):
    every process's memory over the run (its slope), the missed commands, whether the
    recording is complete and verifies."""
    from deploy.bench_soak import bench_soak as run_soak

    return run_soak(minutes, fidelity)


def bench_realtime(seconds: float, pairs: int) -> dict:
    """Two NAOs in real time with the recorder, their bodies one tick late (as LoLA) and
    prompt in turn, ``pairs`` pairs of ``seconds`` each, then four LIP walkers
    (`deploy.bench_realtime`): missed commands, round trips, the recording's completeness."""
    from deploy.bench_realtime import bench_realtime as run_realtime

    return run_realtime(seconds, pairs)


def bench_inprocess(ticks: int, repeat: int = 1) -> dict:
    """The in-process runner against the distributed lockstep run (`deploy.bench_inprocess`):
    per run the command's wall time, its CPU time and the episode's wall time, and their
    ratios, at lip (``ticks`` ticks) and mujoco (at most 500), on the same scenario and seed."""
    from deploy.bench_inprocess import bench_inprocess as run_inprocess

    return run_inprocess(ticks, repeat)


BENCHMARKS = {"gait": bench_gait, "record": bench_record, "walk": bench_walk, "system": bench_system,
              "bridge": bench_bridge, "agent": bench_agent, "mutation": bench_mutation, "soak": bench_soak,
              "inprocess": bench_inprocess, "realtime": bench_realtime}


def run(args: argparse.Namespace) -> int:
    if args.target != "mutation" and (args.module or args.results_only or args.jobs != 1):
        raise UsageError("--module, --results-only and --jobs belong to `bench mutation`")
    if args.view is not None and args.target != "record":
        raise UsageError("--view: only the record benchmark streams into a viewer")
    if args.target == "mutation":
        result = bench_mutation(tuple(args.module) or None, not args.results_only, args.jobs)
    elif args.target == "soak":
        minutes = 10.0 if args.minutes is None else args.minutes
        if not minutes > 0:
            raise UsageError(f"--minutes: must be positive, got {minutes!r}")
        result = bench_soak(minutes, args.fidelity)
    elif args.target == "realtime":
        minutes = 1.0 if args.minutes is None else args.minutes
        if not minutes > 0 or args.repeat < 1:
            raise UsageError("--minutes must be positive and --repeat at least 1")
        result = bench_realtime(60.0 * minutes, args.repeat)
    elif args.target == "inprocess":
        if args.repeat < 1:
            raise UsageError(f"--repeat: want at least 1, got {args.repeat}")
        result = bench_inprocess(args.ticks, args.repeat)
    elif args.target == "record" and args.view is not None:
        result = bench_record(args.ticks, live.resolve_view(args.view, Path(tempfile.gettempdir()) / "bench.viewer.log"))
    else:
        result = BENCHMARKS[args.target](args.ticks)
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))
    return 0


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("target", choices=sorted(BENCHMARKS), help="what to measure")
    parser.add_argument("--ticks", type=int, default=2000, help="control ticks to time (≥ 2000 for the README)")
    parser.add_argument("--minutes", type=float, default=None,
                        help="soak: the run's length (default 10); realtime: each run's (default 1)")
    parser.add_argument("--fidelity", choices=("unicycle", "lip", "mujoco"), default="mujoco",
                        help="soak: the robots' fidelity (default mujoco: two NAOs)")
    parser.add_argument("--repeat", type=int, default=1,
                        help="inprocess: runs of each runner per fidelity; realtime: pairs of two-NAO runs (default 1)")
    parser.add_argument("--json", action="store_true", help="one JSON object on one line")
    parser.add_argument("--module", action="append", default=[], metavar="PATH",
                        help="mutation: only this module (e.g. robot_agent/swing.py; repeatable)")
    parser.add_argument("--results-only", action="store_true",
                        help="mutation: print the last run's scores without running mutmut")
    parser.add_argument("--jobs", type=int, default=1, help="mutation: mutants tested at once (default 1)")
    live.add_view_option(parser)
    parser.set_defaults(run=run)
