"""The text log: episode events, what the agents' status says changed (QP fallbacks,
evasion, falls), what a real robot's body did to keep it safe (its state and every new
intervention), processes joining and leaving (liveliness), and what the recorder
refused."""

from __future__ import annotations

from typing import TYPE_CHECKING

import rerun as rr

from messages.safety import BodyStatus
from messages.telemetry import Status
from messages.world import EpisodeEvent

if TYPE_CHECKING:
    from deploy.recording.columns import Sink

_EVENT_LEVELS = {"capture": "WARN", "fall": "ERROR", "deadline_miss": "WARN", "robot_lost": "WARN"}
_BODY_STATE_LEVELS = {"active": "INFO", "ramping_up": "INFO", "ramping_down": "INFO", "off": "INFO",
                      "holding": "WARN", "safe_stop": "ERROR", "fallen": "ERROR"}


class LogsView:
    def __init__(self, sink: Sink) -> None:
        # Text entries are rare: logged directly, at the current time (`Sink.log`).
        self.log = sink.log
        self.last: dict[str, Status] = {}
        self.last_body: dict[str, BodyStatus] = {}

    def event(self, e: EpisodeEvent) -> None:
        who = f" [{e.robot}]" if e.robot else ""
        self.log("log/events", rr.TextLog(f"{e.kind}{who} at tick {e.tick}: {e.detail}",
                                              level=_EVENT_LEVELS.get(e.kind, "INFO")))

    def status(self, s: Status) -> list[str]:
        """Log what changed since the robot's last status; returns the lines (for tests)."""
        before = self.last.get(s.robot)
        self.last[s.robot] = s
        lines = []
        if before is None:
            lines.append((f"{s.robot} ({s.role}) reports: {s.state}", "INFO"))
        else:
            if s.qp_fallbacks > before.qp_fallbacks:
                lines.append((f"{s.robot}: {s.qp_fallbacks - before.qp_fallbacks} QP fallback(s), "
                              f"{s.qp_fallbacks} since start", "WARN"))
            if s.evading != before.evading:
                lines.append((f"{s.robot}: evasion {'started' if s.evading else 'ended'}", "INFO"))
            if s.fell and not before.fell:
                lines.append((f"{s.robot}: fell", "ERROR"))
            if s.state != before.state:
                lines.append((f"{s.robot}: {before.state} → {s.state}", "DEBUG"))
        for text, level in lines:
            self.log("log/agents", rr.TextLog(text, level=level))
        return [text for text, _ in lines]

    def body(self, b: BodyStatus) -> list[str]:
        """Log a body's state changes and its new interventions since its last status;
        returns the lines (for tests)."""
        before = self.last_body.get(b.robot)
        self.last_body[b.robot] = b
        lines = []
        if before is None or b.state != before.state:
            lines.append((f"{b.robot} body: {b.state}: {b.reason}", _BODY_STATE_LEVELS.get(b.state, "INFO")))
        now, then = b.interventions(), before.interventions() if before is not None else {}
        new = {name: count - then.get(name, 0) for name, count in now.items() if count > then.get(name, 0)}
        if new:
            listed = ", ".join(f"{count} {name.replace('_', ' ')}" for name, count in new.items())
            lines.append((f"{b.robot} body at cycle {b.tick}: {listed}", "WARN"))
        for text, level in lines:
            self.log("log/bodies", rr.TextLog(text, level=level))
        return [text for text, _ in lines]

    def presence(self, participant: str, name: str, alive: bool) -> None:
        self.log("log/liveliness", rr.TextLog(f"{participant} {name} {'joined' if alive else 'left'}",
                                                  level="INFO" if alive else "WARN"))

    def refused(self, key: str, reason: str, count: int) -> None:
        self.log("log/recorder", rr.TextLog(f"refused a payload on {key} ({count} so far): {reason}",
                                                level="WARN"))

    def note(self, text: str, level: str = "INFO") -> None:
        self.log("log/recorder", rr.TextLog(text, level=level))
