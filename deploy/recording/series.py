"""Time series of the agents' Status: v and ω commands, heading error, MPC solve and tick
times, late and missed ticks, QP fallbacks; the foot forces from the sensors. Each
message's values are buffered as they came and turned into rows for all buffered ticks
at once (`Sink.defer`)."""

from __future__ import annotations

from functools import partial
from typing import TYPE_CHECKING, Callable, Iterable

import numpy as np
import rerun as rr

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
        self._expansions: dict[tuple[str, Callable], Callable[[list], Iterable[Entity]]] = {}

    def _style(self, robot: str) -> None:
        if robot in self.styled:
            return
        self.styled.add(robot)
        static = self.sink.static
        static(f"plots/commands/{robot}", rr.SeriesLines(names=[f"{robot} v", f"{robot} ω"]))
        static(f"plots/heading/{robot}/error", rr.SeriesLines(names=[f"{robot} heading error"]))
        static(f"plots/heading/{robot}/next_step_turn", rr.SeriesLines(names=[f"{robot} next step θ − support θ"]))
        static(f"plots/timing/{robot}", rr.SeriesLines(names=[f"{robot} MPC solve", f"{robot} tick"]))
        static(f"plots/late/{robot}", rr.SeriesLines(names=[f"{robot} late", f"{robot} missed", f"{robot} QP fallbacks"]))
        static(f"plots/feet/{robot}", rr.SeriesLines(names=[f"{robot} left", f"{robot} right"]))

    def style_pair(self, pair: str) -> None:
        self.sink.static(f"plots/distance/{pair}", rr.SeriesLines(names=[pair]))

    def log_status(self, s: Status) -> None:
        self._style(s.robot)
        # The values as they came; the four plots' rows are built when sent (`status_rows`).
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
    """v and ω, heading error, MPC solve and tick times, late and missed ticks and QP
    fallbacks of every buffered status: one row each per status."""
    table = np.array(values, dtype=float)  # (n, 8); the counts are ints on the wire, plotted as floats
    n = len(table)
    for path, columns in ((f"plots/commands/{robot}", [0, 1]), (f"plots/heading/{robot}/error", [2]),
                          (f"plots/timing/{robot}", [3, 4]), (f"plots/late/{robot}", [5, 6, 7])):
        yield path, rr.Scalars, {"scalars": (table[:, columns].reshape(-1), np.full(n, len(columns)))}, None


def feet_rows(robot: str, forces: list[np.ndarray]) -> Iterable[Entity]:
    """The left and right foot's summed force of every buffered proprioception."""
    force = np.stack([np.asarray(f, dtype=float) for f in forces])
    sums = np.column_stack([force[:, _LEFT].sum(axis=1), force[:, ~_LEFT].sum(axis=1)])
    yield f"plots/feet/{robot}", rr.Scalars, {"scalars": (sums.reshape(-1), np.full(len(force), 2))}, None
