"""Footsteps from a sole's track: the places where the sole stood still.

The world reports each sole's planar pose at every state, not when it touched down, so a
footstep is read off the motion: a run of samples in which the sole moves slower than
`STILL_SPEED_MPS` and turns slower than `STILL_TURN_RATE_RADPS`, lasting at least
`MIN_STANCE_S`, is one footstep at the run's mean pose. Two consecutive stances closer than
`MERGE_DISTANCE_M` are one footstep (a sole that slid a little, or paused in a sample
where it jittered), so a robot standing still leaves one footstep per foot, not many.
A sole that glides continuously (the unicycle template carries its soles with the torso)
leaves none.
"""

from __future__ import annotations

import numpy as np

STILL_SPEED_MPS = 0.02
STILL_TURN_RATE_RADPS = 0.2
MIN_STANCE_S = 0.05
MERGE_DISTANCE_M = 0.01


def detect_footsteps(time: np.ndarray, sole: np.ndarray) -> np.ndarray:
    """(K, 3) planar poses [x, y, yaw] of the footsteps of one sole, in time order.

    ``time`` (n,) increasing, ``sole`` (n, 3) planar poses of the sole at those times."""
    time, sole = np.asarray(time, dtype=float), np.asarray(sole, dtype=float)
    if len(time) != len(sole) or sole.ndim != 2 or sole.shape[1] != 3:
        raise ValueError(f"detect_footsteps: time {time.shape} and sole {sole.shape} do not match as (n,), (n, 3)")
    if len(time) < 2:
        return np.zeros((0, 3))
    dt = np.diff(time)
    speed = np.linalg.norm(np.diff(sole[:, :2], axis=0), axis=1) / dt
    turn = np.abs(np.angle(np.exp(1j * np.diff(sole[:, 2])))) / dt
    still_step = (speed < STILL_SPEED_MPS) & (turn < STILL_TURN_RATE_RADPS)  # between samples i and i+1
    steps: list[np.ndarray] = []
    for first, last in _runs(still_step):  # samples first..last+1 stood still
        if time[last + 1] - time[first] < MIN_STANCE_S:
            continue
        pose = _mean_pose(sole[first:last + 2])
        if steps and np.linalg.norm(pose[:2] - steps[-1][:2]) < MERGE_DISTANCE_M:
            continue  # the same footstep again
        steps.append(pose)
    return np.array(steps).reshape(-1, 3)


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) indices of every run of True in ``flags``."""
    padded = np.concatenate([[False], flags, [False]]).astype(np.int8)
    edges = np.diff(padded)
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), ends.tolist()))


def _mean_pose(poses: np.ndarray) -> np.ndarray:
    yaw = np.angle(np.mean(np.exp(1j * poses[:, 2])))
    return np.array([poses[:, 0].mean(), poses[:, 1].mean(), yaw])
