"""What every process shares at run time: percentiles, drop counting, counted publishing,
stopping on signals; and the one angle wrap."""

from __future__ import annotations

import logging
import math
import os
import signal
import threading
import time

import numpy as np
import pytest
import zenoh

from loopback import client, router  # noqa: F401 (a fixture)
from messages.angles import wrap_angle
from messages.runtime import (MSGPACK, RESYNC_QUIET_S, RESYNC_RUN, TICKS_AHEAD, CountedPublishers, DropCounter, Samples,
                              TickWindow, percentiles, stop_on_signals)


def test_percentiles_of_samples_and_of_none():
    assert percentiles([]) is None
    assert percentiles(iter(())) is None
    # Linear between order statistics: p99 of 1, 2, 3 lies 98 % of the way from 1 to 3.
    assert percentiles([3.0, 1.0, 2.0]) == {"p50": 2.0, "p99": pytest.approx(2.98), "max": 3.0}
    # Any iterable, in the caller's unit.
    from collections import deque
    assert percentiles(deque([0.001, 0.002, 0.004]), scale=1e3) == {"p50": 2.0, "p99": pytest.approx(3.96),
                                                                     "max": 4.0}
    one = percentiles([0.123456789])
    assert one == {"p50": 0.1235, "p99": 0.1235, "max": 0.1235}  # rounded to 4 decimals


def test_samples_keep_the_newest_in_order_in_memory_fixed_from_the_start():
    samples = Samples(5)
    assert len(samples) == 0 and percentiles(samples) is None
    held = samples._ring
    for value in (3.0, 1.0, 2.0):
        samples.append(value)
    assert len(samples) == 3 and list(samples) == [3.0, 1.0, 2.0]
    assert percentiles(samples) == percentiles([3.0, 1.0, 2.0])
    for value in range(10, 17):  # 10 values in all: the first five are gone
        samples.append(float(value))
    assert len(samples) == 5 and samples.values().tolist() == [12.0, 13.0, 14.0, 15.0, 16.0]
    assert percentiles(samples, scale=2.0) == percentiles([24.0, 26.0, 28.0, 30.0, 32.0])
    assert samples._ring is held and held.nbytes == 5 * 8  # the one buffer, allocated at the start
    samples.values()[0] = -1.0
    assert samples.values()[0] == 12.0  # a copy
    with pytest.raises(ValueError, match="at least 1"):
        Samples(0)


def test_drops_are_counted_per_kind_and_logged_first_then_every_hundredth(caplog):
    drops = DropCounter(logging.getLogger("test-drops"), "world")
    with caplog.at_level(logging.WARNING, logger="test-drops"):
        for i in range(250):
            assert drops.drop("command", f"k/{i % 3}", "garbage") == i + 1
        drops.drop("request", "k/q", "no payload")
    assert drops.counts() == {"command": 250, "request": 1} and drops.total() == 251
    logged = [r.getMessage() for r in caplog.records]
    # The 1st-5th, the 100th and the 200th command, and the one request.
    assert len(logged) == 8
    assert logged[0] == "world: dropped command on k/0: garbage (1 so far)"
    assert logged[5] == "world: dropped command on k/0: garbage (100 so far)"
    assert logged[-1] == "world: dropped request on k/q: no payload (1 so far)"
    assert [DropCounter.logs(n) for n in (1, 5, 6, 99, 100, 101, 200)] == [True, True, False, False, True, False, True]


def test_drops_by_key_count_each_key_apart():
    drops = DropCounter(logging.getLogger("test-drops"), "recorder", by_key=True)
    drops.drop("a payload", "s/plan/red", "bad")
    drops.drop("a payload", "s/plan/red", "bad")
    drops.drop("a payload", "s/status/blue", "bad")
    assert drops.counts() == {"s/plan/red": 2, "s/status/blue": 1}


def test_counted_publishers_count_what_they_put_per_key(router):  # noqa: F811
    sender, receiver = client(router), client(router)
    try:
        got: list[bytes] = []
        held = receiver.declare_subscriber("runtimetest/**", lambda s: got.append(s.payload.to_bytes()))  # noqa: F841
        out = CountedPublishers(sender)
        out.declare("a", "runtimetest/a", encoding=MSGPACK)
        out.declare("b", "runtimetest/b", encoding=MSGPACK, congestion_control=zenoh.CongestionControl.BLOCK)
        assert out.published == {}  # a key counts once something is put on it
        probes = 0
        give_up = time.monotonic() + 5.0
        while not got:  # until the subscription has reached the sender
            assert time.monotonic() < give_up
            out.put("a", b"probe")
            probes += 1
            time.sleep(0.02)
        for i in range(3):
            out.put("b", bytes([i]))
        out.put("a", b"x")
        assert out.published == {"runtimetest/a": probes + 1, "runtimetest/b": 3}
        while got[-1] != b"x":
            assert time.monotonic() < give_up + 5.0, got
            time.sleep(0.01)
        assert got[-4:] == [b"\x00", b"\x01", b"\x02", b"x"]
        with pytest.raises(KeyError):
            out.put("never declared", b"")
    finally:
        sender.close()
        receiver.close()


