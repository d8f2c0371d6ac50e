"""The world's sensing service: turns an agent's request into the reply its sensors would
give, from the latest ground-truth snapshot, using the oracle's geometry.

The world loop calls `update` once per tick with every robot's pose; the query handlers
(Zenoh threads) call `line_of_sight` / `closest_obstacle` concurrently, so the snapshot is
swapped under a lock and never mutated.

Decisions:
- Whom a robot looks for: the nearest robot of the other role that it sees; when it sees
  none, the nearest one, reported not visible.
- A camera's rate (`sensing.line_of_sight_rate_hz`): line-of-sight measurements are taken
  at every n-th tick (n = control rate / camera rate, from tick 0) and held in between; the
  reply's tick and time are the measurement's, which may precede the request's. Obstacle
  sensing is measured at the current tick.
- The reply describes the world's latest tick whatever tick the request names: a late
  asker learns how old the answer is from the reply's tick.
- Noise draws come from a generator seeded by (noise seed, robot, measurement tick, kind),
  so a run's answers do not depend on the order or number of queries.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from messages.sensing import LineOfSightReply, LineOfSightRequest, ObstacleReply, ObstacleRequest
from world_sim.oracle import Pose, SensingOracle, SensorNoise, Sighting
from world_sim.scenario import Scenario

_LINE_OF_SIGHT, _OBSTACLE = 0, 1


class SensingError(ValueError):
    """A well-formed request the world cannot answer (unknown robot, episode not begun)."""


@dataclass(frozen=True)
class _Snapshot:
    tick: int
    time: float
    poses: Mapping[str, Pose]


class SensingService:
    def __init__(self, scenario: Scenario) -> None:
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
        self._lock = threading.Lock()
        self._now: _Snapshot | None = None
        self._camera: _Snapshot | None = None  # the poses of the last line-of-sight measurement
        self._sightings: dict[str, LineOfSightReply] = {}

    def update(self, tick: int, time: float, poses: Mapping[str, Pose]) -> None:
        missing = set(self._roles) - set(poses)
        if missing:
            raise ValueError(f"poses lack robots {sorted(missing)}")
        snapshot = _Snapshot(tick, time, dict(poses))
        with self._lock:
            self._now = snapshot
            if self._camera is None or tick % self.hold_ticks == 0 or tick - self._camera.tick >= self.hold_ticks:
                self._camera = snapshot
                self._sightings = {}

    def line_of_sight(self, request: LineOfSightRequest) -> LineOfSightReply:
        asker = self._known(request.robot)
        with self._lock:
            camera = self._camera
            cached = self._sightings.get(asker)
        if camera is None:
            raise SensingError("the episode has not begun: no measurement yet")
        if cached is not None:
            return cached
        reply = self._measure_line_of_sight(asker, camera)
        with self._lock:
            if self._camera is camera:  # not replaced meanwhile by a newer measurement
                self._sightings[asker] = reply
        return reply

    def closest_obstacle(self, request: ObstacleRequest) -> ObstacleReply:
        asker = self._known(request.robot)
        with self._lock:
            now = self._now
        if now is None:
            raise SensingError("the episode has not begun: no measurement yet")
        rng = self._rng(asker, now.tick, _OBSTACLE)
        seen = self.oracle.closest_obstacle(now.poses[asker], self._fov[asker], self._max_range, rng)
        return ObstacleReply(robot=asker, tick=now.tick, time=now.time, found=seen.found,
                             field_of_view=self._fov[asker], max_range=self._max_range,
                             range=seen.range, bearing=seen.bearing)

    def _measure_line_of_sight(self, asker: str, camera: _Snapshot) -> LineOfSightReply:
        role = self._roles[asker]
        opponents = [name for name, other in self._roles.items() if other != role]
        if not opponents:
            raise SensingError(f"{asker} has no opponent in this scenario")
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

    def _known(self, robot: str) -> str:
        if robot not in self._roles:
            raise SensingError(f"no robot {robot!r} in this episode")
        return robot

    def _rng(self, robot: str, tick: int, kind: int) -> np.random.Generator | None:
        if not self._noisy:
            return None
        return np.random.default_rng([self._noise_seed, self._index[robot], tick, kind])
