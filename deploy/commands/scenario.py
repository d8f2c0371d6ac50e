"""`pursuit scenario`: make and check scenario files.

    pursuit scenario random --seed 7                         # a sparse field's TOML on standard output
    pursuit scenario random --seed 7 --preset dense --out runs/fields/dense-7.toml
    pursuit scenario random --seed 7 --obstacles 4-6 --gap 0.8 --out field.toml
    pursuit scenario check deploy/scenarios/corridor.toml   # every field checked, as `pursuit run` does

The fields' distribution is written out in deploy/fields.py.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from deploy.errors import UsageError


def _count(text: str) -> tuple[int, int]:
    low, _, high = text.partition("-")
    try:
        low_n = int(low)
        high_n = int(high) if high else low_n
    except ValueError:
        raise argparse.ArgumentTypeError(f"want K or K1-K2 (whole numbers), got {text!r}") from None
    if not 1 <= low_n <= high_n:
        raise argparse.ArgumentTypeError(f"want 1 <= K1 <= K2, got {text!r}")
    return low_n, high_n


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = "Make a random obstacle field as a scenario file, or check a scenario file."
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    random = sub.add_parser("random", help="a seeded random field on and around the open-field cycle",
                            description="A seeded random field on and around the open-field cycle; the "
                                        "distribution is documented in deploy/fields.py.")
    random.add_argument("--seed", type=int, required=True, metavar="N")
    random.add_argument("--preset", choices=("sparse", "dense"), default="sparse",
                        help="sparse: 3-5 obstacles, gaps >= 0.9 m (default); dense: 5-7, gaps >= 0.6 m")
    random.add_argument("--obstacles", type=_count, default=None, metavar="K|K1-K2", help="replace the preset's count")
    random.add_argument("--gap", type=float, default=None, metavar="M", help="replace the preset's least gap")
    random.add_argument("--name", default=None, help="the scenario's name (default field-SEED)")
    random.add_argument("--out", type=Path, default=None, metavar="FILE", help="write here (default: standard output)")
    random.set_defaults(run=run_random)
    check = sub.add_parser("check", help="check a scenario file as `pursuit run` would, then say what it holds")
    check.add_argument("scenario", metavar="NAME|PATH")
    check.set_defaults(run=run_check)


def run_random(args: argparse.Namespace) -> int:
    from deploy.fields import PRESETS, random_scenario
    from deploy.toml_writer import toml_text

    spec = PRESETS[args.preset]
    try:
        if args.obstacles is not None:
            spec = dataclasses.replace(spec, count=args.obstacles)
        if args.gap is not None:
            spec = dataclasses.replace(spec, gap_m=args.gap)
        text = toml_text(random_scenario(args.seed, spec, args.name))
    except ValueError as exc:
        raise UsageError(f"scenario random: {exc}") from exc
    if args.out is None:
        sys.stdout.write(text)
    else:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        print(f"scenario random: wrote {args.out}", file=sys.stderr)
    return 0


def run_check(args: argparse.Namespace) -> int:
    from deploy.commands.world import find_scenario, resolve_scenario

    scenario = resolve_scenario(str(find_scenario(args.scenario)))
    kinds = ", ".join(f"{o.kind} at ({o.x:g}, {o.y:g})" for o in scenario.obstacles) or "none"
    robots = ", ".join(f"{r.name} ({r.role}) at ({r.x:g}, {r.y:g})" for r in scenario.robots)
    print(f"{scenario.name}: {scenario.duration_s:g} s, robots {robots}; obstacles: {kinds}")
    return 0
