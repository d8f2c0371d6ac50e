"""The simulated body's read over a real Zenoh session on loopback: which of the measurements
that came since the last read the agent answers, as the body applies commands at once or
one tick late."""

from __future__ import annotations

import logging
import time

import numpy as np
import pytest
import zenoh

from loopback import client, router  # noqa: F401 (router: a fixture)
from messages.keys import Keys
from messages.runtime import DropCounter
from messages.template import TemplateSensors
from robot_agent.bodies.simulated import SimulatedBody


def sensors(tick: int) -> bytes:
    return TemplateSensors(robot="red", tick=tick, time=0.01 * tick, fidelity="unicycle", pose=np.zeros(3), v=0.0,
                           omega=0.0).encode()


def body_and_publisher(router, answer_behind: int):  # noqa: F811 (the fixture's value)
    session = client(router)
    keys = Keys("bodytest")
    body = SimulatedBody(session, keys, "red", TemplateSensors, lambda key, handler: session.declare_subscriber(
        key, handler), DropCounter(logging.getLogger("test"), "test"), answer_behind=answer_behind)
    publisher = session.declare_publisher(keys.sensors("red"), congestion_control=zenoh.CongestionControl.BLOCK)
    time.sleep(0.3)  # the subscription reaches the router
    return session, body, publisher


def arrived(publisher, ticks) -> None:
    for tick in ticks:
        publisher.put(sensors(tick))
    time.sleep(0.3)  # all of them in the body's inbox before it reads


@pytest.mark.parametrize("answer_behind, read, skipped", [
    (0, [3, 5], 3),  # a body that applies commands at once: only the newest is worth answering
    # One tick late: the one before the newest too, still in time for its step; not 3 once 5 is
    # out (the step that would have applied it is done).
    (1, [2, 4, 5], 2),
    (3, [1, 2, 3, 4, 5], 0),
])
def test_a_body_that_applies_commands_late_has_the_ticks_still_in_time_answered(router, answer_behind, read,  # noqa: F811
                                                                                 skipped):
    session, body, publisher = body_and_publisher(router, answer_behind)
    try:
        got = []
        arrived(publisher, [1, 2, 3])
        while (sensed := body.read(0.05)) is not None:
            got.append(sensed.tick)
            if sensed.tick == got[0]:
                arrived(publisher, [4, 5])  # two more while the agent computes
        assert got == read and body.skipped == skipped
        body.reset()  # a new world: its ticks start again, and nothing of the old one is left
        arrived(publisher, [1])
        assert body.read(1.0).tick == 1 and body.read(0.05) is None
    finally:
        session.close()
