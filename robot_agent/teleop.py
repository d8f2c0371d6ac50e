"""A velocity given by hand in place of laws (1)-(2): for a robot with no world to ask (a real
NAO on its own) or a person walking it.

`pursuit agent ... --velocity V,W` starts the agent with (v, ω) = (V, W) and asks the world
nothing (no line of sight, no closest obstacle): the gait walks (3)-(9) on that command.
While it runs, each line on the agent's standard input changes it:

    0.1 0        walk forward at 0.1 m/s
    0.05 0.3     forward and turning left at 0.3 rad/s
    0 0          stop (the gait lands the foot in the air first, then stands)

Two numbers, separated by blanks or a comma; blank lines and lines starting with ``#`` are
ignored; anything else is refused with a logged warning naming the line, and the command
stays as it was. The end of the input keeps the last command (stop with ``0 0``, or end the
agent: SIGINT/SIGTERM).
"""

from __future__ import annotations

import logging
import math
import threading
from typing import Callable, TextIO

from messages.template import MAX_SPEED, MAX_TURN_RATE

log = logging.getLogger("agent")


def parse_velocity(text: str, what: str = "velocity") -> tuple[float, float]:
    """``"v w"`` or ``"v,w"`` as (v m/s, ω rad/s); a ValueError naming ``what`` otherwise."""
    parts = text.replace(",", " ").split()
    if len(parts) != 2:
        raise ValueError(f"{what}: expected two numbers 'v w' (m/s, rad/s), got {text.strip()!r}")
    try:
        v, omega = float(parts[0]), float(parts[1])
    except ValueError:
        raise ValueError(f"{what}: expected two numbers 'v w' (m/s, rad/s), got {text.strip()!r}") from None
    if not (math.isfinite(v) and abs(v) <= MAX_SPEED):
        raise ValueError(f"{what}: v must be a finite speed within ±{MAX_SPEED} m/s, got {parts[0]}")
    if not (math.isfinite(omega) and abs(omega) <= MAX_TURN_RATE):
        raise ValueError(f"{what}: ω must be a finite turn rate within ±{MAX_TURN_RATE} rad/s, got {parts[1]}")
    return v, omega


def read_velocities(stream: TextIO, apply: Callable[[float, float], None], stop: threading.Event) -> threading.Thread:
    """A daemon thread that reads ``stream`` line by line and hands each valid (v, ω) to
    ``apply`` until the stream ends or ``stop`` is set."""

    def loop() -> None:
        for number, line in enumerate(stream, start=1):
            if stop.is_set():
                return
            text = line.strip()
            if not text or text.startswith("#"):
                continue
            try:
                v, omega = parse_velocity(text, f"standard input, line {number}")
            except ValueError as exc:
                log.warning("%s; the command stays as it was", exc)
                continue
            log.info("velocity from standard input: v %.3f m/s, ω %.3f rad/s", v, omega)
            apply(v, omega)

    thread = threading.Thread(target=loop, name="velocity-input", daemon=True)
    thread.start()
    return thread


__all__ = ["parse_velocity", "read_velocities"]
