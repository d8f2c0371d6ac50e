"""Time series of the agents' Status: v and ω commands, heading error, MPC solve and tick
times, late and missed ticks, QP fallbacks; the foot forces from the sensors."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import rerun as rr

from messages.body import Proprioception
from messages.robot import FSR_NAMES
from messages.telemetry import Status

if TYPE_CHECKING:
    from deploy.recording.columns import Sink

_LEFT = np.array([name.startswith("left") for name in FSR_NAMES])


class SeriesView:
    def __init__(self, sink: Sink) -> None:
        self.sink = sink
        self.styled: set[str] = set()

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
        row = self.sink.row
        # Floats as rr.Scalars would store them (the counts are ints on the wire).
        row(f"plots/commands/{s.robot}", rr.Scalars, scalars=(float(s.commanded_speed), float(s.commanded_turn_rate)))
        row(f"plots/heading/{s.robot}/error", rr.Scalars, scalars=(float(s.heading_error),))
        row(f"plots/timing/{s.robot}", rr.Scalars, scalars=(float(s.mpc_solve_ms), float(s.tick_ms)))
        row(f"plots/late/{s.robot}", rr.Scalars,
            scalars=(float(s.late_ticks), float(s.missed_ticks), float(s.qp_fallbacks)))

    def log_sensors(self, p: Proprioception) -> None:
        self._style(p.robot)
        force = np.asarray(p.foot_force, dtype=float)
        self.sink.row(f"plots/feet/{p.robot}", rr.Scalars, scalars=(float(force[_LEFT].sum()), float(force[~_LEFT].sum())))
