"""The sensing oracle: what a robot's own sensors would tell it, computed from the world's
ground truth (assumptions A2 and A3 of the paper), in the robot's own frame.

Pure geometry in the floor plane, numpy only. A robot is the ground projection of its
torso with the torso's yaw (`Pose`); obstacles are the scenario's cylinders (circles) and
boxes (rectangles turned by their yaw). Bearings are measured from the robot's x axis,
counter-clockwise positive, in [-π, π); ranges in metres. A field of view is a full angle
centred on the x axis; a point exactly on its edge is inside.

Decisions:
- Line of sight (A2) has no range limit, only the field of view and occlusion: it is
  blocked when the segment between the two torsos passes through an obstacle's interior
  (grazing a surface does not block). Obstacles block whatever their height, and robots
  never block each other.
- Closest obstacle (A3) is the closest point of the *visible part* of the obstacles: the
  points of their outlines inside the field-of-view sector and within range. For a convex
  obstacle that point is either its closest point overall (when that lies in the sector)
  or where one of the sector's two edge rays first enters it, so both cases are exact and
  cheap. Occlusion needs no extra test: anything hiding a point is nearer along the same
  ray. A robot standing inside an obstacle (penetration) reads range 0 towards its centre.
- Noise is added after deciding visibility, to the bearing and range of a true sighting,
  from a generator the caller passes in (None: exact), so the caller decides how draws are
  seeded; a noisy bearing is wrapped, a noisy range clipped to [0, max range].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from messages.angles import FULL_CIRCLE, wrap_angle
from world_sim.scene import Obstacle

# Rounding slack for "on the edge of the field of view is inside", so that answers do not
# flip when the whole world is rotated and translated.
_EDGE_SLACK = 1e-12


@dataclass(frozen=True)
class Pose:
    """A robot's planar pose in the world: torso ground projection (m) and yaw (rad)."""

    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class Sighting:
    """Line of sight to another robot, in the asker's frame."""

    visible: bool
    bearing: float | None = None  # rad, when visible
    range: float | None = None  # m, when visible and asked for


@dataclass(frozen=True)
class ObstacleSighting:
    """The closest visible obstacle point, in the asker's frame."""

    found: bool
    range: float | None = None  # m, to the obstacle's surface
    bearing: float | None = None  # rad


@dataclass(frozen=True)
class SensorNoise:
    bearing_std: float = 0.0  # rad
    range_std: float = 0.0  # m

    def __post_init__(self) -> None:
        for name in ("bearing_std", "range_std"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"SensorNoise.{name} must be a finite number >= 0, got {value!r}")


def in_field_of_view(bearing: float, field_of_view: float) -> bool:
    return field_of_view >= FULL_CIRCLE or abs(bearing) <= field_of_view / 2 + _EDGE_SLACK


