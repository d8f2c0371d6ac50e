"""`pursuit run --in-process`: a lockstep session in one process, without Zenoh.

The same world (`world_sim.process.World`: physics, sensing oracle, clock, episode rules)
and the same agents (`robot_agent.process.Agent`: laws (1)-(2), the gait, the walking
controller, the one-tick sensing delay) as `pursuit run --lockstep`, driven tick by tick
by `World.play`; only the transport differs. Every message still crosses as the bytes its
schema encodes (messages/), decoded and checked on the other side as over the wire:

    world  ──► proprioception bytes ──► DirectBody.deliver ──► Agent.tick
    Agent.tick ──► command bytes ──► World.take_command        (the clock's lockstep rules)
    Agent.tick ──► question bytes ──► World.answer_request ──► reply bytes ──► checked_reply
    events, statuses ──► bytes ──► the run's metrics (deploy.metrics)
    the ground truth's track ──► from the world itself (world_sim.track_log), as for `pursuit run`

so the run's tracks are bit-identical to the distributed lockstep run's for the same
scenario and seed (tests/system/test_inprocess.py). Per tick the world observes, delivers
each robot's sensors, lets each agent tick in the scenario's order (their questions about
tick k are answered from the snapshot of tick k, as the world's queryables answer them,
whenever they come), and steps once every command is in: no deadline can pass, nothing
is late or missed.

What it leaves out: real time, external robots (a NAO's body is a process of its own),
the recorder (no session.rrd), liveliness, the router and the progress line. It writes what the sweep reads:
DIR/summary.json (the same episode fields as the launcher's, `topology` "in-process"),
DIR/tracks.npz, DIR/scenario.toml and DIR/controller.toml.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

from deploy.commands.agent import controller_params
from deploy.launcher import RunOptions, episode_summary, save_figure_inputs
from deploy.metrics import RunMetrics
from deploy.toml_writer import toml_text
from messages.codec import Message
from messages.keys import Keys, Kind
from messages.runtime import DropCounter, stop_on_signals
from messages.telemetry import Status
from messages.world import EpisodeEvent
from robot_agent.bodies import DirectBody
from robot_agent.process import QUESTION_KINDS, Agent, AgentOptions, checked_reply
from world_sim.process import Refusal, World, WorldOptions

log = logging.getLogger("inprocess")

TOPOLOGY = "in-process"


class _Telemetry:
    """A process's publishers, in-process: each put counted by key (as `CountedPublishers`
    counts) and handed, as bytes, to the reader of that name, if any."""

    def __init__(self, keys: dict[str, str], readers: dict[str, Callable[[bytes], None]]) -> None:
        self._keys = keys
        self._readers = readers
        self.published: dict[str, int] = {}

    def declare(self, name: str, key: str, **options: object) -> None:
        self._keys[name] = key

    def put(self, name: str, payload: bytes) -> None:
        key = self._keys[name]
        self.published[key] = self.published.get(key, 0) + 1
        reader = self._readers.get(name)
        if reader is not None:
            reader(payload)


@dataclass
class _Asked:
    """One sensor tick's questions, answered at once: per kind the reply's bytes or the
    world's refusal, and the key it was asked on."""

    tick: int
    replies: dict[str, tuple[str, bytes | Refusal]]


class _WorldSenses:
    """An agent's `Senses` in the world's process: a question's bytes go to the world's
    `answer_request` as they would come on its queryable, the reply's bytes through the
    agent's own checks (`checked_reply`)."""

    def __init__(self, world: World, keys: Keys, robot: str, drops: DropCounter) -> None:
        self.world = world
        self.robot = robot
        self.drops = drops
        self._keys = {"los": keys.los_query(robot), "obstacle": keys.obstacle_query(robot)}

    def ask(self, tick: int) -> _Asked:
        replies = {}
        for kind, (request_type, _) in QUESTION_KINDS.items():
            key = self._keys[kind]
            replies[kind] = (key, self.world.answer_request(kind, key, request_type(robot=self.robot, tick=tick).encode()))
        return _Asked(tick, replies)

    def answers(self, asked: object) -> dict[str, Message | None]:
        assert isinstance(asked, _Asked)
        out: dict[str, Message | None] = {}
        for kind, (key, reply) in asked.replies.items():
            if isinstance(reply, Refusal):
                self.drops.drop("reply", key, f"error: {reply.reason[:200]}")
                out[kind] = None
            else:
                out[kind] = checked_reply(reply, QUESTION_KINDS[kind][1], asked.tick, self.robot, key, self.drops)
        return out

    def drain(self, asked: object) -> None:
        """Nothing waits: the replies are there as soon as the questions are asked."""


