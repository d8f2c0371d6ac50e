"""What a run did, from the world's ground truth and the agents' status: the numbers of
`summary.json`. The ground truth is the track the world kept of every world state
(`world_sim.track_log`, handed over at the end: `use_world_tracks`); while the run goes on,
the world's progress (`on_progress`, every few ticks) is what the progress line shows. No
agent reads either.

Decisions:
- Distances are torso to torso in the floor plane (the world's capture rule). With no
  track (a world that died before writing it), the closest distance is the closest the
  progress reported.
- Path length sums the torso's planar displacement between consecutive world states.
- The limit cycle (Section III: both robots on one circle, at the same speed, at right
  angles) is fitted over the last third of the run to both robots' torso positions
  together (algebraic circle fit). It is reported only when it is a circle: the fit's RMS
  residual is below `CYCLE_MAX_RESIDUAL` of its radius, the radius below
  `CYCLE_MAX_RADIUS_M`, and the robots sweep at least `CYCLE_MIN_SWEEP_RAD` around its
  centre; otherwise null. `separation_m` is the mean distance between the two robots over
  that window, `relative_heading_rad` the circular mean of the angle between their
  directions of motion (not their torsos: the evader walks backwards).
- `save_tracks` writes what the figures of `pursuit report` need to `DIR/tracks.npz`
  (plain arrays, loadable with ``allow_pickle=False``): per robot NAME, `NAME/role` and from
  the world's track `NAME/time`, `NAME/torso_xy`, `NAME/yaw`, `NAME/com_xy`, `NAME/left_sole`,
  `NAME/right_sole` (planar poses), from the agent's status `NAME/status_time`, `NAME/speed`,
  `NAME/turn_rate`, `NAME/evading` (these stop growing at `MAX_SAMPLES`).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from messages.runtime import Samples, percentiles
from messages.telemetry import Status
from messages.world import WorldProgress
from world_sim.track_log import TRACK_ARRAYS

CYCLE_MAX_RESIDUAL = 0.15
CYCLE_MAX_RADIUS_M = 20.0
CYCLE_MIN_SWEEP_RAD = math.pi / 2
MAX_SAMPLES = 2_000_000
STATUS_TIMINGS = 100_000  # per robot: 10,000 s of statuses at 10 Hz
# The per-robot arrays of `tracks.npz` (written here, read by `deploy.report.run_data`):
# name → columns per sample (None: one value), on the world states' clock and on the
# statuses' clock.
TRACK_WORLD_ARRAYS = TRACK_ARRAYS
TRACK_STATUS_ARRAYS = {"status_time": None, "speed": None, "turn_rate": None, "evading": None}


@dataclass
class _Track:
    time: list[float] = field(default_factory=list)
    xy: list[tuple[float, float]] = field(default_factory=list)
    yaw: list[float] = field(default_factory=list)
    com_xy: list[tuple[float, float]] = field(default_factory=list)
    left_sole: list[tuple[float, float, float]] = field(default_factory=list)
    right_sole: list[tuple[float, float, float]] = field(default_factory=list)


@dataclass
class _StatusLog:
    # The newest statuses' timings, for the summary's percentiles (a ring: flat memory).
    tick_ms: Samples = field(default_factory=lambda: Samples(STATUS_TIMINGS))
    mpc_ms: Samples = field(default_factory=lambda: Samples(STATUS_TIMINGS))
    time: list[float] = field(default_factory=list)
    speed: list[float] = field(default_factory=list)
    turn_rate: list[float] = field(default_factory=list)
    evading: list[bool] = field(default_factory=list)
    qp_fallbacks: int = 0
    evading_since_s: float | None = None
    count: int = 0


class RunMetrics:
    """Fed from subscriber threads (`on_progress`, `on_status`) and the world's track
    (`use_world_tracks`), read at the end."""

    def __init__(self, roles: dict[str, str]) -> None:
        self.roles = dict(roles)
        self._lock = threading.Lock()
        self._tracks = {name: _Track() for name in roles}
        self._status = {name: _StatusLog() for name in roles}
        self._last_tick = -1
        self.latest_time = 0.0
        self.latest_distance: float | None = None
        self.progress_min_distance: float | None = None  # the closest of every progress' distance

    # --- feeding --------------------------------------------------------------------------------

    def on_progress(self, progress: WorldProgress) -> None:
        """The world's progress: the newest sim time and distance (an older tick is ignored)."""
        with self._lock:
            if progress.tick <= self._last_tick:
                return
            self._last_tick = progress.tick
            self.latest_time = progress.time
            distance = progress.distance
            self.latest_distance = distance
            if distance is not None and (self.progress_min_distance is None or distance < self.progress_min_distance):
                self.progress_min_distance = distance

    def use_world_tracks(self, arrays: dict[str, np.ndarray]) -> None:
        """The tracks the world kept of every world state (`world_sim.track_log`): the
        robots' tracks of `track_arrays`, and what the distances and the cycle come from."""
        with self._lock:
            for name, track in self._tracks.items():
                if f"{name}/time" not in arrays:
                    continue
                track.time, track.yaw = arrays[f"{name}/time"], arrays[f"{name}/yaw"]
                track.xy, track.com_xy = arrays[f"{name}/torso_xy"], arrays[f"{name}/com_xy"]
                track.left_sole, track.right_sole = arrays[f"{name}/left_sole"], arrays[f"{name}/right_sole"]

    def on_status(self, status: Status) -> None:
        with self._lock:
            log = self._status.get(status.robot)
            if log is None:
                return
            log.count += 1
            log.tick_ms.append(status.tick_ms)
            if status.mpc_solve_ms > 0:
                log.mpc_ms.append(status.mpc_solve_ms)
            log.qp_fallbacks = max(log.qp_fallbacks, status.qp_fallbacks)
            if status.evading and log.evading_since_s is None:
                log.evading_since_s = status.time
            if len(log.time) < MAX_SAMPLES:
                log.time.append(status.time)
                log.speed.append(status.commanded_speed)
                log.turn_rate.append(status.commanded_turn_rate)
                log.evading.append(bool(status.evading))

    def pairs(self) -> list[tuple[str, str]]:
        return [(p, e) for p, rp in self.roles.items() for e, re in self.roles.items()
                if rp == "pursuer" and re == "evader"]

    # --- reading ----------------------------------------------------------------------------------

    def arrays(self, robot: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        with self._lock:
            track = self._tracks[robot]
            return np.array(track.time), np.array(track.xy).reshape(-1, 2), np.array(track.yaw)

    def min_distance(self) -> float | None:
        """The closest any pursuer came to any evader: over the tracks, or with none over
        the progress."""
        distances = [entry["min_distance_m"] for entry in self.pair_distances() if entry["min_distance_m"] is not None]
        if distances:
            return min(distances)
        with self._lock:
            return self.progress_min_distance

    def pair_distances(self) -> list[dict[str, object]]:
        """Per pursuer-evader pair (all of them: with several robots each pursuer chases the
        nearest evader it senses, so any pair may meet): the names and their closest distance."""
        entries = []
        for p, e in self.pairs():
            tp, xp, _ = self.arrays(p)
            te, xe, _ = self.arrays(e)
            n = min(len(tp), len(te))
            d = float(np.min(np.linalg.norm(xp[:n] - xe[:n], axis=1))) if n else None
            entries.append({"pursuer": p, "evader": e, "min_distance_m": d})
        return entries

    def path_length(self, robot: str) -> float:
        _, xy, _ = self.arrays(robot)
        return float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1))) if len(xy) > 1 else 0.0

    def limit_cycle(self) -> dict[str, object] | None:
        """Section III's two-robot cycle, fitted to the first pursuer-evader pair (the file's
        order); the entry names that pair, since with several robots there are others."""
        pairs = self.pairs()
        if not pairs:
            return None
        p, e = pairs[0]
        _, xp, _ = self.arrays(p)
        _, xe, _ = self.arrays(e)
        n = min(len(xp), len(xe))
        if n < 30:
            return None
        start = n - n // 3
        xp, xe = xp[start:n], xe[start:n]
        cycle = fit_limit_cycle(xp, xe)
        return None if cycle is None else {**cycle, "pursuer": p, "evader": e}

    def track_arrays(self) -> dict[str, np.ndarray]:
        """Every robot's track and commands as the named arrays of `tracks.npz`."""
        arrays: dict[str, np.ndarray] = {}
        with self._lock:
            for name, role in self.roles.items():
                track, log = self._tracks[name], self._status[name]
                arrays[f"{name}/role"] = np.array(role)
                samples = {"time": track.time, "torso_xy": track.xy, "yaw": track.yaw, "com_xy": track.com_xy,
                           "left_sole": track.left_sole, "right_sole": track.right_sole,
                           "status_time": log.time, "speed": log.speed, "turn_rate": log.turn_rate,
                           "evading": log.evading}
                for key, columns in (TRACK_WORLD_ARRAYS | TRACK_STATUS_ARRAYS).items():
                    array = np.array(samples[key], dtype=bool if key == "evading" else float)
                    arrays[f"{name}/{key}"] = array if columns is None else array.reshape(-1, columns)
        return arrays

    def save_tracks(self, path: Path) -> None:
        """`tracks.npz` for `pursuit report` (see the module's docstring)."""
        with open(path, "wb") as out:
            np.savez_compressed(out, **self.track_arrays())

    def status_summary(self, robot: str) -> dict[str, object]:
        with self._lock:
            log = self._status[robot]
            return {"tick_ms": percentiles(log.tick_ms), "mpc_solve_ms": percentiles(log.mpc_ms),
                    "qp_fallbacks": log.qp_fallbacks, "status_messages": log.count,
                    "evading_since_s": log.evading_since_s}


