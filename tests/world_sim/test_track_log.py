"""The world's track: the rows it keeps of every world state, in memory or spooled to disk
block by block, give the same arrays, bit for bit, and a spooled log holds one block at most."""

from __future__ import annotations

import numpy as np
import pytest

from messages.angles import yaw_of_quaternion
from messages.world import RobotState, WorldState
from world_sim.track_log import ROW, TrackLog, load_track_arrays


def states(n: int, seed: int = 3) -> list[WorldState]:
    """``n`` world states of two robots wandering at random (blue joins at the 5th)."""
    rng = np.random.default_rng(seed)
    out = []
    for tick in range(n):
        robots = []
        for name in ("red", "blue") if tick >= 5 else ("red",):
            q = rng.normal(size=4)
            robots.append(RobotState(name=name, base_pose=np.concatenate([rng.normal(size=3), q / np.linalg.norm(q)]),
                                     com=rng.normal(size=3), left_sole=rng.normal(size=3),
                                     right_sole=rng.normal(size=3)))
        out.append(WorldState(tick=tick, time=0.01 * tick, robots=tuple(robots)))
    return out


def expected(fed: list[WorldState], name: str) -> dict[str, np.ndarray]:
    mine = [(s.time, r) for s in fed for r in s.robots if r.name == name]
    return {"time": np.array([t for t, _ in mine]),
            "torso_xy": np.array([r.base_pose[:2] for _, r in mine]),
            "yaw": np.array([yaw_of_quaternion(r.base_pose[3:]) for _, r in mine]),
            "com_xy": np.array([r.com[:2] for _, r in mine]),
            "left_sole": np.array([r.left_sole for _, r in mine]),
            "right_sole": np.array([r.right_sole for _, r in mine])}


@pytest.mark.parametrize("spooled", [False, True])
@pytest.mark.parametrize("n", [1, 7, 8, 50])  # within a block, one block exactly plus one, several
def test_the_track_holds_every_state_whether_kept_in_memory_or_spooled(tmp_path, spooled, n):
    fed = states(n)
    log = TrackLog(tmp_path / "spool" if spooled else None, block_rows=6)
    for state in fed:
        log.add(state)
    arrays = log.arrays()
    assert sorted(arrays) == sorted(f"{name}/{key}" for name in ({"red", "blue"} if n > 5 else {"red"})
                                    for key in expected(fed, "red"))
    for name in ("red", "blue") if n > 5 else ("red",):
        for key, values in expected(fed, name).items():
            np.testing.assert_array_equal(arrays[f"{name}/{key}"], values)
    log.save(tmp_path / "track.npz")
    saved = load_track_arrays(tmp_path / "track.npz")
    assert sorted(saved) == sorted(arrays)
    assert all(np.array_equal(saved[key], arrays[key]) for key in arrays)


def test_a_spooled_track_keeps_one_block_in_memory_and_the_rest_on_disk(tmp_path):
    spool = tmp_path / "world-tracks.npz.rows"
    log = TrackLog(spool, block_rows=10)
    fed = states(95)
    for count, state in enumerate(fed, start=1):
        log.add(state)
        on_disk = sorted(p.stat().st_size for p in spool.iterdir())
        red_rows, blue_rows = count, max(0, count - 5)
        assert on_disk == sorted(8 * ROW * 10 * (rows // 10) for rows in (red_rows, blue_rows) if rows or count > 5)
    assert sum(block.size for blocks in log._blocks.values() for block in blocks) == 0  # nothing else kept
    log.remove_spool()
    assert not spool.exists()


def test_a_new_track_in_the_same_spool_starts_afresh(tmp_path):
    """A world started again into the same run directory: its track is its own."""
    spool = tmp_path / "rows"
    first = TrackLog(spool, block_rows=4)
    for state in states(30):
        first.add(state)
    second = TrackLog(spool, block_rows=4)
    fed = states(9, seed=8)
    for state in fed:
        second.add(state)
    np.testing.assert_array_equal(second.arrays()["red/torso_xy"], expected(fed, "red")["torso_xy"])


def test_a_block_has_a_row_at_least():
    with pytest.raises(ValueError, match="at least 1"):
        TrackLog(block_rows=0)
