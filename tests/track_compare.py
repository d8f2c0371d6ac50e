"""Comparing two runs' `tracks.npz` tick for tick, and their summaries but for timings
(lockstep determinism tests)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

FIELDS = ("torso_xy", "yaw", "com_xy")
# What differs between two runs of one scenario and seed however exact they are: timings,
# process ids, the session's name (also inside every key).
TIMINGS = frozenset({"wall_time_s", "real_time_factor", "launcher_wall_time_s", "pids", "tick_ms", "mpc_solve_ms",
                     "round_trip_ms", "tick_cost_ms", "physics_cpu_ms", "controller_cpu_ms", "cpu_per_tick_ms",
                     "session"})


def without_timings(summary: dict[str, Any]) -> Any:
    """A run's summary without `TIMINGS`, its session's name spelled ``<session>``."""
    def strip(value: Any) -> Any:
        if isinstance(value, dict):
            return {key: strip(item) for key, item in value.items() if key not in TIMINGS}
        if isinstance(value, list):
            return [strip(item) for item in value]
        return value
    return strip(json.loads(json.dumps(summary).replace(summary["session"], "<session>")))


def load_tracks(out: Path) -> dict[str, np.ndarray]:
    with np.load(out / "tracks.npz") as data:
        return {key: data[key] for key in data.files if key.endswith(("/time",) + tuple(f"/{f}" for f in FIELDS))}


def assert_same_tracks(a: dict[str, np.ndarray], b: dict[str, np.ndarray], robots: tuple[str, ...], ticks: int) -> None:
    """Equal at every tick both runs recorded, and both hold at least 95 % of `ticks`. The
    tracks are the world's own track log (`world-tracks.npz`, a sample per tick it
    stepped), which `pursuit run` and the in-process runner both write into `tracks.npz`."""
    assert sorted(a) == sorted(b) and len(a) == len(robots) * (1 + len(FIELDS))
    for robot in robots:
        common, in_a, in_b = np.intersect1d(a[f"{robot}/time"], b[f"{robot}/time"], return_indices=True)
        assert len(common) >= 0.95 * ticks, (robot, len(a[f"{robot}/time"]), len(b[f"{robot}/time"]))
        for field in FIELDS:
            key = f"{robot}/{field}"
            assert np.array_equal(a[key][in_a], b[key][in_b]), key
