"""Sweeps: many scenario × seed × fidelity sessions as independent jobs, and their table.

A sweep directory holds

    jobs.txt        one `pursuit run` command line per job, nothing shared between them
                    (`--in-process` by default: the world and the agents in one process, the
                    same tracks as the distributed lockstep run; `--runner processes` for that)
    scenarios/      every scenario file a job runs (random fields and given files), its method
                    of going round obstacles written in
    runs/<job>/     each job's own run directory (summary.json, tracks.npz, logs/)
    runs.csv        one row per finished job
    table.md, table.csv   one row per group (a random-field preset or a scenario with its method,
                          at a fidelity)
    sweep.png       escape rate and the evader's closest approach per group

`pursuit sweep` writes the job list, then runs the jobs not yet done (a job is done when its
run directory holds a summary with an end), a few at a time, and tabulates; run again, it
resumes. Because every line of jobs.txt stands alone, any batch system can spread them
instead, over machines that share the directory, for example

    xargs -P 4 -I{} sh -c {} < DIR/jobs.txt                            # 4 at a time here
    sbatch --array=1-$(grep -vc '^#' DIR/jobs.txt) --wrap 'grep -v "^#" DIR/jobs.txt | sed -n "${SLURM_ARRAY_TASK_ID}p" | sh'

and `pursuit sweep --out DIR --table-only` then tabulates what they left.

What a row says, per run: whether and when the pursuer caught the evader, the evader's
closest approach, falls, obstacle contacts, the least robot–obstacle clearance (the
physics' or the template's), and how long each role stood stalled: its torso moved less
than `STALL_DISTANCE_M` in the `STALL_WINDOW_S` before, while it should walk (the pursuer
from `STALL_FROM_S`, the evader from the moment it started evading).
"""

from __future__ import annotations

import csv
import json
import math
import shlex
import shutil
import subprocess
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from deploy.paths import REPO

STALL_WINDOW_S = 1.0
STALL_DISTANCE_M = 0.02  # in STALL_WINDOW_S: a fifth of v̄
STALL_FROM_S = 1.0
MARGIN_M = 0.5
# How a job runs: `pursuit run --in-process` (one process, no Zenoh) or as the distributed
# session's processes (router, world, agents; `--record` needs these).
RUNNERS = ("inprocess", "processes")  # a run "with margin": the evader never came closer to a pursuer than this
JOBS_HEADER = """\
# One `pursuit run` per line, each independent of the others (run from the repository root,
# in its environment: ./deploy/pursuit ... or .venv/bin/pursuit ...). Any line may run on any
# machine that shares this directory; `pursuit sweep --out {out} --table-only` tabulates.
"""


@dataclass(frozen=True)
class Job:
    name: str  # the run directory's name, unique in the sweep
    group: str  # what the table pools it with: a preset or a scenario name
    scenario: Path
    seed: int
    fidelity: str
    duration_s: float | None
    record: bool = False
    deadline_ms: float = 2000.0  # lockstep: a loaded machine must not change the outcome
    runner: str = "inprocess"  # one of RUNNERS

    def __post_init__(self) -> None:
        if self.runner not in RUNNERS:
            raise ValueError(f"runner must be one of {', '.join(RUNNERS)}, got {self.runner!r}")
        if self.record and self.runner == "inprocess":
            raise ValueError("the in-process runner does not record: recording needs the processes runner")

    def command(self, out: Path) -> list[str]:
        words = ["pursuit", "run", "--scenario", str(self.scenario), "--fidelity", self.fidelity,
                 "--seed", str(self.seed), "--out", str(out / "runs" / self.name), "--quiet"]
        if self.runner == "inprocess":
            words.append("--in-process")
        else:
            words += ["--deadline-ms", repr(self.deadline_ms)]
        if self.duration_s is not None:
            words += ["--duration", repr(self.duration_s)]
        if not self.record and self.runner == "processes":
            words.append("--no-record")
        return words


def write_jobs(out: Path, jobs: list[Job]) -> Path:
    names = [job.name for job in jobs]
    if len(set(names)) != len(names):
        doubled = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"sweep: jobs named twice: {', '.join(doubled)}")
    path = out / "jobs.txt"
    path.write_text(JOBS_HEADER.format(out=shlex.quote(str(out)))
                    + "".join(shlex.join(job.command(out)) + "\n" for job in jobs))
    return path