class InProcessRun:
    """One lockstep episode of simulated robots in this process."""

    def __init__(self, options: RunOptions, stop: threading.Event | None = None) -> None:
        o = options
        if o.clock != "lockstep":
            raise ValueError("the in-process runner is lockstep only: use `pursuit run --realtime` for real time")
        if o.scenario.external_robots:
            raise ValueError(f"the in-process runner simulates every robot; {', '.join(o.scenario.external_robots)} "
                             "is external (a body of its own): use `pursuit run`")
        if o.record or o.view is not None:
            raise ValueError("the in-process runner does not record: give record=False (`--no-record`)")
        self.options = o
        self.stop = stop or threading.Event()
        self.session_name = o.session or f"inproc-{os.getpid()}-{int(time.time()) % 100000}"
        self.keys = Keys(self.session_name)
        self.metrics = RunMetrics({r.name: r.role for r in o.scenario.robots})
        self.events: list[EpisodeEvent] = []
        self.started_at: float | None = None
        self.ended_at: float | None = None
        world_out = _Telemetry({"state": self.keys.world_state(), "progress": self.keys.world_progress(),
                                "events": self.keys.world_events(), "episode": self.keys.episode()},
                               {"events": self._on_event})
        o.out.mkdir(parents=True, exist_ok=True)
        self.world = World(WorldOptions(scenario=o.scenario, session=self.session_name, clock="lockstep",
                                        deadline_s=o.deadline_ms / 1e3, wait_agents_s=0.0, fidelity=o.fidelity,
                                        actuation_delay=o.body_delay, keep_track=True),
                           None, self.stop, publishers=world_out)
        # The agents' parameters as `pursuit agent --params DIR/controller.toml --control-period P`
        # reads them for a body the world simulates.
        params_file = o.out / "controller.toml"
        params_file.write_text(toml_text(dict(o.scenario.controller)))
        params, period = controller_params(argparse.Namespace(body="world", params=params_file, actuation_delay=o.body_delay,
                                                              control_period=o.scenario.control_period_s))
        self.agents: dict[str, Agent] = {}
        for robot in o.scenario.robots:
            agent_options = AgentOptions(name=robot.name, role=robot.role, session=self.session_name,
                                         fidelity=o.fidelity, params=params, sensor_rate_hz=o.sensor_rate_hz or None,
                                         control_period_s=period)
            out = _Telemetry({}, {"status": self._on_status})
            agent = Agent(agent_options, None, self.stop, publishers=out)
            out.declare("status", self.keys.status(robot.name))
            out.declare("plan", self.keys.plan(robot.name))
            body = DirectBody(self.keys, robot.name, Kind.SENSORS.type_at(o.fidelity), agent.drops,
                              self.world.take_command, o.scenario.control_period_s)
            agent.declare(body=body, senses=_WorldSenses(self.world, self.keys, robot.name, agent.drops))
            self.agents[robot.name] = agent

    # --- the readers of the telemetry -------------------------------------------------------------

    def _on_event(self, payload: bytes) -> None:
        event = EpisodeEvent.decode(payload)
        self.events.append(event)
        if event.kind == "start" and self.started_at is None:
            self.started_at = time.monotonic()
        elif event.kind == "end":
            self.ended_at = time.monotonic()

    def _on_status(self, payload: bytes) -> None:
        self.metrics.on_status(Status.decode(payload))

    # --- the run ----------------------------------------------------------------------------------

    def _advance(self, tick: int, started: float) -> None:
        """`World.play`'s step: the sensors of ``tick`` to every body, every agent's tick
        (its command straight to the world's clock), then the world's step."""
        world = self.world
        world.clock.open(tick)
        for robot, agent in self.agents.items():
            agent.body.deliver(world.physics.proprioception(robot, tick).encode())  # type: ignore[union-attr]
        for robot, agent in self.agents.items():
            sensed = agent.body.read(0.0)  # type: ignore[union-attr]
            if sensed is not None:
                agent.tick(sensed)
        busy = time.perf_counter() - started
        outcome = world.clock.close()
        resumed = time.perf_counter()
        world.conclude(tick, outcome)
        world.tick_costs.append(busy + time.perf_counter() - resumed)

    def run(self) -> dict[str, Any]:
        o = self.options
        wall_start = time.monotonic()
        failures: list[str] = []
        world_summary: dict[str, Any] = {}
        try:
            world_summary = json.loads(json.dumps(self.world.play(self._advance)))
        except Exception as exc:  # a controller or world bug: said in the summary, as a process's death is
            log.exception("inprocess: the episode failed")
            failures.append(f"in-process run failed: {exc!r}"[:300])
        # The world's track as it kept it, however the episode ended (a failed one too).
        self.metrics.use_world_tracks(self.world.track_log.arrays())  # type: ignore[union-attr]
        agents = {name: json.loads(json.dumps(agent.summary())) for name, agent in self.agents.items()}
        wall = None if self.started_at is None else (self.ended_at or time.monotonic()) - self.started_at
        summary = {
            **episode_summary(o, TOPOLOGY, self.session_name, self.metrics, self.events, world_summary, agents,
                              wall, failures),
            "failure": "; ".join(failures) or None,
            "launcher_wall_time_s": round(time.monotonic() - wall_start, 3),
        }
        (o.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        save_figure_inputs(o, self.metrics)
        return summary


def run_inprocess(options: RunOptions) -> dict[str, Any]:
    """The whole in-process run; SIGINT/SIGTERM end the episode cleanly (the summary still
    written)."""
    stop = threading.Event()
    with stop_on_signals(stop):
        return InProcessRun(options, stop).run()


__all__ = ["InProcessRun", "run_inprocess"]
