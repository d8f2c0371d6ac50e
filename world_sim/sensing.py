"""The world's sensing service: turns an agent's request into the reply its sensors would
give at the tick the request names, from that tick's ground-truth snapshot, using the
oracle's geometry.

The world loop calls `update` once per tick with every robot's pose, and whoever answers
the questions calls `line_of_sight` / `closest_obstacle` (or `answer`, which also gives the
encoded reply): the world process answers them on its loop, but the service may be asked
from any thread, so the history is changed under a lock and a snapshot is never mutated. Every reply is computed once per tick and asker and then held with its tick
(a camera's line of sight once per measurement): the world loop may compute the answers it
expects to be asked for ahead of the question (`prepare`), off the question's way, and the
handler then only looks them up. Whoever computes a reply first, it is the same reply: a
reply depends only on the snapshot and the seeded noise, so when it is computed changes
nothing (lockstep runs stay repeatable).

Decisions:
- Whom a robot looks for: the nearest robot of the other role that it sees; when it sees
  none, the nearest one, reported not visible.
- A camera's rate (`sensing.line_of_sight_rate_hz`): line-of-sight measurements are taken
  at every n-th tick (n = control rate / camera rate, from tick 0) and held in between; the
  reply's tick and time are the measurement's, which may precede the request's. Obstacle
  sensing is measured at the current tick.
- A request is answered from the snapshot of the tick it names, even when the world has
  stepped on since: an agent asks at tick k and uses the answer from tick k+1 on, and in
  lockstep the world may already be at k+1 when the question arrives. Answering from the
  latest snapshot instead would make the answer depend on that race. The last
  `history_ticks` snapshots are held (1 s at 100 Hz by default); a request for a tick not
  held (evicted, or not reached yet) is refused with `TickNotHeld`, which says which ticks
  are held.
- Noise draws come from a generator seeded by (noise seed, robot, measurement tick, kind),
  so a run's answers do not depend on the order or number of queries.
- An external robot (world_sim.external) may be lost at a tick: the world does not know
  where it is. Its own questions about that tick are refused with the reason; to the others
  it is not there (not seen; when every opponent is lost, the nearest is reported not
  visible as the first of them). Its questions name its own body's ticks, not the world's:
  `answer_newest` answers them from the newest snapshot, and the reply names the asked tick.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from messages.sensing import LineOfSightReply, LineOfSightRequest, ObstacleReply, ObstacleRequest
from world_sim.oracle import Pose, SensingOracle, SensorNoise, Sighting
from world_sim.scenario import Scenario

_LINE_OF_SIGHT, _OBSTACLE = 0, 1
HISTORY_TICKS = 100


class SensingError(ValueError):
    """A well-formed request the world cannot answer (unknown robot, episode not begun)."""


class TickNotHeld(SensingError):
    """A request for a tick whose snapshot the world does not hold (any more, or yet)."""


@dataclass(frozen=True)
class _Snapshot:
    tick: int
    time: float
    poses: Mapping[str, Pose]
    lost: Mapping[str, str] = field(default_factory=dict)  # robot -> why the world does not know its pose


@dataclass(frozen=True)
class _Held:
    """What the world knows of one tick: its snapshot, the camera's last measurement at or
    before it, and that measurement's line-of-sight replies, computed once per asker."""

    now: _Snapshot
    camera: _Snapshot
    sightings: dict[str, LineOfSightReply] = field(default_factory=dict)  # shared by a camera's ticks
    obstacles: dict[str, ObstacleReply] = field(default_factory=dict)  # this tick's, per asker
    # The encoded replies, per (kind, asker); line of sight shared by a camera's ticks.
    sighting_payloads: dict[str, bytes] = field(default_factory=dict)
    obstacle_payloads: dict[str, bytes] = field(default_factory=dict)


