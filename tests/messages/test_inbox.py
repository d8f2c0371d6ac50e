"""`Inbox`, for real on loopback: samples taken on the waiting thread, in order; timeouts
kept (short and long) although Zenoh's channel has none; the wake-up tokens never leave the
process; a closed session ends a wait; a full channel holds (no sample lost).

No wall-clock upper bounds: a wait that should end early (a sample came, the session
closed) is given a timeout far beyond the test's own (`pytest.mark.timeout`), so a wait that
does not end fails the test instead of making it slow; that a timeout is never cut short
is a lower bound, which a loaded machine cannot break."""

from __future__ import annotations

import threading
import time

import pytest
import zenoh

from messages.inbox import WAKER_POLL_S, Inbox, _Waker
from loopback import client, router  # noqa: F401 - router is a fixture


def wait_until_matched(publisher: zenoh.Publisher, timeout: float = 5.0) -> None:
    give_up = time.monotonic() + timeout
    while not publisher.matching_status.matching:
        assert time.monotonic() < give_up, "the subscriber never reached the publisher"
        time.sleep(0.01)


NEVER_S = 600.0  # a timeout no test waits for: past the test's own timeout


@pytest.mark.timeout(120)
def test_samples_come_in_order_and_timeouts_hold(router):
    receiver, sender = client(router), client(router)
    try:
        inbox = Inbox(receiver, "inboxtest/command/*", "inboxtest/command/red")
        publisher = sender.declare_publisher("inboxtest/command/blue")
        wait_until_matched(publisher)
        for i in range(20):
            publisher.put(f"m{i}".encode())
        taken = []
        while len(taken) < 20:
            sample = inbox.take(2.0)
            assert sample is not None, taken
            taken.append(sample.payload.to_bytes().decode())
        assert taken == [f"m{i}" for i in range(20)]
        assert inbox.take_ready() is None
        # Shorter and longer than the waker's poll: each wait ends with None, not before its
        # timeout (and ends at all: the test's timeout guards that), and leaves no token
        # behind that the next wait would mistake for its own.
        for timeout in (0.01, WAKER_POLL_S / 2, 2 * WAKER_POLL_S, 0.25):
            started = time.monotonic()
            assert inbox.take(timeout) is None
            assert time.monotonic() - started >= timeout, timeout
        # A sample during a wait ends it, however long the timeout.
        threading.Timer(0.1, publisher.put, args=(b"late",)).start()
        sample = inbox.take(NEVER_S)
        assert sample is not None and sample.payload.to_bytes() == b"late"
        publisher.put(b"after")
        assert inbox.take(NEVER_S).payload.to_bytes() == b"after"
        assert inbox.take_ready() is None and not inbox.closed
    finally:
        sender.close()
        receiver.close()


def test_waits_ended_by_a_sample_before_their_deadline_do_not_wake_the_waker(router):
    """The world's loop: it waits up to `WAKER_POLL_S` at a time for each command, and the
    command comes first. Those waits cost the waker nothing: it keeps its own period
    instead of waking at each wait's start."""
    receiver, sender = client(router), client(router)
    try:
        inbox = Inbox(receiver, "inboxtest4/command/*", "inboxtest4/command/red")
        publisher = sender.declare_publisher("inboxtest4/command/blue")
        wait_until_matched(publisher)
        waker = _Waker.instance()
        samples, period = 60, 0.005
        looks = waker.looks
        started = time.monotonic()
        feeder = threading.Thread(target=lambda: [(time.sleep(period), publisher.put(b"c")) for _ in range(samples)])
        feeder.start()
        for _ in range(samples):
            assert inbox.take(WAKER_POLL_S) is not None
        feeder.join()
        elapsed = time.monotonic() - started
        # About one look per waker period over the whole loop, far fewer than one per wait.
        assert waker.looks - looks <= elapsed / WAKER_POLL_S + 3, (waker.looks - looks, elapsed)
    finally:
        sender.close()
        receiver.close()


def test_wake_tokens_stay_in_the_process_and_are_never_taken(router):
    receiver, other = client(router), client(router)
    try:
        seen = []
        held = other.declare_subscriber("inboxtest2/**", lambda s: seen.append(s))  # noqa: F841
        inbox = Inbox(receiver, "inboxtest2/sensors/red", "inboxtest2/sensors/red")
        time.sleep(0.3)
        for _ in range(5):
            assert inbox.take(0.02) is None  # each timeout puts a token on the key
        time.sleep(0.3)
        assert seen == []  # not one reached another session
        assert inbox.take_ready() is None  # and tokens left over from those waits are skipped
    finally:
        other.close()
        receiver.close()


@pytest.mark.timeout(60)
def test_closing_the_session_ends_a_wait(router):
    session = client(router)
    inbox = Inbox(session, "inboxtest3/a", "inboxtest3/a")
    threading.Timer(0.2, session.close).start()
    assert inbox.take(NEVER_S) is None
    assert inbox.closed


def test_a_wake_key_the_inbox_does_not_hear_is_refused(router):
    session = client(router)
    try:
        with pytest.raises(ValueError, match="wake key"):
            Inbox(session, "inboxtest4/command/*", "inboxtest4/sensors/red")
    finally:
        session.close()


def test_a_full_channel_holds_the_sender_back_and_loses_nothing(router):
    receiver, sender = client(router), client(router)
    try:
        inbox = Inbox(receiver, "inboxtest5/a", "inboxtest5/a", capacity=8)
        publisher = sender.declare_publisher("inboxtest5/a", congestion_control=zenoh.CongestionControl.BLOCK)
        wait_until_matched(publisher)
        n = 200
        threading.Thread(target=lambda: [publisher.put(str(i).encode()) for i in range(n)], daemon=True).start()
        time.sleep(0.3)  # the channel fills while nobody takes
        taken = []
        while len(taken) < n:
            sample = inbox.take(5.0)
            assert sample is not None, len(taken)
            taken.append(int(sample.payload.to_bytes()))
        assert taken == list(range(n))
    finally:
        sender.close()
        receiver.close()
