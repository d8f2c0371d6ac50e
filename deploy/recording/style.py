"""Each robot's colour, and colours and sizes logged once per entity, static; each tick
then logs only what moves (Rerun combines the two per component), which keeps the
buffered rows small.

A robot has one colour everywhere: its body, trails and footsteps in the scene, and
every series of it in the plots (its second and third series of a plot in lighter tints,
`tint`). A robot named after a colour is drawn in that colour (the scenarios name their
robots so: red, blue, green); any other takes its role's colours in turn."""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable, Iterable

if TYPE_CHECKING:
    from deploy.recording.columns import Sink

Color = tuple[int, int, int]

NAMED_COLORS: dict[str, Color] = {
    "red": (220, 60, 50), "blue": (50, 110, 220), "green": (40, 160, 70), "orange": (235, 140, 30),
    "purple": (150, 80, 200), "yellow": (220, 190, 30), "cyan": (30, 180, 200), "magenta": (210, 60, 170),
}
ROLE_COLORS: dict[str, tuple[Color, ...]] = {
    "pursuer": (NAMED_COLORS["red"], NAMED_COLORS["orange"], NAMED_COLORS["magenta"]),
    "evader": (NAMED_COLORS["blue"], NAMED_COLORS["cyan"], NAMED_COLORS["purple"]),
}
OTHER_COLOR: Color = (120, 120, 120)
TINTS = (0.0, 0.4, 0.65)  # towards white: a robot's first, second and third series in one plot


def rgba(color: tuple[int, ...], alpha: int = 255) -> int:
    r, g, b = color[:3]
    a = color[3] if len(color) > 3 else alpha
    return (r << 24) | (g << 16) | (b << 8) | a


def robot_colors(robots: Iterable[tuple[str, str]]) -> dict[str, Color]:
    """(name, role) of an episode's robots, in its order → each robot's colour."""
    colors: dict[str, Color] = {}
    taken: dict[str, int] = {}
    for name, role in robots:
        if name.lower() in NAMED_COLORS:
            colors[name] = NAMED_COLORS[name.lower()]
            continue
        palette = ROLE_COLORS.get(role, (OTHER_COLOR,))
        colors[name] = palette[taken.get(role, 0) % len(palette)]
        taken[role] = taken.get(role, 0) + 1
    return colors


def tint(color: Color, series: int) -> Color:
    """The colour of a robot's ``series``-th series in one plot: 0 its own, then lighter."""
    mix = TINTS[min(series, len(TINTS) - 1)]
    return tuple(round(c + (255 - c) * mix) for c in color)  # type: ignore[return-value]


class Styles:
    def __init__(self, sink: Sink) -> None:
        self.sink = sink
        self.done: set[str] = set()

    def once(self, path: str, make: Callable[[], object]) -> None:
        """Log ``make()`` at ``path``, static, the first time only (built only then)."""
        if path not in self.done:
            self.done.add(path)
            self.sink.static(path, make())