def test_signals_set_the_stop_flag_inside_the_block_only():
    before = signal.getsignal(signal.SIGTERM)
    stop = threading.Event()
    with stop_on_signals(stop, logging.getLogger("test-signals")):
        os.kill(os.getpid(), signal.SIGTERM)
        give_up = time.monotonic() + 5.0
        while not stop.is_set():  # the handler runs between bytecodes of this thread
            assert time.monotonic() < give_up
            time.sleep(0.01)
        stop.clear()
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C: the same, no KeyboardInterrupt
        while not stop.is_set():
            assert time.monotonic() < give_up
            time.sleep(0.01)
    assert signal.getsignal(signal.SIGTERM) is before


def test_signals_are_left_alone_off_the_main_thread():
    before = signal.getsignal(signal.SIGTERM)
    seen = []

    def body() -> None:
        with stop_on_signals(threading.Event()):
            seen.append(signal.getsignal(signal.SIGTERM))

    worker = threading.Thread(target=body)
    worker.start()
    worker.join()
    assert seen == [before]


def test_the_angle_wrap_is_half_open_and_keeps_the_direction():
    assert wrap_angle(math.pi) == -math.pi
    assert wrap_angle(-math.pi) == -math.pi
    assert wrap_angle(3 * math.pi) == pytest.approx(-math.pi)
    # Just below −π the modulo rounds up to a full circle; the wrap still says −π, never +π.
    assert wrap_angle(math.nextafter(-math.pi, -math.inf)) == -math.pi
    assert wrap_angle(0.0) == 0.0 and wrap_angle(1.0) == 1.0 and wrap_angle(-1.0) == -1.0
    rng = np.random.default_rng(3)
    for angle in rng.uniform(-50.0, 50.0, 2000):
        wrapped = wrap_angle(float(angle))
        assert -math.pi <= wrapped < math.pi
        assert math.cos(wrapped) == pytest.approx(math.cos(angle), abs=1e-9)
        assert math.sin(wrapped) == pytest.approx(math.sin(angle), abs=1e-9)


class _Wall:
    def __init__(self) -> None:
        self.now = 50.0

    def __call__(self) -> float:
        return self.now


def test_tick_window_refuses_the_future_and_the_past_and_never_adopts_them():
    wall = _Wall()
    window = TickWindow(0.01, clock=wall)
    assert window.check(2**62) == "tick 4611686018427387904 is beyond any session"
    assert window.floor == -1
    assert window.check(0) is None and window.floor == 0
    for tick in range(1, 10):
        wall.now += 0.001  # faster than real time (lockstep): consecutive ticks always pass
        assert window.check(tick) is None
    assert "from the future" in window.check(2**62)
    assert "from the future" in window.check(9 + TICKS_AHEAD + 1)
    assert window.check(9) == "tick 9 after tick 9" and window.check(3) == "tick 3 after tick 9"
    assert window.floor == 9
    assert window.check(10) is None  # the real stream goes on
    wall.now += 1.0  # a second of wall time: a real-time world may be 200 ticks further
    assert window.check(10 + TICKS_AHEAD + 150) is None
    assert window.resyncs == 0


def test_tick_window_follows_a_stream_that_really_moved_but_not_a_forgery_in_a_live_one():
    wall = _Wall()
    window = TickWindow(0.01, clock=wall)
    assert window.check(1_000_000) is None  # a forged first tick becomes the floor...
    refused = []
    for tick in range(RESYNC_RUN + 200):  # ...until the real stream, from tick 0, is a run
        wall.now += 0.01
        refused.append(window.check(tick))
        if refused[-1] is None:
            break
    assert window.floor == tick and window.resyncs == 1
    assert tick >= RESYNC_RUN - 1 and wall.now - 50.0 >= RESYNC_QUIET_S
    assert all("after tick 1000000" in reason for reason in refused[:-1])
    # Forgeries interleaved with a live stream, even a run of them, are never adopted.
    floor = window.floor
    for step in range(100):
        wall.now += 0.01
        for forged in range(RESYNC_RUN + 1):
            assert window.check(10**7 + step * 10 + forged) is not None
        assert window.check(floor + step + 1) is None
    assert window.floor == floor + 100 and window.resyncs == 1
    window.reset()
    assert window.check(0) is None