def fit_circle(points: np.ndarray) -> tuple[np.ndarray, float, float] | None:
    """(centre, radius, RMS residual) of the algebraic (Kåsa) fit, or None if degenerate."""
    a = np.column_stack([points, np.ones(len(points))])
    b = np.sum(points ** 2, axis=1)
    try:
        solution, *_ = np.linalg.lstsq(a, b, rcond=None)
    except np.linalg.LinAlgError:
        return None
    centre = solution[:2] / 2
    squared = solution[2] + float(centre @ centre)
    if not (math.isfinite(squared) and squared > 0):
        return None
    radius = math.sqrt(squared)
    residual = float(np.sqrt(np.mean((np.linalg.norm(points - centre, axis=1) - radius) ** 2)))
    return centre, radius, residual


def _sweep(points: np.ndarray, centre: np.ndarray) -> float:
    angles = np.unwrap(np.arctan2(points[:, 1] - centre[1], points[:, 0] - centre[0]))
    return float(abs(angles[-1] - angles[0]))


def fit_limit_cycle(pursuer: np.ndarray, evader: np.ndarray) -> dict[str, object] | None:
    fit = fit_circle(np.vstack([pursuer, evader]))
    if fit is None:
        return None
    centre, radius, residual = fit
    if radius > CYCLE_MAX_RADIUS_M or residual > CYCLE_MAX_RESIDUAL * radius:
        return None
    if min(_sweep(pursuer, centre), _sweep(evader, centre)) < CYCLE_MIN_SWEEP_RAD:
        return None
    dp, de = np.diff(pursuer, axis=0), np.diff(evader, axis=0)
    moving = (np.linalg.norm(dp, axis=1) > 1e-9) & (np.linalg.norm(de, axis=1) > 1e-9)
    if not moving.any():
        return None
    difference = np.arctan2(de[moving, 1], de[moving, 0]) - np.arctan2(dp[moving, 1], dp[moving, 0])
    relative = math.atan2(float(np.mean(np.sin(difference))), float(np.mean(np.cos(difference))))
    return {"radius_m": round(radius, 4), "center": [round(float(c), 4) for c in centre],
            "separation_m": round(float(np.mean(np.linalg.norm(pursuer - evader, axis=1))), 4),
            "relative_heading_rad": round(relative, 4), "residual_m": round(residual, 4)}
