"""Random obstacle fields around the open-field limit cycle, seeded, for sweeps.

The robots start as in every shipped scenario (the pursuer 1.2 m from the evader, walking
straight at it; `deploy/scenarios/open.toml`, whose sensing and Section V controller the
fields keep). Without obstacles they settle on a circle of radius about 0.64 m centred near
(-0.1, 0.7): the open-field cycle. A field puts its obstacles on and around that cycle, so
that they stand in the robots' way:

- the count is drawn uniformly from ``FieldSpec.count`` (inclusive);
- each obstacle is a cylinder (probability ``cylinder_share``, radius uniform in
  ``radius_m``) or a box (half sides each uniform in ``half_side_m``, yaw uniform in [0, π));
- its centre lies on the cycle (within ``on_cycle_band_m`` of it, at a uniform angle) for
  the first obstacle of every field and, with probability ``on_cycle_share``, for each
  later one; otherwise it is uniform over the disc of radius ``CYCLE_RADIUS + spread_m``
  about the cycle's centre: inside the cycle, on it, and beyond it;
- it is kept when its outline is at least ``gap_m`` from every obstacle already placed
  (outlines sampled every 2 cm or finer), at least ``start_clear_m`` from each robot's start
  (torso to outline) and from the segment between the two starts (the first seconds are
  the paper's: the pursuer walks straight at the evader, both in view), else drawn again;
  after ``RESTART_AFTER`` rejections in a row the field so far is dropped and begun again.

The same seed always gives the same field (numpy's PCG64). A field that cannot be placed
within ``attempts`` draws is an error naming the spec, never a field with fewer obstacles.
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass
from typing import Any

import numpy as np

from deploy.paths import SCENARIO_DIR
from world_sim.scenario import scenario_from_mapping
from world_sim.scene import Obstacle, signed_distance

CYCLE_CENTRE = (-0.1, 0.7)  # m, world frame of the shipped starts (open.toml)
CYCLE_RADIUS = 0.64  # m, v̄ / (k π / 4) for Section V's v̄ = 0.1 m/s, k = 0.2
OUTLINE_STEP_M = 0.02
RESTART_AFTER = 300  # rejected draws in a row before a field is started again


@dataclass(frozen=True)
class FieldSpec:
    count: tuple[int, int] = (3, 5)
    gap_m: float = 0.9
    cylinder_share: float = 0.5
    radius_m: tuple[float, float] = (0.15, 0.35)
    half_side_m: tuple[float, float] = (0.1, 0.5)
    spread_m: float = 0.9
    on_cycle_share: float = 0.3
    on_cycle_band_m: float = 0.15
    start_clear_m: float = 0.5
    height_m: float = 0.6
    attempts: int = 20000

    def __post_init__(self) -> None:
        low, high = self.count
        if not 1 <= low <= high:
            raise ValueError(f"FieldSpec.count: want 1 <= low <= high, got {self.count}")
        for name in ("radius_m", "half_side_m"):
            a, b = getattr(self, name)
            if not 0.0 < a <= b:
                raise ValueError(f"FieldSpec.{name}: want 0 < low <= high, got {(a, b)}")
        for name in ("cylinder_share", "on_cycle_share"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"FieldSpec.{name}: want a probability, got {getattr(self, name)}")
        for name in ("gap_m", "spread_m", "on_cycle_band_m", "start_clear_m", "height_m"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"FieldSpec.{name}: want > 0, got {getattr(self, name)}")


# Sparse: the paper's Fig. 10 kind of field; dense: narrower gaps, more obstacles.
PRESETS = {
    "sparse": FieldSpec(count=(3, 5), gap_m=0.9, spread_m=1.2),
    "dense": FieldSpec(count=(5, 7), gap_m=0.6, radius_m=(0.15, 0.3), half_side_m=(0.1, 0.35), spread_m=1.1),
}


def _base() -> dict[str, Any]:
    with open(SCENARIO_DIR / "open.toml", "rb") as f:
        return tomllib.load(f)


def _starts(base: dict[str, Any]) -> list[tuple[float, float]]:
    return [(float(r["x"]), float(r["y"])) for r in base["robots"]]


def outline(obstacle: Obstacle, step: float = OUTLINE_STEP_M) -> np.ndarray:
    """Points on the obstacle's outline, at most ``step`` apart (n × 2)."""
    if obstacle.kind == "cylinder":
        n = max(16, math.ceil(2 * math.pi * obstacle.radius / step))
        a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
        return np.column_stack([obstacle.x + obstacle.radius * np.cos(a), obstacle.y + obstacle.radius * np.sin(a)])
    hx, hy = obstacle.half_x, obstacle.half_y
    corners = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
    points = []
    for (ax, ay), (bx, by) in zip(corners, corners[1:] + corners[:1]):
        n = max(2, math.ceil(math.hypot(bx - ax, by - ay) / step))
        t = np.linspace(0.0, 1.0, n, endpoint=False)
        points.append(np.column_stack([ax + t * (bx - ax), ay + t * (by - ay)]))
    local = np.vstack(points)
    c, s = math.cos(obstacle.yaw), math.sin(obstacle.yaw)
    return np.column_stack([obstacle.x + c * local[:, 0] - s * local[:, 1], obstacle.y + s * local[:, 0] + c * local[:, 1]])


