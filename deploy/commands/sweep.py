"""`pursuit sweep`: many sessions as independent jobs, resumable, tabulated.

    pursuit sweep --out runs/sweep --random sparse:50 --random dense:50 --fidelity lip
    pursuit sweep --out runs/sweep --scenario on-path --scenario corridor --seeds 1,2,3 --fidelity lip,mujoco
    pursuit sweep --out runs/sweep --scenario on-path --runner processes --record   # as separate processes
    pursuit sweep --out runs/sweep --plan-only        # jobs.txt for a batch system, nothing run
    pursuit sweep --out runs/sweep --table-only       # tabulate what the jobs left

See deploy/sweep.py for the directory's layout, the table's columns and how to spread the
jobs over machines.
"""

from __future__ import annotations

import argparse
import json
import tomllib
import os
import sys
from pathlib import Path

from deploy.errors import UsageError
from deploy.sweep import RUNNERS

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
    parser.add_argument("--method", type=_list(str), default=["extended"], metavar="M1,M2",
                        help="how the robots go round obstacles: extended (the defaults), paper (the paper's rules), "
                             "or both; each scenario is run once per method")
    parser.add_argument("--duration", type=float, default=None, metavar="S", help="replace every scenario's duration")
    parser.add_argument("--runner", choices=RUNNERS, default="inprocess",
                        help="inprocess (default): each job one process, the world and the agents without Zenoh "
                             "(`pursuit run --in-process`, the same tracks); processes: the distributed session "
                             "(router, world, agents as processes over Zenoh)")
    parser.add_argument("--jobs", type=int, default=None, metavar="N",
                        help="runs at a time (default: the cores in-process, half of them with --runner processes, "
                             "whose every run is several busy processes)")
    parser.add_argument("--record", action="store_true",
                        help="keep each run's session.rrd (needs --runner processes; it costs a process)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--plan-only", action="store_true", help="write jobs.txt (and the fields), run nothing")
    mode.add_argument("--table-only", action="store_true", help="tabulate the finished runs of DIR/jobs.txt")
    parser.set_defaults(run=run)


def plan(args: argparse.Namespace):
    from deploy.commands.world import find_scenario, resolve_scenario
    from deploy.fields import METHODS, PRESETS, random_scenario, with_method
    from deploy.sweep import Job
    from deploy.toml_writer import toml_text

    bad = [f for f in args.fidelity if f not in ("unicycle", "lip", "mujoco")]
    if bad:
        raise UsageError(f"sweep --fidelity: unknown {', '.join(bad)} (unicycle, lip, mujoco)")
    unknown = [m for m in args.method if m not in METHODS]
    if unknown:
        raise UsageError(f"sweep --method: unknown {', '.join(unknown)} ({', '.join(METHODS)})")
    jobs = []
    variants = args.out / "scenarios"  # every file a job runs, its method written in
    variants.mkdir(parents=True, exist_ok=True)
    tables = []  # (group, name, table, seeds)
    for preset, count, first in args.random:
        for seed in range(first, first + count):
            try:
                tables.append((preset, f"{preset}-{seed}", random_scenario(seed, PRESETS[preset]), [seed]))
            except ValueError as exc:
                raise UsageError(f"sweep --random {preset}: {exc}") from exc
    for name in args.scenario:
        path = find_scenario(name).resolve()
        scenario = resolve_scenario(str(path))
        with open(path, "rb") as f:
            tables.append((scenario.name, scenario.name, tomllib.load(f), args.seeds or [scenario.seed]))
    for group, name, table, seeds in tables:
        for method in args.method:
            path = variants / f"{name}-{method}.toml"
            path.write_text(toml_text(with_method(table, method)))
            for seed in seeds:
                tag = name if len(seeds) == 1 and group != name else f"{name}-s{seed}"
                jobs += [Job(f"{tag}-{method}-{f}", f"{group} ({method})", path.resolve(), seed, f, args.duration,
                             args.record, runner=args.runner) for f in args.fidelity]
    return jobs


def run(args: argparse.Namespace) -> int:
    from deploy import sweep

    if args.jobs is None:
        cores = os.cpu_count() or 2
        args.jobs = cores if args.runner == "inprocess" else max(1, cores // 2)
    if args.jobs < 1:
        raise UsageError("sweep --jobs: want at least 1")
    if args.record and args.runner == "inprocess":
        raise UsageError("sweep --record: the in-process runner does not record; add --runner processes")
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
