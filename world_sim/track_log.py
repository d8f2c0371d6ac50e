"""The ground truth's track as the world publishes it, kept by the world for the run's
figures and metrics, so that nobody has to read every world state off the wire for them.

Per robot, at every world state it is in: the time, the torso's planar position and yaw,
the whole-body CoM's planar position and both soles' planar poses: the arrays
`TRACK_ARRAYS` names, as ``NAME/<array>`` in an ``.npz`` file (plain float arrays, loadable
with ``allow_pickle=False``). Values are the published ones, bit for bit.

Rows are kept in blocks of `BLOCK_ROWS` per robot (96 bytes a row). Given a spool
directory, every full block is appended to a file of raw float64 rows there, one per
robot, so that the world's memory stays flat however long the run (two robots at 100 Hz
make about 1.2 MB a minute); without one, the blocks stay in memory (a 120 s episode of two
robots is about 2 MB).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from messages.angles import yaw_of_quaternion
from messages.world import WorldState

# name → columns per sample (None: one value)
TRACK_ARRAYS = {"time": None, "torso_xy": 2, "yaw": None, "com_xy": 2, "left_sole": 3, "right_sole": 3}
BLOCK_ROWS = 1024
_F64 = np.dtype("<f8")


def _layout() -> tuple[dict[str, slice], int]:
    """Where each array sits in a row, and the row's width."""
    slices, start = {}, 0
    for name, columns in TRACK_ARRAYS.items():
        slices[name] = slice(start, start + (columns or 1))
        start += columns or 1
    return slices, start


_SLICES, ROW = _layout()


class TrackLog:
    """Every robot's rows, one per world state it appears in (``spool``: a directory for
    the full blocks, made if missing, its files replaced)."""

    def __init__(self, spool: Path | None = None, block_rows: int = BLOCK_ROWS) -> None:
        if block_rows < 1:
            raise ValueError(f"block_rows must be at least 1, got {block_rows}")
        self.spool = spool
        self._block_rows = block_rows
        self._blocks: dict[str, list[np.ndarray]] = {}  # full blocks kept in memory (no spool)
        self._files: dict[str, Path] = {}  # per robot, its spool file (numbered: names stay out of paths)
        self._rows: dict[str, np.ndarray] = {}  # the block being filled
        self._count: dict[str, int] = {}
        if spool is not None:
            spool.mkdir(parents=True, exist_ok=True)

    def add(self, state: WorldState) -> None:
        for robot in state.robots:
            name = robot.name
            rows = self._rows.get(name)
            if rows is None:
                rows = self._start(name)
            n = self._count[name]
            row = rows[n]
            row[_SLICES["time"]] = state.time
            row[_SLICES["torso_xy"]] = robot.base_pose[:2]
            row[_SLICES["yaw"]] = yaw_of_quaternion(robot.base_pose[3:])
            row[_SLICES["com_xy"]] = robot.com[:2]
            row[_SLICES["left_sole"]] = robot.left_sole
            row[_SLICES["right_sole"]] = robot.right_sole
            n += 1
            if n == len(rows):
                self._put_away(name, rows)
                n = 0
            self._count[name] = n

    def _start(self, name: str) -> np.ndarray:
        rows = self._rows[name] = np.empty((self._block_rows, ROW), dtype=_F64)
        self._count[name] = 0
        self._blocks[name] = []
        if self.spool is not None:
            path = self._files[name] = self.spool / f"robot-{len(self._files)}.f64"
            path.write_bytes(b"")
        return rows

    def _put_away(self, name: str, rows: np.ndarray) -> None:
        if self.spool is None:
            self._blocks[name].append(rows.copy())
            return
        with open(self._files[name], "ab") as out:
            out.write(rows.tobytes())

    def _all_rows(self, name: str) -> np.ndarray:
        parts = list(self._blocks[name])
        if self.spool is not None:
            parts.insert(0, np.fromfile(self._files[name], dtype=_F64).reshape(-1, ROW))
        parts.append(self._rows[name][:self._count[name]])
        return np.concatenate(parts)

    def arrays(self) -> dict[str, np.ndarray]:
        out = {}
        for name in self._rows:
            rows = self._all_rows(name)
            for key, columns in TRACK_ARRAYS.items():
                part = rows[:, _SLICES[key]]
                out[f"{name}/{key}"] = part[:, 0].copy() if columns is None else part.copy()
        return out

    def save(self, path: Path) -> None:
        with open(path, "wb") as out:
            np.savez(out, **self.arrays())

    def remove_spool(self) -> None:
        """Delete the spool directory (once the track is saved)."""
        if self.spool is not None:
            shutil.rmtree(self.spool, ignore_errors=True)


def load_track_arrays(path: Path) -> dict[str, np.ndarray]:
    """A file `TrackLog.save` wrote, as its named arrays."""
    with np.load(path, allow_pickle=False) as archive:
        return {key: archive[key] for key in archive.files}