def read_jobs(path: Path) -> list[list[str]]:
    return [shlex.split(line) for line in path.read_text().splitlines() if line.strip() and not line.startswith("#")]


def run_dir(words: list[str]) -> Path:
    return Path(words[words.index("--out") + 1])


def finished(directory: Path) -> dict[str, Any] | None:
    """The summary of a run that ended (with or without a failure), else None: a run cut
    off (SIGINT/SIGTERM: its summary says "interrupted") is run again on resuming, not
    tabulated with its partial figures."""
    try:
        summary = json.loads((directory / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    if summary.get("end") == "interrupted":
        return None
    return summary if summary.get("end") is not None or summary.get("failure") is not None else None


def run_jobs(path: Path, parallel: int, report: Callable[[str], None]) -> tuple[int, int]:
    """Runs every job of the list whose run is not finished, ``parallel`` at a time;
    returns (ran, failed)."""
    pending = [words for words in read_jobs(path) if finished(run_dir(words)) is None]
    lock, counts = threading.Lock(), {"ran": 0, "failed": 0}

    def one(words: list[str]) -> None:
        directory = run_dir(words)
        if directory.exists():
            shutil.rmtree(directory)  # an unfinished run's leftovers
        directory.mkdir(parents=True)
        command = [sys.executable, "-m", "deploy.cli", *words[1:]] if words[0] == "pursuit" else words
        with open(directory.parent / f"{directory.name}.log", "w") as log:
            code = subprocess.call(command, cwd=REPO, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        summary = finished(directory)
        with lock:
            counts["ran"] += 1
            counts["failed"] += int(code != 0 or summary is None)
            done = counts["ran"]
        outcome = ("no summary" if summary is None else
                   f"captured at {summary['capture_time_s']:.1f} s" if summary.get("captured") else "escaped")
        report(f"sweep: {done}/{len(pending)} {directory.name}: {outcome} (exit {code})")

    with ThreadPoolExecutor(max_workers=max(1, parallel)) as pool:
        list(pool.map(one, pending))
    return counts["ran"], counts["failed"]


def stalled_s(times: np.ndarray, xy: np.ndarray, since: float) -> float:
    """Seconds (from ``since`` on) during which the torso had moved less than
    STALL_DISTANCE_M over the last STALL_WINDOW_S."""
    if len(times) < 2:
        return 0.0
    back = np.searchsorted(times, times - STALL_WINDOW_S, side="left")
    moved = np.linalg.norm(xy - xy[back], axis=1)
    counted = (times >= max(since, times[0] + STALL_WINDOW_S)) & (moved < STALL_DISTANCE_M)
    dt = np.diff(times, append=times[-1])
    return float(dt[counted].sum())


def row(name: str, group: str, fidelity: str, directory: Path) -> dict[str, Any]:
    """The runs.csv row of one finished run."""
    s = finished(directory) or {}
    robots = s.get("robots", {})
    stall: dict[str, float] = {"pursuer": 0.0, "evader": 0.0}
    try:
        tracks = np.load(directory / "tracks.npz")
        for robot, info in robots.items():
            since = STALL_FROM_S if info["role"] == "pursuer" else info.get("evading_since_s")
            if since is not None:
                t, xy = tracks[f"{robot}/time"], tracks[f"{robot}/torso_xy"]
                stall[info["role"]] = max(stall[info["role"]], stalled_s(t, xy, since))
    except (OSError, KeyError):
        stall = {"pursuer": math.nan, "evader": math.nan}
    clearances = [r.get("min_obstacle_clearance_m") for r in robots.values()]
    clearances = [c for c in clearances if c is not None]
    return {
        "run": name, "group": group, "fidelity": fidelity, "seed": s.get("seed"), "end": s.get("end"),
        "failure": s.get("failure"), "captured": bool(s.get("captured")), "capture_time_s": s.get("capture_time_s"),
        "min_distance_m": s.get("min_distance_m"), "falls": sum(bool(r.get("fell")) for r in robots.values()),
        "contacts": sum(int(r.get("obstacle_contacts") or 0) for r in robots.values()),
        "min_clearance_m": min(clearances) if clearances else None,
        "pursuer_stalled_s": round(stall["pursuer"], 2), "evader_stalled_s": round(stall["evader"], 2),
        "sim_time_s": s.get("sim_time_s"), "wall_time_s": s.get("wall_time_s"),
    }


def groups(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """One line per (group, fidelity): rates and extremes over its runs."""
    pooled: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        pooled.setdefault((r["group"], r["fidelity"]), []).append(r)
    table = []
    for (group, fidelity), runs in sorted(pooled.items()):
        ok = [r for r in runs if r["end"] is not None and not r["failure"]]
        captured = [r for r in ok if r["captured"]]
        distances = [r["min_distance_m"] for r in ok if r["min_distance_m"] is not None]
        clearances = [r["min_clearance_m"] for r in ok if r["min_clearance_m"] is not None]
        table.append({
            "group": group, "fidelity": fidelity, "runs": len(runs), "failed": len(runs) - len(ok),
            # Escaped: the episode ran its whole length (a fall ends it early, and is no escape).
            "escaped_rate": round(sum(r["end"] == "duration" and not r["captured"] for r in ok) / len(ok), 3)
            if ok else None,
            "captures": len(captured),
            "capture_time_median_s": round(float(np.median([r["capture_time_s"] for r in captured])), 1) if captured else None,
            "margin_rate": round(sum(d >= MARGIN_M for d in distances) / len(distances), 3) if distances else None,
            "min_distance_m": round(min(distances), 3) if distances else None,
            "falls": sum(r["falls"] for r in ok), "contacts": sum(r["contacts"] for r in ok),
            "min_clearance_m": round(min(clearances), 3) if clearances else None,
            "evader_stalled_median_s": round(float(np.median([r["evader_stalled_s"] for r in ok])), 1) if ok else None,
            "pursuer_stalled_median_s": round(float(np.median([r["pursuer_stalled_s"] for r in ok])), 1) if ok else None,
        })
    return table


def _csv(path: Path, rows: list[dict[str, Any]]) -> None:
    with open(path, "w", newline="") as f:
        if rows:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)


def _markdown(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return "no finished runs\n"
    head = list(rows[0])
    cell = lambda v: "–" if v is None else str(v)  # noqa: E731
    return "\n".join(["| " + " | ".join(head) + " |", "|" + "---|" * len(head),
                      *("| " + " | ".join(cell(r[k]) for k in head) + " |" for r in rows)]) + "\n"


def tabulate(out: Path, jobs_file: Path, meta: dict[str, tuple[str, str]]) -> list[dict[str, Any]]:
    """runs.csv, table.csv and table.md from the finished runs of the job list; ``meta``
    maps a run's name to its (group, fidelity)."""
    rows = []
    for words in read_jobs(jobs_file):
        directory = run_dir(words)
        if finished(directory) is None:
            continue
        group, fidelity = meta.get(directory.name, (directory.name, words[words.index("--fidelity") + 1]))
        rows.append(row(directory.name, group, fidelity, directory))
    _csv(out / "runs.csv", rows)
    table = groups(rows)
    _csv(out / "table.csv", table)
    (out / "table.md").write_text(_markdown(table))
    return table


def figure(out: Path, table: list[dict[str, Any]], rows_file: Path) -> Path | None:
    """sweep.png: per group, the escape rate and the evader's closest approaches."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    with open(rows_file) as f:
        rows = list(csv.DictReader(f))
    labels = [f"{g['group']}\n{g['fidelity']}" for g in table]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(max(6, 1.2 * len(table) + 2), 7), sharex=True)
    top.bar(range(len(table)), [g["escaped_rate"] or 0.0 for g in table], color="tab:blue")
    for i, g in enumerate(table):
        top.text(i, (g["escaped_rate"] or 0.0) + 0.02, f"{round((g['escaped_rate'] or 0.0) * (g['runs'] - g['failed']))}"
                 f"/{g['runs'] - g['failed']}", ha="center", fontsize=8)
    top.set_ylim(0, 1.15)
    top.set_ylabel("evader escaped (share of runs)")
    distances = [[float(r["min_distance_m"]) for r in rows if r["group"] == g["group"] and r["fidelity"] == g["fidelity"]
                  and r["min_distance_m"] not in ("", "None")] for g in table]
    bottom.boxplot([d if d else [math.nan] for d in distances], positions=range(len(table)))
    bottom.axhline(MARGIN_M, color="tab:green", linestyle="--", linewidth=1, label=f"margin {MARGIN_M} m")
    bottom.set_ylabel("evader's closest pursuer (m)")
    bottom.set_xticks(range(len(table)), labels, fontsize=8)
    bottom.legend(fontsize=8)
    fig.tight_layout()
    path = out / "sweep.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
