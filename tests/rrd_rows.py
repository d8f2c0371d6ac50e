"""Reading back a Rerun recording in tests: rows per entity."""

from __future__ import annotations

import collections
from pathlib import Path

from rerun.chunk import RrdReader


def temporal_rows(path: Path) -> dict[str, int]:
    """How many rows each entity has on the timelines (static data left out)."""
    rows: collections.Counter = collections.Counter()
    for chunk in RrdReader(str(path)).stream().to_chunks():
        if not chunk.is_static:
            rows[chunk.entity_path] += chunk.num_rows
    return rows
