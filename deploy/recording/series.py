"""Time series of the agents' Status: v and ω commands, heading error, MPC solve and tick
times, late and missed ticks, QP fallbacks; the foot forces from the sensors."""

from __future__ import annotations

import numpy as np
import rerun as rr

from messages.body import Proprioception
from messages.robot import FSR_NAMES
from messages.telemetry import Status

_LEFT = np.array([name.startswith("left") for name in FSR_NAMES])


class SeriesView:
    def __init__(self, rec: rr.RecordingStream) -> None:
        self.rec = rec
        self.styled: set[str] = set()

    def _style(self, robot: str) -> None:
        if robot in self.styled:
            return
        self.styled.add(robot)
        rec = self.rec
        rec.log(f"plots/commands/{robot}", rr.SeriesLines(names=[f"{robot} v", f"{robot} ω"]), static=True)
        rec.log(f"plots/heading/{robot}/error", rr.SeriesLines(names=[f"{robot} heading error"]), static=True)
        rec.log(f"plots/heading/{robot}/next_step_turn", rr.SeriesLines(names=[f"{robot} next step θ − support θ"]),
                static=True)
        rec.log(f"plots/timing/{robot}", rr.SeriesLines(names=[f"{robot} MPC solve", f"{robot} tick"]), static=True)
        rec.log(f"plots/late/{robot}", rr.SeriesLines(names=[f"{robot} late", f"{robot} missed",
                                                             f"{robot} QP fallbacks"]), static=True)
        rec.log(f"plots/feet/{robot}", rr.SeriesLines(names=[f"{robot} left", f"{robot} right"]), static=True)

    def style_pair(self, pair: str) -> None:
        self.rec.log(f"plots/distance/{pair}", rr.SeriesLines(names=[pair]), static=True)

    def log_status(self, s: Status) -> None:
        self._style(s.robot)
        rec = self.rec
        rec.log(f"plots/commands/{s.robot}", rr.Scalars([s.commanded_speed, s.commanded_turn_rate]))
        rec.log(f"plots/heading/{s.robot}/error", rr.Scalars([s.heading_error]))
        rec.log(f"plots/timing/{s.robot}", rr.Scalars([s.mpc_solve_ms, s.tick_ms]))
        rec.log(f"plots/late/{s.robot}", rr.Scalars([s.late_ticks, s.missed_ticks, s.qp_fallbacks]))

    def log_sensors(self, p: Proprioception) -> None:
        self._style(p.robot)
        force = np.asarray(p.foot_force, dtype=float)
        self.rec.log(f"plots/feet/{p.robot}", rr.Scalars([float(force[_LEFT].sum()), float(force[~_LEFT].sum())]))
