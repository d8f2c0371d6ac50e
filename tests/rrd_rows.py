"""Reading back a Rerun recording in tests: rows per entity, and an entity's text logs."""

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


def text_logs(path: Path, entity: str) -> list[str]:
    """The texts of ``entity``'s TextLog rows, in the file's order."""
    texts = []
    for chunk in RrdReader(str(path)).stream().to_chunks():
        if chunk.entity_path == entity and not chunk.is_static:
            batch = chunk.to_record_batch()
            column = next(n for n in batch.schema.names if n.endswith(":text"))
            texts += [v[0] if isinstance(v, list) else v for v in batch.column(column).to_pylist()]
    return texts
