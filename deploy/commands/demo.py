"""`pursuit demo`: the main job. For now a LIP walk of the gait core past an obstacle;
the distributed pursuit-evasion run replaces it once the runtime exists."""

from __future__ import annotations

import argparse
import json

from deploy.lip_walker import Cylinder, LipWalker, summarize
from robot_agent.params import ControllerParams


def run(args: argparse.Namespace) -> int:
    walker = LipWalker(ControllerParams(), "pursuer", (Cylinder(1.2, 0.1, 0.2),))
    print("demo: gait core on the LIP model, 20 s at v = 0.1 m/s towards a cylinder (r = 0.2 m at x = 1.2 m)")
    walker.walk(0.1, 0.0, 20.0)
    summary = summarize(walker, 0.1, 0.0)
    print(json.dumps(summary, indent=2))
    return 0 if summary["com_bounded"] and summary["max_zmp_violation_m"] == 0.0 else 1


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("demo", help="run the main job")
    parser.set_defaults(run=run)
