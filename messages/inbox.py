"""A subscription whose samples the waiting thread takes itself, with a timeout: how a
control loop (the world's, an agent's) receives its inputs. Shared by `world_sim` and
`robot_agent`, which do not import each other, so it lives with the wire schema.
"""

from __future__ import annotations

import math
import os
import threading
import time
import weakref
from typing import Callable

import zenoh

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
    A deadline before the waker's next look nudges it; later ones cost nothing (a loop that
    waits up to `WAKER_POLL_S` at a time, as the world's does, never wakes it).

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
                    self._waker_thread.wake_by(deadline)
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
        self._look_at = math.inf  # when the waker looks next; inf while it is looking
        self.looks = 0  # how often it has looked (each is a wake-up of its thread)
        threading.Thread(target=self._run, name="inbox-waker", daemon=True).start()

    def watch(self, inbox: Inbox) -> None:
        with self._lock:
            self._inboxes.add(inbox)

    def wake_by(self, deadline: float) -> None:
        """A wait until ``deadline`` began (its inbox holds it already): if the waker would
        look only later, or is looking now and may have missed it, it looks again at once."""
        if deadline < self._look_at:
            self._nudged.set()

    def _run(self) -> None:
        while True:
            # Cleared before looking, and `_look_at` at inf while looking: a deadline set
            # meanwhile nudges, and the wait below then returns at once.
            self._look_at = math.inf
            self._nudged.clear()
            self.looks += 1
            now = time.monotonic()
            look = now + WAKER_POLL_S
            with self._lock:
                inboxes = list(self._inboxes)
            for inbox in inboxes:
                due = inbox._wake_if_due(now)
                if due is not None and due < look:
                    look = due
            del inboxes
            self._look_at = look
            self._nudged.wait(max(0.0, look - time.monotonic()))