class SensingOracle:
    """Answers sensing questions about a fixed set of obstacles (the world's are static)."""

    def __init__(self, obstacles: Sequence[Obstacle], noise: SensorNoise = SensorNoise()) -> None:
        self.noise = noise
        circles = [o for o in obstacles if o.kind == "cylinder"]
        boxes = [o for o in obstacles if o.kind == "box"]
        self._circle_centres = np.array([[o.x, o.y] for o in circles], dtype=float).reshape(-1, 2)
        self._circle_radii = np.array([o.radius for o in circles], dtype=float)
        self._box_centres = np.array([[o.x, o.y] for o in boxes], dtype=float).reshape(-1, 2)
        # Rows are the box's own axes in world coordinates: local = axes @ (p - centre).
        self._box_axes = np.array([[[math.cos(o.yaw), math.sin(o.yaw)], [-math.sin(o.yaw), math.cos(o.yaw)]]
                                   for o in boxes], dtype=float).reshape(-1, 2, 2)
        self._box_half = np.array([[o.half_x, o.half_y] for o in boxes], dtype=float).reshape(-1, 2)

    # --- the two questions ---------------------------------------------------------------

    def line_of_sight(self, asker: Pose, other: Pose, field_of_view: float, with_range: bool,
                      rng: np.random.Generator | None = None) -> Sighting:
        """Whether ``asker`` sees ``other``: bearing in the asker's frame, and the torso-to-
        torso range when ``with_range`` (an evader's range sensor, A2)."""
        dx, dy = other.x - asker.x, other.y - asker.y
        bearing = wrap_angle(math.atan2(dy, dx) - asker.yaw)
        if not in_field_of_view(bearing, field_of_view):
            return Sighting(False)
        if self.occluded((asker.x, asker.y), (other.x, other.y)):
            return Sighting(False)
        distance = math.hypot(dx, dy)
        bearing, distance = self._noisy(bearing, distance, rng, math.inf)
        return Sighting(True, bearing, distance if with_range else None)

    def closest_obstacle(self, asker: Pose, field_of_view: float, max_range: float,
                         rng: np.random.Generator | None = None) -> ObstacleSighting:
        """The closest point of the obstacles' visible part (see the module's decisions)."""
        point = np.array([asker.x, asker.y])
        ranges, directions = self._closest_points(point)
        bearings = np.array([wrap_angle(math.atan2(d[1], d[0]) - asker.yaw) for d in directions])
        best_range, best_bearing = math.inf, None
        for distance, bearing in zip(ranges.tolist(), bearings.tolist()):
            if distance < best_range and in_field_of_view(bearing, field_of_view):
                best_range, best_bearing = distance, bearing
        if field_of_view < FULL_CIRCLE:
            for side in (1.0, -1.0):
                edge = side * field_of_view / 2
                entry = self._ray_entry(point, asker.yaw + edge)
                if entry < best_range:
                    best_range, best_bearing = entry, wrap_angle(edge)
        if best_bearing is None or best_range > max_range:
            return ObstacleSighting(False)
        bearing, distance = self._noisy(best_bearing, best_range, rng, max_range)
        return ObstacleSighting(True, distance, bearing)

    # --- geometry --------------------------------------------------------------------------

    def occluded(self, a: Sequence[float], b: Sequence[float]) -> bool:
        """Whether the segment a-b passes through the interior of an obstacle."""
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        segment = b - a
        length2 = float(segment @ segment)
        if len(self._circle_radii):
            if length2 > 0.0:
                t = np.clip((self._circle_centres - a) @ segment / length2, 0.0, 1.0)
            else:
                t = np.zeros(len(self._circle_radii))
            nearest = a + t[:, None] * segment
            if np.any(np.linalg.norm(self._circle_centres - nearest, axis=1) < self._circle_radii):
                return True
        if len(self._box_half):
            origin = np.einsum("kij,kj->ki", self._box_axes, a - self._box_centres)
            direction = np.einsum("kij,j->ki", self._box_axes, segment)
            enter, leave = _slab_interval(origin, direction, self._box_half)
            # Strictly positive overlap with [0, 1]: a segment along a face only grazes it.
            if np.any(np.maximum(enter, 0.0) < np.minimum(leave, 1.0)):
                return True
        return False

    def _closest_points(self, point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per obstacle: the distance from ``point`` to its outline (0 inside) and the world
        direction towards that closest point (towards the centre when inside)."""
        ranges, directions = [], []
        if len(self._circle_radii):
            towards = self._circle_centres - point
            distance = np.linalg.norm(towards, axis=1)
            ranges.append(np.maximum(distance - self._circle_radii, 0.0))
            directions.append(towards)
        if len(self._box_half):
            local = np.einsum("kij,kj->ki", self._box_axes, point - self._box_centres)
            to_surface = np.clip(local, -self._box_half, self._box_half) - local
            distance = np.linalg.norm(to_surface, axis=1)
            inside = distance == 0.0
            to_surface[inside] = -local[inside]
            ranges.append(distance)
            # Back to world axes: the axes matrix is orthonormal, its transpose inverts it.
            directions.append(np.einsum("kji,kj->ki", self._box_axes, to_surface))
        if not ranges:
            return np.zeros(0), np.zeros((0, 2))
        return np.concatenate(ranges), np.concatenate(directions)

    def _ray_entry(self, point: np.ndarray, angle: float) -> float:
        """Distance along the ray from ``point`` at world ``angle`` to the first obstacle it
        enters (0 when it starts inside one); inf when it hits none."""
        direction = np.array([math.cos(angle), math.sin(angle)])
        best = math.inf
        if len(self._circle_radii):
            offset = point - self._circle_centres
            half_b = offset @ direction
            c = np.einsum("ij,ij->i", offset, offset) - self._circle_radii ** 2
            disc = half_b ** 2 - c
            with np.errstate(invalid="ignore"):
                t = np.where(c <= 0.0, 0.0, -half_b - np.sqrt(disc))
            hits = (c <= 0.0) | ((disc >= 0.0) & (t >= 0.0))
            if np.any(hits):
                best = min(best, float(t[hits].min()))
        if len(self._box_half):
            origin = np.einsum("kij,kj->ki", self._box_axes, point - self._box_centres)
            local_direction = np.einsum("kij,j->ki", self._box_axes, direction)
            enter, leave = _slab_interval(origin, local_direction, self._box_half)
            entry = np.maximum(enter, 0.0)
            hits = entry <= leave
            if np.any(hits):
                best = min(best, float(entry[hits].min()))
        return best

    def _noisy(self, bearing: float, distance: float, rng: np.random.Generator | None,
               max_range: float) -> tuple[float, float]:
        if rng is None or (self.noise.bearing_std == 0.0 and self.noise.range_std == 0.0):
            return bearing, distance
        bearing = wrap_angle(bearing + self.noise.bearing_std * float(rng.standard_normal()))
        distance = min(max(distance + self.noise.range_std * float(rng.standard_normal()), 0.0), max_range)
        return bearing, distance


def _slab_interval(origin: np.ndarray, direction: np.ndarray, half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For lines origin + t·direction in each box's own frame (rows), the parameter
    interval [enter, leave] inside the box |x| <= half; empty (enter > leave) on a miss.
    A line parallel to a face and not strictly between the two faces misses."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half - origin) / direction
        t2 = (half - origin) / direction
    parallel = direction == 0.0
    between = np.abs(origin) < half
    low = np.where(parallel, np.where(between, -np.inf, np.inf), np.minimum(t1, t2))
    high = np.where(parallel, np.where(between, np.inf, -np.inf), np.maximum(t1, t2))
    return low.max(axis=1), high.min(axis=1)
