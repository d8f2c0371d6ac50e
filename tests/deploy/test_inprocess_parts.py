"""The in-process runner's pieces (deploy/inprocess.py) on a real lip world: nothing from
the other side is trusted more than over the wire."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from deploy.commands.world import find_scenario, resolve_scenario, with_overrides
from deploy.inprocess import InProcessRun
from deploy.launcher import RunOptions
from messages.keys import Kind
from messages.runtime import DropCounter
from messages.sensing import LineOfSightRequest
from messages.template import LipCommand
from robot_agent.bodies import DirectBody
from world_sim.process import Refusal


def in_process(tmp_path: Path, seconds: float = 0.5) -> InProcessRun:
    path = find_scenario("on-path")
    scenario = with_overrides(resolve_scenario(str(path)), 4, seconds)
    return InProcessRun(RunOptions(scenario=scenario, scenario_path=path.resolve(), fidelity="lip", out=tmp_path,
                                   record=False, progress=None))


def test_a_direct_body_checks_the_sensors_as_the_wire_body_does(tmp_path):
    run = in_process(tmp_path)
    world, sent = run.world, []
    drops = DropCounter(logging.getLogger("test"), "test")
    body = DirectBody(run.keys, "red", Kind.SENSORS.type_at("lip"), drops, lambda key, payload: sent.append(key))
    world.sensing.update(0, 0.0, world.physics.poses())
    body.deliver(world.physics.proprioception("blue", 0).encode())  # another robot's
    body.deliver(b"\x93garbage")
    assert body.read(0.0) is None and sum(drops.counts().values()) == 2
    body.deliver(world.physics.proprioception("red", 0).encode())
    body.deliver(world.physics.proprioception("red", 1).encode())
    sensed = body.read(0.0)
    assert sensed.robot == "red" and sensed.tick == 1 and body.skipped == 1
    body.deliver(world.physics.proprioception("red", 1).encode())  # not newer than the last
    assert body.read(0.0) is None and sum(drops.counts().values()) == 3
    body.send(sensed)  # whatever it is given goes out encoded on its own command key
    assert sent == [run.keys.command("red")] and body.published == {run.keys.command("red"): 1}


def test_the_world_refuses_what_it_would_refuse_on_the_wire(tmp_path):
    world = in_process(tmp_path).world
    world.sensing.update(0, 0.0, world.physics.poses())
    keys = world.keys
    # A question on red's key naming blue, one about a tick not held, one on no robot's key.
    asked = [world.answer_request("los", keys.los_query("red"), LineOfSightRequest(robot="blue", tick=0).encode()),
             world.answer_request("los", keys.los_query("red"), LineOfSightRequest(robot="red", tick=7).encode()),
             world.answer_request("los", "pursuit/@v2/x/los/green", LineOfSightRequest(robot="red", tick=0).encode())]
    assert all(isinstance(a, Refusal) for a in asked) and "ask on your own" in asked[0].reason
    assert world.queries["refused"] == 3 and world.queries["not_held"] == 1
    answer = world.answer_request("los", keys.los_query("red"), LineOfSightRequest(robot="red", tick=0).encode())
    assert isinstance(answer, bytes) and world.queries["los"] == 1
    # A command that does not decode, and one on blue's key naming red: dropped, never applied.
    world.clock.open(0)
    world.take_command(keys.command("blue"), b"\x00")
    red = LipCommand(robot="red", tick=0, zmp_velocity=np.zeros(2), heading=0.0, landing=None, landing_side=None)
    world.take_command(keys.command("blue"), red.encode())
    assert world.clock.answered() == frozenset() and world.drops.total() == 5
    world.take_command(keys.command("red"), red.encode())
    assert world.clock.answered() == frozenset({"red"})


def test_an_in_process_run_that_fails_says_so_in_its_summary(tmp_path, monkeypatch):
    run = in_process(tmp_path)

    def broken(sensed):
        raise RuntimeError("a controller bug")

    monkeypatch.setattr(run.agents["blue"], "tick", broken)
    summary = run.run()
    assert summary["failure"] is not None and "a controller bug" in summary["failure"]
    assert summary["end"] == "failure" and (tmp_path / "summary.json").is_file()


@pytest.mark.parametrize("change, why", [(dict(clock="realtime"), "lockstep only"), (dict(record=True), "record")])
def test_the_in_process_runner_refuses_what_it_cannot_run(tmp_path, change, why):
    path = find_scenario("on-path")
    options = dict(scenario=resolve_scenario(str(path)), scenario_path=path, fidelity="lip", out=tmp_path,
                   record=False, progress=None)
    with pytest.raises(ValueError, match=why):
        InProcessRun(RunOptions(**{**options, **change}))
