"""The ground truth's track as the world publishes it, kept by the world for the run's
figures and metrics, so that nobody has to read every world state off the wire for them.

Per robot, at every world state it is in: the time, the torso's planar position and yaw,
the whole-body CoM's planar position and both soles' planar poses: the arrays
`TRACK_ARRAYS` names, as ``NAME/<array>`` in an ``.npz`` file (plain float arrays, loadable
with ``allow_pickle=False``). Values are the published ones, bit for bit. The rows live in
arrays that double when full: a 120 s episode of two robots at 100 Hz is about 2 MB.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from messages.angles import yaw_of_quaternion
from messages.world import WorldState

# name → columns per sample (None: one value)
TRACK_ARRAYS = {"time": None, "torso_xy": 2, "yaw": None, "com_xy": 2, "left_sole": 3, "right_sole": 3}


def _layout() -> tuple[dict[str, slice], int]:
    """Where each array sits in a row, and the row's width."""
    slices, start = {}, 0
    for name, columns in TRACK_ARRAYS.items():
        slices[name] = slice(start, start + (columns or 1))
        start += columns or 1
    return slices, start


_SLICES, ROW = _layout()
INITIAL_ROWS = 1024


class TrackLog:
    """Every robot's rows, one per world state it appears in."""

    def __init__(self) -> None:
        self._rows: dict[str, np.ndarray] = {}
        self._count: dict[str, int] = {}

    def add(self, state: WorldState) -> None:
        for robot in state.robots:
            rows = self._rows.get(robot.name)
            n = self._count.get(robot.name, 0)
            if rows is None or n == len(rows):
                grown = np.empty((max(INITIAL_ROWS, 2 * n), ROW))
                if rows is not None:
                    grown[:n] = rows
                rows = self._rows[robot.name] = grown
            row = rows[n]
            row[_SLICES["time"]] = state.time
            row[_SLICES["torso_xy"]] = robot.base_pose[:2]
            row[_SLICES["yaw"]] = yaw_of_quaternion(robot.base_pose[3:])
            row[_SLICES["com_xy"]] = robot.com[:2]
            row[_SLICES["left_sole"]] = robot.left_sole
            row[_SLICES["right_sole"]] = robot.right_sole
            self._count[robot.name] = n + 1

    def arrays(self) -> dict[str, np.ndarray]:
        out = {}
        for name, rows in self._rows.items():
            rows = rows[:self._count[name]]
            for key, columns in TRACK_ARRAYS.items():
                part = rows[:, _SLICES[key]]
                out[f"{name}/{key}"] = part[:, 0].copy() if columns is None else part.copy()
        return out

    def save(self, path: Path) -> None:
        with open(path, "wb") as out:
            np.savez(out, **self.arrays())


def load_track_arrays(path: Path) -> dict[str, np.ndarray]:
    """A file `TrackLog.save` wrote, as its named arrays."""
    with np.load(path, allow_pickle=False) as archive:
        return {key: archive[key] for key in archive.files}
