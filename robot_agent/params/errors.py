"""The one error a parameter set raises, naming the field (``walking.correction.gain``)."""

from __future__ import annotations


class ParamsError(ValueError):
    """A parameter file or override is malformed; the message names the field."""


def check(condition: bool, name: str, what: str) -> None:
    """Raise ``ParamsError("<name>: <what>")`` unless ``condition`` holds."""
    if not condition:
        raise ParamsError(f"{name}: {what}")
