"""`pursuit bench inprocess`: the in-process runner (`pursuit run --in-process`) against the
distributed lockstep run (`pursuit run --lockstep --no-record`, the secure star), on the
same scenario and seed, at lip and at mujoco, one after the other in the same benchmark.

Per run, as a sweep's job pays it: the whole command's wall time (interpreters' start,
processes, the episode, the stop), its CPU time (user + system of every process of the
run, all threads: what a sweep spreading jobs over every core pays per job), and the
episode's own wall time (summary `wall_time_s`, start event to end). The ratios are
processes / in-process of the medians; `same_tracks` says whether the two runs' world
tracks were bit-identical. The machine's load average is given before and after: other
work on it slows both runners, the distributed one (several processes that wait for
each other) the more.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from deploy.metrics import TRACK_WORLD_ARRAYS
from deploy.paths import REPO

SCENARIO = "on-path"
SEED = 4
MUJOCO_TICKS = 500  # at most, at mujoco (each tick costs several times lip's)
RUNNERS = {"processes": ("--lockstep", "--no-record", "--deadline-ms", "5000"), "inprocess": ("--in-process",)}


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _one(out: Path, runner: str, fidelity: str, seconds: float) -> dict[str, Any]:
    command = [sys.executable, "-m", "deploy.cli", "run", "--scenario", SCENARIO, "--fidelity", fidelity,
               "--duration", repr(seconds), "--seed", str(SEED), "--out", str(out), "--quiet", *RUNNERS[runner]]
    cpu, wall = _children_cpu_s(), time.perf_counter()
    done = subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=600 + 60 * seconds)
    wall, cpu = time.perf_counter() - wall, _children_cpu_s() - cpu
    if done.returncode != 0:
        raise RuntimeError(f"bench inprocess: {runner} {fidelity} failed: {done.stderr[-2000:]}")
    summary = json.loads((out / "summary.json").read_text())
    return {"command_wall_s": round(wall, 3), "cpu_s": round(cpu, 3), "episode_wall_s": summary["wall_time_s"],
            "end": summary["end"], "min_distance_m": summary["min_distance_m"]}


def _same_tracks(a: Path, b: Path) -> bool:
    with np.load(a / "tracks.npz") as ta, np.load(b / "tracks.npz") as tb:
        keys = [k for k in ta.files if k.split("/")[-1] in TRACK_WORLD_ARRAYS]
        return sorted(ta.files) == sorted(tb.files) and all(np.array_equal(ta[k], tb[k]) for k in keys)


def bench_inprocess(ticks: int, repeat: int = 1) -> dict[str, Any]:
    """``ticks`` control ticks at lip (at most `MUJOCO_TICKS` at mujoco), each runner
    ``repeat`` times per fidelity, alternating which goes first."""
    if ticks < 1 or repeat < 1:
        raise ValueError("bench inprocess: ticks and repeat must be at least 1")
    load_before = os.getloadavg()
    results: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="bench-inprocess-") as tmp:
        for fidelity, n in (("lip", ticks), ("mujoco", min(ticks, MUJOCO_TICKS))):
            seconds = n * 0.01
            runs: dict[str, list[dict[str, Any]]] = {name: [] for name in RUNNERS}
            same = []
            for i in range(repeat):
                order = list(RUNNERS) if i % 2 == 0 else list(reversed(RUNNERS))
                outs = {}
                for runner in order:
                    outs[runner] = Path(tmp) / f"{fidelity}-{runner}-{i}"
                    runs[runner].append(_one(outs[runner], runner, fidelity, seconds))
                same.append(_same_tracks(outs["processes"], outs["inprocess"]))
            medians = {runner: {key: float(np.median([r[key] for r in entries]))
                                for key in ("command_wall_s", "cpu_s", "episode_wall_s")}
                       for runner, entries in runs.items()}
            results[fidelity] = {
                "ticks": n, "runs": runs, "median": medians, "same_tracks": all(same),
                "ratio": {key: round(medians["processes"][key] / medians["inprocess"][key], 2)
                          for key in ("command_wall_s", "cpu_s", "episode_wall_s")},
            }
    return {
        "benchmark": "inprocess", "scenario": SCENARIO, "seed": SEED, "repeat": repeat, **results,
        "load_average_before": [round(v, 2) for v in load_before],
        "load_average_after": [round(v, 2) for v in os.getloadavg()],
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "processor": platform.machine()},
    }
