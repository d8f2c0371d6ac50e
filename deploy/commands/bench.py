"""`pursuit bench TARGET`: timing benchmarks with JSON output (medians and p99 of one run).

Speed is measured here, never asserted in tests: the machines are shared and noisy."""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

from deploy.lip_walker import Cylinder, LipWalker, percentiles
from robot_agent.params import ControllerParams
from robot_agent.velocity import VelocityCommand


def bench_gait(ticks: int) -> dict:
    """A turning walk that passes near an obstacle: footstep QP, MPC update + solve, and
    the whole core tick, per tick."""
    walker = LipWalker(ControllerParams(), "pursuer", (Cylinder(0.9, 0.55, 0.2),))
    command = VelocityCommand(0.1, 0.15, 0.0, False)
    warmup = 50
    start = time.perf_counter()
    for _ in range(ticks + warmup):
        walker.tick(command)
    wall = time.perf_counter() - start
    log = walker.log
    return {
        "benchmark": "gait",
        "ticks": ticks,
        "scenario": "LIP walker, v=0.1 m/s, omega=0.15 rad/s, cylinder r=0.2 m at (0.9, 0.55)",
        "footstep_qp_ms": percentiles(log.footstep_ms[warmup:]),
        "mpc_update_solve_ms": percentiles(log.mpc_ms[warmup:]),
        "core_tick_ms": percentiles(log.tick_ms[warmup:]),
        "qp_fallbacks": walker.gait.stats.fallbacks,
        "qp_inexact": walker.gait.stats.inexact,
        "min_footstep_clearance_m": min(
            (walker.obstacles[0].closest_point([f.x, f.y])[1] for f in log.footsteps), default=None
        ),
        "wall_s": wall,
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "processor": platform.machine()},
    }


BENCHMARKS = {"gait": bench_gait}


def run(args: argparse.Namespace) -> int:
    result = BENCHMARKS[args.target](args.ticks)
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("bench", help="run a timing benchmark (JSON output)")
    parser.add_argument("target", choices=sorted(BENCHMARKS), help="what to measure")
    parser.add_argument("--ticks", type=int, default=2000, help="control ticks to time (≥ 2000 for the README)")
    parser.add_argument("--json", action="store_true", help="one JSON object on one line")
    parser.set_defaults(run=run)
