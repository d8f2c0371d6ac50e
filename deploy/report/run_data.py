"""One finished run as the figures need it: its summary, its scenario and its tracks.

Everything comes from files `pursuit run` writes (see `deploy.metrics.RunMetrics.save_tracks`
and `deploy.launcher`); a missing or unreadable file is a `ReportError` naming it, so an
old run directory or a damaged file gives one clear line rather than a traceback.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from deploy.metrics import TRACK_STATUS_ARRAYS, TRACK_WORLD_ARRAYS
from world_sim.scenario import Scenario, ScenarioError, load_scenario

SUMMARY_FILE = "summary.json"
TRACKS_FILE = "tracks.npz"
SCENARIO_FILE = "scenario.toml"


class ReportError(Exception):
    """A run directory cannot be drawn; the text says which file and why."""


@dataclass(frozen=True)
class RobotTrack:
    """One robot's ground truth (world frame, per world state) and its commands (per status)."""

    name: str
    role: str
    time: np.ndarray  # (n,) s
    torso_xy: np.ndarray  # (n, 2) m
    yaw: np.ndarray  # (n,) rad, of the torso
    com_xy: np.ndarray  # (n, 2) m, whole-body centre of mass
    left_sole: np.ndarray  # (n, 3) planar poses [x, y, yaw]
    right_sole: np.ndarray  # (n, 3)
    status_time: np.ndarray  # (m,) s
    speed: np.ndarray  # (m,) m/s, commanded v
    turn_rate: np.ndarray  # (m,) rad/s, commanded omega
    evading: np.ndarray  # (m,) bool


@dataclass(frozen=True)
class RunData:
    directory: Path
    summary: dict
    scenario: Scenario
    robots: dict[str, RobotTrack]  # in the order the scenario lists them

    @property
    def label(self) -> str:
        return f"{self.directory.resolve().name} ({self.summary.get('scenario', '?')}, {self.summary.get('fidelity', '?')})"

    def pairs(self) -> list[tuple[RobotTrack, RobotTrack]]:
        """Every (pursuer, evader) pair."""
        return [(p, e) for p in self.robots.values() for e in self.robots.values()
                if p.role == "pursuer" and e.role == "evader"]




def load_run(directory: str | Path) -> RunData:
    directory = Path(directory)
    if not directory.is_dir():
        raise ReportError(f"{directory}: not a directory (expected the --out DIR of `pursuit run`)")
    summary = _load_summary(directory / SUMMARY_FILE)
    tracks = _load_tracks(directory / TRACKS_FILE)
    scenario = _load_scenario(directory / SCENARIO_FILE)
    names = [robot.name for robot in scenario.robots]
    missing = [name for name in names if name not in tracks]
    if missing:
        raise ReportError(f"{directory / TRACKS_FILE}: no track for robot(s) {', '.join(missing)} of the scenario")
    return RunData(directory=directory, summary=summary, scenario=scenario, robots={n: tracks[n] for n in names})


def _missing(path: Path) -> ReportError:
    return ReportError(f"{path}: missing (written by `pursuit run`; runs made before figures existed lack "
                       f"{path.name}: run again)")


def _load_summary(path: Path) -> dict:
    if not path.is_file():
        raise _missing(path)
    try:
        summary = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ReportError(f"{path}: not readable JSON ({exc})") from None
    if not isinstance(summary, dict):
        raise ReportError(f"{path}: expected a JSON object")
    return summary


def _load_scenario(path: Path) -> Scenario:
    if not path.is_file():
        raise _missing(path)
    try:
        return load_scenario(path)
    except ScenarioError as exc:
        raise ReportError(str(exc)) from None


def _load_tracks(path: Path) -> dict[str, RobotTrack]:
    if not path.is_file():
        raise _missing(path)
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {key: archive[key] for key in archive.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise ReportError(f"{path}: not a readable tracks file ({type(exc).__name__}: {exc})") from None
    names = sorted({key.split("/", 1)[0] for key in arrays if "/" in key})
    if not names:
        raise ReportError(f"{path}: holds no robot track")
    return {name: _robot_track(path, name, arrays) for name in names}


def _robot_track(path: Path, name: str, arrays: dict[str, np.ndarray]) -> RobotTrack:
    def take(field: str, columns: int | None, length: int | None) -> np.ndarray:
        key = f"{name}/{field}"
        if key not in arrays:
            raise ReportError(f"{path}: no array {key!r}")
        array = arrays[key]
        shape = (length if length is not None else array.shape[0],) if columns is None else \
            (length if length is not None else array.shape[0], columns)
        if array.ndim != len(shape) or array.shape != shape:
            raise ReportError(f"{path}: {key!r} has shape {array.shape}, expected {shape}")
        if array.dtype.kind in "fi" and not np.all(np.isfinite(array)):
            raise ReportError(f"{path}: {key!r} holds non-finite values")
        return array

    role_key = f"{name}/role"
    if role_key not in arrays or arrays[role_key].dtype.kind != "U":
        raise ReportError(f"{path}: no text array {role_key!r}")
    time = take("time", None, None)
    if len(time) > 1 and not np.all(np.diff(time) > 0):
        raise ReportError(f"{path}: '{name}/time' is not increasing")
    world = {field: take(field, columns, len(time)) for field, columns in TRACK_WORLD_ARRAYS.items()}
    status_time = take("status_time", None, None)
    status = {field: take(field, columns, len(status_time)) for field, columns in TRACK_STATUS_ARRAYS.items()}
    return RobotTrack(name=name, role=str(arrays[role_key]), **world, **status)
