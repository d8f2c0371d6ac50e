"""`pursuit bench soak --minutes N`: one long real-time `pursuit run` of two robots (by
default the NAOs in MuJoCo) with the recorder, every process's memory sampled as it goes.

Per process (router, world, agents, recorder, and the launcher itself) the resident set
size is read from /proc every `SAMPLE_S`; the JSON gives its first, last and largest
values and its slope over the run after a warm-up (`WARMUP_SHARE` of the samples: imports,
first solves, caches), by least squares, in MB per minute; and the CPU each process used.
Beside them the run's own figures: the missed and late commands (real time: a tick whose
slot ended without a new command), the real-time factor, whether the recording is
complete (every key the world and the agents published, as many times in the file) and
whether it verifies (`rerun rrd verify`), and the machine's load before and after.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from deploy.bench_system import LauncherSampler, _process_cpu_s
from deploy.paths import SCENARIO_DIR

SAMPLE_S = 1.0
WARMUP_SHARE = 0.1


def _rss_mb(pid: int) -> float | None:
    """A live process's resident set size in MB, from /proc."""
    try:
        with open(f"/proc/{pid}/status") as status:
            for line in status:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


class _MemoryMeter(LauncherSampler):
    """Every child's (and the launcher's own) RSS and CPU, every `SAMPLE_S`, while a run goes on."""

    def __init__(self, launcher: Any) -> None:
        super().__init__(launcher, SAMPLE_S)
        self.samples: dict[str, list[tuple[float, float]]] = {}  # name -> (seconds since the start, MB)
        self.cpu_s: dict[str, float] = {}  # the last CPU seconds seen per process

    def sample(self) -> None:
        launcher = self.launcher
        if launcher.started_at is None:
            return
        now = time.monotonic() - launcher.started_at
        pids = {child.name: child.pid for child in list(launcher.children.values())}
        pids["launcher"] = os.getpid()
        for name, pid in pids.items():
            rss, cpu = _rss_mb(pid), _process_cpu_s(pid)
            if rss is not None:
                self.samples.setdefault(name, []).append((now, rss))
            if cpu is not None:
                self.cpu_s[name] = cpu

    def figures(self) -> dict[str, dict[str, float | int | None]]:
        out = {}
        for name, samples in sorted(self.samples.items()):
            times = np.array([t for t, _ in samples])
            rss = np.array([m for _, m in samples])
            start = int(len(samples) * WARMUP_SHARE)
            slope = None
            if len(samples) - start >= 3 and times[-1] > times[start]:
                slope = float(np.polyfit(times[start:] / 60.0, rss[start:], 1)[0])
            out[name] = {"samples": len(samples), "rss_first_mb": round(float(rss[0]), 1),
                         "rss_last_mb": round(float(rss[-1]), 1), "rss_max_mb": round(float(rss.max()), 1),
                         "rss_slope_mb_per_min": None if slope is None else round(slope, 3),
                         "cpu_s": round(self.cpu_s.get(name, 0.0), 1)}
        return out


def _verifies(path: Path) -> bool | None:
    rerun = Path(sys.executable).with_name("rerun")
    if not path.exists() or not rerun.exists():
        return None
    return subprocess.run([str(rerun), "rrd", "verify", str(path)], capture_output=True, timeout=600).returncode == 0


def recording_figures(summary: dict[str, Any], out: Path) -> dict[str, Any]:
    """A run's recording from its summary: its files, whether it is complete (every key in
    it as many times as it was published), what is short per key, and whether it verifies."""
    recording = summary.get("recording") or {}
    published, recorded = recording.get("published") or {}, recording.get("recorded") or {}
    short = {key: published[key] - recorded.get(key, 0) for key in published if recorded.get(key, 0) != published[key]}
    return {"files": recording.get("files"), "complete": not short and not recording.get("missing"),
            "messages_short": short, "missing": recording.get("missing"), "verifies": _verifies(out / "session.rrd")}


def bench_soak(minutes: float, fidelity: str = "mujoco", scenario: str = "open", out: Path | None = None) -> dict[str, Any]:
    from deploy.launcher import Launcher, RunOptions
    from world_sim.scenario import load_scenario

    if not minutes > 0:
        raise ValueError(f"minutes must be positive, got {minutes!r}")
    path = SCENARIO_DIR / f"{scenario}.toml"
    spec = load_scenario(path).with_duration(60.0 * minutes)
    out = out or Path(tempfile.mkdtemp(prefix="pursuit-soak-"))
    options = RunOptions(scenario=spec, scenario_path=path, fidelity=fidelity, out=out, clock="realtime",
                         progress=None, record=True)
    load_before = os.getloadavg()
    launcher = Launcher(options)
    with _MemoryMeter(launcher) as meter:
        summary = launcher.run()
    robots = summary["robots"]
    return {
        "benchmark": "soak", "minutes": minutes, "scenario": spec.name, "fidelity": fidelity, "clock": "realtime",
        "out": str(out), "end": summary.get("end"), "failure": summary.get("failure"),
        "sim_time_s": summary.get("sim_time_s"), "wall_time_s": summary.get("wall_time_s"),
        "real_time_factor": summary.get("real_time_factor"),
        "commands": {name: {"missed": robot.get("missed_commands"), "late": robot.get("late_commands"),
                            "fell": robot.get("fell")} for name, robot in robots.items()},
        "ticks": round((summary.get("sim_time_s") or 0.0) / spec.control_period_s),
        "memory": meter.figures(),
        "recording": recording_figures(summary, out),
        "load_average_before": [round(x, 2) for x in load_before],
        "load_average_after": [round(x, 2) for x in os.getloadavg()],
        "machine": {"cpus": os.cpu_count()},
    }
