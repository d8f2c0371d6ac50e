"""Opening a Zenoh session from one of our JSON5 config files, with command-line overrides.

The files under `deploy/zenoh/` say how a run is laid out (a router and its clients on one
machine, or across several); a test or a launcher only changes the endpoint, so the
override replaces the file's `connect` or `listen` endpoints and keeps everything else.
A client cannot open while its router is not up yet (Zenoh fails at once), so
`open_session` retries for a while: processes of a run may start in any order.

`Inbox`: a subscription whose samples the waiting thread takes itself (a control loop's
inputs), with a timeout; see there.
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
import weakref
from pathlib import Path
from typing import Callable, Sequence

import zenoh

log = logging.getLogger(__name__)

MODES = ("client", "peer", "router")
RETRY_INTERVAL_S = 0.2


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
    for key, endpoints in (("connect/endpoints", connect), ("listen/endpoints", listen)):
        if endpoints:
            try:
                config.insert_json5(key, json.dumps(list(endpoints)))
            except zenoh.ZError as exc:
                raise SessionConfigError(f"zenoh {key.split('/')[0]} {list(endpoints)}: {_first_line(exc)}") from None
    return config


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


# --- Inbox ---------------------------------------------------------------------------------

INBOX_CAPACITY = 1024
WAKER_POLL_S = 0.05  # the waker looks at the waiting inboxes at least this often


class Inbox:
    """One subscription's samples, taken by the thread that waits for them.

    Why: a subscriber with a Python callback costs every sample two hand-offs. Zenoh runs
    the callback on a Python thread of its own (zenoh-python's default, "indirect"), which
    must take the GIL, and that callback then wakes the loop waiting for the sample, which
    takes the GIL again; each is a thread wake-up, and on a loaded machine a scheduling
    delay. Here the samples go into Zenoh's own channel (a `FifoChannel`, filled on
    Zenoh's Rust threads without the GIL) and `take` blocks in Rust until one is there: one
    wake-up, and only the receiving thread touches Python.

    A Rust `recv` has no timeout, so timeouts come from one waker thread per process: a
    thread waiting in `take(timeout)` leaves its deadline where the waker looks (no
    signal, no wake-up of the waker in the common case that the sample comes first), and
    when a deadline passes the waker puts a session-local sample (never sent to the
    network: `Locality.SESSION_LOCAL`) with this inbox's random token attached on ``wake_key``,
    which must be matched by ``key``. `take` recognises its token and returns None once its
    deadline has passed; a token that arrives late, after a real sample, is skipped.
    Timeouts shorter than `WAKER_POLL_S` nudge the waker; longer ones cost nothing.

    ``subscribe(key, handler)`` declares the subscriber (default: on ``session``), so that
    a caller that records its subscriptions (the agent) can. The channel holds
    `INBOX_CAPACITY` samples: when it is full Zenoh waits for room (it never drops), so
    whoever takes from an inbox must keep up, as a control loop does.
    """

    def __init__(self, session: zenoh.Session, key: str, wake_key: str,
                 subscribe: Callable[[str, object], object] | None = None, capacity: int = INBOX_CAPACITY) -> None:
        if not zenoh.KeyExpr(key).includes(zenoh.KeyExpr(wake_key)):
            raise ValueError(f"the wake key {wake_key!r} must be one the inbox's key {key!r} matches")
        handler = zenoh.handlers.FifoChannel(capacity)
        declare = subscribe or session.declare_subscriber
        self._subscriber = declare(key, handler)
        self._waker = session.declare_publisher(wake_key, allowed_destination=zenoh.Locality.SESSION_LOCAL)
        self._token = b"\x00inbox-wake:" + os.urandom(16)
        self._deadline: float | None = None  # set while a thread waits with a timeout
        self._woken_for: float | None = None  # the deadline the waker has sent a token for
        self.closed = False
        self._waker_thread = _Waker.instance()
        self._waker_thread.watch(self)

    def take(self, timeout: float) -> zenoh.Sample | None:
        """The next sample, waiting up to ``timeout`` s for it; None when none came in
        time, or the subscription has ended (then `closed` is set)."""
        subscriber = self._subscriber
        deadline: float | None = None
        while True:
            try:
                sample = subscriber.try_recv()
                if sample is None:
                    now = time.monotonic()
                    if deadline is None:
                        deadline = now + timeout
                    if now >= deadline:
                        return None
                    self._deadline = deadline
                    if deadline - now < WAKER_POLL_S:
                        self._waker_thread.nudge()
                    try:
                        sample = subscriber.recv()
                    finally:
                        self._deadline = None
            except zenoh.ZError:  # the subscriber was undeclared, or its session closed
                self.closed = True
                return None
            if self._is_token(sample):
                if deadline is not None and time.monotonic() >= deadline:
                    return None
                continue  # a token sent for an earlier wait
            return sample

    def take_ready(self) -> zenoh.Sample | None:
        """A sample that is already there, or None at once (wake tokens are skipped)."""
        while True:
            try:
                sample = self._subscriber.try_recv()
            except zenoh.ZError:
                self.closed = True
                return None
            if sample is None:
                return None
            if self._is_token(sample):
                continue
            return sample

    def _is_token(self, sample: zenoh.Sample) -> bool:
        attachment = sample.attachment
        return attachment is not None and attachment.to_bytes() == self._token

    def _wake_if_due(self, now: float) -> float | None:
        """The waker's part: wake a wait whose deadline passed; the deadline still to come."""
        deadline = self._deadline
        if deadline is None:
            return None
        if deadline > now:
            return deadline
        if self._woken_for != deadline:
            self._woken_for = deadline
            try:
                self._waker.put(b"", attachment=self._token)
            except zenoh.ZError:  # the session is closing: the waiting recv ends anyway
                pass
        return None


class _Waker:
    """The thread that ends timed-out `Inbox.take` waits (one per process, started on the
    first inbox, a daemon: it holds the inboxes weakly and exits with the process)."""

    _instance: _Waker | None = None
    _instance_lock = threading.Lock()

    @classmethod
    def instance(cls) -> _Waker:
        with cls._instance_lock:
            if cls._instance is None:
                cls._instance = cls()
            return cls._instance

    def __init__(self) -> None:
        self._inboxes: weakref.WeakSet[Inbox] = weakref.WeakSet()
        self._lock = threading.Lock()
        self._nudged = threading.Event()
        threading.Thread(target=self._run, name="inbox-waker", daemon=True).start()

    def watch(self, inbox: Inbox) -> None:
        with self._lock:
            self._inboxes.add(inbox)

    def nudge(self) -> None:
        """A wait shorter than the poll began: look at once (and then until its deadline)."""
        self._nudged.set()

    def _run(self) -> None:
        while True:
            now = time.monotonic()
            look = now + WAKER_POLL_S
            with self._lock:
                inboxes = list(self._inboxes)
            for inbox in inboxes:
                due = inbox._wake_if_due(now)
                if due is not None and due < look:
                    look = due
            del inboxes
            self._nudged.wait(max(0.0, look - time.monotonic()))
            self._nudged.clear()