class SensingService:
    def __init__(self, scenario: Scenario, history_ticks: int = HISTORY_TICKS) -> None:
        if history_ticks < 1:
            raise ValueError(f"history_ticks must be at least 1, got {history_ticks!r}")
        sensing = scenario.sensing
        self.oracle = SensingOracle(scenario.obstacles,
                                    SensorNoise(sensing.bearing_noise_std_rad, sensing.range_noise_std_m))
        self._roles = {robot.name: robot.role for robot in scenario.robots}
        self._index = {robot.name: i for i, robot in enumerate(scenario.robots)}
        self._fov = {robot.name: scenario.field_of_view(robot.name) for robot in scenario.robots}
        self._max_range = sensing.max_range_m
        rate = sensing.line_of_sight_rate_hz
        self.hold_ticks = 1 if rate is None else max(1, round(1.0 / (rate * scenario.control_period_s)))
        self._noise_seed = scenario.noise_seed
        self._noisy = sensing.bearing_noise_std_rad > 0.0 or sensing.range_noise_std_m > 0.0
        self.history_ticks = history_ticks
        self._lock = threading.Lock()
        self._history: OrderedDict[int, _Held] = OrderedDict()  # by tick, oldest first
        self._last: _Held | None = None

    def update(self, tick: int, time: float, poses: Mapping[str, Pose], lost: Mapping[str, str] | None = None) -> None:
        """The snapshot of ``tick``: every robot's pose, or (``lost``) why it has none."""
        lost = dict(lost or {})
        missing = set(self._roles) - set(poses) - set(lost)
        if missing:
            raise ValueError(f"poses lack robots {sorted(missing)}")
        snapshot = _Snapshot(tick, time, dict(poses), lost)
        with self._lock:
            last = self._last
            if last is not None and tick <= last.now.tick:
                raise ValueError(f"tick {tick} after tick {last.now.tick}")
            if last is None or tick % self.hold_ticks == 0 or tick - last.camera.tick >= self.hold_ticks:
                held = _Held(snapshot, snapshot)
            else:  # the camera's measurement (and its replies) are held from the tick it was taken
                held = _Held(snapshot, last.camera, last.sightings, sighting_payloads=last.sighting_payloads)
            self._history[tick] = self._last = held
            while len(self._history) > self.history_ticks:
                self._history.popitem(last=False)

    def held_ticks(self) -> tuple[int, int] | None:
        """The oldest and newest tick a request may name, or None before the first."""
        with self._lock:
            if not self._history:
                return None
            return next(iter(self._history)), self._last.now.tick  # type: ignore[union-attr]

    def line_of_sight(self, request: LineOfSightRequest) -> LineOfSightReply:
        return self._line_of_sight(self._known(request.robot), self._held(request.tick))[0]

    def closest_obstacle(self, request: ObstacleRequest) -> ObstacleReply:
        return self._closest_obstacle(self._known(request.robot), self._held(request.tick))[0]

    def answer(self, request: LineOfSightRequest | ObstacleRequest) -> tuple[LineOfSightReply | ObstacleReply, bytes]:
        """The reply to a request (of either kind) and its encoding, computed once."""
        asker, held = self._known(request.robot), self._held(request.tick)
        if isinstance(request, LineOfSightRequest):
            return self._line_of_sight(asker, held)
        return self._closest_obstacle(asker, held)

    def answer_newest(self, request: LineOfSightRequest | ObstacleRequest) -> tuple[LineOfSightReply | ObstacleReply, bytes]:
        """The reply from the newest snapshot, naming the request's tick: for a robot whose
        ticks are its own body's (an external robot), not the world's."""
        asker = self._known(request.robot)
        with self._lock:
            held = self._last
        if held is None:
            raise SensingError("the episode has not begun: no measurement yet")
        reply, _ = self.answer_from(asker, held, request)
        reply = dataclasses.replace(reply, tick=request.tick)
        return reply, reply.encode()

    def answer_from(self, asker: str, held: _Held, request: LineOfSightRequest | ObstacleRequest):
        if isinstance(request, LineOfSightRequest):
            return self._line_of_sight(asker, held)
        return self._closest_obstacle(asker, held)

    def newest_time(self) -> float | None:
        """The time of the newest snapshot, or None before the first."""
        with self._lock:
            return None if self._last is None else self._last.now.time

    def prepare(self, tick: int, line_of_sight: tuple[str, ...] = (), obstacle: tuple[str, ...] = ()) -> None:
        """Compute the replies of ``tick`` for these askers now, ahead of their questions
        (a tick not held, or an unknown robot, is left for the question to be refused)."""
        with self._lock:
            held = self._history.get(tick)
        if held is None:
            return
        for asker in line_of_sight:
            if asker in self._roles and asker not in held.now.lost:
                self._line_of_sight(asker, held)
        for asker in obstacle:
            if asker in self._roles and asker not in held.now.lost:
                self._closest_obstacle(asker, held)

    def _line_of_sight(self, asker: str, held: _Held) -> tuple[LineOfSightReply, bytes]:
        if asker in held.camera.lost:
            raise SensingError(held.camera.lost[asker])
        with self._lock:
            cached = held.sightings.get(asker)
            if cached is not None:
                return cached, held.sighting_payloads[asker]
        reply = self._measure_line_of_sight(asker, held.camera)
        payload = reply.encode()
        with self._lock:
            if held.sightings.setdefault(asker, reply) is reply:  # the first one computed is kept
                held.sighting_payloads[asker] = payload
            return held.sightings[asker], held.sighting_payloads[asker]

    def _closest_obstacle(self, asker: str, held: _Held) -> tuple[ObstacleReply, bytes]:
        if asker in held.now.lost:
            raise SensingError(held.now.lost[asker])
        with self._lock:
            cached = held.obstacles.get(asker)
            if cached is not None:
                return cached, held.obstacle_payloads[asker]
        now = held.now
        rng = self._rng(asker, now.tick, _OBSTACLE)
        seen = self.oracle.closest_obstacle(now.poses[asker], self._fov[asker], self._max_range, rng)
        reply = ObstacleReply(robot=asker, tick=now.tick, time=now.time, found=seen.found,
                              field_of_view=self._fov[asker], max_range=self._max_range,
                              range=seen.range, bearing=seen.bearing)
        payload = reply.encode()
        with self._lock:
            if held.obstacles.setdefault(asker, reply) is reply:
                held.obstacle_payloads[asker] = payload
            return held.obstacles[asker], held.obstacle_payloads[asker]

    def _measure_line_of_sight(self, asker: str, camera: _Snapshot) -> LineOfSightReply:
        role = self._roles[asker]
        opponents = [name for name, other in self._roles.items() if other != role]
        if not opponents:
            raise SensingError(f"{asker} has no opponent in this scenario")
        located = [name for name in opponents if name in camera.poses]
        if not located:  # every opponent lost: nobody to see
            return LineOfSightReply(robot=asker, target=opponents[0], tick=camera.tick, time=camera.time,
                                    visible=False, bearing=None, range=None)
        opponents = located
        pose = camera.poses[asker]
        fov = self._fov[asker]
        with_range = role == "evader"  # A2: only the evader measures distance

        def distance(name: str) -> float:
            other = camera.poses[name]
            return math.hypot(other.x - pose.x, other.y - pose.y)

        by_distance = sorted(opponents, key=distance)
        exact = {name: self.oracle.line_of_sight(pose, camera.poses[name], fov, with_range) for name in by_distance}
        target = next((name for name in by_distance if exact[name].visible), by_distance[0])
        sighting: Sighting = exact[target]
        rng = self._rng(asker, camera.tick, _LINE_OF_SIGHT)
        if sighting.visible and rng is not None:
            sighting = self.oracle.line_of_sight(pose, camera.poses[target], fov, with_range, rng)
        return LineOfSightReply(robot=asker, target=target, tick=camera.tick, time=camera.time,
                                visible=sighting.visible, bearing=sighting.bearing, range=sighting.range)

    def _held(self, tick: int) -> _Held:
        with self._lock:
            held = self._history.get(tick)
            if held is not None:
                return held
            if not self._history:
                raise SensingError("the episode has not begun: no measurement yet")
            oldest, newest = next(iter(self._history)), self._last.now.tick  # type: ignore[union-attr]
        when = "not reached yet" if tick > newest else "no longer held"
        raise TickNotHeld(f"tick {tick} is {when}: the world holds ticks {oldest}..{newest}")

    def _known(self, robot: str) -> str:
        if robot not in self._roles:
            raise SensingError(f"no robot {robot!r} in this episode")
        return robot

    def _rng(self, robot: str, tick: int, kind: int) -> np.random.Generator | None:
        if not self._noisy:
            return None
        return np.random.default_rng([self._noise_seed, self._index[robot], tick, kind])
