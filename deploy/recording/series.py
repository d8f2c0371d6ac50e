"""Time series of the agents' Status: v and ω commands, heading error, MPC solve and tick
times, late and missed ticks, QP fallbacks; the foot forces from the sensors; the
pursuer–evader distances (drawn by robots.py). Each message's values are buffered as they
came and turned into rows for all buffered ticks at once (`Sink.defer`).

Every series of a robot is drawn in the robot's colour (a plot's second and third series
of one robot in lighter tints), known once the episode is: series styled before it are
styled again then."""

from __future__ import annotations

from functools import partial
from typing import TYPE_CHECKING, Callable, Iterable

import numpy as np
import rerun as rr

from deploy.recording.style import Color, tint
from messages.body import Proprioception
from messages.robot import FSR_NAMES
from messages.telemetry import Status

if TYPE_CHECKING:
    from deploy.recording.columns import Entity, Sink

_LEFT = np.array([name.startswith("left") for name in FSR_NAMES])


class SeriesView:
    def __init__(self, sink: Sink) -> None:
        self.sink = sink
        self.styled: set[str] = set()
        self.colors: dict[str, Color] = {}
        self._expansions: dict[tuple[str, Callable], Callable[[list], Iterable[Entity]]] = {}

    def set_colors(self, colors: dict[str, Color]) -> None:
        """Each robot's colour, from the episode."""
        self.colors = dict(colors)
        for robot in self.styled:
            self._log_styles(robot)

    def _style(self, robot: str) -> None:
        if robot not in self.styled:
            self.styled.add(robot)
            self._log_styles(robot)

    def _log_styles(self, robot: str) -> None:
        # (path, series names, the tint of the first): the heading plot has two entities
        # per robot, the second in the tint.
        for path, names, first in ((f"plots/speed/{robot}", [robot], 0), (f"plots/turn_rate/{robot}", [robot], 0),
                                   (f"plots/heading/{robot}/error", [f"{robot} heading error"], 0),
                                   (f"plots/heading/{robot}/next_step_turn", [f"{robot} next step θ − support θ"], 1),
                                   (f"plots/timing/{robot}", [f"{robot} MPC solve", f"{robot} tick"], 0),
                                   (f"plots/late/{robot}", [f"{robot} late", f"{robot} missed",
                                                            f"{robot} QP fallbacks"], 0),
                                   (f"plots/feet/{robot}", [f"{robot} left", f"{robot} right"], 0)):
            self.sink.static(path, self._lines(robot, names, first))

    def style_pair(self, pursuer: str, evader: str) -> None:
        """A pursuer–evader distance, drawn in the pursuer's colour."""
        self.sink.static(f"plots/distance/{pursuer}-{evader}", self._lines(pursuer, [f"{pursuer}–{evader}"]))

    def _lines(self, robot: str, names: list[str], first: int = 0) -> rr.SeriesLines:
        color = self.colors.get(robot)
        if color is None:  # before the episode: Rerun's own colours until then
            return rr.SeriesLines(names=names)
        return rr.SeriesLines(names=names, colors=[tint(color, first + i) for i in range(len(names))])

    def log_status(self, s: Status) -> None:
        self._style(s.robot)
        # The values as they came; the plots' rows are built when sent (`status_rows`).
        self.sink.defer(f"plots/*/{s.robot}", (s.commanded_speed, s.commanded_turn_rate, s.heading_error, s.mpc_solve_ms,
                                               s.tick_ms, s.late_ticks, s.missed_ticks, s.qp_fallbacks),
                        self._expansion(s.robot, status_rows))

    def log_sensors(self, p: Proprioception) -> None:
        self._style(p.robot)
        self.sink.defer(f"plots/feet/{p.robot}", p.foot_force, self._expansion(p.robot, feet_rows))

    def _expansion(self, robot: str, rows: Callable[..., Iterable[Entity]]) -> Callable[[list], Iterable[Entity]]:
        expand = self._expansions.get((robot, rows))
        if expand is None:  # one object per robot and kind: the buffer's key stays the same
            expand = self._expansions[(robot, rows)] = partial(rows, robot)
        return expand


def status_rows(robot: str, values: list[tuple]) -> Iterable[Entity]:
    """v, ω, heading error, MPC solve and tick times, late and missed ticks and QP
    fallbacks of every buffered status: one row each per status."""
    table = np.array(values, dtype=float)  # (n, 8); the counts are ints on the wire, plotted as floats
    n = len(table)
    for path, columns in ((f"plots/speed/{robot}", [0]), (f"plots/turn_rate/{robot}", [1]),
                          (f"plots/heading/{robot}/error", [2]),
                          (f"plots/timing/{robot}", [3, 4]), (f"plots/late/{robot}", [5, 6, 7])):
        yield path, rr.Scalars, {"scalars": (table[:, columns].reshape(-1), np.full(n, len(columns)))}, None


def feet_rows(robot: str, forces: list[np.ndarray]) -> Iterable[Entity]:
    """The left and right foot's summed force of every buffered proprioception."""
    force = np.stack([np.asarray(f, dtype=float) for f in forces])
    sums = np.column_stack([force[:, _LEFT].sum(axis=1), force[:, ~_LEFT].sum(axis=1)])
    yield f"plots/feet/{robot}", rr.Scalars, {"scalars": (sums.reshape(-1), np.full(len(force), 2))}, None