def distances(obstacle: Obstacle, points: np.ndarray) -> np.ndarray:
    """`world_sim.scene.signed_distance` of every point (n × 2) at once."""
    dx, dy = points[:, 0] - obstacle.x, points[:, 1] - obstacle.y
    if obstacle.kind == "cylinder":
        return np.hypot(dx, dy) - obstacle.radius
    c, s = math.cos(obstacle.yaw), math.sin(obstacle.yaw)
    qx, qy = np.abs(c * dx + s * dy) - obstacle.half_x, np.abs(-s * dx + c * dy) - obstacle.half_y
    return np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0)) + np.minimum(np.maximum(qx, qy), 0.0)


def gap(a: Obstacle, b: Obstacle) -> float:
    """The distance between two obstacles' outlines (negative when they overlap)."""
    if a.kind == "cylinder" and b.kind == "cylinder":
        return math.hypot(a.x - b.x, a.y - b.y) - a.radius - b.radius
    return float(min(distances(b, outline(a)).min(), distances(a, outline(b)).min()))


def _radii(obstacle: Obstacle) -> tuple[float, float]:
    """Circles about the centre inside and around the outline."""
    if obstacle.kind == "cylinder":
        return obstacle.radius, obstacle.radius
    return min(obstacle.half_x, obstacle.half_y), math.hypot(obstacle.half_x, obstacle.half_y)


def apart(a: Obstacle, b: Obstacle, width: float) -> bool:
    """Whether the outlines are at least ``width`` apart; the circles inside and around
    each outline settle most pairs without sampling them."""
    centres = math.hypot(a.x - b.x, a.y - b.y)
    (inner_a, outer_a), (inner_b, outer_b) = _radii(a), _radii(b)
    if centres - outer_a - outer_b >= width:
        return True
    if centres - inner_a - inner_b < width:
        return False
    return gap(a, b) >= width


def segment_clearance(obstacle: Obstacle, p: tuple[float, float], q: tuple[float, float]) -> float:
    """The least distance from the segment p–q to the obstacle's outline (sampled)."""
    n = max(2, math.ceil(math.hypot(q[0] - p[0], q[1] - p[1]) / OUTLINE_STEP_M))
    t = np.linspace(0.0, 1.0, n + 1)
    return float(distances(obstacle, np.column_stack([p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])])).min())


def _draw(rng: np.random.Generator, spec: FieldSpec, on_cycle: bool) -> Obstacle:
    if on_cycle:
        r = CYCLE_RADIUS + rng.uniform(-spec.on_cycle_band_m, spec.on_cycle_band_m)
    else:
        r = (CYCLE_RADIUS + spec.spread_m) * math.sqrt(rng.random())  # uniform over the disc's area
    a = rng.uniform(0.0, 2 * math.pi)
    x, y = CYCLE_CENTRE[0] + r * math.cos(a), CYCLE_CENTRE[1] + r * math.sin(a)
    x, y = round(x, 3), round(y, 3)  # as a person would write the file
    if rng.random() < spec.cylinder_share:
        return Obstacle("cylinder", x, y, radius=round(rng.uniform(*spec.radius_m), 3), height=spec.height_m)
    return Obstacle("box", x, y, yaw=round(rng.uniform(0.0, math.pi), 3), half_x=round(rng.uniform(*spec.half_side_m), 3),
                    half_y=round(rng.uniform(*spec.half_side_m), 3), height=spec.height_m)


def random_obstacles(seed: int, spec: FieldSpec) -> list[Obstacle]:
    """The field of ``seed`` under ``spec`` (see the module docstring)."""
    rng = np.random.default_rng(seed)
    base = _base()
    starts = _starts(base)
    count = int(rng.integers(spec.count[0], spec.count[1] + 1))
    placed: list[Obstacle] = []
    rejected = 0
    for _ in range(spec.attempts):
        if len(placed) == count:
            return placed
        if rejected == RESTART_AFTER:  # the obstacles so far leave no room: start the field again
            placed, rejected = [], 0
        candidate = _draw(rng, spec, on_cycle=not placed or rng.random() < spec.on_cycle_share)
        if (any(signed_distance(candidate, x, y) < spec.start_clear_m for x, y in starts)
                or segment_clearance(candidate, starts[0], starts[1]) < spec.start_clear_m
                or not all(apart(candidate, other, spec.gap_m) for other in placed)):
            rejected += 1
            continue
        placed.append(candidate)
        rejected = 0
    if len(placed) == count:
        return placed
    raise ValueError(f"no field of {count} obstacles with gaps >= {spec.gap_m} m found in {spec.attempts} draws "
                     f"(seed {seed}, {spec}); widen spread_m or lower the count")


def _obstacle_table(obstacle: Obstacle) -> dict[str, Any]:
    table: dict[str, Any] = {"kind": obstacle.kind, "x": obstacle.x, "y": obstacle.y}
    if obstacle.kind == "cylinder":
        table["radius"] = obstacle.radius
    else:
        table.update(yaw=obstacle.yaw, half_x=obstacle.half_x, half_y=obstacle.half_y)
    table["height"] = obstacle.height
    return table


def random_scenario(seed: int, spec: FieldSpec, name: str | None = None) -> dict[str, Any]:
    """A whole scenario table (as a TOML file holds it) with the field of ``seed``; checked
    by the scenario loader before it is returned."""
    base = copy.deepcopy(_base())
    obstacles = random_obstacles(seed, spec)
    base["name"] = name or f"field-{seed}"
    base["description"] = (f"random field, seed {seed}: {len(obstacles)} obstacles, gaps >= {spec.gap_m:g} m, "
                           f"on and around the open-field cycle (pursuit scenario random)")
    base["seed"] = seed
    base["obstacles"] = [_obstacle_table(o) for o in obstacles]
    scenario_from_mapping(base)
    return base
