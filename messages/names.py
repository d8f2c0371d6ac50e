"""What a name (robot, session, participant) may look like: it becomes a key-expression
chunk, so it must be a plain word that no Zenoh wildcard or reserved character can hide in."""

from __future__ import annotations

import re

MAX_NAME_LEN = 64
NAME_PATTERN = r"[A-Za-z0-9_-]+"  # the whole name must match

_NAME = re.compile(NAME_PATTERN)


# Names already found valid: a session uses a handful (its robots, frames), checked in
# every message; bounded so that a peer sending ever new names cannot grow it.
_VALID: set[str] = set()
_VALID_HELD = 1024


def name_problem(name: object) -> str | None:
    """Why ``name`` is not a valid name, or None when it is."""
    if type(name) is str and name in _VALID:
        return None
    if not isinstance(name, str):
        return f"must be a string, not {type(name).__name__}"
    if not name:
        return "must not be empty"
    if len(name) > MAX_NAME_LEN:
        return f"longer than {MAX_NAME_LEN} characters"
    if _NAME.fullmatch(name) is None:
        return f"{name!r} may only contain A-Z a-z 0-9 _ -"
    if type(name) is str and len(_VALID) < _VALID_HELD:
        _VALID.add(name)
    return None
