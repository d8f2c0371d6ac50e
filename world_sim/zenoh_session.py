"""Opening a Zenoh session from one of our JSON5 config files, with command-line overrides.

The files under `deploy/zenoh/` say how a run is laid out (a router and its clients on one
machine, or across several); a test or a launcher only changes the endpoint, so the
override replaces the file's `connect` or `listen` endpoints and keeps everything else.
A client cannot open while its router is not up yet (Zenoh fails at once), so
`open_session` retries for a while: processes of a run may start in any order.

The receiving end of a control loop's subscriptions (`messages.inbox.Inbox`) lives with the
wire schema, since agents and the world both use it and do not import each other.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from pathlib import Path
from typing import Sequence

import zenoh

log = logging.getLogger(__name__)

MODES = ("client", "peer", "router")
RETRY_INTERVAL_S = 0.2
# Batches each priority's transmission queue holds, in every process, where the config file
# does not say (Zenoh's default is 2). A message sent with DROP congestion
# control (sensors and telemetry in real time) is dropped once its queue has been full for
# a millisecond, and express messages take a batch each: with two, a reader whose link lags
# a few milliseconds on a loaded machine (the recorder) lost some of every robot's sensors
# in each real-time minute; with sixteen, none. The batches are allocated only when used.
TX_QUEUE_BATCHES = 16
TX_QUEUE_KEY = "transport/link/tx/queue/size"


class SessionConfigError(ValueError):
    """A config file or endpoint that Zenoh rejects; the text says which."""


def load_config(path: str | Path | None, *, mode: str | None = None, connect: Sequence[str] = (),
                listen: Sequence[str] = ()) -> zenoh.Config:
    """The config in ``path`` (Zenoh's defaults when None), with ``connect`` / ``listen``
    endpoints replacing the file's when given."""
    try:
        config = zenoh.Config.from_file(str(path)) if path is not None else zenoh.Config()
    except zenoh.ZError as exc:
        raise SessionConfigError(f"zenoh config {path}: {_first_line(exc)}") from None
    if mode is not None:
        if mode not in MODES:
            raise SessionConfigError(f"zenoh mode {mode!r} is not one of {', '.join(MODES)}")
        config.insert_json5("mode", json.dumps(mode))
    _deepen_tx_queues(config)
    for key, endpoints in (("connect/endpoints", connect), ("listen/endpoints", listen)):
        if endpoints:
            try:
                config.insert_json5(key, json.dumps(list(endpoints)))
            except zenoh.ZError as exc:
                raise SessionConfigError(f"zenoh {key.split('/')[0]} {list(endpoints)}: {_first_line(exc)}") from None
    return config


def _deepen_tx_queues(config: zenoh.Config) -> None:
    """`TX_QUEUE_BATCHES` for every priority whose queue size the file left at Zenoh's default."""
    default = json.loads(zenoh.Config().get_json(TX_QUEUE_KEY))
    sizes = json.loads(config.get_json(TX_QUEUE_KEY))
    deeper = {priority: TX_QUEUE_BATCHES if size == default.get(priority) else size for priority, size in sizes.items()}
    if deeper != sizes:
        config.insert_json5(TX_QUEUE_KEY, json.dumps(deeper))


def open_session(config: zenoh.Config, retry_s: float = 0.0, stop: threading.Event | None = None) -> zenoh.Session:
    """A session; while it fails to open (no router yet), retry until ``retry_s`` passed or
    ``stop`` is set, then raise `SessionConfigError` with Zenoh's reason."""
    give_up = time.monotonic() + retry_s
    attempts = 0
    while True:
        attempts += 1
        try:
            return zenoh.open(config)
        except zenoh.ZError as exc:
            if time.monotonic() >= give_up or (stop is not None and stop.is_set()):
                raise SessionConfigError(f"cannot open a zenoh session after {attempts} attempt(s): "
                                         f"{_first_line(exc)}") from None
            if attempts == 1:
                log.info("zenoh: %s; retrying for up to %.0f s", _first_line(exc), retry_s)
            if stop is not None:
                stop.wait(RETRY_INTERVAL_S)
            else:
                time.sleep(RETRY_INTERVAL_S)


def _first_line(exc: Exception) -> str:
    # Zenoh appends the Rust source location; the reason alone reads better in a log line.
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return text.split(" at /")[0].strip()
