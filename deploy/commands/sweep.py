"""`pursuit sweep`: many sessions as independent jobs, resumable, tabulated.

    pursuit sweep --out runs/sweep --random sparse:50 --random dense:50 --fidelity lip
    pursuit sweep --out runs/sweep --scenario on-path --scenario corridor --seeds 1,2,3 --fidelity lip,mujoco
    pursuit sweep --out runs/sweep --plan-only        # jobs.txt for a batch system, nothing run
    pursuit sweep --out runs/sweep --table-only       # tabulate what the jobs left

See deploy/sweep.py for the directory's layout, the table's columns and how to spread the
jobs over machines.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from deploy.errors import UsageError

GROUPS_FILE = "groups.json"


def _random(text: str) -> tuple[str, int, int]:
    parts = text.split(":")
    from deploy.fields import PRESETS

    try:
        preset, count = parts[0], int(parts[1])
        first = int(parts[2]) if len(parts) > 2 else 1
    except (IndexError, ValueError):
        raise argparse.ArgumentTypeError(f"want PRESET:N[:FIRST_SEED], got {text!r}") from None
    if preset not in PRESETS or count < 1 or len(parts) > 3:
        raise argparse.ArgumentTypeError(f"want PRESET:N[:FIRST_SEED] with PRESET one of {', '.join(PRESETS)} "
                                         f"and N >= 1, got {text!r}")
    return preset, count, first


def _list(kind):
    def parse(text: str):
        try:
            return [kind(v) for v in text.split(",") if v]
        except ValueError:
            raise argparse.ArgumentTypeError(f"want a comma-separated list, got {text!r}") from None
    return parse


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = ("Run many scenario x seed x fidelity sessions (`pursuit run` each, a few at a time), "
                          "resumable, and write one table and a figure.")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR")
    parser.add_argument("--scenario", action="append", default=[], metavar="NAME|PATH",
                        help="a scenario to run (repeatable), at each of --seeds")
    parser.add_argument("--random", action="append", default=[], type=_random, metavar="PRESET:N[:FIRST]",
                        help="N random fields of a preset (sparse, dense), seeds FIRST.. (default 1); repeatable")
    parser.add_argument("--seeds", type=_list(int), default=None, metavar="S1,S2",
                        help="seeds of the --scenario runs (default: each scenario's own)")
    parser.add_argument("--fidelity", type=_list(str), default=["lip"], metavar="F1,F2",
                        help="unicycle, lip, mujoco (default lip)")
    parser.add_argument("--duration", type=float, default=None, metavar="S", help="replace every scenario's duration")
    parser.add_argument("--jobs", type=int, default=max(1, (os.cpu_count() or 2) // 2), metavar="N",
                        help="runs at a time (default: half the cores; each run is five processes)")
    parser.add_argument("--record", action="store_true", help="keep each run's session.rrd (off: it costs a process)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--plan-only", action="store_true", help="write jobs.txt (and the fields), run nothing")
    mode.add_argument("--table-only", action="store_true", help="tabulate the finished runs of DIR/jobs.txt")
    parser.set_defaults(run=run)


def plan(args: argparse.Namespace):
    from deploy.commands.world import find_scenario, resolve_scenario
    from deploy.fields import PRESETS, random_scenario
    from deploy.sweep import Job
    from deploy.toml_writer import toml_text

    bad = [f for f in args.fidelity if f not in ("unicycle", "lip", "mujoco")]
    if bad:
        raise UsageError(f"sweep --fidelity: unknown {', '.join(bad)} (unicycle, lip, mujoco)")
    jobs = []
    fields = args.out / "fields"
    for preset, count, first in args.random:
        fields.mkdir(parents=True, exist_ok=True)
        for seed in range(first, first + count):
            path = fields / f"{preset}-{seed}.toml"
            try:
                path.write_text(toml_text(random_scenario(seed, PRESETS[preset], name=f"{preset}-{seed}")))
            except ValueError as exc:
                raise UsageError(f"sweep --random {preset}: {exc}") from exc
            jobs += [Job(f"{preset}-{seed}-{f}", preset, path.resolve(), seed, f, args.duration, args.record)
                     for f in args.fidelity]
    for name in args.scenario:
        path = find_scenario(name).resolve()
        scenario = resolve_scenario(str(path))
        for seed in args.seeds or [scenario.seed]:
            jobs += [Job(f"{scenario.name}-s{seed}-{f}", scenario.name, path, seed, f, args.duration, args.record)
                     for f in args.fidelity]
    return jobs


def run(args: argparse.Namespace) -> int:
    from deploy import sweep

    if args.jobs < 1:
        raise UsageError("sweep --jobs: want at least 1")
    args.out = args.out.resolve()  # the job lines run from the checkout, wherever this was started
    args.out.mkdir(parents=True, exist_ok=True)
    jobs_file, groups_file = args.out / "jobs.txt", args.out / GROUPS_FILE
    if not args.table_only:
        jobs = plan(args)
        if not jobs:
            raise UsageError("sweep: nothing to run: give --random PRESET:N and/or --scenario NAME")
        try:
            sweep.write_jobs(args.out, jobs)
        except ValueError as exc:
            raise UsageError(str(exc)) from exc
        groups_file.write_text(json.dumps({j.name: [j.group, j.fidelity] for j in jobs}, indent=1) + "\n")
        print(f"sweep: {len(jobs)} jobs in {jobs_file}", file=sys.stderr)
        if args.plan_only:
            return 0
        ran, failed = sweep.run_jobs(jobs_file, args.jobs, lambda line: print(line, file=sys.stderr, flush=True))
        print(f"sweep: ran {ran} job(s), {failed} without a clean end (their logs: {args.out / 'runs'}/*.log)",
              file=sys.stderr)
    elif not jobs_file.is_file():
        raise UsageError(f"sweep --table-only: no {jobs_file}; plan the sweep first")
    meta = {k: tuple(v) for k, v in json.loads(groups_file.read_text()).items()} if groups_file.is_file() else {}
    table = sweep.tabulate(args.out, jobs_file, meta)
    picture = sweep.figure(args.out, table, args.out / "runs.csv")
    sys.stdout.write((args.out / "table.md").read_text())
    print(f"sweep: {args.out / 'table.md'}, {args.out / 'runs.csv'}"
          + (f", {picture}" if picture else " (no figure: matplotlib is not installed)"), file=sys.stderr)
    return 0
