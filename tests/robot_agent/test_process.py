"""The agent's wiring without a network: what it may subscribe to."""

from __future__ import annotations

import threading

import pytest

from messages.keys import Keys
from robot_agent.process import Agent, AgentOptions


class FakeSession:
    def __init__(self) -> None:
        self.declared: list[str] = []

    def declare_subscriber(self, key, callback):
        self.declared.append(key)
        return object()


def agent() -> tuple[Agent, FakeSession, Keys]:
    session = FakeSession()
    options = AgentOptions(name="red", role="pursuer", session="s1", fidelity="unicycle")
    return Agent(options, session, threading.Event()), session, Keys("s1")  # type: ignore[arg-type]


@pytest.mark.parametrize("key", [
    "pursuit/@v2/s1/world/state", "pursuit/@v2/s1/world/*", "pursuit/@v2/s1/**", "pursuit/@v2/**",
    "pursuit/@v2/s1/world/events", "pursuit/@v2/s1/sensors/blue", "pursuit/@v2/s1/sensors/*",
])
def test_an_agent_cannot_subscribe_to_the_ground_truth_or_others_sensors(key):
    a, session, _ = agent()
    with pytest.raises(ValueError, match="may not subscribe"):
        a.subscribe(key, lambda sample: None)
    assert session.declared == [] and a.subscriptions == []


def test_an_agent_subscribes_to_its_own_sensors():
    a, session, keys = agent()
    a.subscribe(keys.sensors("red"), lambda sample: None)
    assert session.declared == a.subscriptions == [keys.sensors("red")]


def test_options_are_checked():
    with pytest.raises(ValueError, match="role"):
        AgentOptions(name="red", role="referee", session="s", fidelity="lip")
    with pytest.raises(ValueError, match="fidelity"):
        AgentOptions(name="red", role="pursuer", session="s", fidelity="hover")
    assert AgentOptions(name="r", role="evader", session="s", fidelity="lip", sensor_rate_hz=25.0).sensor_every == 4
    assert AgentOptions(name="r", role="evader", session="s", fidelity="lip", sensor_rate_hz=None).sensor_every == 1
