"""Colours and sizes are logged once per entity, static; each tick then logs only what
moves (Rerun combines the two per component), which keeps the buffered rows small."""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable

if TYPE_CHECKING:
    from deploy.recording.columns import Sink


def rgba(color: tuple[int, ...], alpha: int = 255) -> int:
    r, g, b = color[:3]
    a = color[3] if len(color) > 3 else alpha
    return (r << 24) | (g << 16) | (b << 8) | a


class Styles:
    def __init__(self, sink: Sink) -> None:
        self.sink = sink
        self.done: set[str] = set()

    def once(self, path: str, make: Callable[[], object]) -> None:
        """Log ``make()`` at ``path``, static, the first time only (built only then)."""
        if path not in self.done:
            self.done.add(path)
            self.sink.static(path, make())
