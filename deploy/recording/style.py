"""Colours and sizes are logged once per entity, static; each tick then logs only what
moves (Rerun combines the two per component). This halves the cost of a log call."""

from __future__ import annotations

from typing import Callable

import rerun as rr


def rgba(color: tuple[int, ...], alpha: int = 255) -> int:
    r, g, b = color[:3]
    a = color[3] if len(color) > 3 else alpha
    return (r << 24) | (g << 16) | (b << 8) | a


class Styles:
    def __init__(self, rec: rr.RecordingStream) -> None:
        self.rec = rec
        self.done: set[str] = set()

    def once(self, path: str, make: Callable[[], object]) -> None:
        """Log ``make()`` at ``path``, static, the first time only (built only then)."""
        if path not in self.done:
            self.done.add(path)
            self.rec.log(path, make(), static=True)
